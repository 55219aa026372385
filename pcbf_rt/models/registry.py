"""The model registry: the names a scenario config may give as ``scenario.model``.

Each entry says how to build the model's :class:`~pcbf_rt.problem.Problem` from a validated
config (its ``[model]`` table and its signals), the names and default start of its state and
parameter, which signals it needs, which true safety limits it declares (counted as
violations), and which figures draw it. The keys each model accepts are declared with the
rest of the config schema in :mod:`pcbf_rt.config`.

Configs name a model; they never contain code (no ``eval``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from pcbf_rt.problem import Problem
from pcbf_rt.signals import Signal
from pcbf_rt.stepper import Trajectory

Params = Mapping[str, Any]
"""The validated ``[model]`` table of a config."""
Signals = Mapping[str, Signal]
"""The scenario's signals by role (``leader``, ``reference``)."""
Limits = Mapping[str, Any]
"""The validated ``[limits]`` table: the true safety limits counted as violations."""


@dataclass(frozen=True)
class ModelSpec:
    """One registry entry.

    Attributes:
        name: Registry name (``scenario.model``).
        summary: One line for ``pcbf-rt list``.
        state_names: Names of the state coordinates (CSV columns, ``initial.x`` order).
        param_names: Names of the parameter coordinates (``initial.k`` order).
        input_names: Names of the inputs.
        x0: Default start state (the paper's).
        horizon: The paper's horizon [s].
        signal_roles: Signals the model uses (``leader``, ``reference``).
        figure_kind: Which figures :mod:`pcbf_rt.plots` draws: ``"acc"`` (Fig. 3) or
            ``"lmi"`` (Figs. 4 and 5).
        build: (model table, signals) → problem.
        violations: (trajectory, model table, signals, limits table) → samples breaking each
            true safety limit, by limit name.
        input_bounds: Model table → (u_min, u_max) drawn in the figures.
        max_dt: Model table → the largest dt the model's sampled-data rows are proven for.
    """

    name: str
    summary: str
    state_names: tuple[str, ...]
    param_names: tuple[str, ...]
    input_names: tuple[str, ...]
    x0: tuple[float, ...]
    horizon: float
    signal_roles: tuple[str, ...]
    figure_kind: str
    build: Callable[[Params, Signals], Problem]
    violations: Callable[[Trajectory, Params, Signals, Limits], dict[str, int]]
    input_bounds: Callable[[Params], tuple[float, float]]
    max_dt: Callable[[Params], float]


# --------------------------------------------------------------------------- adaptive cruise
def _acc_build(params: Params, signals: Signals) -> Problem:
    from pcbf_rt.models import acc

    return acc.make_problem(signals["leader"], mu=params["mu"], gamma_h=params["gamma_h"],
                            gamma_rho=params["gamma_rho"], v_max=params["v_max"],
                            u_max=params["u_max"])


def _acc_violations(traj: Trajectory, params: Params, signals: Signals, limits: Limits
                    ) -> dict[str, int]:
    from pcbf_rt.models import acc

    def limit(key: str) -> float:
        value = limits.get(key)
        return float(params[key] if value is None else value)

    return acc.violations(traj.t, traj.x, traj.u, signals["leader"], v_max=limit("v_max"),
                          u_max=limit("u_max"), tol=limits["tol"])


def _acc_max_dt(params: Params) -> float:
    from pcbf_rt.models import acc

    return acc.max_dt(params["gamma_h"], params["gamma_rho"])


ACC = ModelSpec(
    name="acc",
    summary="adaptive cruise control behind a leader d(t) (paper §4.1, Fig. 3)",
    state_names=("p", "v"), param_names=("p0", "v0"), input_names=("u",),
    x0=(0.0, 0.0), horizon=15.0, signal_roles=("leader", "reference"), figure_kind="acc",
    build=_acc_build, violations=_acc_violations,
    input_bounds=lambda p: (-p["u_max"], p["u_max"]), max_dt=_acc_max_dt)


# --------------------------------------------------------------------------- LMI example
def _lmi_build(params: Params, signals: Signals) -> Problem:
    from pcbf_rt.models import lmi

    def matrix(value: Any) -> Any:
        import numpy as np

        return None if value is None else np.array(value, dtype=np.float64)

    return lmi.make_problem(mu=params["mu"], gamma_h=params["gamma_h"],
                            gamma_R=params["gamma_R"], n_refine=params["n_refine"],
                            predict=params["predict"],
                            lqr_Q=matrix(params["lqr_Q"]), lqr_R=matrix(params["lqr_R"]),
                            b0=params["b0"], sampled=params["sampled"],
                            rate_limit=params["rate_limit"])


def _lmi_violations(traj: Trajectory, params: Params, signals: Signals, limits: Limits
                    ) -> dict[str, int]:
    from pcbf_rt.models import lmi

    return lmi.violations(traj.t, traj.x, traj.u, tol=limits["tol"])


LMI = ModelSpec(
    name="lmi",
    summary="double integrator kept in |x1| ≤ 1 by ellipsoidal PCBF with 3 LMIs (paper §4.2, "
            "Figs. 4–5)",
    state_names=("x1", "x2"), param_names=("b", "P11", "P12", "P22", "K1", "K2"),
    input_names=("u",), x0=(0.0, 0.0), horizon=2.5, signal_roles=("reference",),
    figure_kind="lmi", build=_lmi_build, violations=_lmi_violations,
    input_bounds=lambda p: (-1.0, 1.0), max_dt=lambda p: 1.0 / max(p["gamma_h"], p["gamma_R"]))


MODELS: dict[str, ModelSpec] = {spec.name: spec for spec in (ACC, LMI)}
"""All registered models by name."""


def names() -> tuple[str, ...]:
    """Registered model names."""
    return tuple(MODELS)


def get(name: str) -> ModelSpec:
    """The registry entry called ``name``.

    Raises:
        KeyError: If no model has that name.
    """
    return MODELS[name]
