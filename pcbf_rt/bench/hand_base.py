"""The shared part of the hand-written sample-exact floors: a warm DAQP model, rounds, guard.

Written out as a careful user would (no library calls, only its constants).

A floor subclass owns its QP buffers (``H``, ``q``, ``A``, ``lo``, ``hi``), writes its rows by
hand in :meth:`SampleExactFloor.fill` with each checked row's lower bound ``lo⁰ + s`` (s its
margin), and gives, at an answer z, the one-step conditions of its checked rows
(:meth:`SampleExactFloor.one_step`) and its guard margin at k⁺ (:meth:`SampleExactFloor.guard`).
The step is then the library's rule (docs/design.md §5) with its constants:

1. solve; up to ``ROUNDS`` times: evaluate D and the truncation E at the answer, and if some
   D_j < −ε raise each such row's margin to s_j = E_j·(1 + CUSHION) + ε (its lower bound by
   the same amount) and solve again;
2. the guard: if the smallest ρ_i(k⁺, t + dt) is below −τ, take the largest fraction
   s ∈ {½, ¼, …, 2⁻²⁹, 0} of the k-step that passes (else the best one);
3. carry: every checked row's margin for the next step is E_j·(1 + CUSHION) + ε where the
   truncation at the kept answer exceeds ε, else 0;

with ε = 10 × DAQP's primal tolerance and τ = 1e-12 + that tolerance, as the library's DAQP
backend gives them.
"""

from __future__ import annotations

import math

import numpy as np

from pcbf_rt.backends.daqp_ import PRIMAL_TOL
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.filter_parts import SAMPLE_TOL_ROWS
from pcbf_rt.guard import GUARD_TOL, HALVINGS
from pcbf_rt.sampled import CUSHION, ROUNDS

EPS_D = SAMPLE_TOL_ROWS * PRIMAL_TOL
"""ε: the tolerance on a one-step condition D [units of φ per s]."""
TAU = GUARD_TOL + PRIMAL_TOL
"""τ: a guard margin passes if it is ≥ −τ."""
GROW = 1.0 + CUSHION


class WarmDaqp:
    """One ``daqp.Model`` over the caller's buffers, updated and solved warm each call."""

    def __init__(self, H: FloatArray, q: FloatArray, A: FloatArray, lo: FloatArray,
                 hi: FloatArray) -> None:
        """Keep the buffers (read at every solve) and set the model up cold."""
        self.H, self.q, self.A, self.lo, self.hi = H, q, A, lo, hi
        self.new()

    def new(self) -> None:
        """A cold model (pcbf_rt's DAQP settings: 4000 iterations, primal tolerance)."""
        import daqp

        model = daqp.Model()
        model.setup(self.H, self.q, self.A, self.hi, self.lo,
                    np.zeros(self.A.shape[0], dtype=np.int32))
        settings = model.settings
        settings["iter_limit"] = 4000
        settings["primal_tol"] = PRIMAL_TOL
        model.settings = settings
        self.model = model

    def solve(self) -> FloatArray:
        """Update from the buffers and solve; the answer z, shape (n_z,).

        Raises:
            RuntimeError: DAQP did not solve (the harness counts the step as failed).
        """
        model = self.model
        model.update(f=self.q, A=self.A, bupper=self.hi, blower=self.lo)
        z, _, flag, _ = model.solve()
        if flag < 1:
            raise RuntimeError(f"daqp exit flag {flag}")
        return z


class SampleExactFloor:
    """The step loop of a hand-written sample-exact floor (module doc).

    Attributes:
        rows: QP row index of each checked row, in the order of :meth:`one_step`'s lists.
        s: Margin of each checked row.
        k: The parameter, a list of floats.
        t: Time of the current step [s].
        n_u: Number of inputs (k̇ is ``z[n_u:]``).
        dt: Control period [s].
    """

    n_u: int
    dt: float

    def __init__(self, k0: list[float], rows: list[int], H: FloatArray, q: FloatArray,
                 A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Bind the buffers; ``k0`` the initial parameter, ``rows`` the checked rows."""
        self.k0, self.rows = list(k0), rows
        self.qp = WarmDaqp(H, q, A, lo, hi)
        self.lo = lo
        self._restart()

    def _restart(self) -> None:
        self.k = list(self.k0)
        self.s = [0.0] * len(self.rows)
        self.t = 0.0
        self.xn: tuple[float, ...] = ()

    def reset(self) -> None:
        """Back to k0, no margins, a cold solver."""
        self._restart()
        self.qp.new()

    # ----------------------------------------------------------- per problem
    def fill(self, x: FloatArray, u_ref: FloatArray, t: float, w: FloatArray | None) -> None:
        """Write this step's rows (checked rows with ``lo⁰ + s``) and q."""
        raise NotImplementedError

    def one_step(self, z: FloatArray, kd: list[float]) -> tuple[list[float], list[float]]:
        """D and E of every checked row at u = z[:n_u] and k̇ = kd; sets ``xn`` to x̂⁺."""
        raise NotImplementedError

    def guard(self, k_next: list[float]) -> float:
        """The smallest ρ_i at (k_next, t + dt)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ step
    def _tighten(self, D: list[float], E: list[float]) -> bool:
        if not D or min(D) >= -EPS_D:
            return False
        s, lo, changed = self.s, self.lo, False
        for j, row in enumerate(self.rows):
            if D[j] < -EPS_D:
                new = E[j] * GROW + EPS_D
                old = s[j]
                if new > old:
                    s[j] = new
                    lo[row] = lo[row] + (new - old) if math.isfinite(new) else math.inf
                    changed = True
        return changed

    def _advance(self, z: FloatArray, kd: list[float], E: list[float]) -> list[float]:
        """Guard and carry; returns k̇ as kept (scaled if the guard backtracked)."""
        k, dt = self.k, self.dt
        k_next = [a + dt * b for a, b in zip(k, kd, strict=True)]
        first = self.guard(k_next)
        if first < -TAU:
            kd, k_next = self._backtrack(kd, first)
            E = self.one_step(z, kd)[1]
        self.s = [e * GROW + EPS_D if e > EPS_D else 0.0 for e in E]
        self.k = k_next
        return kd

    def _backtrack(self, kd: list[float], first: float) -> tuple[list[float], list[float]]:
        """The largest passing fraction of the k-step, else the one with the best margin."""
        k, dt = self.k, self.dt
        best, best_kd, best_k = first, kd, [a + dt * b for a, b in zip(k, kd, strict=True)]
        scale = 0.5
        for i in range(HALVINGS):
            f = 0.0 if i == HALVINGS - 1 else scale
            cand = [f * b for b in kd]
            kn = [a + dt * b for a, b in zip(k, cand, strict=True)]
            m = self.guard(kn)
            if m >= -TAU:
                return cand, kn
            if m > best:
                best, best_kd, best_k = m, cand, kn
            scale *= 0.5
        return best_kd, best_k

    def __call__(self, x: FloatArray, u_ref: FloatArray, t: float,
                 w: FloatArray | None = None) -> FloatArray:
        """One filter step; returns z = (u, k̇) with k̇ as kept."""
        self.t = t
        self.fill(x, u_ref, t, w)
        solve, n_u = self.qp.solve, self.n_u
        z = solve()
        fresh = False
        E: list[float] = []
        for _ in range(ROUNDS):
            D, E = self.one_step(z, z[n_u:].tolist())
            fresh = True
            if not self._tighten(D, E):
                break
            z = solve()
            fresh = False
        kd = z[n_u:].tolist()
        if not fresh:
            E = self.one_step(z, kd)[1]
        kept = self._advance(z, kd, E)
        if kept is not kd:
            z = z.copy()
            z[n_u:] = kept
        return z

    def predicted_state(self) -> FloatArray:
        """x̂⁺ of the last step (the model's RK4 step under its input)."""
        return np.array(self.xn)
