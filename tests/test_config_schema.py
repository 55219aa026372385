"""The scenario config schema (pcbf_rt/config_schema.py): every table's keys, defaults and errors.

Each table is validated on its own at the key path a config gives it, and every failure is the
one-line ConfigError ``path = value: reason`` of :mod:`pcbf_rt.schema`; messages are compared in
full where the schema declares them here (cross-key checks, the backend, the top-level names).
The full schema of one model is built from the adaptive-cruise model's real layout.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

import pytest

from pcbf_rt import config_schema as cs
from pcbf_rt.backends.base import SolverOptions
from pcbf_rt.backends.registry import NAMES
from pcbf_rt.errors import ConfigError
from pcbf_rt.filter import ENGINES
from pcbf_rt.filter_parts import as_program
from pcbf_rt.models.builtin import MODELS
from pcbf_rt.record import InfeasiblePolicy
from pcbf_rt.signals import Constant

ROOT = Path(__file__).resolve().parents[1]


def _error(spec: Any, value: Any, path: str) -> str:
    with pytest.raises(ConfigError) as err:
        spec.validate(value, path)
    return str(err.value)


@pytest.mark.parametrize(("data", "kept"), [
    ({"kind": "constant", "position": 5}, {"position": 5.0}),
    ({"kind": "linear", "start": 2, "speed": 1.5}, {"start": 2.0, "speed": 1.5}),
    ({"kind": "piecewise_linear", "times": [0, 8], "positions": [2, 10]},
     {"times": (0.0, 8.0), "positions": (2.0, 10.0)}),
    ({"kind": "sinusoid", "d0": 1, "speed": 0.5, "amplitude": 0.2, "omega": 3},
     {"d0": 1.0, "speed": 0.5, "amplitude": 0.2, "omega": 3.0}),
])
def test_every_leader_kind_validates_to_floats_and_keeps_its_kind(data: dict, kept: dict) -> None:
    assert cs.LEADER.validate(data, "signals.leader") == {"kind": data["kind"], **kept}


@pytest.mark.parametrize(("data", "message"), [
    ({"kind": "linaer", "start": 0, "speed": 1},
     'signals.leader.kind = "linaer": unknown leader signal kind; did you mean "linear"? '
     "allowed: constant, linear, piecewise_linear, sinusoid"),
    ({"kind": "piecewise_linear", "times": [0, 1], "positions": [1]},
     "signals.leader.positions = [1]: must have as many entries as times (2)"),
    ({"kind": "piecewise_linear", "times": [1, 1], "positions": [1, 2]},
     "signals.leader.times = [1, 1]: must increase strictly"),
    ({"kind": "constant", "value": 3},
     "signals.leader.value: unknown key in signals.leader; allowed keys: kind, position"),
])
def test_a_bad_leader_names_the_key(data: dict, message: str) -> None:
    assert _error(cs.LEADER, data, "signals.leader") == message


def test_reference_sinusoid_phases_default_and_lengths_are_checked_against_amplitudes() -> None:
    ok = cs.REFERENCE.validate({"kind": "sinusoid", "offset": 0.5, "amplitudes": [1],
                                "omegas": [6]}, "signals.reference")
    assert ok == {"kind": "sinusoid", "offset": 0.5, "amplitudes": (1.0,), "omegas": (6.0,),
                  "phases": None}
    empty = cs.REFERENCE.validate({"kind": "sinusoid", "offset": 2, "amplitudes": [],
                                   "omegas": []}, "r")
    assert empty["amplitudes"] == () and empty["omegas"] == ()  # a constant written as one
    base = {"kind": "sinusoid", "offset": 0, "amplitudes": [1, 2]}
    assert _error(cs.REFERENCE, {**base, "omegas": [1]}, "signals.reference") == (
        "signals.reference.omegas = [1]: must have as many entries as amplitudes (2)")
    assert _error(cs.REFERENCE, {**base, "omegas": [1, 2], "phases": [0]},
                  "signals.reference") == (
        "signals.reference.phases = [0]: must have as many entries as amplitudes (2)")
    assert _error(cs.REFERENCE, {"kind": "piecewise_constant", "times": [0, 1], "values": [1]},
                  "signals.reference") == (
        "signals.reference.values = [1]: must have as many entries as times (2)")


def test_measured_signals_share_the_reference_kinds_and_add_linear_ramps_and_rates() -> None:
    assert cs.SIGNAL.variants["sinusoid"] is cs.REFERENCE.variants["sinusoid"]
    assert cs.SIGNAL.variants["piecewise_constant"] is cs.REFERENCE.variants["piecewise_constant"]
    assert set(cs.SIGNAL.variants) == {"constant", "linear", "piecewise_linear",
                                       "piecewise_constant", "sinusoid", "rate"}
    assert cs.SIGNAL.validate({"kind": "rate", "of": "d"}, "signals.d_dot") == {
        "kind": "rate", "of": "d"}
    assert _error(cs.SIGNAL, {"kind": "rate"}, "signals.d_dot") == (
        "signals.d_dot.of: missing required key; expected string — name of the signal whose "
        "time derivative this is")
    assert _error(cs.SIGNAL, {"kind": "rate", "of": 3}, "signals.d_dot") == (
        "signals.d_dot.of = 3: expected a string, got integer")


def test_scenario_defaults_and_its_dt_within_horizon_check() -> None:
    out = cs.SCENARIO.validate({"model": "acc", "horizon": 1, "dt": 1}, "scenario")
    assert out == {"name": None, "description": "", "model": "acc", "horizon": 1.0, "dt": 1.0,
                   "max_steps": cs.MAX_STEPS}  # dt = horizon is allowed: one step
    assert _error(cs.SCENARIO, {"model": "acc", "horizon": 1, "dt": 2}, "scenario") == (
        "scenario.dt = 2: must be ≤ horizon (1 s)")
    assert _error(cs.SCENARIO, {"model": "acc", "horizon": 1, "dt": 0.1, "max_steps": 0},
                  "scenario") == "scenario.max_steps = 0: must be ≥ 1"
    assert _error(cs.SCENARIO, {"horizon": 1, "dt": 0.1}, "scenario").startswith(
        "scenario.model: missing required key; expected string")


@pytest.mark.parametrize(("name", "ok"), [("acc_1.v-2", True), ("A", True), ("a b", False),
                                          ("_hidden", False), ("-x", False), ("x/y", False)])
def test_scenario_names_follow_the_name_pattern(name: str, ok: bool) -> None:
    assert bool(re.fullmatch(cs.NAME_PATTERN, name)) is ok
    data = {"model": "acc", "horizon": 1, "dt": 0.1, "name": name}
    if ok:
        assert cs.SCENARIO.validate(data, "scenario")["name"] == name
    else:
        assert _error(cs.SCENARIO, data, "scenario") == (
            f"scenario.name = \"{name}\": must be a name of letters, digits, '_', '.', '-'")


def test_solver_defaults_are_the_backends_own() -> None:
    defaults = SolverOptions()
    assert cs.SOLVER.validate({}, "filter.solver") == {
        "eps": defaults.eps, "max_iter": defaults.max_iter, "time_limit": defaults.time_limit}
    assert _error(cs.SOLVER, {"eps": 0}, "filter.solver") == "filter.solver.eps = 0: must be > 0"
    assert _error(cs.SOLVER, {"max_iter": 1.5}, "filter.solver") == (
        "filter.solver.max_iter = 1.5: expected an integer ≥ 1, got float")
    assert cs.SOLVER.validate({"time_limit": 0}, "filter.solver")["time_limit"] == 0.0


def test_filter_defaults_and_choices_follow_the_filter() -> None:
    out = cs.FILTER.validate({}, "filter")
    assert out == {"backend": "daqp", "engine": None, "infeasible": "slack", "guard": True,
                   "sample_exact": True, "safe_tol": 1e-6, "max_refine_rounds": None,
                   "deadline": None, "solver": cs.SOLVER.validate({}, "filter.solver")}
    for engine in ENGINES:
        assert cs.FILTER.validate({"engine": engine}, "filter")["engine"] == engine
    for policy in InfeasiblePolicy:
        assert cs.FILTER.validate({"infeasible": policy.value}, "filter")["infeasible"] == (
            policy.value)
    assert _error(cs.FILTER, {"engine": "natve"}, "filter") == (
        'filter.engine = "natve": unknown engine; did you mean "native"? allowed: auto, '
        "native, python")
    assert _error(cs.FILTER, {"infeasible": "skip"}, "filter") == (
        'filter.infeasible = "skip": unknown policy; allowed: slack, hold, raise')
    assert _error(cs.FILTER, {"solver": {"epss": 1e-9}}, "filter").startswith(
        "filter.solver.epss: unknown key in filter.solver; did you mean 'eps'?")


@pytest.mark.parametrize("name", NAMES)
def test_every_registered_backend_is_accepted(name: str) -> None:
    assert cs.FILTER.validate({"backend": name}, "filter")["backend"] == name


@pytest.mark.parametrize(("value", "message"), [
    ("dapq", 'filter.backend = "dapq": unknown backend \'dapq\'; allowed: daqp, osqp, '
             "proxsuite, piqp, qpsolvers:<solver>"),
    (3, 'filter.backend = 3: expected a one of "daqp", "osqp", "proxsuite", "piqp", '
        '"qpsolvers:<solver>"'),
])
def test_a_bad_backend_is_one_line_with_the_registrys_reason(value: Any, message: str) -> None:
    assert _error(cs.FILTER, {"backend": value}, "filter").startswith(message)


def test_the_limits_tolerance_key() -> None:
    assert cs.TOL.name == "tol" and cs.TOL.default == 1e-9
    assert cs.TOL.spec.validate(0, "limits.tol") == 0.0
    assert _error(cs.TOL.spec, -1.0, "limits.tol") == "limits.tol = -1.0: must be ≥ 0"


def test_the_top_level_names_are_checked_before_any_value() -> None:
    top = cs.top_level()
    assert tuple(k.name for k in top.keys) == cs.TOP_LEVEL
    # values are not looked at here (the model decides their tables); absent tables are None
    assert top.validate({"scenario": 3}, "") == {"scenario": 3, **dict.fromkeys(
        cs.TOP_LEVEL[1:])}
    assert _error(top, {"filtr": {}}, "") == (
        "filtr: unknown key in the file; did you mean 'filter'? allowed keys: scenario, "
        "initial, model, filter, signals, limits")
    marker = object()
    assert cs.AnyValue().validate(marker, "x") is marker
    assert cs.AnyValue().describe() == "any value"


@pytest.fixture(scope="module")
def acc_schema() -> Any:
    spec = MODELS["acc"]
    problem = spec.build(spec.params.validate({}, "model"),
                         {"leader": Constant(20.0), "reference": Constant(0.0)})
    return cs.schema(spec, as_program(problem).layout, spec.signals)


def test_the_model_schema_has_the_top_level_tables_and_the_models_dimensions(acc_schema) -> None:
    assert tuple(k.name for k in acc_schema.keys) == cs.TOP_LEVEL
    initial = acc_schema.key("initial").spec
    assert initial.key("x").spec.describe() == "array of 2 numbers (p, v)"
    assert initial.key("k").spec.describe() == "array of 2 numbers (p0, v0)"
    assert initial.key("k").default is None and initial.key("x").required
    assert acc_schema.key("model").spec is MODELS["acc"].params
    assert acc_schema.key("limits").spec is MODELS["acc"].limits
    assert acc_schema.key("filter").spec is cs.FILTER
    assert acc_schema.key("scenario").spec is cs.SCENARIO


def test_the_model_schema_validates_a_shipped_config_and_fills_the_defaults(acc_schema) -> None:
    with (ROOT / "configs" / "acc_sudden_stop.toml").open("rb") as fh:
        raw = tomllib.load(fh)
    out = acc_schema.validate(raw, "")
    assert out["initial"] == {"x": (0.0, 0.0), "k": (-0.25, 1.0)}
    assert out["scenario"]["max_steps"] == cs.MAX_STEPS
    assert out["filter"]["safe_tol"] == 1e-6 and out["filter"]["engine"] is None
    assert out["limits"] == {"v_max": None, "u_max": None, "tol": 1e-9}
    assert out["signals"]["leader"]["positions"] == (2.0, 10.0)
    raw["initial"]["x"] = [0.0, 0.0, 1.0]
    assert _error(acc_schema, raw, "") == (
        "initial.x = [0.0, 0.0, 1.0]: has 3 entries; the model needs array of 2 numbers (p, v)")
