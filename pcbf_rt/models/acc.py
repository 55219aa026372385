"""Adaptive cruise control, exactly as published (paper §4.1, eqs. 11–14), as a symbolic model.

State x = (p, v), input u ∈ [−1, 1], parameter k = (p0, v0),

    h  = min{ h0 = (p0 − p) + ½(v0² − v²),  h1 = v,  h2 = p − p0 }          (eq. 12)
    ρ1 = d − (p0 + ½v0²),   ρ2 = v0,   ρ3 = v_max − v0                       (eq. 13)

with μ = 0.1, α(y) = 5y, α_ρ(y) = y, u_ref = 1, x(0) = (0, 0), k(0) = (−0.25, 1).

Two forms of the leader position d:

* **look-ahead** (the paper's): d(t) is a known function of time (a scenario signal), and the
  rows use its step average (d(t + dt) − d(t))/dt;
* **causal** (a real car): the range d and range rate ḋ are *measured* inputs,
  w = (d, ḋ), declared with ḋ ≥ 0 (the leader never reverses) and |d̈| ≤ a_max; the rows use the
  worst next range d⁺ ≥ max(d + dt·ḋ − ½dt²·a_max, d) instead of the future (a_max = ∞, the
  default, assumes only ḋ ≥ 0: the leader may stop at any instant).

Sampled-data rows (docs/design.md §3), written as custom rows of the public API: each is a
*sufficient condition for the exact one-step inequality* φ⁺ ≥ φ − dt·α(φ) of its function φ
under p⁺ = p + v·dt + ½u·dt², v⁺ = v + u·dt and the parameter step k⁺ = R(k, dt·k̇), with
(a, b) = (ṗ0, v̇0) and the retraction R((p0, v0), (ξa, ξb)) = (p0 + ξa − ½ξb², v0 + ξb), under
which the stopping point p0 + ½v0² moves exactly linearly:

* h2:  v + ½dt·u − a ≥ −α(h2) (exact: drops +½dt·b² ≥ 0);
* h1:  u ≥ −v/dt always (v⁺ ≥ 0 exactly); u ≥ −α(v) only while h1 is the smallest piece;
* h0:  on h̃0 = h0 − ½v·dt, whose exact rate a + v0·b − v − (v + dt)u − ½dt·u² has its
  concave −½dt·u² replaced by the chord over [u_lo, u_hi], u_lo = max(−u_max, −v/dt, −α(v) if
  h1 is imposed);
* ρ1:  −a − v0·b ≥ −D − α_ρ(ρ1) + r/dt, D the (worst) step-average leader speed, r a rounding
  reserve of 8 machine epsilons of the positions;
* ρ2, ρ3: the default rows (exact: linear);
* an implied stopping cut −c·u ≥ lo_h0 + lo_ρ1, c = v + dt + ½dt(u_lo + u_hi): the sum of the
  h0 and ρ1 rows, which cancels k̇; redundant, but it lets ADMM (OSQP) resolve the nearly
  parallel pair near a stop.

With these rows z = (u_lo, k̇ = 0) is feasible at every sample of the safe set and each imposed
row reproduces its hypothesis at the next sample when γ·dt ≤ 1 (docs/design.md §3), so h ≥ 0,
ρ ≥ 0, p ≤ d and 0 ≤ v ≤ 4 hold at every sample in exact arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.errors import ProblemError
from pcbf_rt.signals import Constant, Minimum, Signal
from pcbf_rt.signals import Linear as LinearSignal
from pcbf_rt.symbolic import Model, Row

_EPS = float(np.finfo(float).eps)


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


def make_model(
    leader: Signal | None,
    *,
    mu: float = 0.1,
    gamma_h: float = 5.0,
    gamma_rho: float = 1.0,
    v_max: float = 4.0,
    u_max: float = 1.0,
    k0: tuple[float, float] = (-0.25, 1.0),
    a_max: float = math.inf,
) -> Model:
    """Build the adaptive-cruise PCBF-QP (eq. 14).

    Args:
        leader: Leader position d(t) [m], non-decreasing (look-ahead form); None for the causal
            form, whose filter takes w = (d, ḋ) at every call.
        mu: Weight μ on ‖k̇‖² (paper: 0.1).
        gamma_h: Gain of α(y) = γ_h·y; ≥ 1 (Proposition 3) (paper: 5).
        gamma_rho: Gain of α_ρ(y) = γ_ρ·y (paper: 1).
        v_max: Speed limit [m/s] (paper: 4).
        u_max: Input bound: u ∈ [−u_max, u_max] [m/s²] (paper: 1).
        k0: Initial parameter (p0, v0) (paper: (−0.25, 1)).
        a_max: Causal form: bound |d̈| ≤ a_max on the leader's acceleration [m/s²].

    Returns:
        The model; its parameter's ``init`` is ``k0``.
    """
    if not gamma_h >= 1.0:
        raise ProblemError(f"gamma_h must be ≥ 1 (Proposition 3 needs α(y) ≥ y), got {gamma_h}")
    if not (u_max > 0 and v_max > 0):
        raise ProblemError("u_max and v_max must be > 0")
    if not a_max > 0:
        raise ProblemError(f"a_max must be > 0 (inf: no bound), got {a_max}")
    m = Model("acc" if leader is not None else "acc_causal", mu=mu, alpha=gamma_h,
              alpha_rho=gamma_rho)
    p, v = ca.vertsplit(m.state("p", "v"))
    u = m.input("u", lo=-u_max, hi=u_max)
    p0, v0 = ca.vertsplit(m.param("p0", "v0", init=k0))
    m.retraction(lambda k, xi: ca.vertcat(k[0] + xi[0] - 0.5 * xi[1] * xi[1], k[1] + xi[1]))
    m.dynamics(ca.vertcat(v, u))
    dt = m.dt
    if leader is not None:
        d = leader.expr(m.t)
        d_next = m.at_next_time(d)
    else:
        d = m.measured("d", rate="d_dot")
        m.measured("d_dot", bounds=(0.0, math.inf), rate=(-a_max, a_max))
        d_next = m.next_lower(d)
    h0 = (p0 - p) + 0.5 * (v0 * v0 - v * v)
    h2 = p - p0
    u_lo = ca.fmax(-u_max, -v / dt)
    u_lo = ca.if_else(m.imposed("h1"), ca.fmax(u_lo, -(gamma_h * v)), u_lo)
    c = v + dt + 0.5 * dt * (u_lo + u_max)
    lo_h0 = v - 0.5 * dt * u_lo * u_max - gamma_h * (h0 - 0.5 * v * dt)
    m.barrier("h0", h0, rows=[Row(u=-c, kdot=[1.0, v0], lo=lo_h0)])
    m.barrier("h1", v, activity_margin=0.0,
              rows=[Row(u=1.0, lo=-(gamma_h * v)), Row(u=1.0, lo=-v / dt, when="always")])
    m.barrier("h2", h2, rows=[Row(u=0.5 * dt, kdot=[-1.0, 0.0], lo=-v - gamma_h * h2)])
    rho1 = d - (p0 + 0.5 * v0 * v0)
    scale = ca.fmax(ca.fmax(ca.fabs(d), ca.fabs(d_next)), ca.fabs(p0) + 0.5 * v0 * v0)
    lo_r1 = -((d_next - d) / dt) - gamma_rho * rho1 + 8.0 * _EPS * scale / dt
    m.rho("rho1", rho1, rows=[Row(kdot=[-1.0, -v0], lo=lo_r1)])
    m.rho("rho2", v0)
    m.rho("rho3", v_max - v0)
    m.row("stopping_cut", u=-1.0, lo=ca.if_else(c > 0, (lo_h0 + lo_r1) / c, -math.inf))
    return m


def max_dt(gamma_h: float, gamma_rho: float) -> float:
    """Largest step for which the sampled-data rows keep positivity: γ·dt ≤ 1."""
    return 1.0 / max(gamma_h, gamma_rho)


def measured(leader: Signal, t: float) -> FloatArray:
    """The causal form's measured inputs w = (d(t), ḋ(t)) from a leader signal."""
    return np.array([leader.value(t), leader.rate(t)])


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
