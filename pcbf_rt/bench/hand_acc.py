"""The adaptive-cruise QP written by hand: the floor and what users would otherwise write.

The rows are exactly the sampled-data rows :mod:`pcbf_rt.models.acc` builds (same order, same
arithmetic), computed inline in plain Python floats for this one problem:

* row 0: u ∈ [−u_max, u_max];
* row 1 (h0): −c·u + ṗ0 + v0·v̇0 ≥ v − ½dt·u_lo·u_hi − γ(h0 − ½v·dt), c = v + dt + ½dt(u_lo + u_hi);
* row 2 (h1, only while h1 is the smallest piece, else −∞): u ≥ −γ·v;
* row 3 (h1 floor): u ≥ −v/dt;
* row 4 (h2): ½dt·u − ṗ0 ≥ −v − γ·h2;
* row 5 (ρ1): −ṗ0 − v0·v̇0 ≥ −D − γρ·ρ1 + 8·eps·scale/dt, D the step-average leader speed,
  eps the float64 machine epsilon and scale the largest position magnitude (a rounding
  reserve);
* rows 6, 7 (ρ2, ρ3): ±v̇0 ≥ −γρ·v0, −γρ·(v_max − v0);
* row 8 (stopping cut): −u ≥ (lo1 + lo5)/c;

with the cost ‖u − u_ref‖² + μ‖k̇‖², the retraction k⁺ = (p0 + dt·ṗ0 − ½(dt·v̇0)², v0 + dt·v̇0)
and the same sample-exact guard (halve the k-step while some ρ(k⁺) < −τ). The library checks
the one-step conditions of its default rows (ρ2, ρ3) after each solve; both are linear in k
under the retraction, their truncation is rounding (far below the tolerance ε), so their
margins stay 0 and they never tighten: the floor needs no such check. Only the QP
solve differs between the classes: :class:`AccFloor` (``floor:daqp``) keeps one warm
``daqp.Model``; :class:`AccQpsolvers` (``qpsolvers:<solver>``) calls ``qpsolvers.solve_qp``
from scratch; :class:`AccCvxpy` (``cvxpy:<solver>``) re-solves a parametrised cvxpy problem.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from pcbf_rt.backends.daqp_ import PRIMAL_TOL
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.guard import GUARD_TOL

Leader = Callable[[float], float]
_NINF = -math.inf
_EPS = float(np.finfo(np.float64).eps)
GUARD_FLOOR = -(GUARD_TOL + PRIMAL_TOL)
"""The guard's threshold −τ with DAQP: −(1e-12 + DAQP's primal tolerance)."""


class AccHand:
    """Inline ACC rows and k-update shared by every hand-written solver.

    Attributes:
        A: Constraint rows, shape (9, 3).
        lo: Lower bounds, shape (9,).
        hi: Upper bounds, shape (9,).
        q: Linear cost, shape (3,).
        H: Hessian 2·diag(1, μ, μ).
    """

    def __init__(self, leader: Leader, dt: float, *, mu: float = 0.1, gamma_h: float = 5.0,
                 gamma_rho: float = 1.0, v_max: float = 4.0, u_max: float = 1.0,
                 k0: tuple[float, float] = (-0.25, 1.0)) -> None:
        """Allocate the rows once (constant entries written here).

        Args:
            leader: Leader position d(t) [m] as a plain function.
            dt: Control period [s].
            mu: Weight on ‖k̇‖².
            gamma_h: Gain of α(h) = γ_h·h.
            gamma_rho: Gain of α_ρ(ρ) = γ_ρ·ρ.
            v_max: Speed limit [m/s].
            u_max: Input bound [m/s²].
            k0: Initial parameter (p0, v0).
        """
        self.d, self.dt, self.g, self.gr = leader, dt, gamma_h, gamma_rho
        self.v_max, self.u_max, self.k0 = v_max, u_max, k0
        self.H = np.diag([2.0, 2.0 * mu, 2.0 * mu])
        A = np.zeros((9, 3))
        A[0, 0] = A[2, 0] = A[3, 0] = 1.0
        A[1, 1] = 1.0
        A[4, 0], A[4, 1] = 0.5 * dt, -1.0
        A[5, 1] = -1.0
        A[6, 2], A[7, 2] = 1.0, -1.0
        A[8, 0] = -1.0
        self.A = A
        self.lo = np.full(9, _NINF)
        self.hi = np.full(9, math.inf)
        self.lo[0], self.hi[0] = -u_max, u_max
        self.q = np.zeros(3)
        self.reset()

    def reset(self) -> None:
        """Back to k0."""
        self.p0, self.v0 = self.k0

    def fill(self, x: FloatArray, u_ref: float, t: float) -> None:
        """Write this step's rows (same formulas and order as ``pcbf_rt.models.acc``)."""
        p, v = x.tolist()
        p0, v0, dt, g = self.p0, self.v0, self.dt, self.g
        A, lo = self.A, self.lo
        h0 = (p0 - p) + 0.5 * (v0 * v0 - v * v)
        h2 = p - p0
        hmin = min(h0, v, h2)
        h1_on = v <= hmin
        u_lo = max(-self.u_max, -v / dt)
        if h1_on:
            u_lo = max(u_lo, -(g * v))
        u_hi = self.u_max
        c = v + dt + 0.5 * dt * (u_lo + u_hi)
        A[1, 0] = -c
        A[1, 2] = v0
        lo1 = v - 0.5 * dt * u_lo * u_hi - g * (h0 - 0.5 * v * dt)
        d_now, d_next = self.d(t), self.d(t + dt)
        scale = max(abs(d_now), abs(d_next), abs(p0) + 0.5 * v0 * v0)
        rho1 = d_now - (p0 + 0.5 * v0 * v0)
        lo5 = -((d_next - d_now) / dt) - self.gr * rho1 + 8.0 * _EPS * scale / dt
        A[5, 2] = -v0
        lo[1:9] = (lo1, -(g * v) if h1_on else _NINF, -v / dt, -v - g * h2, lo5,
                   -(self.gr * v0), -(self.gr * (self.v_max - v0)),
                   (lo1 + lo5) / c if c > 0.0 else _NINF)
        self.q[0] = -2.0 * u_ref

    def advance(self, a: float, b: float, t: float) -> None:
        """Advance k ← retract(k, s·dt·(a, b)), the largest s ∈ {1, ½, …} keeping ρ(k⁺) ≥ −τ."""
        dt, p0, v0 = self.dt, self.p0, self.v0
        d_next = self.d(t + dt)
        s = 1.0
        for _ in range(30):
            da, db = s * dt * a, s * dt * b
            p0n, v0n = p0 + da - 0.5 * db * db, v0 + db
            if (d_next - (p0n + 0.5 * v0n * v0n) >= GUARD_FLOOR and v0n >= GUARD_FLOOR
                    and self.v_max - v0n >= GUARD_FLOOR):
                self.p0, self.v0 = p0n, v0n
                return
            s *= 0.5


class AccFloor(AccHand):
    """``floor:daqp``: the rows above against one warm-started ``daqp.Model``."""

    def __init__(self, leader: Leader, dt: float, **kwargs: Any) -> None:
        """Set the DAQP model up once (same settings as pcbf_rt's DAQP backend)."""
        super().__init__(leader, dt, **kwargs)
        self._new_model()

    def _new_model(self) -> None:
        import daqp

        self.model = daqp.Model()
        self.model.setup(self.H, self.q, self.A, self.hi, self.lo, np.zeros(9, dtype=np.int32))
        settings = self.model.settings
        settings["iter_limit"] = 4000
        settings["primal_tol"] = PRIMAL_TOL  # as pcbf_rt.backends.daqp_
        self.model.settings = settings
        self.failures = 0

    def reset(self) -> None:
        """Back to k0 with a cold solver."""
        super().reset()
        if hasattr(self, "model"):
            self._new_model()

    def __call__(self, x: FloatArray, u_ref: FloatArray, t: float) -> FloatArray:
        """One filter step; returns z = (u, ṗ0, v̇0)."""
        self.fill(x, u_ref[0], t)
        model = self.model
        model.update(f=self.q, A=self.A, bupper=self.hi, blower=self.lo)
        z, _, flag, _ = model.solve()
        if flag < 1:
            self.failures += 1
            raise RuntimeError(f"daqp exit flag {flag}")
        self.advance(z[1], z[2], t)
        return z


_QPSOLVERS_TOL: dict[str, dict[str, Any]] = {
    # the tolerances pcbf_rt's own qpsolvers backend maps SolverOptions(eps=1e-9) onto
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
    "piqp": {"eps_abs": 1e-9, "eps_rel": 1e-12},
    "clarabel": {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-9},
}


def qpsolvers_tolerances(solver: str) -> dict[str, Any]:
    """Keyword arguments a careful user passes to ``qpsolvers.solve_qp`` for ``solver``."""
    return dict(_QPSOLVERS_TOL.get(solver, {}))


def solve_qp_rows(solver: str, H: FloatArray, q: FloatArray, A: FloatArray, lo: FloatArray,
                  hi: FloatArray, tol: dict[str, Any]) -> FloatArray | None:
    """``qpsolvers.solve_qp`` on lo ≤ A z ≤ hi written as G z ≤ h (finite sides only)."""
    import qpsolvers

    up, dn = hi < math.inf, lo > _NINF
    G = np.vstack((A[up], -A[dn]))
    h = np.concatenate((hi[up], -lo[dn]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # dense→sparse conversion notices on every call
        return qpsolvers.solve_qp(H, q, G, h, solver=solver, **tol)


class AccQpsolvers(AccHand):
    """``qpsolvers:<solver>``: the same rows, ``qpsolvers.solve_qp`` from scratch each step."""

    def __init__(self, solver: str, leader: Leader, dt: float, **kwargs: Any) -> None:
        """Remember the solver name and its tolerances."""
        super().__init__(leader, dt, **kwargs)
        self.solver = solver
        self.tol = qpsolvers_tolerances(solver)
        self.failures = 0

    def __call__(self, x: FloatArray, u_ref: FloatArray, t: float) -> FloatArray:
        """One filter step; returns z."""
        self.fill(x, u_ref[0], t)
        z = solve_qp_rows(self.solver, self.H, self.q, self.A, self.lo, self.hi, self.tol)
        if z is None:
            self.failures += 1
            raise RuntimeError(f"qpsolvers/{self.solver} found no solution")
        self.advance(float(z[1]), float(z[2]), t)
        return z


class AccCvxpy(AccHand):
    """``cvxpy:<solver>``: a parametrised cvxpy problem (DPP) re-solved each step.

    Rows at −∞ are given the finite stand-in −1e6 (a cvxpy Parameter cannot be −∞ inside a
    DPP constraint); far below any bound this problem reaches.
    """

    def __init__(self, solver: str, leader: Leader, dt: float, **kwargs: Any) -> None:
        """Build and compile the problem once."""
        import cvxpy as cp

        super().__init__(leader, dt, **kwargs)
        self.solver = solver
        self._z = cp.Variable(3)
        self._A = cp.Parameter((9, 3))
        self._lo = cp.Parameter(9)
        self._uref = cp.Parameter()
        z = self._z
        mu = self.H[1, 1] / 2.0
        cost = cp.square(z[0] - self._uref) + mu * cp.sum_squares(z[1:])
        cons = [self._A @ z >= self._lo, z[0] <= self.u_max]
        self._problem = cp.Problem(cp.Minimize(cost), cons)
        self.failures = 0

    def __call__(self, x: FloatArray, u_ref: FloatArray, t: float) -> FloatArray:
        """One filter step; returns z."""
        self.fill(x, u_ref[0], t)
        self._A.value = self.A
        self._lo.value = np.maximum(self.lo, -1e6)
        self._uref.value = float(u_ref[0])
        self._problem.solve(solver=self.solver, warm_start=True)
        z = self._z.value
        if z is None or self._problem.status != "optimal":
            self.failures += 1
            raise RuntimeError(f"cvxpy/{self.solver} status {self._problem.status}")
        self.advance(float(z[1]), float(z[2]), t)
        return np.asarray(z)
