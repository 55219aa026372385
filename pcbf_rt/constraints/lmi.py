"""LMI parameter constraints R(k, t) ⪰ 0 by eigen-decomposition cuts (paper eq. 20–25; design §4).

The PCBF-QP condition of an LMI constraint is Ṙ + γ_R R ⪰ 0 (eq. 25), with

    Ṙ(k̇) = Σ_l (∂R/∂k_l) k̇_l + ∂R/∂t,

linear in k̇ at fixed (k, t). Every step the block diagonalises R = Σ_j λ_j ξ_j ξ_jᵀ and imposes
one scalar row per eigenvector (an *eigen-cut*, eq. 25 restricted to ξ = ξ_j):

    Σ_l (ξ_jᵀ ∂R/∂k_l ξ_j) k̇_l ≥ −ξ_jᵀ (∂R/∂t) ξ_j − γ_R λ_j.

The cuts are necessary conditions of the LMI, so they relax it (an outer approximation).
**Refinement** recovers the exact condition: after a solve, M = Ṙ(k̇*) + γ_R R is formed; if
λ_min(M) < −tol, the cut of its eigenvector ζ (ζᵀṘ(k̇)ζ ≥ −γ_R ζᵀRζ) is added and the QP is
re-solved warm. Each LMI owns r + n_refine rows from compile time; refinement rows not used in a
step keep lower bound −∞, so the sparsity never changes.

**Sampled-data guard.** The cuts are a continuous-time condition (d/dt λ_min = ξᵀṘξ ≥ −γλ_min
at a simple eigenvalue), but k moves by an Euler step. :meth:`LmiRows.guard_margin` returns
min_i λ_min(R_i(k, t)) so the filter's sample-exact guard backtracks any k-step that would leave
the cone. Backtracking is a last resort: it also shrinks the barrier's k-terms, so the defaults
(10 refinement rows, tol 1e-6) are chosen so that it never fired in any measured replay.
``docs/lmi.md`` records the measurements behind the defaults.

Hot path: every buffer is preallocated at compile time; 2×2 LMIs run on Python floats
(:mod:`pcbf_rt.constraints.lmi_small`: closed-form eigen-decomposition, cuts and refinement),
larger ones on NumPy with ``numpy.linalg.eigh``.
"""

from __future__ import annotations

import math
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
from pcbf_rt.constraints.lmi_small import Small2, eig2, quad
from pcbf_rt.constraints.matrix_constraint import LmiConstraint, MatrixConstraint, sym_eig
from pcbf_rt.errors import ModelError, ProblemError

__all__ = ["DEFAULT_N_REFINE", "DEFAULT_TOL", "LmiConstraint", "LmiRows", "MatrixConstraint",
           "sym_eig"]

DEFAULT_N_REFINE = 10
"""Refinement rows per LMI: |u − u_SDP| ≤ 7e-5 on the §4.2 replays and no guard backtracking."""
DEFAULT_TOL = 1e-6
"""Refinement stops once λ_min(Ṙ(k̇*) + γ_R R) ≥ −tol; tighter (1e-8) made DAQP cycle on the
nearly parallel last cuts (docs/lmi.md)."""


class _State:
    """Preallocated per-LMI buffers of an :class:`LmiRows` block."""

    def __init__(self, c: MatrixConstraint, n_kd: int, n_refine: int) -> None:
        r = c.size
        self.c = c
        self.r = r
        self.R = np.zeros((r, r))
        self.dR = np.zeros((n_kd, r, r))
        self.dR_flat = self.dR.reshape(n_kd, r * r)
        self.dRt = np.zeros((r, r))
        self.R_flat = self.R.reshape(r * r)
        self.dRt_flat = self.dRt.reshape(r * r)
        self.M = np.zeros((r, r))
        self.M_flat = self.M.reshape(r * r)
        self.W3 = np.zeros((r, r, r))
        self.W = self.W3.reshape(r * r, r)
        self.C = np.zeros((n_kd, r))
        self.v = np.zeros((n_kd, r))
        self.coef = np.zeros(n_kd)
        self.eig = np.zeros(r)
        self.V = np.zeros((r, r))
        self.wM = np.zeros(r)
        self.VM = np.zeros((r, r))
        self.guard_R = np.zeros((r, r))
        self.used = 0
        """Refinement cuts added in the current step (the report's ``rounds``)."""
        self.filled = 0
        """Refinement rows holding a cut (kept across steps, re-evaluated by fill)."""
        self.n_refine = n_refine
        self.Z = np.zeros((n_refine, r * r))
        """Row j: vec(ζ_j ζ_jᵀ) of the cut direction in refinement slot j."""
        self.neg_rhs = np.zeros(r * r)
        self.slack = np.zeros(n_refine)
        self.A = np.zeros((0, 0))
        self.lo = np.zeros(0)
        self.warm: list[tuple[FloatArray, FloatArray, FloatArray]] = []
        """Per filled count f: views (Z[:f], slot rows of A, slot lower bounds)."""
        self.row0 = 0
        self.cols: tuple[int, ...] = ()
        self.small: Small2 | None = None
        self.lam_at: tuple[list[float] | None, float] = (None, 0.0)
        """λ_min(Ṙ(k̇) + γ_R R) last computed by refine, with the k̇ it was computed at."""
        self.eig_f = flat_view(self.eig)


class LmiRows(RowBlock):
    """Eigen-cut rows with refinement for one or more LMI constraints (module doc).

    Attributes:
        constraints: The LMIs, in row order.
        gamma: γ_R of α_R(y) = γ_R·y in [1/s] (eq. 25).
        n_refine: Refinement rows per LMI (= most refinement rounds per step).
        tol: Refinement tolerance on λ_min(Ṙ(k̇*) + γ_R R).
    """

    soft = True

    def __init__(
        self,
        constraints: Sequence[MatrixConstraint],
        gamma: float,
        *,
        n_refine: int = DEFAULT_N_REFINE,
        tol: float = DEFAULT_TOL,
        name: str = "lmi",
    ) -> None:
        """Group LMI constraints into one block.

        Args:
            constraints: At least one LMI; names must be unique.
            gamma: γ_R > 0 [1/s].
            n_refine: Refinement rows per LMI (≥ 0).
            tol: Refinement tolerance (> 0).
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
        if not (isinstance(n_refine, int) and n_refine >= 0):
            raise ProblemError(f"n_refine must be an integer ≥ 0, got {n_refine!r}")
        if not (math.isfinite(tol) and tol > 0):
            raise ProblemError(f"refinement tol must be finite and > 0, got {tol!r}")
        self.name = name
        self.uses_dynamics = False
        self.constraints = tuple(constraints)
        self.gamma = float(gamma)
        self.n_refine = n_refine
        self.tol = float(tol)
        self.refine_rounds = n_refine
        self.n_rows = sum(c.size + n_refine for c in constraints)
        self.report_names = tuple(
            n for c in constraints
            for n in (*(f"{c.name}.eig{j}" for j in range(c.size)),
                      f"{c.name}.lambda_min_exact", f"{c.name}.rounds"))
        self._states: list[_State] = []
        self._m = 0
        self._ctx: StepContext | None = None

    # ----------------------------------------------------------------- compile
    def pattern(self, layout: Layout) -> BoolArray:
        """Rows touch only the k̇ columns each LMI depends on.

        Each filter compiles its own deep copy of a problem's blocks, so filters sharing one
        problem never share these buffers.
        """
        m, n_kd = layout.n_u, layout.n_kd
        self._m = m
        mask = np.zeros((self.n_rows, layout.n_z), dtype=bool)
        self._states = []
        row = 0
        for c in self.constraints:
            c.set_dims(n_kd)
            cols = range(n_kd) if c.depends_on is None else c.depends_on
            for l in cols:
                if not 0 <= l < n_kd:
                    raise ProblemError(f"LMI {c.name!r}: depends_on index {l} outside "
                                       f"[0, {n_kd})")
            stop = row + c.size + self.n_refine
            mask[row:stop, [m + l for l in cols]] = True
            s = _State(c, n_kd, self.n_refine)
            s.row0, s.cols = row, tuple(cols)
            s.small = Small2(s.cols) if c.size == 2 else None
            self._states.append(s)
            row = stop
        return mask

    def bind(self, A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Bind the rows; every row is one-sided (hi = +∞), refinement rows start unused."""
        super().bind(A, lo, hi)
        hi[:] = INF
        lo[:] = -INF
        self._Af, self._lof, self._nz = flat_view(A), flat_view(lo), A.shape[1]
        row = 0
        for s in self._states:
            stop = row + s.r + self.n_refine
            s.A = A[row:stop, self._m:]
            s.lo = lo[row:stop]
            s.warm = [(s.Z[:f], s.A[s.r:s.r + f], s.lo[s.r:s.r + f])
                      for f in range(s.n_refine + 1)]
            row = stop

    def reset(self) -> None:
        """Drop the kept refinement cuts (their rows return to −∞ with the filter's reset)."""
        for s in self._states:
            s.used = s.filled = 0
            s.Z[:] = 0.0
            s.lam_at = (None, 0.0)

    # -------------------------------------------------------------------- step
    def fill(self, ctx: StepContext) -> None:
        """Evaluate each R, diagonalise it, write its r eigen-cuts and re-evaluate kept cuts."""
        k, t, g = ctx.k, ctx.t, self.gamma
        self._ctx = ctx
        for s in self._states:
            c = s.c
            try:
                c.evaluate(k, t, s.R, s.dR, s.dRt)
            except ModelError:
                raise
            except Exception as exc:  # a user model may raise anything: name the LMI
                raise ModelError(c.name, f"evaluate raised {type(exc).__name__}: {exc}") from exc
            if s.small is not None:
                self._fill_small(s, s.small)
                continue
            if not math.isfinite(float(s.R.sum()) + float(s.dR_flat.sum())):
                raise ModelError(c.name, "R or ∂R/∂k is not finite")
            sym_eig(s.R, s.eig, s.V)
            w, V = s.eig, s.V
            r = s.r
            # coefficient of k̇_l in the cut of ξ_j: ξ_jᵀ dR_l ξ_j = ⟨dR_l, ξ_jξ_jᵀ⟩ for all (l, j)
            np.multiply(V[:, None, :], V[None, :, :], out=s.W3)
            np.matmul(s.dR_flat, s.W, out=s.C)
            s.A[:r] = s.C.T
            lo = s.lo
            np.multiply(w, -g, out=lo[:r])
            if c.time_varying:
                lo[:r] -= s.dRt.reshape(-1) @ s.W
            self._refill(s)

    def _write_row(self, s: _State, row: int, coefs: list[float], lo: float) -> None:
        """Row ``row`` of the block: ``coefs`` on the LMI's k̇ columns, lower bound ``lo``."""
        Af, off = self._Af, row * self._nz + self._m
        for l, v in zip(s.cols, coefs, strict=True):
            Af[off + l] = v
        self._lof[row] = lo

    def _fill_small(self, s: _State, sm: Small2) -> None:
        """The r = 2 cuts on floats (``lmi_small``); refinement rows of the last step parked."""
        c = s.c
        sm.load(s.R, s.dR_flat, s.dRt if c.time_varying else None)
        l0, l1, cs, sn = eig2(sm.R)
        cut0, cut1 = sm.cut(-sn, cs), sm.cut(cs, sn)
        lo0, lo1 = -self.gamma * l0, -self.gamma * l1
        if c.time_varying:
            lo0 -= quad(sm.dRt, -sn, cs)
            lo1 -= quad(sm.dRt, cs, sn)
        if not math.isfinite(lo0 + lo1 + sum(cut0) + sum(cut1)):
            raise ModelError(c.name, "R or ∂R/∂k is not finite")
        s.eig_f[0], s.eig_f[1] = l0, l1
        row = s.row0
        self._write_row(s, row, cut0, lo0)
        self._write_row(s, row + 1, cut1, lo1)
        self._refill(s)

    def _refill(self, s: _State) -> None:
        """Re-evaluate the kept refinement cuts at this step's R, ∂R/∂k and ∂R/∂t (warm cuts).

        Every direction ζ gives a cut ζᵀ(Ṙ(k̇) + γ_R R)ζ ≥ 0 that the exact condition (eq. 25)
        implies, so keeping earlier steps' directions tightens the relaxation without changing
        the exact answer; the directions that bound the last step's answer usually bound this
        one's, which saves most re-solves. A slot once used is never parked at −∞ again
        (DAQP 0.11 returns NaN when a bound of a row in its working set becomes infinite).
        """
        s.used = 0
        s.lam_at = (None, 0.0)
        f = s.filled
        if not f:
            return
        Z, A_slots, lo_slots = s.warm[f]
        np.matmul(Z, s.dR_flat.T, out=A_slots)
        rhs = s.neg_rhs
        np.multiply(s.R_flat, -self.gamma, out=rhs)
        if s.c.time_varying:
            rhs -= s.dRt_flat
        np.matmul(Z, rhs, out=lo_slots)

    def _slot(self, s: _State, M_flat: FloatArray | list[float]) -> int:
        """Refinement slot for a new cut: a free one, else the kept cut slackest at M.

        ``M_flat`` is vec(Ṙ(k̇*) + γ_R R) at the current answer; the slack of slot j is
        Z_j·vec(M) = ζ_jᵀ M ζ_j. Cuts added this step bind the answer (slack ≈ 0), so they
        are not the ones replaced.
        """
        f = s.filled
        if f < s.n_refine:
            s.filled = f + 1
            return f
        np.matmul(s.Z, M_flat, out=s.slack)
        return int(np.argmax(s.slack))

    def _exact(self, s: _State, kdot: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Eigen-decomposition of M = Ṙ(k̇) + γ_R R (eq. 25) at ``kdot``."""
        np.matmul(kdot, s.dR_flat, out=s.M_flat)
        s.M += self.gamma * s.R
        if s.c.time_varying:
            s.M += s.dRt
        sym_eig(s.M, s.wM, s.VM)
        return s.wM, s.VM

    def refine(self, ctx: StepContext) -> bool:
        """Add the cut of λ_min(Ṙ(k̇*) + γ_R R) for every LMI where it is < −tol."""
        kdot = ctx.z[self._m:]
        kd = kdot.tolist()
        changed = False
        for s in self._states:
            if s.used >= s.n_refine:
                continue
            sm = s.small
            if sm is not None:
                tv = s.c.time_varying
                M = sm.rate(kd, self.gamma, tv)
                lam, _, cs, sn = eig2(M)
                s.lam_at = (kd, lam)
                if lam >= -self.tol:
                    continue
                x, y = -sn, cs
                rhs = -self.gamma * quad(sm.R, x, y)
                if tv:
                    rhs -= quad(sm.dRt, x, y)
                m11, m12, m22 = M
                slot = self._slot(s, [m11, m12, m12, m22])
                xy = x * y
                s.Z[slot] = (x * x, xy, xy, y * y)
                self._write_row(s, s.row0 + s.r + slot, sm.cut(x, y), rhs)
                s.used += 1
                changed = True
                continue
            w, V = self._exact(s, kdot)
            if w[0] >= -self.tol:
                continue
            r = s.r
            zeta = V[:, 0]
            np.matmul(s.dR, zeta, out=s.v)
            np.matmul(s.v, zeta, out=s.coef)
            rhs = -self.gamma * float(zeta @ s.R @ zeta)
            if s.c.time_varying:
                rhs -= float(zeta @ s.dRt @ zeta)
            row = r + self._slot(s, s.M_flat)
            s.Z[row - r] = np.outer(zeta, zeta).reshape(-1)
            s.A[row] = s.coef
            s.lo[row] = rhs
            s.used += 1
            changed = True
        return changed

    def report(self, out: FloatArray) -> None:
        """Per LMI: eigenvalues of R (ascending), λ_min(Ṙ(k̇) + γ_R R), rounds used."""
        ctx = self._ctx  # the filter reports with ctx.z = the chosen solution
        kdot = ctx.z[self._m:] if ctx is not None else None
        kd = kdot.tolist() if kdot is not None else []
        i = 0
        for s in self._states:
            out[i:i + s.r] = s.eig
            i += s.r
            if kdot is None:
                out[i] = math.nan
            elif s.small is not None:
                at, lam = s.lam_at  # refine's last evaluation is usually at the final k̇
                out[i] = lam if at == kd else eig2(s.small.rate(kd, self.gamma,
                                                                s.c.time_varying))[0]
            else:
                out[i] = self._exact(s, kdot)[0][0]
            out[i + 1] = s.used
            i += 2

    def guard_margin(self, k: FloatArray, t: float) -> float:
        """Return min_i λ_min(R_i(k, t)) for the sample-exact guard (design §5).

        Also usable on a block that no filter compiled (e.g. to check a start point).
        """
        best = INF
        if not self._states:
            for c in self.constraints:
                R = np.zeros((c.size, c.size))
                c.value(k, t, R)
                best = min(best, float(np.linalg.eigvalsh(R)[0]))
            return best
        for s in self._states:
            s.c.value(k, t, s.guard_R)
            if s.r == 2:
                (a, b), (_, d) = s.guard_R.tolist()
                lam = eig2((a, b, d))[0]
            else:
                sym_eig(s.guard_R, s.wM, s.VM)
                lam = float(s.wM[0])
            if lam < best:
                best = lam
        return best
