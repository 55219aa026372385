"""Adaptive cruise control, exactly as published (paper §4.1, eqs. 11–14).

State x = (p, v), input u ∈ [−1, 1], parameter k = (p0, v0),

    h  = min{ h0 = (p0 − p) + ½(v0² − v²),  h1 = v,  h2 = p − p0 }          (eq. 12)
    ρ1 = d(t) − (p0 + ½v0²),   ρ2 = v0,   ρ3 = v_max − v0                    (eq. 13)

with μ = 0.1, α(y) = 5y, α_ρ(y) = y, u_ref = 1, x(0) = (0, 0), k(0) = (−0.25, 1).

Sampled-data rows (design §3). The published rows are continuous-time conditions; imposed at a
fixed step with zero-order hold of u and an Euler step of k they either clash near the final
stop (every piece imposed) or drift negative (active piece only). Each row here is instead a
*sufficient condition for the exact one-step inequality* φ⁺ ≥ φ − dt·α(φ) of its function φ
under p⁺ = p + v·dt + ½u·dt², v⁺ = v + u·dt and the parameter step k⁺ = R(k, dt·k̇), with
(a, b) = (ṗ0, v̇0). R is the retraction of :class:`AccParameters`,

    R((p0, v0), (ξa, ξb)) = (p0 + ξa − ½ξb², v0 + ξb),

a valid retraction of R² (R(k, 0) = k, DR(k, 0) = I) chosen so that the stopping point
p0 + ½v0² moves exactly linearly: (p0 + ½v0²)⁺ = p0 + ½v0² + dt·(a + v0·b). Then:

* h2:  (h2⁺ − h2)/dt = v + ½dt·u − a + ½dt·b² ≥ v + ½dt·u − a.
* h1 floor (always):      u ≥ −v/dt, i.e. v⁺ ≥ 0 exactly.
* h1 CBF row (only while h1 is the smallest piece): u ≥ −α(v) (exact, linear).
* h0 with a velocity reserve: the row is imposed on h̃0 = h0 − ½v·dt, whose exact rate is
  a + v0·b − v − (v + dt)·u − ½dt·u², where −½dt·u² is replaced
  by its chord over the admissible interval [u_lo, u_hi] (exact at both ends), where
  u_lo = max(u_min, −v/dt, −α(v) if h1 is imposed). h̃0 ≥ 0 implies h0 ≥ ½v·dt ≥ 0.
* ρ1 with the step-average leader speed D = (d(t + dt) − d(t))/dt. Its Euler drift
  −½dt·b² (from ½v0²) is removed by the parameter space's retraction (below), so the row
  D − a − v0·b ≥ −α_ρ(ρ1) is exact.
* ρ2, ρ3 (exact, linear).
* An implied *aggregate cut*: the h0 row plus the ρ1 row cancels k̇ (their k-coefficients are
  (1, v0) and (−1, −v0)) and leaves −c·u ≥ lo_h0 + lo_ρ1 with c = v + dt + ½dt(u_lo + u_hi) > 0.
  It is redundant (it never changes the feasible set or the solution) but states explicitly
  the bound on u that the two rows imply. Near a stop those two rows meet at an angle of order
  c, and without the explicit bound OSQP's ADMM hit its iteration limit on a third of the
  steps (dt = 0.01) and on 7 % of them at dt = 0.001 whatever its settings; with it OSQP
  needs ≤ 125 iterations and matches the exact solution to 1e-8 (measured).

Why the QP is then feasible at every step (induction). Suppose h̃0, h2, v, ρ1..3 ≥ 0 at a sample
and the h1 row is imposed only when v ≤ h0. Then z = (u_lo, k̇ = 0) satisfies every row:
the ρ rows reduce to D + α_ρ(ρ) ≥ 0; the h2 row to v + ½dt·u_lo ≥ ½v ≥ 0; the h0 row at u_lo is
exact and equals ½dt > 0 if u_lo = −1 (v ≥ dt), ½v²/dt ≥ 0 if u_lo = −v/dt, and
v(γ − 1 + γv + ½γdt − ½γ²v·dt) − ½γv·dt·… ≥ 0 when u_lo = −γv with v ≤ h0 and γ ≥ 1 (the
condition α(y) ≥ y of Proposition 3). Each imposed row then makes the next sample satisfy the
same hypotheses (with γ·dt ≤ 1), so no step is infeasible and h ≥ 0, ρ ≥ 0, p ≤ d, v ≥ 0 hold
at every sample in exact arithmetic. The sample-exact ρ guard of the filter absorbs rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pcbf_rt.classk import ClassKFunction, Linear
from pcbf_rt.constraints.barrier import BarrierPiece, MinBarrier
from pcbf_rt.constraints.base import INF, BoolArray, FloatArray, Layout, RowBlock, StepContext
from pcbf_rt.constraints.inputs import InputPolytope
from pcbf_rt.constraints.param import ParamConstraint
from pcbf_rt.errors import ProblemError
from pcbf_rt.models.acc_kernel import AccKernel
from pcbf_rt.problem import Problem
from pcbf_rt.signals import Constant, Minimum, Signal
from pcbf_rt.signals import Linear as LinearSignal

_A = np.array([[0.0, 1.0], [0.0, 0.0]])
_B = np.array([[0.0], [1.0]])


def _alpha(alpha: ClassKFunction, y: float) -> float:
    return alpha.gamma * y if type(alpha) is Linear else alpha(y)


class _Input:
    """The scalar input interval shared by the sampled-data rows."""

    def __init__(self, u_min: float, u_max: float) -> None:
        self.u_min = u_min
        self.u_max = u_max


class StoppingPiece(BarrierPiece):
    """h0 = (p0 − p) + ½(v0² − v²): the car can stop before p0 + ½v0² (eq. 12).

    Attributes:
        row_u: u-coefficient of the last filled row (read by :class:`StoppingCut`).
        row_lo: Lower bound of the last filled row (−inf when not imposed).
    """

    def __init__(self, box: _Input, speed: SpeedPiece) -> None:
        self.name = "h0"
        self.box = box
        self.speed = speed
        self.row_u = 0.0
        self.row_lo = -INF

    def value(self, x: FloatArray, k: FloatArray, t: float) -> float:
        """Return h0."""
        return float((k[0] - x[0]) + 0.5 * (k[1] * k[1] - x[1] * x[1]))

    def grad_x(self, x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        """Return ∂h0/∂x = (−1, −v)."""
        return np.array([-1.0, -x[1]])

    def grad_k(self, x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        """Return ∂h0/∂k = (1, v0)."""
        return np.array([1.0, k[1]])

    def fill_rows(self, ctx: StepContext, h: float, imposed: bool, group: MinBarrier,
                  A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Sampled-data row on h̃0 = h0 − ½v·dt with the chord of −½dt·u² (module doc)."""
        if not imposed:
            lo[0] = -INF
            self.row_lo = -INF
            return
        alpha = group.alpha
        dt, v, v0 = ctx.dt, ctx.xs[1], ctx.ks[1]
        u_lo = max(self.box.u_min, -v / dt)
        if group.is_imposed(self.speed):
            u_lo = max(u_lo, -_alpha(alpha, v))
        u_hi = self.box.u_max
        row = A[0]
        self.row_u = row[0] = -(v + dt + 0.5 * dt * (u_lo + u_hi))
        row[1] = 1.0
        row[2] = v0
        self.row_lo = lo[0] = v - 0.5 * dt * u_lo * u_hi - _alpha(alpha, h - 0.5 * v * dt)


class SpeedPiece(BarrierPiece):
    """h1 = v (eq. 12): a floor row v⁺ ≥ 0 always, the CBF row only while h1 is smallest."""

    n_rows = 2
    activity_margin = 0.0

    def __init__(self) -> None:
        self.name = "h1"

    def value(self, x: FloatArray, k: FloatArray, t: float) -> float:
        """Return h1 = v."""
        return float(x[1])

    def grad_x(self, x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        """Return ∂h1/∂x = (0, 1)."""
        return np.array([0.0, 1.0])

    def grad_k(self, x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        """Return ∂h1/∂k = 0."""
        return np.zeros(2)

    def fill_rows(self, ctx: StepContext, h: float, imposed: bool, group: MinBarrier,
                  A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Row 0: u ≥ −α(v) when imposed; row 1: u ≥ −v/dt always."""
        A[0, 0] = 1.0
        A[1, 0] = 1.0
        lo[0] = -_alpha(group.alpha, h) if imposed else -INF
        lo[1] = -h / ctx.dt


class BehindPiece(BarrierPiece):
    """h2 = p − p0 (eq. 12), with the exact one-step row v + ½dt·u − a ≥ −α(h2)."""

    def __init__(self) -> None:
        self.name = "h2"

    def value(self, x: FloatArray, k: FloatArray, t: float) -> float:
        """Return h2."""
        return float(x[0] - k[0])

    def grad_x(self, x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        """Return ∂h2/∂x = (1, 0)."""
        return np.array([1.0, 0.0])

    def grad_k(self, x: FloatArray, k: FloatArray, t: float) -> FloatArray:
        """Return ∂h2/∂k = (−1, 0)."""
        return np.array([-1.0, 0.0])

    def fill_rows(self, ctx: StepContext, h: float, imposed: bool, group: MinBarrier,
                  A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Exact sampled-data row."""
        if not imposed:
            lo[0] = -INF
            return
        A[0, 0] = 0.5 * ctx.dt
        A[0, 1] = -1.0
        lo[0] = -ctx.xs[1] - _alpha(group.alpha, h)


class LeaderConstraint(ParamConstraint):
    """ρ1 = d(t) − (p0 + ½v0²) (eq. 13) with the step-average leader speed.

    Attributes:
        row_lo: Lower bound of the last filled row (read by :class:`StoppingCut`).
    """

    def __init__(self, leader: Signal) -> None:
        self.name = "rho1"
        self.leader = leader
        self.row_lo = -INF

    def value(self, k: FloatArray, t: float) -> float:
        """Return ρ1."""
        return float(self.leader.value(t) - (k[0] + 0.5 * k[1] * k[1]))

    def grad_k(self, k: FloatArray, t: float) -> FloatArray:
        """Return ∂ρ1/∂k = (−1, −v0)."""
        return np.array([-1.0, -k[1]])

    def grad_t(self, k: FloatArray, t: float) -> float:
        """Return ∂ρ1/∂t = ḋ(t) ≥ 0."""
        return self.leader.rate(t)

    def fill_rows(self, ctx: StepContext, rho: float, alpha: ClassKFunction,
                  A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Exact one-step row −a − v0·b ≥ −D − α_ρ(ρ1) + r/dt (module doc).

        r = 8·ulp of the positions involved is a rounding reserve: ρ1 = d − p0 − ½v0² is a
        difference of numbers of size |d|, so when the row is tight the *computed* ρ1⁺ carries
        rounding noise of a few ulp(|d|) (measured −1e-12 at d ≈ 200 m). The reserve keeps the
        computed ρ1 ≥ 0; it is ≈ 1e-12 m/s at d = 20 m, far below anything physical.
        """
        dt, t, v0 = ctx.dt, ctx.t, ctx.ks[1]
        d_now, d_next = self.leader.value(t), self.leader.value(t + dt)
        step_speed = (d_next - d_now) / dt
        scale = max(abs(d_now), abs(d_next), abs(ctx.ks[0]) + 0.5 * v0 * v0)
        A[0, 1] = -1.0
        A[0, 2] = -v0
        self.row_lo = lo[0] = -step_speed - _alpha(alpha, rho) + 8.0 * math.ulp(scale) / dt


class StoppingCut(RowBlock):
    """The implied row (h0 row) + (ρ1 row): −u ≥ (lo_h0 + lo_ρ1)/c (module doc).

    Filled after the barrier and ρ blocks, from the numbers they just wrote.
    """

    soft = True

    def __init__(self, stopping: StoppingPiece, leader: LeaderConstraint) -> None:
        self.name = "stopping_cut"
        self.uses_dynamics = False
        self.n_rows = 1
        self.stopping = stopping
        self.leader = leader

    def pattern(self, layout: Layout) -> BoolArray:
        """The cut touches only u."""
        mask = np.zeros((1, layout.n_z), dtype=bool)
        mask[0, 0] = True
        return mask

    def bind(self, A: FloatArray, lo: FloatArray, hi: FloatArray) -> None:
        """Bind and write the constant coefficient."""
        super().bind(A, lo, hi)
        A[0, 0] = -1.0

    def fill(self, ctx: StepContext) -> None:
        """Refresh the bound; −inf when h0 is not imposed or c ≤ 0 (outside the safe set)."""
        c = -self.stopping.row_u
        lo_h0 = self.stopping.row_lo
        if lo_h0 == -INF or not c > 0.0:
            self.lo[0] = -INF
        else:
            self.lo[0] = (lo_h0 + self.leader.row_lo) / c


class AccParameters:
    """k = (p0, v0) ∈ R² with the retraction R(k, ξ) = (p0 + ξa − ½ξb², v0 + ξb)."""

    dim = 2
    tangent_dim = 2

    def retract(self, k: FloatArray, dk: FloatArray, out: FloatArray) -> None:
        """Write R(k, dk) into ``out`` (see the module doc)."""
        out[0], out[1] = self.retract_floats(k.tolist(), dk.tolist())

    def retract_floats(self, k: list[float], dk: list[float]) -> list[float]:
        """R(k, dk) on Python floats (the filter's fast path)."""
        p0, v0 = k
        da, db = dk
        return [p0 + da - 0.5 * db * db, v0 + db]

    def __repr__(self) -> str:
        return "AccParameters()"


class LinearParam(ParamConstraint):
    """ρ = c + wᵀk (ρ2 = v0 and ρ3 = v_max − v0): the default row is exact."""

    def __init__(self, name: str, const: float, weights: tuple[float, float]) -> None:
        self.name = name
        self.const = const
        self.w = np.array(weights)

    def value(self, k: FloatArray, t: float) -> float:
        """Return c + wᵀk."""
        return float(self.const + self.w[0] * k[0] + self.w[1] * k[1])

    def grad_k(self, k: FloatArray, t: float) -> FloatArray:
        """Return w."""
        return self.w


@dataclass(frozen=True)
class AccScenario:
    """A published adaptive-cruise scenario.

    Attributes:
        name: Scenario name.
        leader: Leader position d(t) [m].
        x0: Initial state (p, v).
        horizon: Final time [s].
    """

    name: str
    leader: Signal
    x0: tuple[float, float] = (0.0, 0.0)
    horizon: float = 15.0


SCENARIOS = {
    "stopped_leader": AccScenario("stopped_leader", Constant(20.0)),
    "constant_speed_leader": AccScenario("constant_speed_leader", LinearSignal(2.0, 2.0)),
    "sudden_stop": AccScenario("sudden_stop", Minimum(LinearSignal(2.0, 1.0), Constant(10.0))),
}
"""The paper's three scenarios (§4.1.1–4.1.3)."""


def make_problem(
    leader: Signal,
    *,
    mu: float = 0.1,
    gamma_h: float = 5.0,
    gamma_rho: float = 1.0,
    v_max: float = 4.0,
    u_max: float = 1.0,
    k0: tuple[float, float] = (-0.25, 1.0),
    fused: bool = True,
) -> Problem:
    """Build the adaptive-cruise PCBF-QP (eq. 14) for a leader profile.

    Args:
        leader: Leader position d(t) in [m], non-decreasing.
        mu: Weight μ on ‖k̇‖² (paper: 0.1).
        gamma_h: Gain of α(y) = γ_h·y; ≥ 1 (Proposition 3) (paper: 5).
        gamma_rho: Gain of α_ρ(y) = γ_ρ·y (paper: 1).
        v_max: Speed limit [m/s] (paper: 4).
        u_max: Input bound: u ∈ [−u_max, u_max] [m/s²] (paper: 1).
        k0: Initial parameter (p0, v0) (paper: (−0.25, 1)).
        fused: Fill all rows in one pass (:class:`~pcbf_rt.models.acc_kernel.AccKernel`);
            False fills them piece by piece (the reference path, identical numbers).

    Returns:
        The problem; ``k0`` is its default initial parameter.
    """
    if not gamma_h >= 1.0:
        raise ProblemError(f"gamma_h must be ≥ 1 (Proposition 3 needs α(y) ≥ y), got {gamma_h}")
    if not (u_max > 0 and v_max > 0):
        raise ProblemError("u_max and v_max must be > 0")
    box = _Input(-u_max, u_max)
    speed = SpeedPiece()
    stopping = StoppingPiece(box, speed)
    pieces = [stopping, speed, BehindPiece()]
    leader_rho = LeaderConstraint(leader)
    rho = [leader_rho, LinearParam("rho2", 0.0, (0.0, 1.0)),
           LinearParam("rho3", v_max, (0.0, -1.0))]
    return Problem(
        f=lambda x: _A @ x, g=lambda x: _B, n_x=2,
        inputs=InputPolytope.box(-u_max, u_max), params=AccParameters(), barrier=pieces, rho=rho,
        blocks=[StoppingCut(stopping, leader_rho), *([AccKernel()] if fused else [])],
        mu=mu, alpha=gamma_h, alpha_rho=gamma_rho, k0=k0,
        state_names=("p", "v"), input_names=("u",), param_names=("p0", "v0"), name="acc")


def max_dt(gamma_h: float, gamma_rho: float) -> float:
    """Largest step for which the sampled-data rows keep positivity: γ·dt ≤ 1."""
    return 1.0 / max(gamma_h, gamma_rho)


def violations(t: FloatArray, x: FloatArray, u: FloatArray, leader: Signal,
               v_max: float = 4.0, u_max: float = 1.0, tol: float = 1e-9) -> dict[str, int]:
    """Count samples breaking each true safety limit (rules 1–3 of §4.1).

    Args:
        t: Sample times, shape (N,).
        x: States, shape (N, 2).
        u: Inputs, shape (N, 1) (NaN rows are skipped).
        leader: Leader position d(t).
        v_max: Speed limit.
        u_max: Input bound.
        tol: Tolerance on each limit.

    Returns:
        Counts for ``p<=d``, ``v>=0``, ``v<=vmax`` and ``|u|<=umax``.
    """
    d = np.array([leader.value(float(ti)) for ti in t])
    uu = u[~np.isnan(u[:, 0]), 0]
    return {
        "p<=d": int(np.sum(x[:, 0] > d + tol)),
        "v>=0": int(np.sum(x[:, 1] < -tol)),
        "v<=vmax": int(np.sum(x[:, 1] > v_max + tol)),
        "|u|<=umax": int(np.sum(np.abs(uu) > u_max + tol)),
    }


