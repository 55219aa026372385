"""The LMI row block's compile-time layout: rows, stacked buffers and per-LMI views (design §4).

:class:`LmiLayout` validates the settings, declares the rows' pattern and allocates every
buffer the per-step work of :class:`pcbf_rt.constraints.lmi.LmiRows` (its subclass) writes:
the LMIs' data stacked column-wise (vec R, ∂vec R/∂k, the right-hand sides, vec ∂R/∂t) in one
array, the block's direction matrix Z (one row per eigen-cut or refinement slot), the −∞
penalty of unused slots, and the precompiled ``struct`` writers of the float path. Each LMI
sees its part through :class:`LmiState`'s views.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

import numpy as np

from pcbf_rt.constraints.base import (
    INF,
    BoolArray,
    FloatArray,
    Layout,
    RowBlock,
    StepContext,
    flat_view,
)
from pcbf_rt.constraints.matrix_constraint import MatrixConstraint
from pcbf_rt.errors import ProblemError

DEFAULT_N_REFINE = 10
"""Refinement rows per 2×2 LMI: |u − u_SDP| ≤ 7e-5 on the §4.2 replays and no guard
backtracking. Larger LMIs get more by default (:func:`default_n_refine`)."""
DEFAULT_TOL = 1e-6
"""Refinement stops once λ_min(Ṙ(k̇*) + γ_R R) ≥ −tol; tighter (1e-8) made DAQP cycle on the
nearly parallel last cuts (docs/lmi.md)."""


_NO_PACK = struct.Struct("")


def default_n_refine(r: int) -> int:
    """Refinement rows of an r×r LMI by default: max(DEFAULT_N_REFINE, r(r+1)/2 + r).

    At a repeated λ_min(R) = 0 the exact condition bounds Ṙ on a whole eigenspace, and the
    kept cuts must span the r(r+1)/2-dimensional space of symmetric Ṙ to hold it. Measured on
    the scaling benchmark's ellipse LMIs (P − 2b·I ⪰ 0, 600 steps, DAQP): with 10 rows the
    refinement ran out of rows on 181–333 steps for r = 5…8 (λ_min of the exact condition down
    to −1.2 at the kept answer) and the guard backtracked each of them; with r(r+1)/2 + r rows
    no step ran out for r = 3…8 and the kept answers met the exact condition to the 1e-6
    tolerance. 2×2 LMIs keep 10.
    """
    return max(DEFAULT_N_REFINE, r * (r + 1) // 2 + r)


class LmiState:
    """One LMI's views into its block's stacked buffers, and its scratch.

    The block stacks the LMIs' data column-wise: LMI i owns columns ``off : off + r²`` of the
    stacked vec(R), ∂vec(R)/∂k, vec(∂R/∂t) and of the direction matrix Z, and rows
    ``row0 : row0 + r + n_refine`` of the block: r eigen-cuts, then its refinement slots from
    ``first_slot`` (which also take the predicted cuts of a predicting block).
    """

    def __init__(self, c: MatrixConstraint, n_refine: int, row0: int, off: int,
                 predict: bool) -> None:
        r = c.size
        self.c, self.r, self.rr = c, r, r * r
        self.n_refine, self.row0, self.off = n_refine, row0, off
        self.predicts = predict and r == 2 and n_refine > 0
        """Whether the block writes this LMI's predicted cut (into a refinement slot)."""
        self.first_slot = row0 + r
        self.n_rows = r + n_refine
        self.final_pq: tuple[float, float] | None = None
        """(p, q) of λ_min's eigenvector of M at the last refinement pass (``proj2``)."""
        self.final_lam = 0.0
        """λ_min(M) at the last refinement pass (the prediction's binding test)."""
        self.prev_pq: tuple[float, float] | None = None
        """The same one step earlier (the prediction extrapolates from both)."""
        self.slot_pq: list[tuple[float, float]] = []
        """(p, q) of the cut held by each filled refinement slot (a predicting LMI's): a copy
        of the slots' rows of Z kept for the prediction's nearest-cut search, which reads it at
        0.65 µs for ten slots against 1.6 µs reading the rows back (timeit)."""
        self.pred_slot = -1
        """The slot holding this step's predicted cut, −1 once a refinement cut took it."""
        self.pred_pq = (0.0, 0.0)
        """(p, q) of this step's predicted cut."""
        self.cols: tuple[int, ...] = ()
        # views into the block's stacked buffers, set by LmiRows.pattern
        self.R: FloatArray = np.zeros((r, r))
        self.dR: FloatArray = np.zeros((0, r, r))
        self.dRt: FloatArray = np.zeros((r, r))
        self.eig = np.zeros(r)
        """Eigenvalues of R, ascending (r > 2; a 2×2 LMI's are ``eig2``)."""
        self.eig2 = (0.0, 0.0)
        """(λ_min, λ_max) of a 2×2 LMI's R at the current step."""
        self.V = np.zeros((r, r))
        self.W3 = np.zeros((r, r, r))
        self.W = self.W3.reshape(r * r, r)
        self.M = np.zeros(r * r)
        """View of the block's stacked vec M = vec(Ṙ(k̇) + γ_R R) (set by LmiRows.pattern)."""
        self.Z_slots = np.zeros((n_refine, r * r))
        """View of Z's refinement-slot rows and this LMI's columns (set by LmiRows.pattern)."""
        self.wM = np.zeros(r)
        self.VM = np.zeros((r, r))
        self.ZZ = np.zeros((r, r))
        self.slack = np.zeros(n_refine)
        self.guard_R = np.zeros((r, r))
        self.small = r == 2
        """Closed-form 2×2 eigen-decompositions on floats (``lmi_small.proj2``)."""
        self.value2 = r == 2 and type(c).value2 is not MatrixConstraint.value2
        """The guard reads R through ``c.value2`` (floats)."""
        self.floats = (r == 2 and not c.time_varying
                       and type(c).evaluate2 is not MatrixConstraint.evaluate2)
        """Fill reads R and ∂R/∂k through ``c.evaluate2`` (floats)."""
        self.eig_rows_at = 0
        """Byte offset of the LMI's first eigen-cut entry in the block's Z."""
        self.pack_eig = _NO_PACK
        """Writes both eigen-cut rows of Z (2×2 LMIs; set by LmiRows.pattern)."""
        self.used = 0
        """Refinement cuts added in the current step (the report's ``rounds``)."""
        self.filled = 0
        """Refinement slots holding a cut (kept across steps, re-evaluated by fill)."""
        self.lam_at: tuple[list[float] | None, float] = (None, 0.0)
        """λ_min(Ṙ(k̇) + γ_R R) last computed by refine, with the k̇ it was computed at."""


class LmiLayout(RowBlock):
    """The rows and buffers of an LMI block (module doc); :class:`LmiRows` fills them.

    Attributes:
        constraints: The LMIs, in row order.
        gamma: γ_R of α_R(y) = γ_R·y in [1/s] (eq. 25).
        n_refine: Refinement rows per LMI as given (None: :func:`default_n_refine` of each
            LMI's size).
        tol: Refinement tolerance on λ_min(Ṙ(k̇*) + γ_R R).
        predict: Whether each 2×2 LMI gets a predicted cut (``LmiRows._predict``).
    """

    soft = True
    writes_finite = True
    """Every row comes from the directions (finite) and R, ∂R/∂k, ∂R/∂t, which fill checks."""

    def __init__(
        self,
        constraints: Sequence[MatrixConstraint],
        gamma: float,
        *,
        n_refine: int | None = None,
        tol: float = DEFAULT_TOL,
        predict: bool = True,
        name: str = "lmi",
    ) -> None:
        """Group LMI constraints into one block.

        Args:
            constraints: At least one LMI; names must be unique.
            gamma: γ_R > 0 [1/s].
            n_refine: Refinement rows per LMI (≥ 0) — the most refinement cuts it adds per
                step; None: :func:`default_n_refine` of each LMI's size (10 for 2×2).
            tol: Refinement tolerance (> 0).
            predict: Write each 2×2 LMI's cut along its null direction extrapolated from the
                last two steps into the refinement slot nearest to it (docs/lmi.md §2; no
                effect on larger LMIs or with n_refine = 0). It halves the re-solves of the
                §4.2 replay (2.04 → 1.05 per step).
            name: Block name.

        Raises:
            ProblemError: For empty or duplicate constraints or invalid settings.
        """
        if not constraints:
            raise ProblemError("LmiRows needs at least one LMI constraint")
        names = [c.name for c in constraints]
        if len(set(names)) != len(names):
            raise ProblemError(f"LMI names must be unique, got {names}")
        if not (math.isfinite(gamma) and gamma > 0):
            raise ProblemError(f"gamma_R must be finite and > 0, got {gamma!r}")
        if n_refine is not None and not (isinstance(n_refine, int) and n_refine >= 0):
            raise ProblemError(f"n_refine must be an integer ≥ 0 or None, got {n_refine!r}")
        if not (math.isfinite(tol) and tol > 0):
            raise ProblemError(f"refinement tol must be finite and > 0, got {tol!r}")
        if not isinstance(predict, bool):
            raise ProblemError(f"predict must be True or False, got {predict!r}")
        self.name = name
        self.uses_dynamics = False
        self.constraints = tuple(constraints)
        self.gamma = float(gamma)
        self.n_refine = n_refine
        self._n_refines = tuple(default_n_refine(c.size) if n_refine is None else n_refine
                                for c in self.constraints)
        self.tol = float(tol)
        self.refine_rounds = max(self._n_refines)
        self.predict = predict
        self.n_rows = sum(c.size + n for c, n in zip(self.constraints, self._n_refines,
                                                     strict=True))
        self.report_names = tuple(
            n for c in constraints
            for n in (*(f"{c.name}.eig{j}" for j in range(c.size)),
                      f"{c.name}.lambda_min_exact", f"{c.name}.rounds"))
        self._states: list[LmiState] = []
        self._m = 0
        self._ctx: StepContext | None = None
        self._report_out: FloatArray | None = None
        self._z_of_kdot: FloatArray | None = None
        self._kdot: FloatArray = np.zeros(0)

    # ----------------------------------------------------------------- compile
    def pattern(self, layout: Layout) -> BoolArray:
        """Rows touch only the k̇ columns each LMI depends on; allocate the stacked buffers.

        Each filter compiles its own deep copy of a problem's blocks, so filters sharing one
        problem never share these buffers.
        """
        m, n_kd = layout.n_u, layout.n_kd
        self._m = m
        mask = np.zeros((self.n_rows, layout.n_z), dtype=bool)
        self._states = []
        row = off = 0
        C_all = sum(c.size * c.size for c in self.constraints)
        for c, n_refine in zip(self.constraints, self._n_refines, strict=True):
            c.set_dims(n_kd)
            cols = range(n_kd) if c.depends_on is None else c.depends_on
            for l in cols:
                if not 0 <= l < n_kd:
                    raise ProblemError(f"LMI {c.name!r}: depends_on index {l} outside "
                                       f"[0, {n_kd})")
            s = LmiState(c, n_refine, row, off, self.predict)
            s.cols = tuple(cols)
            s.eig_rows_at = 8 * (row * C_all + off)
            if s.r == 2:
                s.pack_eig = struct.Struct(f"4d{8 * (C_all - 4)}x4d")
            mask[row:row + s.n_rows, [m + l for l in cols]] = True
            self._states.append(s)
            row += s.n_rows
            off += s.rr
        # stacked: [vec R_i ...], ∂/∂k as (C, n_kd), rhs, [vec ∂R_i/∂t ...] in one buffer (one
        # dot product checks what evaluate wrote; the float path writes all but ∂R/∂t at once)
        C = off
        self._C = C
        self._data = np.zeros(C * (n_kd + 3))
        self._Rv = self._data[:C]
        self._DR = self._data[C:C * (n_kd + 1)].reshape(C, n_kd)
        self._rhs = self._data[C * (n_kd + 1):C * (n_kd + 2)]
        """−γ_R vec(R) − vec(∂R/∂t): row j of the block is Z_j·(∂vec R/∂k) k̇ ≥ Z_j·rhs."""
        self._dRtv = self._data[C * (n_kd + 2):]
        self._n2 = 3 + 3 * n_kd
        # the float path writes through precompiled structs into the buffers' bytes (one call
        # for all of R, ∂R/∂k and rhs, one per LMI for its two eigen-cut rows of Z; 0.7 µs
        # against 1.8 for a NumPy slice assignment from a list, measured for 96 numbers)
        self._data_bytes = self._data.data.cast("B")
        self._pack_data = struct.Struct(f"{C * (n_kd + 2)}d")
        self._rhs_l: list[float] = []
        """``_rhs`` as floats (when some LMI is 2×2) for the bounds of refinement cuts."""
        self._Mv = np.zeros(C)
        self._Z = np.zeros((self.n_rows, C))
        self._Zf = flat_view(self._Z)
        self._Z_bytes = self._Z.data.cast("B")
        self._pack_report = struct.Struct(f"{len(self.report_names)}d")
        self._report_out, self._report_bytes = None, self._Z_bytes
        self._pen = np.zeros(self.n_rows)
        """0 on rows holding a cut, −∞ on refinement slots never used (added to lo)."""
        for s in self._states:
            cs = slice(s.off, s.off + s.rr)
            s.R = self._Rv[cs].reshape(s.r, s.r)
            s.dRt = self._dRtv[cs].reshape(s.r, s.r)
            s.dR = self._DR[cs].T.reshape(n_kd, s.r, s.r)
            if not np.shares_memory(s.dR, self._DR):  # pragma: no cover - numpy guarantees
                raise ProblemError("internal: ∂R/∂k view is not a view")
            self._pen[s.row0 + s.r:s.row0 + s.n_rows] = -INF
            s.Z_slots = self._Z[s.first_slot:s.first_slot + s.n_refine, cs]
            s.M = self._Mv[cs]
        self._pred_states = [s for s in self._states if s.predicts]
        self._n_free = self._n_unused()
        """Rows never used (while > 0, fill adds the −∞ of ``_pen`` to lo)."""
        self._time_varying = any(c.time_varying for c in self.constraints)
        self._any_small = any(s.small for s in self._states)
        self._floats = all(s.floats for s in self._states)
        """Every LMI is 2×2, time-invariant and offers ``evaluate2``: fill on floats."""
        self._float_plan = ([(s, s.c.evaluate2, s.pack_eig.pack_into, s.eig_rows_at)
                             for s in self._states] if self._floats else [])
        return mask

    def bind(self, A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Bind the rows; every row is one-sided (hi = +∞), refinement rows start unused."""
        super().bind(A, lo, hi)
        hi[:] = INF
        lo[:] = -INF
        self._lof, self._pen_f = flat_view(lo), flat_view(self._pen)
        self._Ak = A[:, self._m:]
        self._row_views = [(self._Z[i], self._Ak[i]) for i in range(self.n_rows)]

    def _n_unused(self) -> int:
        return sum(s.n_refine for s in self._states)

    def reset(self) -> None:
        """Drop the kept cuts (their rows return to −∞ with the filter's reset)."""
        self._n_free = self._n_unused()
        for s in self._states:
            s.used = s.filled = 0
            rows = slice(s.row0 + s.r, s.row0 + s.n_rows)
            self._Z[rows] = 0.0
            self._pen[rows] = -INF
            s.lam_at = (None, 0.0)
            s.final_pq = s.prev_pq = None
            s.slot_pq.clear()
            s.pred_slot = -1
