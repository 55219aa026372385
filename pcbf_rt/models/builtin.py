"""The built-in models a config may name: the paper's two examples, and the causal cruise.

Each entry says how to build the model from a validated config (its ``[model]`` table and its
signals), which keys its tables accept, which true safety limits it declares (counted as
violations) and which figures draw it.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from pcbf_rt.config_schema import LEADER, REFERENCE, TOL
from pcbf_rt.models import acc, hocbf, lmi, rover_spec
from pcbf_rt.models.registry import Limits, ModelSpec, Params, Signals, signal_of
from pcbf_rt.schema import Boolean, Integer, Key, Matrix, Number, Table
from pcbf_rt.signals import leader_is_monotone

RATE_KEY = {"linear": "speed", "piecewise_linear": "positions", "sinusoid": "speed"}
"""The leader key that decides whether a leader of each kind moves backwards."""


def _defaults(make: Callable[..., Any]) -> dict[str, Any]:
    """Keyword defaults of a model's builder (the schema defaults follow the model)."""
    return {name: p.default for name, p in inspect.signature(make).parameters.items()
            if p.default is not inspect.Parameter.empty}


_ACC, _LMI = _defaults(acc.make_model), _defaults(lmi.make_model)
_ACC_KEYS = (
    Key("mu", Number(gt=0), "weight μ on ‖k̇‖² (paper: 0.1)", _ACC["mu"]),
    Key("gamma_h", Number(ge=1), "α(y) = γ_h·y of the barrier rows; ≥ 1 (Proposition 3)",
        _ACC["gamma_h"]),
    Key("gamma_rho", Number(gt=0), "α_ρ(y) = γ_ρ·y of the ρ rows (paper: 1)", _ACC["gamma_rho"]),
    Key("v_max", Number(gt=0), "speed limit [m/s] (ρ3 and the v ≤ v_max limit)", _ACC["v_max"]),
    Key("u_max", Number(gt=0), "input bound |u| ≤ u_max [m/s²]", _ACC["u_max"]),
)
_ACC_LIMITS = Table((
    Key("v_max", Number(gt=0), "speed limit counted by `v<=vmax` [m/s] (default: model.v_max)",
        None),
    Key("u_max", Number(gt=0), "input limit counted by `|u|<=umax` [m/s²] (default: "
        "model.u_max)", None),
    TOL,
), doc="counted: p<=d, v>=0, v<=vmax, |u|<=umax")
_ACC_SIGNALS = Table((
    Key("leader", LEADER, "leader position d(t) [m], non-decreasing"),
    Key("reference", REFERENCE, "reference input u_ref(t) [m/s²] (paper: 1)",
        {"kind": "constant", "value": 1.0}),
))


def _acc_kwargs(params: Params) -> dict[str, Any]:
    return {k: params[k] for k in ("mu", "gamma_h", "gamma_rho", "v_max", "u_max")}


def _acc_violations(traj: Any, params: Params, signals: Signals, limits: Limits
                    ) -> dict[str, int]:
    def limit(key: str) -> float:
        value = limits.get(key)
        return float(params[key] if value is None else value)

    return acc.violations(traj.t, traj.x, traj.u, signal_of(signals, "leader"),
                          v_max=limit("v_max"), u_max=limit("u_max"), tol=limits["tol"])


def _acc_check(params: Params, signals: Signals, horizon: float) -> tuple[str, Any, str] | None:
    leader = signal_of(signals, "leader")
    if leader_is_monotone(leader, horizon):
        return None
    key = RATE_KEY.get(leader.kind)
    return (f"signals.leader.{key}" if key else "signals.leader", None,
            f"the leader moves backwards (min ḋ = {leader.min_rate(horizon):.4g} m/s on "
            f"[0, {horizon:g}] s); the theory needs ḋ ≥ 0 (paper §4.1 rule 3)")


def _leader_recorded(params: Params, signals: Signals) -> dict[str, Callable[[float], float]]:
    return {"d": signal_of(signals, "leader").value}


ACC = ModelSpec(
    name="acc",
    summary="adaptive cruise control behind a leader d(t) known ahead (paper §4.1, Fig. 3)",
    build=lambda p, s: acc.make_model(signal_of(s, "leader"), **_acc_kwargs(p)),
    params=Table(_ACC_KEYS, doc="adaptive cruise (paper §4.1)"), signals=_ACC_SIGNALS,
    limits=_ACC_LIMITS, violations=_acc_violations, recorded=_leader_recorded,
    check=_acc_check, figure="acc", input_bounds=lambda p: (-p["u_max"], p["u_max"]))


def _causal_measured(params: Params, signals: Signals) -> Callable[[float], Any]:
    leader = signal_of(signals, "leader")
    return lambda t: acc.measured(leader, t)


ACC_CAUSAL = ModelSpec(
    name="acc_causal",
    summary="adaptive cruise measuring the leader's range and range rate w = (d, ḋ) (causal)",
    build=lambda p, s: acc.make_model(None, a_max=p["a_max"], **_acc_kwargs(p)),
    params=Table((*_ACC_KEYS, Key("a_max", Number(gt=0), "declared bound |d̈| ≤ a_max on the "
                                  "leader's acceleration [m/s²] (inf: only ḋ ≥ 0)", math.inf)),
                 doc="causal adaptive cruise"),
    signals=_ACC_SIGNALS, limits=_ACC_LIMITS, violations=_acc_violations,
    measured=_causal_measured, recorded=_leader_recorded, check=_acc_check, figure="acc",
    input_bounds=lambda p: (-p["u_max"], p["u_max"]))


def _lmi_build(params: Params, signals: Signals) -> Any:
    def matrix(value: Any) -> Any:
        return None if value is None else np.array(value, dtype=np.float64)

    return lmi.make_model(mu=params["mu"], gamma_h=params["gamma_h"], gamma_R=params["gamma_R"],
                          n_refine=params["n_refine"], predict=params["predict"],
                          lqr_Q=matrix(params["lqr_Q"]), lqr_R=matrix(params["lqr_R"]),
                          b0=params["b0"], sampled=params["sampled"],
                          rate_limit=params["rate_limit"])


LMI = ModelSpec(
    name="lmi",
    summary="double integrator kept in |x1| ≤ 1 by an ellipsoidal PCBF with 3 LMIs (paper "
            "§4.2, Figs. 4–5)",
    build=_lmi_build,
    params=Table((
        Key("mu", Number(gt=0), "weight μ on ‖k̇‖²", _LMI["mu"]),
        Key("gamma_h", Number(gt=0), "α(y) = γ_h·y of the barrier row", _LMI["gamma_h"]),
        Key("gamma_R", Number(gt=0), "γ_R of the LMI rows Ṙ + γ_R R ⪰ 0 (eq. 25)",
            _LMI["gamma_R"]),
        Key("n_refine", Integer(ge=0), "refinement cut rows per LMI (docs/lmi.md)",
            _LMI["n_refine"]),
        Key("predict", Boolean(), "a predicted cut per LMI along its null direction "
            "extrapolated from the last two steps (docs/lmi.md §2)", _LMI["predict"]),
        Key("lqr_Q", Matrix(2, 2), "LQR state weight giving P(0), K(0), symmetric positive "
            "semidefinite with q11 > 0 (default: identity)", None),
        Key("lqr_R", Matrix(1, 1), "LQR input weight giving P(0), K(0), > 0 (default: [[1]])",
            None),
        Key("b0", Number(gt=0), "b(0), the initial level of D_h (paper: 1e-6)", _LMI["b0"]),
        Key("sampled", Boolean(), "the hand-derived sampled-data barrier row (true) or the "
            "default row of eq. 9 made sample-exact by the library (false)", _LMI["sampled"]),
        Key("rate_limit", Number(gt=0), "κ of the rate limit |Ṗ_l| ≤ κ on P's entries [1/s]",
            _LMI["rate_limit"]),
    ), doc="constrained double integrator (paper §4.2)"),
    signals=Table((
        Key("reference", REFERENCE, "reference input u_ref(t) (paper: 0.5 + cos 6t)",
            {"kind": "sinusoid", "offset": 0.5, "amplitudes": [1.0], "omegas": [6.0]}),
    )),
    limits=Table((TOL,), doc="counted: |x1|<=1, |u|<=1"),
    violations=lambda traj, p, s, lim: lmi.violations(traj.t, traj.x, traj.u, tol=lim["tol"]),
    figure="lmi", input_bounds=lambda p: (-1.0, 1.0))


MODELS: dict[str, ModelSpec] = {spec.name: spec for spec in (ACC, ACC_CAUSAL, LMI,
                                                               hocbf.SPEC, rover_spec.ROVER)}
"""All built-in models by name."""
