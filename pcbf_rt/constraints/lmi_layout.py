"""The LMI row block's compile-time layout: rows, stacked buffers and per-LMI views (docs/lmi.md).

:class:`LmiLayout` validates the settings, declares the rows' pattern and allocates every
buffer the per-step work of :class:`pcbf_rt.constraints.lmi.LmiRows` (its subclass) touches:
the LMIs' data stacked column-wise (vec R, ∂vec R/∂k, the right-hand sides) in one array that
the evaluator fills (:mod:`pcbf_rt.evaluation`), the block's direction matrix Z (one row per
eigen-cut or refinement slot) and the −∞ penalty of unused slots. Each LMI sees its part
through :class:`LmiState`'s views.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pcbf_rt.constraints.base import INF, BoolArray, FloatArray, Layout, RowBlock, flat_view
from pcbf_rt.errors import ProblemError

DEFAULT_N_REFINE = 10
"""Refinement rows per 2×2 LMI (docs/lmi.md §2: the §4.2 replays stay within 7e-5 of the exact
SDP and the guard never backtracks). Larger LMIs get more by default (:func:`default_n_refine`)."""
DEFAULT_TOL = 1e-6
"""Refinement stops once λ_min(Ṙ(k̇*) + γ_R R) ≥ −tol; a tighter tolerance made DAQP cycle on
the nearly parallel last cuts (docs/lmi.md)."""


def default_n_refine(r: int) -> int:
    """Refinement rows of an r×r LMI by default: max(DEFAULT_N_REFINE, r(r+1)/2 + r).

    At a repeated λ_min(R) = 0 the exact condition bounds Ṙ on a whole eigenspace, and the
    kept cuts must span the r(r+1)/2-dimensional space of symmetric Ṙ to hold it
    (docs/lmi.md §2).
    """
    return max(DEFAULT_N_REFINE, r * (r + 1) // 2 + r)


@dataclass(frozen=True)
class LmiSpec:
    """One LMI R ⪰ 0 as the row block sees it.

    Attributes:
        name: Name (report columns ``<name>.eig0`` …).
        size: r, the side of R.
        depends_on: Tangent coordinates l with ∂R/∂k_l possibly ≠ 0 (the rows' pattern).
    """

    name: str
    size: int
    depends_on: tuple[int, ...]


class LmiState:
    """One LMI's views into its block's stacked buffers, and its per-step state.

    LMI i owns columns ``off : off + r²`` of the stacked vec R, ∂vec R/∂k, rhs and of the
    direction matrix Z, and rows ``row0 : row0 + r + n_refine`` of the block: r eigen-cuts, then
    its refinement slots from ``first_slot`` (which also take a predicting LMI's predicted cut).
    """

    def __init__(self, spec: LmiSpec, n_refine: int, row0: int, off: int,
                 predict: bool) -> None:
        r = spec.size
        self.spec, self.name, self.r, self.rr = spec, spec.name, r, r * r
        self.n_refine, self.row0, self.off = n_refine, row0, off
        self.predicts = predict and r == 2 and n_refine > 0
        """Whether the block writes this LMI's predicted cut (into a refinement slot)."""
        self.first_slot = row0 + r
        self.n_rows = r + n_refine
        self.small = r == 2
        """Closed-form 2×2 eigen-decompositions on floats (``lmi_small``)."""
        self.final_pq: tuple[float, float] | None = None
        """(p, q) of λ_min's eigenvector of M at the last refinement pass."""
        self.final_lam = 0.0
        """λ_min(M) at the last refinement pass (the prediction's binding test)."""
        self.prev_pq: tuple[float, float] | None = None
        """The same one step earlier (the prediction extrapolates from both)."""
        self.slot_pq: list[tuple[float, float]] = []
        """(p, q) of the cut held by each filled refinement slot (a predicting LMI's)."""
        self.pred_slot = -1
        """The slot holding this step's predicted cut, −1 once a refinement cut took it."""
        self.pred_pq = (0.0, 0.0)
        """(p, q) of this step's predicted cut."""
        self.eig = np.zeros(r)
        """Eigenvalues of R, ascending, at the current step."""
        self.V = np.zeros((r, r))
        self.W3 = np.zeros((r, r, r))
        self.W = self.W3.reshape(r * r, r)
        self.R = np.zeros((r, r))
        self.M = np.zeros(r * r)
        self.Z_slots = np.zeros((n_refine, r * r))
        self.wM = np.zeros(r)
        self.VM = np.zeros((r, r))
        self.ZZ = np.zeros((r, r))
        self.slack = np.zeros(n_refine)
        self.eig_rows_at = 0
        """Byte offset of the LMI's first eigen-cut entry in the block's Z."""
        self.pack_eig = struct.Struct("")
        """Writes both eigen-cut rows of Z (2×2 LMIs)."""
        self.used = 0
        """Refinement cuts added in the current step (the report's ``rounds``)."""
        self.filled = 0
        """Refinement slots holding a cut (kept across steps, re-evaluated by fill)."""
        self.lam_at: tuple[list[float] | None, float] = (None, 0.0)
        """λ_min(Ṙ(k̇) + γ_R R) last computed by refine, with the k̇ it was computed at."""


class LmiLayout(RowBlock):
    """The rows and buffers of an LMI block (module doc); :class:`LmiRows` fills them.

    Attributes:
        specs: The LMIs, in row order.
        n_refine: Refinement rows per LMI as given (None: :func:`default_n_refine`).
        tol: Refinement tolerance on λ_min(Ṙ(k̇*) + γ_R R).
        predict: Whether each 2×2 LMI gets a predicted cut (``LmiRows._predict``).
        data: The stacked vec R (C), ∂vec R/∂k (C × n_kd, row-major) and rhs (C) that the
            evaluator writes each step (after :meth:`pattern`).
    """

    soft = True

    def __init__(self, specs: Sequence[LmiSpec], *, n_refine: int | None = None,
                 tol: float = DEFAULT_TOL, predict: bool = True, name: str = "lmi") -> None:
        """Group LMIs into one block.

        Args:
            specs: At least one LMI; names must be unique.
            n_refine: Refinement rows per LMI (≥ 0); None: :func:`default_n_refine`.
            tol: Refinement tolerance (> 0).
            predict: Write each 2×2 LMI's cut along its null direction extrapolated from the
                last two steps into the refinement slot nearest to it (docs/lmi.md §2).
            name: Block name.

        Raises:
            ProblemError: For empty or duplicate LMIs or invalid settings.
        """
        if not specs:
            raise ProblemError("an LMI block needs at least one LMI")
        names = [c.name for c in specs]
        if len(set(names)) != len(names):
            raise ProblemError(f"LMI names must be unique, got {names}")
        if n_refine is not None and not (isinstance(n_refine, int) and n_refine >= 0):
            raise ProblemError(f"n_refine must be an integer ≥ 0 or None, got {n_refine!r}")
        if not (math.isfinite(tol) and tol > 0):
            raise ProblemError(f"refinement tol must be finite and > 0, got {tol!r}")
        if not isinstance(predict, bool):
            raise ProblemError(f"predict must be True or False, got {predict!r}")
        self.name = name
        self.specs = tuple(specs)
        self.n_refine = n_refine
        self._n_refines = tuple(default_n_refine(c.size) if n_refine is None else n_refine
                                for c in self.specs)
        self.tol = float(tol)
        self.refine_rounds = max(self._n_refines)
        self.predict = predict
        self.n_rows = sum(c.size + n for c, n in zip(self.specs, self._n_refines, strict=True))
        self.report_names = tuple(
            n for c in specs
            for n in (*(f"{c.name}.eig{j}" for j in range(c.size)),
                      f"{c.name}.lambda_min_exact", f"{c.name}.rounds"))
        self._states: list[LmiState] = []
        self._m = 0

    # ----------------------------------------------------------------- compile
    def pattern(self, layout: Layout) -> BoolArray:
        """Rows touch only the k̇ columns each LMI depends on; allocate the stacked buffers."""
        m, n_kd = layout.n_u, layout.n_kd
        self._m = m
        mask = np.zeros((self.n_rows, layout.n_z), dtype=bool)
        self._states = []
        row = off = 0
        C_all = sum(c.size * c.size for c in self.specs)
        for c, n_refine in zip(self.specs, self._n_refines, strict=True):
            for l in c.depends_on:
                if not 0 <= l < n_kd:
                    raise ProblemError(f"LMI {c.name!r}: depends_on index {l} outside "
                                       f"[0, {n_kd})")
            s = LmiState(c, n_refine, row, off, self.predict)
            s.eig_rows_at = 8 * (row * C_all + off)
            if s.small:
                s.pack_eig = struct.Struct(f"4d{8 * (C_all - 4)}x4d")
            mask[row:row + s.n_rows, [m + l for l in c.depends_on]] = True
            self._states.append(s)
            row += s.n_rows
            off += s.rr
        C = off
        self._C = C
        self.data = np.zeros(C * (n_kd + 2))
        self._Rv = self.data[:C]
        self._DR = self.data[C:C * (n_kd + 1)].reshape(C, n_kd)
        self._rhs = self.data[C * (n_kd + 1):]
        """−γ_R vec(R) − vec(∂R/∂t): row j of the block is Z_j·(∂vec R/∂k) k̇ ≥ Z_j·rhs."""
        self._rhs_l: list[float] = []
        """``_rhs`` as floats (when some LMI is 2×2) for the bounds of refinement cuts."""
        self._Mv = np.zeros(C)
        self._Z = np.zeros((self.n_rows, C))
        self._Zf = flat_view(self._Z)
        self._Z_bytes = self._Z.data.cast("B")
        self._pen = np.zeros(self.n_rows)
        """0 on rows holding a cut, −∞ on refinement slots never used (added to lo)."""
        for s in self._states:
            cs = slice(s.off, s.off + s.rr)
            s.R = self._Rv[cs].reshape(s.r, s.r)
            self._pen[s.row0 + s.r:s.row0 + s.n_rows] = -INF
            s.Z_slots = self._Z[s.first_slot:s.first_slot + s.n_refine, cs]
            s.M = self._Mv[cs]
        self._pred_states = [s for s in self._states if s.predicts]
        self._n_free = self._n_unused()
        """Rows never used (while > 0, fill adds the −∞ of ``_pen`` to lo)."""
        self._any_small = any(s.small for s in self._states)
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

    def owner(self, row: int) -> str:
        """Name of the LMI owning block row ``row``."""
        for s in self._states:
            if s.row0 <= row < s.row0 + s.n_rows:
                return s.name
        return self.name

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
