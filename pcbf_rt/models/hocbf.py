"""High-order adaptive cruise: a PCBF of relative degree 2 on a double integrator (``hocbf_acc``).

A follower with position x1 [m] and speed x2 [m/s], ẋ1 = x2, ẋ2 = u, u ∈ [−u_max, u_max]
[m/s²], keeps behind a *virtual stop point* k [m], the PCBF parameter, and the stop point
keeps δ behind the leader's position p_f(t):

    h = k − x1 ≥ 0,        ρ = p_f(t) − k − δ ≥ 0,        so   p_f − x1 ≥ δ.

u acts on h only through its second derivative (relative degree 2), so the barrier row is the
high-order chain of eq. 9 (paper ref. [9], docs/hocbf.md), derived by the library:

    φ_0 = h,   φ_1 = L_f h + α_1(h) = −x2 + α_1(k − x1),
    level 1:   φ_1 + ∂h/∂k·k̇ = −x2 + α_1(k − x1) + k̇ ≥ 0,
    level 2:   ∂φ_1/∂x·g·u + ∂φ_1/∂k·k̇ ≥ −∂φ_1/∂x·f − α_2(φ_1),
               i.e.  −u + α_1'(h)·k̇ ≥ α_1'(h)·x2 − γ·φ_1,
    ρ row:     −k̇ ≥ −ṗ_f(t) − β(ρ),

with α_1(z) = √(a·z + ε²) − ε (for z ≥ 0; continued linearly with its slope a/(2ε) at 0 for
z < 0, so the rows stay defined at a trial answer just outside the set), α_2(z) = γ·z and
β(y) = γ_ρ·y. α_1 makes φ_1 ≥ 0 the braking condition x2 ≤ √(a·h + ε²) − ε: with a = 2·u_max
a follower on φ_1 = 0 can stop before k at full braking. The reference is a speed controller,
u_ref = L·(v_ref − x2), so the filter is what stops the follower behind a leader slower than
v_ref.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from pcbf_rt.config_schema import LEADER, TOL
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.errors import ProblemError
from pcbf_rt.models.registry import Limits, ModelSpec, Params, Signals, signal_of
from pcbf_rt.schema import Key, Number, Table
from pcbf_rt.signals import Linear, Minimum, Signal, SinusoidRamp, leader_is_monotone
from pcbf_rt.symbolic import Model

LEADERS: dict[str, Signal] = {
    "constant": Linear(1.0, 1.0),
    "wavy": SinusoidRamp(1.0, 1.0, 0.5, 2.0),
    "sudden_stop": Minimum(Linear(1.0, 1.0), Linear(6.0, 0.0)),
}
"""The example's leader profiles p_f(t) [m]: 1 + t; 1 + t + 0.5·sin 2t; min(1 + t, 6)."""
X0 = (0.0, 0.0)
"""Start state (x1, x2)."""
HORIZON = 15.0
"""Scenario length [s]."""


def alpha1(a: float, eps: float) -> Callable[[Any], Any]:
    """α_1(z) = √(a·z + ε²) − ε for z ≥ 0, a·z/(2ε) for z < 0 (C¹, strictly increasing).

    Args:
        a: Gain a > 0 [m/s²] (α_1(z) ≈ √(a·z) far from 0).
        eps: Smoothing ε > 0 [m/s] (slope a/(2ε) at 0).

    Returns:
        α_1 as a function of a CasADi expression z [m] → [m/s].
    """
    return lambda z: ca.if_else(z >= 0, ca.sqrt(a * z + eps * eps) - eps, a * z / (2.0 * eps))


def make_model(
    leader: Signal,
    *,
    mu: float = 0.01,
    a: float = 2.0,
    eps: float = 0.1,
    gamma: float = 2.0,
    gamma_rho: float = 2.0,
    delta: float = 0.5,
    u_max: float = 1.0,
    k0: float = 0.1,
) -> Model:
    """Build the high-order adaptive-cruise PCBF-QP (module doc).

    Args:
        leader: Leader position p_f(t) [m], non-decreasing.
        mu: Weight μ on k̇² in the cost (eq. 9).
        a: α_1's gain [m/s²].
        eps: α_1's smoothing ε [m/s].
        gamma: α_2(z) = γ·z of the chain's last row [1/s].
        gamma_rho: β(y) = γ_ρ·y of the ρ row [1/s].
        delta: Kept distance δ ≥ 0 between the stop point and the leader [m].
        u_max: Input bound |u| ≤ u_max [m/s²].
        k0: Initial stop point k(0) [m].

    Returns:
        The model (its parameter's ``init`` is ``k0``).

    Raises:
        ProblemError: For a non-positive gain, ε or u_max, or a negative δ, naming it.
    """
    for name, value in (("mu", mu), ("a", a), ("eps", eps), ("gamma", gamma),
                        ("gamma_rho", gamma_rho), ("u_max", u_max)):
        if not (math.isfinite(value) and value > 0):
            raise ProblemError(f"hocbf_acc: {name} must be finite and > 0, got {value!r}")
    if not (math.isfinite(delta) and delta >= 0):
        raise ProblemError(f"hocbf_acc: delta must be finite and ≥ 0, got {delta!r}")
    m = Model("hocbf_acc", mu=mu, alpha=gamma, alpha_rho=gamma_rho)
    x1, x2 = ca.vertsplit(m.state("x1", "x2"))
    u = m.input("u", lo=-u_max, hi=u_max)
    k = m.param("k", init=(k0,))
    m.dynamics(ca.vertcat(x2, u))
    m.barrier("stop", k[0] - x1, relative_degree=2, alphas=[alpha1(a, eps)])
    m.rho("behind_leader", leader.expr(m.t) - k[0] - delta)
    return m


def reference(gain: float, v_ref: float) -> Callable[[float, FloatArray], float]:
    """The speed controller u_ref = L·(v_ref − x2) as a function of (t, x) [m/s²].

    Plain arithmetic on ``x[1]``, so it evaluates on floats and traces on CasADi symbols
    (``pcbf-rt export`` writes it as C).
    """
    return lambda t, x: gain * (v_ref - x[1])


def violations(t: FloatArray, x: FloatArray, k: FloatArray, u: FloatArray, leader: Signal,
               delta: float = 0.5, u_max: float = 1.0, tol: float = 1e-9) -> dict[str, int]:
    """Count samples breaking each true safety limit.

    Args:
        t: Sample times [s], shape (N,).
        x: States (x1, x2), shape (N, 2).
        k: Parameters (stop point k), shape (N, 1).
        u: Inputs, shape (N, 1) (NaN rows are skipped).
        leader: Leader position p_f(t) [m].
        delta: Kept distance δ [m].
        u_max: Input bound [m/s²].
        tol: Tolerance on each limit.

    Returns:
        Counts for ``gap>=delta`` (p_f − x1 ≥ δ), ``h>=0`` (x1 ≤ k) and ``|u|<=umax``.
    """
    pf = np.array([leader.value(float(ti)) for ti in t])
    uu = u[~np.isnan(u[:, 0]), 0]
    return {
        "gap>=delta": int(np.sum(pf - x[:, 0] - delta < -tol)),
        "h>=0": int(np.sum(k[:, 0] - x[:, 0] < -tol)),
        "|u|<=umax": int(np.sum(np.abs(uu) > u_max + tol)),
    }


# ------------------------------------------------------------------ registry entry
_D = {n: q.default for n, q in inspect.signature(make_model).parameters.items()
      if q.default is not inspect.Parameter.empty}
_KEYS = (
    Key("mu", Number(gt=0), "weight μ on k̇² in the cost ‖u − u_ref‖² + μ·k̇²", _D["mu"]),
    Key("a", Number(gt=0), "α_1(z) = √(a·z + ε²) − ε: gain a [m/s²]", _D["a"]),
    Key("eps", Number(gt=0), "α_1's smoothing ε [m/s]", _D["eps"]),
    Key("gamma", Number(gt=0), "α_2(z) = γ·z of the chain's last row [1/s]", _D["gamma"]),
    Key("gamma_rho", Number(gt=0), "β(y) = γ_ρ·y of the ρ row [1/s]", _D["gamma_rho"]),
    Key("delta", Number(ge=0), "kept distance δ: ρ = p_f − k − δ ≥ 0 [m]", _D["delta"]),
    Key("u_max", Number(gt=0), "input bound |u| ≤ u_max [m/s²]", _D["u_max"]),
    Key("gain", Number(gt=0), "L of the reference u_ref = L·(v_ref − x2) [1/s]", 1.0),
    Key("v_ref", Number(), "cruise speed v_ref of the reference [m/s]", 1.5),
)


def _check(params: Params, signals: Signals, horizon: float) -> tuple[str, Any, str] | None:
    leader = signal_of(signals, "leader")
    if leader_is_monotone(leader, horizon):
        return None
    return ("signals.leader", None, f"the leader moves backwards (min ṗ_f = "
            f"{leader.min_rate(horizon):.4g} m/s on [0, {horizon:g}] s); ρ's row needs "
            f"ṗ_f ≥ 0")


def _violations(traj: Any, params: Params, signals: Signals, limits: Limits) -> dict[str, int]:
    return violations(traj.t, traj.x, traj.k, traj.u, signal_of(signals, "leader"),
                      delta=params["delta"], u_max=params["u_max"], tol=limits["tol"])


def _build(params: Params, signals: Signals) -> Model:
    return make_model(signal_of(signals, "leader"),
                      **{k: params[k] for k in ("mu", "a", "eps", "gamma", "gamma_rho", "delta",
                                                "u_max")})


SPEC = ModelSpec(
    name="hocbf_acc",
    summary="adaptive cruise on a double integrator with a relative-degree-2 PCBF h = k − x1 "
            "(virtual stop point k behind the leader p_f(t))",
    build=_build,
    params=Table(_KEYS, doc="high-order adaptive cruise (docs/hocbf.md)"),
    signals=Table((Key("leader", LEADER, "leader position p_f(t) [m], non-decreasing"),)),
    limits=Table((TOL,), doc="counted: gap>=delta, h>=0, |u|<=umax"),
    violations=_violations,
    reference=lambda p, s: reference(p["gain"], p["v_ref"]),
    recorded=lambda p, s: {"p_f": signal_of(s, "leader").value},
    check=_check, figure="generic", input_bounds=lambda p: (-p["u_max"], p["u_max"]))
"""The ``hocbf_acc`` registry entry (:data:`pcbf_rt.models.builtin.MODELS`)."""
