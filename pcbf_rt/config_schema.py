"""Every key a scenario config may contain: the schema, declared in this one place.

The building blocks (typed keys, tables, tagged tables, one-line errors) are in
:mod:`pcbf_rt.schema`; loading, the checks that need a built model, and runnable scenarios are
in :mod:`pcbf_rt.config`. ``docs/cli.md`` documents the same keys (a test checks it against
:func:`reference_rows`).

Layout of a config: ``[scenario]`` (what to run), ``[initial]`` (x(0), k(0)), ``[model]`` (μ,
class-K gains and limits of the model: :data:`MODEL_TABLES`), ``[filter]`` (backend, policy,
guard, ``[filter.solver]``), ``[signals]`` (:data:`SIGNAL_TABLES`, kinds :data:`LEADER` and
:data:`REFERENCE`) and ``[limits]`` (:data:`LIMIT_TABLES`, the true safety limits counted as
violations).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from pcbf_rt.backends.base import SolverOptions
from pcbf_rt.errors import BackendError
from pcbf_rt.models import acc, lmi, registry
from pcbf_rt.models.registry import ModelSpec
from pcbf_rt.record import InfeasiblePolicy
from pcbf_rt.schema import (
    Boolean,
    Integer,
    Key,
    Matrix,
    Number,
    Numbers,
    Spec,
    Table,
    Tagged,
    Text,
    fail,
)


def _same_length(a: str, b: str) -> Callable[[dict[str, Any]], tuple[str, str] | None]:
    def check(data: dict[str, Any]) -> tuple[str, str] | None:
        if data[b] is not None and len(data[a]) != len(data[b]):
            return b, f"must have as many entries as {a} ({len(data[a])})"
        return None
    return check


_ANY = Number()
LEADER = Tagged({
    "constant": Table((Key("position", _ANY, "d = position [m]"),)),
    "linear": Table((Key("start", _ANY, "d(0) [m]"),
                     Key("speed", _ANY, "ḋ [m/s]; d = start + speed·t"))),
    "piecewise_linear": Table(
        (Key("times", Numbers(increasing=True), "knot times [s]"),
         Key("positions", Numbers(), "d at each knot [m]; linear between, constant outside")),
        checks=(_same_length("times", "positions"),)),
    "sinusoid": Table((Key("d0", _ANY, "d(0) [m]"), Key("speed", _ANY, "ramp speed [m/s]"),
                       Key("amplitude", _ANY, "[m]"),
                       Key("omega", _ANY, "[rad/s]; d = d0 + speed·t + amplitude·sin(omega·t)"))),
}, what="leader signal kind")
"""Leader position d(t); its rate ḋ is derived exactly from the same definition."""

REFERENCE = Tagged({
    "constant": Table((Key("value", _ANY, "u_ref = value"),)),
    "sinusoid": Table(
        (Key("offset", _ANY, "constant term"),
         Key("amplitudes", Numbers(min_length=0), "aᵢ"),
         Key("omegas", Numbers(min_length=0), "ωᵢ [rad/s]"),
         Key("phases", Numbers(min_length=0), "φᵢ [rad] (default all 0); "
             "u_ref = offset + Σ aᵢ cos(ωᵢ t + φᵢ)", None)),
        checks=(_same_length("amplitudes", "omegas"), _same_length("amplitudes", "phases"))),
    "piecewise_constant": Table(
        (Key("times", Numbers(increasing=True), "switch times [s]"),
         Key("values", Numbers(), "u_ref on [times[i], times[i+1]) (values[0] before times[0])")),
        checks=(_same_length("times", "values"),)),
}, what="reference signal kind")
"""Reference input u_ref(t)."""

def _defaults(make_problem: Callable[..., Any]) -> dict[str, Any]:
    """Keyword defaults of a model's ``make_problem`` (the schema defaults follow the model)."""
    return {name: p.default for name, p in inspect.signature(make_problem).parameters.items()
            if p.default is not inspect.Parameter.empty}


_ACC, _LMI = _defaults(acc.make_problem), _defaults(lmi.make_problem)
MODEL_TABLES: dict[str, Table] = {
    "acc": Table((
        Key("mu", Number(gt=0), "weight μ on ‖k̇‖² (paper: 0.1)", _ACC["mu"]),
        Key("gamma_h", Number(ge=1), "α(y) = γ_h·y of the barrier rows; ≥ 1 (Proposition 3)",
            _ACC["gamma_h"]),
        Key("gamma_rho", Number(gt=0), "α_ρ(y) = γ_ρ·y of the ρ rows (paper: 1)",
            _ACC["gamma_rho"]),
        Key("v_max", Number(gt=0), "speed limit [m/s] (ρ3 and the v ≤ v_max limit)",
            _ACC["v_max"]),
        Key("u_max", Number(gt=0), "input bound |u| ≤ u_max [m/s²]", _ACC["u_max"]),
        Key("fused", Boolean(), "fill all rows in one pass (true) or piece by piece, the "
            "reference path (false); the numbers are identical", _ACC["fused"]),
    ), doc="adaptive cruise (paper §4.1)"),
    "lmi": Table((
        Key("mu", Number(gt=0), "weight μ on ‖k̇‖²", _LMI["mu"]),
        Key("gamma_h", Number(gt=0), "α(y) = γ_h·y of the barrier row", _LMI["gamma_h"]),
        Key("gamma_R", Number(gt=0), "γ_R of the LMI rows Ṙ + γ_R R ⪰ 0 (eq. 25)",
            _LMI["gamma_R"]),
        Key("n_refine", Integer(ge=0), "refinement cut rows per LMI (design §4)",
            _LMI["n_refine"]),
        Key("predict", Boolean(), "a predicted cut per LMI along its null "
            "direction extrapolated from the last two steps (docs/lmi.md §2)", _LMI["predict"]),
        Key("lqr_Q", Matrix(2, 2), "LQR state weight giving P(0), K(0) (default: identity)",
            None),
        Key("lqr_R", Matrix(1, 1), "LQR input weight giving P(0), K(0) (default: [[1]])", None),
        Key("b0", Number(gt=0), "b(0), the initial level of D_h (paper: 1e-6)", _LMI["b0"]),
        Key("sampled", Boolean(), "sampled-data barrier row (true) or the published row of "
            "eq. 9 (false)", _LMI["sampled"]),
        Key("rate_limit", Number(gt=0), "κ of the rate limit |Ṗ_l| ≤ κ on P's entries [1/s]",
            _LMI["rate_limit"]),
    ), doc="constrained double integrator (paper §4.2)"),
}
"""The ``[model]`` table of each registered model: μ, the class-K gains, model limits."""

_TOL = Key("tol", Number(ge=0), "tolerance on every limit", 1e-9)
LIMIT_TABLES: dict[str, Table] = {
    "acc": Table((
        Key("v_max", Number(gt=0), "speed limit counted by `v<=vmax` [m/s] (default: "
            "model.v_max)", None),
        Key("u_max", Number(gt=0), "input limit counted by `|u|<=umax` [m/s²] (default: "
            "model.u_max)", None),
        _TOL,
    ), doc="counted: p<=d, v>=0, v<=vmax, |u|<=umax"),
    "lmi": Table((_TOL,), doc="counted: |x1|<=1, |u|<=1"),
}
"""The ``[limits]`` table of each model: the true safety limits a run is checked against."""

SIGNAL_TABLES: dict[str, Table] = {
    "acc": Table((
        Key("leader", LEADER, "leader position d(t) [m], non-decreasing"),
        Key("reference", REFERENCE, "reference input u_ref(t) [m/s²] (paper: 1)",
            {"kind": "constant", "value": 1.0}),
    )),
    "lmi": Table((
        Key("reference", REFERENCE, "reference input u_ref(t) (paper: 0.5 + cos 6t)",
            {"kind": "sinusoid", "offset": 0.5, "amplitudes": [1.0], "omegas": [6.0]}),
    )),
}
"""The ``[signals]`` table of each registered model."""

NAME_PATTERN = r"[A-Za-z0-9][A-Za-z0-9_.\-]*"


class _Backend(Spec):
    """A backend name accepted by :func:`pcbf_rt.backends.registry.create`."""

    def describe(self) -> str:
        from pcbf_rt.backends.registry import NAMES

        return "one of " + ", ".join(f'"{n}"' for n in NAMES) + ', "qpsolvers:<solver>"'

    def validate(self, value: Any, path: str) -> str:
        from pcbf_rt.backends.registry import create

        if not isinstance(value, str):
            raise fail(path, value, f"expected a {self.describe()}")
        try:
            create(value)
        except BackendError as exc:
            raise fail(path, value, str(exc)) from None
        return value


def _dt_within_horizon(data: dict[str, Any]) -> tuple[str, str] | None:
    if data["dt"] > data["horizon"]:
        return "dt", f"must be ≤ horizon ({data['horizon']:g} s)"
    return None


SCENARIO = Table((
    Key("name", Text(pattern=NAME_PATTERN, pattern_doc="name of letters, digits, '_', '.', '-'"),
        "scenario name; outputs go to OUT/<name>/ (default: the file name without .toml)", None),
    Key("description", Text(), "one line shown by `pcbf-rt list` and in figure titles", ""),
    Key("model", Text(choices=registry.names(), what="model"),
        "registry model (see `pcbf-rt list`)"),
    Key("horizon", Number(gt=0), "final time [s]"),
    Key("dt", Number(gt=0), "control period = integration step [s]; steps = round(horizon/dt)"),
), checks=(_dt_within_horizon,))

_SOLVER_DEFAULTS = SolverOptions()
SOLVER = Table((
    Key("eps", Number(gt=0), "convergence tolerance of iterative solvers", _SOLVER_DEFAULTS.eps),
    Key("max_iter", Integer(ge=1), "iteration budget per solve", _SOLVER_DEFAULTS.max_iter),
    Key("time_limit", Number(ge=0), "wall-clock budget per solve [s]; 0 = none",
        _SOLVER_DEFAULTS.time_limit),
), doc="solver settings shared by every backend")

FILTER = Table((
    Key("backend", _Backend(), "QP solver backend", "daqp"),
    Key("infeasible", Text(choices=tuple(p.value for p in InfeasiblePolicy), what="policy"),
        "what to do when the QP cannot be solved", InfeasiblePolicy.SLACK.value),
    Key("guard", Boolean(), "keep every ρ ≥ 0 (λ_min ≥ 0) at every sample by backtracking "
        "the k-step", True),
    Key("max_refine_rounds", Integer(ge=0), "re-solves per step for LMI refinement (default: "
        "the model's budget)", None),
    Key("deadline", Number(gt=0), "per-call solver time budget [s]; slower calls are reported "
        "as deadline misses (default: none)", None),
    Key("solver", SOLVER, "solver settings"),
), doc="the safety filter")


def schema(model: ModelSpec) -> Table:
    """The full config schema of one model (the only place config keys are declared)."""
    initial = Table((
        Key("x", Numbers(length=len(model.state_names), names=model.state_names),
            "start state x(0)"),
        Key("k", Numbers(length=len(model.param_names), names=model.param_names),
            "start parameter k(0) (default: the model's, e.g. the paper's)", None),
    ))
    return Table((
        Key("scenario", SCENARIO, "what to run"),
        Key("initial", initial, "start of the run"),
        Key("model", MODEL_TABLES[model.name], "μ, class-K gains and limits of the model"),
        Key("filter", FILTER, "the safety filter"),
        Key("signals", SIGNAL_TABLES[model.name], "scenario signals"),
        Key("limits", LIMIT_TABLES[model.name], "true safety limits counted as violations "
            "(default: the model's own)"),
    ))


def reference_rows() -> dict[str, list[tuple[str, str, str, str]]]:
    """Documentation rows (key, type, default, doc) of the schema, per model."""
    return {name: schema(spec).reference() for name, spec in registry.MODELS.items()}


RATE_KEY = {"linear": "speed", "piecewise_linear": "positions", "sinusoid": "speed"}
"""The leader key that decides whether a leader of each kind moves backwards."""


class AnyValue(Spec):
    """Any value (used to check top-level key names before the model is known)."""

    def describe(self) -> str:
        """Return ``any value``."""
        return "any value"

    def validate(self, value: Any, path: str) -> Any:
        """Return ``value`` unchecked."""
        return value


def top_level() -> Table:
    """The top-level key names (the same for every model), values unchecked."""
    return Table(tuple(Key(k.name, AnyValue(), k.doc, None) for k in schema(registry.ACC).keys))
