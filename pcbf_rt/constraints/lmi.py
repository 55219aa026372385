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

Hot path: every buffer is preallocated at compile time; 2×2 eigen-decompositions use the closed
form of :func:`sym_eig`, larger ones ``numpy.linalg.eigh``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from pcbf_rt.constraints._checks import call_array
from pcbf_rt.constraints.base import INF, BoolArray, FloatArray, Layout, RowBlock, StepContext
from pcbf_rt.errors import ModelError, ProblemError

DEFAULT_N_REFINE = 10
"""Refinement rows per LMI: |u − u_SDP| ≤ 7e-5 on the §4.2 replays and no guard backtracking."""
DEFAULT_TOL = 1e-6
"""Refinement stops once λ_min(Ṙ(k̇*) + γ_R R) ≥ −tol; tighter (1e-8) made DAQP cycle on the
nearly parallel last cuts (docs/lmi.md)."""


def sym_eig(M: FloatArray, w: FloatArray, V: FloatArray) -> None:
    """Ascending eigenvalues ``w`` and orthonormal eigenvectors ``V`` (columns) of symmetric M.

    2×2 matrices (every LMI of §4.2) use the closed form through the rotation angle
    θ = ½·atan2(2m12, m11 − m22), which is exact to rounding and ~20× cheaper than LAPACK
    through numpy; larger ones call ``numpy.linalg.eigh``.

    Args:
        M: Symmetric matrix, shape (r, r) (only the upper triangle is read for r = 2).
        w: Output eigenvalues, shape (r,).
        V: Output eigenvectors, shape (r, r).
    """
    if M.shape[0] == 2:
        a, b, d = float(M[0, 0]), float(M[0, 1]), float(M[1, 1])
        mean, half = 0.5 * (a + d), 0.5 * (a - d)
        rad = math.hypot(half, b)
        theta = 0.5 * math.atan2(b, half)
        c, s = math.cos(theta), math.sin(theta)
        w[0], w[1] = mean - rad, mean + rad
        V[0, 0], V[1, 0] = -s, c
        V[0, 1], V[1, 1] = c, s
        return
    lam, vec = np.linalg.eigh(M)
    w[:] = lam
    V[:] = vec


class MatrixConstraint(ABC):
    """One matrix-valued parameter constraint R(k, t) ⪰ 0, R ∈ S^r.

    Attributes:
        name: Unique name (report columns are ``<name>.eig0`` …).
        size: r, the side of R.
        time_varying: Whether ∂R/∂t can be nonzero (otherwise it is never evaluated).
        depends_on: Tangent coordinates l with ∂R/∂k_l possibly ≠ 0 (None = all); the rows'
            sparsity pattern is declared from it.
    """

    name: str
    size: int
    time_varying: bool = False
    depends_on: Sequence[int] | None = None

    @abstractmethod
    def evaluate(self, k: FloatArray, t: float, R: FloatArray, dR: FloatArray,
                 dRt: FloatArray) -> None:
        """Write R(k, t) and its derivatives in place.

        Args:
            k: Parameter, shape (n_k,).
            t: Time in [s].
            R: Output R(k, t), shape (r, r), symmetric.
            dR: Output ∂R/∂k_l for every tangent coordinate l, shape (n_kd, r, r).
            dRt: Output ∂R/∂t in [1/s], shape (r, r) (left untouched if not time-varying).
        """

    def value(self, k: FloatArray, t: float, R: FloatArray) -> None:
        """Write R(k, t) into ``R`` (shape (r, r)); the guard calls this on candidate k.

        The default evaluates everything into scratch buffers; override when R is cheaper alone.
        """
        dR, dRt = self._scratch
        self.evaluate(k, t, R, dR, dRt)

    _n_kd: int = 0
    _scratch: tuple[FloatArray, FloatArray] = (np.zeros((0, 0, 0)), np.zeros((0, 0)))

    def set_dims(self, n_kd: int) -> None:
        """Record the tangent dimension and allocate scratch (called at compile time)."""
        self._n_kd = n_kd
        self._scratch = (np.zeros((n_kd, self.size, self.size)), np.zeros((self.size, self.size)))


class LmiConstraint(MatrixConstraint):
    """An LMI constraint defined by user callables of ``(k, t)`` (checked each call)."""

    def __init__(
        self,
        name: str,
        size: int,
        value: Callable[[FloatArray, float], Any],
        grad_k: Callable[[FloatArray, float], Any],
        grad_t: Callable[[FloatArray, float], Any] | None = None,
        *,
        depends_on: Sequence[int] | None = None,
    ) -> None:
        """Create the constraint.

        Args:
            name: Unique name.
            size: r ≥ 1.
            value: R(k, t) → shape (r, r), symmetric.
            grad_k: ∂R/∂k_l stacked → shape (n_kd, r, r) (see ``pcbf_rt.matrix`` helpers).
            grad_t: ∂R/∂t → shape (r, r); omit when time-invariant.
            depends_on: See :class:`MatrixConstraint`.
        """
        if not (isinstance(size, int) and size >= 1):
            raise ProblemError(f"LMI {name!r}: size must be a positive integer, got {size!r}")
        self.name = name
        self.size = size
        self._value = value
        self._grad_k = grad_k
        self._grad_t = grad_t
        self.time_varying = grad_t is not None
        self.depends_on = depends_on

    def evaluate(self, k: FloatArray, t: float, R: FloatArray, dR: FloatArray,
                 dRt: FloatArray) -> None:
        """Call the user functions and copy their checked results into the buffers."""
        r = self.size
        self.value(k, t, R)
        dR[:] = call_array(self.name, "grad_k", self._grad_k, (self._n_kd, r, r), k, t)
        if self._grad_t is not None:
            dRt[:] = call_array(self.name, "grad_t", self._grad_t, (r, r), k, t)

    def value(self, k: FloatArray, t: float, R: FloatArray) -> None:
        """Write the checked, symmetric R(k, t) into ``R``."""
        r = self.size
        val = call_array(self.name, "value", self._value, (r, r), k, t)
        if not np.allclose(val, val.T, rtol=1e-10, atol=1e-12):
            raise ModelError(self.name, "value must be a symmetric matrix")
        R[:] = val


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
        self.n_refine = n_refine
        self.A = np.zeros((0, 0))
        self.lo = np.zeros(0)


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
            self._states.append(_State(c, n_kd, self.n_refine))
            row = stop
        return mask

    def bind(self, A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Bind the rows; every row is one-sided (hi = +∞), refinement rows start unused."""
        super().bind(A, lo, hi)
        hi[:] = INF
        lo[:] = -INF
        row = 0
        for s in self._states:
            stop = row + s.r + self.n_refine
            s.A = A[row:stop, self._m:]
            s.lo = lo[row:stop]
            row = stop

    # -------------------------------------------------------------------- step
    def fill(self, ctx: StepContext) -> None:
        """Evaluate each R, diagonalise it, write its r eigen-cuts and park refinement rows."""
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
            s.A[r:] = 0.0
            lo[r:] = -INF
            s.used = 0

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
        changed = False
        for s in self._states:
            if s.used >= s.n_refine:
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
            row = r + s.used
            s.A[row] = s.coef
            s.lo[row] = rhs
            s.used += 1
            changed = True
        return changed

    def report(self, out: FloatArray) -> None:
        """Per LMI: eigenvalues of R (ascending), λ_min(Ṙ(k̇) + γ_R R), rounds used."""
        ctx = self._ctx  # the filter reports with ctx.z = the chosen solution
        kdot = ctx.z[self._m:] if ctx is not None else None
        i = 0
        for s in self._states:
            out[i:i + s.r] = s.eig
            i += s.r
            out[i] = self._exact(s, kdot)[0][0] if kdot is not None else math.nan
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
            sym_eig(s.guard_R, s.wM, s.VM)
            lam = float(s.wM[0])
            if lam < best:
                best = lam
        return best
