"""A user's model function as a registry entry (pcbf_rt/models/user.py).

The keyword parameters of a model function declare its ``[model]`` table (types from the
annotations, defaults, required keys); its ``[signals]`` table is derived from the built model
(one reference, or one per input, and one signal per measured input); what the user's code
raises becomes one ConfigError line naming the model. The functions below are real model
functions; the last tests resolve them through a config as ``test_models_user:<function>``
(this folder is on sys.path, as for the other tests that import a sibling test module).
"""

from __future__ import annotations

import copy
from typing import Any

import casadi as ca
import numpy as np
import pytest

from pcbf_rt import Model, config
from pcbf_rt.config_schema import REFERENCE, SIGNAL, TOL
from pcbf_rt.errors import ConfigError
from pcbf_rt.filter_parts import as_program
from pcbf_rt.models.user import (
    measured_of,
    params_table,
    reference_of,
    signals_table,
    spec_of_function,
)
from pcbf_rt.schema import REQUIRED, Boolean, Integer, Number, Numbers, Text
from pcbf_rt.signals import Constant, Linear


def disc_robot(gain: float = 2.0, radius: float = 1.0, mu: float = 1.0) -> Model:
    """Single integrator in the plane kept in a disc around a measured centre (test model).

    More text that is not the summary.
    """
    m = Model("disc_robot", mu=mu, alpha=gain, alpha_rho=1.0)
    x = m.state("px", "py")
    u = m.input("vx", "vy", lo=-1.0, hi=1.0)
    k = m.param("slack", init=0.1)
    cx = m.measured("cx", rate=(-0.5, 0.5))
    cy = m.measured("cy", rate=(-0.5, 0.5))
    m.dynamics(u)
    m.barrier("inside", (radius + k[0]) ** 2 - ca.sumsqr(x - ca.vertcat(cx, cy)))
    m.rho("slack_pos", k[0])
    m.rho("slack_max", 0.2 - k[0])
    return m


def line_robot(gain: float = 2.0) -> Model:
    m = Model("line_robot", mu=1.0, alpha=gain)
    x = m.state("p")
    u = m.input("v", lo=-1.0, hi=1.0)
    k = m.param("c", init=1.0)
    m.dynamics(u)
    m.barrier("wall", k[0] - x[0])
    m.rho("cap", 2.0 - k[0])
    return m


def failing_robot(gain: float = 2.0) -> Model:
    """A model function whose own code fails."""
    raise ValueError(f"gain {gain} is not supported here")


def _declared(fn: Any, annotations: dict[str, Any]) -> Any:
    """``fn`` with real (evaluated) annotations, as a module without postponed ones has."""
    fn.__annotations__ = annotations
    return fn


def test_annotations_and_defaults_declare_the_model_table() -> None:
    def fn(gain=2.0, steps=3, on=True, label="x", gains=(1.0, 2.0), weights=None, ratio=1,
           need=None, *rest, **more):
        raise AssertionError("not called")

    fn = _declared(fn, {"gain": float, "steps": int, "on": bool, "label": str,
                        "gains": tuple, "weights": list, "ratio": float, "need": float})
    table = params_table(fn, "fn")
    assert [k.name for k in table.keys] == ["gain", "steps", "on", "label", "gains", "weights",
                                            "ratio", "need"]  # *rest and **more are not keys
    specs = {k.name: k.spec for k in table.keys}
    assert specs["gain"] == Number() and specs["steps"] == Integer()
    assert specs["on"] == Boolean() and specs["label"] == Text()
    assert specs["gains"] == Numbers(min_length=0) and specs["weights"] == Numbers(min_length=0)
    assert specs["ratio"] == Number()
    assert table.key("gains").default == [1.0, 2.0]  # a tuple default reads as a TOML array
    assert all(k.doc == "keyword argument of fn" for k in table.keys)
    assert table.doc == "keyword arguments of fn"


def test_postponed_annotations_are_read_by_name() -> None:
    """Under ``from __future__ import annotations`` (as here) annotations are strings."""
    def fn(a: float = 1, b: int = 2, c: bool = False, d: str = "s", e: int = 1.5) -> None:
        raise AssertionError("not called")

    specs = {k.name: k.spec for k in params_table(fn, "fn").keys}
    assert specs == {"a": Number(), "b": Integer(), "c": Boolean(), "d": Text(),
                     "e": Number()}  # an int annotation with a float default takes floats


def test_unannotated_defaults_declare_the_types() -> None:
    """No annotations at all: each default's type is the key's (True a boolean, 3 an integer,
    "a" text, a tuple numbers, 2.0 a number)."""
    def fn(flag=True, n=3, label="a", gains=(1.0,), gain=2.0):
        raise AssertionError("not called")

    fn.__annotations__ = {}
    table = params_table(fn, "fn")
    specs = {k.name: k.spec for k in table.keys}
    assert specs == {"flag": Boolean(), "n": Integer(), "label": Text(),
                     "gains": Numbers(min_length=0), "gain": Number()}
    assert table.validate({"flag": False, "n": 4, "label": "b"}, "model")["flag"] is False
    with pytest.raises(ConfigError, match=r"model\.n = 2\.5"):
        table.validate({"n": 2.5}, "model")


def test_a_parameter_without_a_default_is_required() -> None:
    def fn(radius, gain=2.0):
        raise AssertionError("not called")

    table = params_table(fn, "fn")
    assert table.key("radius").default is REQUIRED and table.key("radius").required
    assert table.key("radius").spec == Number()
    with pytest.raises(ConfigError) as err:
        table.validate({}, "model")
    assert str(err.value) == ("model.radius: missing required key; expected number — keyword "
                              "argument of fn")
    assert table.validate({"radius": 2}, "model") == {"radius": 2.0, "gain": 2.0}


def test_the_validated_table_types_the_values() -> None:
    table = params_table(disc_robot, "disc_robot")
    assert table.validate({"gain": 3}, "model") == {"gain": 3.0, "radius": 1.0, "mu": 1.0}
    with pytest.raises(ConfigError) as err:
        table.validate({"gain": True}, "model")
    assert str(err.value) == "model.gain = true: expected a number, got boolean"
    with pytest.raises(ConfigError) as err:
        table.validate({"gian": 3}, "model")
    assert str(err.value) == ("model.gian: unknown key in model; did you mean 'gain'? allowed "
                              "keys: gain, radius, mu")


def test_the_signals_table_follows_the_built_model() -> None:
    one = signals_table(as_program(line_robot()).layout)
    assert [k.name for k in one.keys] == ["reference"]
    assert one.key("reference").spec is REFERENCE
    assert one.key("reference").default == {"kind": "constant", "value": 0.0}
    two = signals_table(as_program(disc_robot()).layout)
    assert [k.name for k in two.keys] == ["reference", "cx", "cy"]
    per_input = two.key("reference").spec
    assert [k.name for k in per_input.keys] == ["vx", "vy"]
    assert all(k.spec is REFERENCE and k.default == {"kind": "constant", "value": 0.0}
               for k in per_input.keys)
    assert two.key("cx").spec is SIGNAL and two.key("cx").required
    out = two.validate({"cx": {"kind": "constant", "value": 1.0},
                        "cy": {"kind": "rate", "of": "cx"}}, "signals")
    assert out["reference"] == {"vx": {"kind": "constant", "value": 0.0},
                                "vy": {"kind": "constant", "value": 0.0}}


def test_references_and_measured_inputs_are_read_in_the_models_order() -> None:
    layout = as_program(disc_robot()).layout
    signals = {"reference": {"vy": Constant(-0.5), "vx": Linear(0.0, 1.0)},  # not in order
               "cy": Constant(3.0), "cx": Linear(1.0, 2.0)}
    ref = reference_of(layout, signals)
    np.testing.assert_array_equal(ref(0.25), [0.25, -0.5])  # (vx, vy)
    w = measured_of(layout, signals)
    assert w is not None
    np.testing.assert_array_equal(w(0.5), [2.0, 3.0])  # (cx, cy)
    line = as_program(line_robot()).layout
    assert measured_of(line, {"reference": Constant(0.3)}) is None
    assert reference_of(line, {"reference": Constant(0.3)})(7.0) == 0.3


def test_a_function_becomes_a_spec_with_its_docstring_as_summary() -> None:
    spec = spec_of_function(disc_robot, "pkg.mod:disc_robot", "module pkg.mod")
    assert spec.name == "pkg.mod:disc_robot" and spec.origin == "module pkg.mod"
    assert spec.summary == ("Single integrator in the plane kept in a disc around a measured "
                            "centre (test model).")
    assert spec.signals.keys == ()  # derived from the built model (signals_table)
    assert spec.limits.keys == (TOL,)
    model = spec.build({"gain": 4.0, "radius": 2.0, "mu": 0.5}, {})
    assert isinstance(model, Model) and model.mu == 0.5
    assert spec_of_function(line_robot, "line", "module m").summary == "user model (module m)"


def test_what_the_users_code_raises_is_one_line_naming_the_model() -> None:
    spec = spec_of_function(failing_robot, "m:failing_robot", "module m")
    with pytest.raises(ConfigError) as err:
        spec.build({"gain": 3.0}, {})
    assert str(err.value) == ("model 'm:failing_robot' (module m) raised ValueError: gain 3.0 "
                              "is not supported here")

    def passes_config_errors(gain: float = 1.0) -> Model:
        raise ConfigError("model.gain = 1.0: my own message")

    spec = spec_of_function(passes_config_errors, "m:p", "module m")
    with pytest.raises(ConfigError) as err:
        spec.build({"gain": 1.0}, {})
    assert str(err.value) == "model.gain = 1.0: my own message"  # passed on unchanged


CONFIG: dict[str, Any] = {
    "scenario": {"name": "disc", "model": "test_models_user:disc_robot", "horizon": 0.05,
                 "dt": 0.01},
    "initial": {"x": [0.0, 0.05]},
    "model": {"gain": 3},
    "signals": {"reference": {"vx": {"kind": "constant", "value": 1.0}},
                "cx": {"kind": "linear", "start": 0.0, "speed": 0.2},
                "cy": {"kind": "constant", "value": 0.0}},
}


def test_a_config_naming_the_function_validates_its_tables() -> None:
    sc = config.parse(copy.deepcopy(CONFIG), "disc.toml")
    assert sc.model.origin == "module test_models_user"
    assert dict(sc.params) == {"gain": 3.0, "radius": 1.0, "mu": 1.0}
    np.testing.assert_array_equal(sc.reference()(0.5), [1.0, 0.0])  # vy took its default 0
    measured = sc.measured()
    assert measured is not None
    np.testing.assert_array_equal(measured(0.5), [0.1, 0.0])
    traj = sc.run()
    assert set(traj.status[:-1]) == {"optimal"} and traj.safe.all()


@pytest.mark.parametrize(("edit", "message"), [
    (lambda c: c["signals"].pop("cy"), "disc.toml: signals.cy: missing required key"),
    (lambda c: c["model"].update(gian=1.0), "disc.toml: model.gian: unknown key in model; did "
                                            "you mean 'gain'?"),
    (lambda c: c["signals"]["reference"].update(vz={"kind": "constant", "value": 0.0}),
     "disc.toml: signals.reference.vz: unknown key in signals.reference; allowed keys: vx, vy"),
    (lambda c: c["scenario"].update(model="test_models_user:failing_robot"),
     "disc.toml: model 'test_models_user:failing_robot' (module test_models_user) raised "
     "ValueError: gain 3.0 is not supported here"),
])
def test_a_bad_config_of_a_user_model_is_one_line(edit: Any, message: str) -> None:
    cfg = copy.deepcopy(CONFIG)
    edit(cfg)
    with pytest.raises(ConfigError) as err:
        config.parse(cfg, "disc.toml")
    assert str(err.value).startswith(message), str(err.value)
