"""Every key a scenario config may contain: the schema, declared in this one place.

The building blocks (typed keys, tables, tagged tables, one-line errors) are in
:mod:`pcbf_rt.schema`; loading, the checks that need a built model, and runnable scenarios are
in :mod:`pcbf_rt.config`. ``docs/cli.md`` documents the same keys (a test checks it against
:func:`pcbf_rt.config.reference_rows`).

Layout of a config: ``[scenario]`` (what to run), ``[initial]`` (x(0), k(0)), ``[model]`` (μ,
class-K gains and limits of the model: each model's own table, :mod:`pcbf_rt.models.builtin`),
``[filter]`` (backend, policy, guard, ``[filter.solver]``), ``[signals]`` (the model's signals,
kinds :data:`LEADER`, :data:`REFERENCE` and :data:`SIGNAL`) and ``[limits]`` (the true safety
limits counted as violations).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pcbf_rt.backends.base import SolverOptions
from pcbf_rt.errors import BackendError
from pcbf_rt.filter import ENGINES
from pcbf_rt.record import InfeasiblePolicy
from pcbf_rt.schema import (
    Boolean,
    Integer,
    Key,
    Number,
    Numbers,
    Spec,
    Table,
    Tagged,
    Text,
    fail,
)

if TYPE_CHECKING:
    from pcbf_rt.evaluation import ModelLayout
    from pcbf_rt.models.registry import ModelSpec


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

SIGNAL = Tagged({
    "constant": Table((Key("value", _ANY, "w = value"),)),
    "linear": Table((Key("start", _ANY, "w(0)"), Key("speed", _ANY, "ẇ; w = start + speed·t"))),
    "piecewise_linear": Table(
        (Key("times", Numbers(increasing=True), "knot times [s]"),
         Key("values", Numbers(), "w at each knot; linear between, constant outside")),
        checks=(_same_length("times", "values"),)),
    "piecewise_constant": REFERENCE.variants["piecewise_constant"],
    "sinusoid": REFERENCE.variants["sinusoid"],
    "rate": Table((Key("of", Text(), "name of the signal whose time derivative this is"),)),
}, what="signal kind")
"""A measured input of a user model as a function of time (or the rate of another signal)."""

TOL = Key("tol", Number(ge=0), "tolerance on every limit", 1e-9)
"""The tolerance key of every ``[limits]`` table."""

MAX_STEPS = 10_000_000
"""The default ceiling on a replay's steps (``scenario.max_steps``, ``--max-steps``)."""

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
    Key("model", Text(), "a built-in or registered model (see `pcbf-rt list`), or "
        "'package.module:function' (imports and runs that module)"),
    Key("horizon", Number(gt=0), "final time [s]"),
    Key("dt", Number(gt=0), "control period = integration step [s]; steps = round(horizon/dt)"),
    Key("max_steps", Integer(ge=1), "refuse runs of more steps than this (their CSV is "
        "≈ 200 bytes a step; raise it for longer runs)", MAX_STEPS),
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
    Key("engine", Text(choices=ENGINES, what="engine"), "auto: the native engine where it can "
        "run (else Python, saying why in summary.json's engine); native; python (default: "
        "$PCBF_RT_ENGINE if set, else auto)", None),
    Key("infeasible", Text(choices=tuple(p.value for p in InfeasiblePolicy), what="policy"),
        "what to do when the QP cannot be solved", InfeasiblePolicy.SLACK.value),
    Key("guard", Boolean(), "keep every ρ ≥ 0 (λ_min ≥ 0) at every sample by backtracking "
        "the k-step", True),
    Key("sample_exact", Boolean(), "check the one-step conditions after each solve and tighten "
        "the default rows by the measured truncation (docs/sampled.md)", True),
    Key("safe_tol", Number(gt=0), "a sample is safe if h, every ρ and every λ_min are ≥ "
        "−safe_tol", 1e-6),
    Key("max_refine_rounds", Integer(ge=0), "re-solves per step for LMI refinement and "
        "sample-exact rounds (default: the model's budget)", None),
    Key("deadline", Number(gt=0), "per-call solver time budget [s]; slower calls are reported "
        "as deadline misses (default: none)", None),
    Key("solver", SOLVER, "solver settings"),
), doc="the safety filter")


def schema(model: ModelSpec, layout: ModelLayout, signals: Table) -> Table:
    """The full config schema of one model (the only place config keys are declared)."""
    initial = Table((
        Key("x", Numbers(length=layout.n_x, names=layout.state_names), "start state x(0)"),
        Key("k", Numbers(length=layout.n_k, names=layout.param_names),
            "start parameter k(0) (default: the model's, e.g. the paper's)", None),
    ))
    return Table((
        Key("scenario", SCENARIO, "what to run"),
        Key("initial", initial, "start of the run"),
        Key("model", model.params, "μ, class-K gains and limits of the model"),
        Key("filter", FILTER, "the safety filter"),
        Key("signals", signals, "scenario signals"),
        Key("limits", model.limits, "true safety limits counted as violations (default: the "
            "model's own)"),
    ))


class AnyValue(Spec):
    """Any value (used to check top-level key names before the model is known)."""

    def describe(self) -> str:
        """Return ``any value``."""
        return "any value"

    def validate(self, value: Any, path: str) -> Any:
        """Return ``value`` unchecked."""
        return value


TOP_LEVEL = ("scenario", "initial", "model", "filter", "signals", "limits")
"""The top-level tables of every config."""


def top_level() -> Table:
    """The top-level key names (the same for every model), values unchecked."""
    return Table(tuple(Key(k, AnyValue(), k, None) for k in TOP_LEVEL))
