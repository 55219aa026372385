"""The built-in model entries (pcbf_rt/models/builtin.py): tables, builds, checks, limits.

Each entry's ``[model]`` defaults must be its builder's keyword defaults; its build must pass
the validated table on; the adaptive cruise must reject a leader that moves backwards naming
the key that decides it; and the violation counts must use the ``[limits]`` values, falling
back to the ``[model]`` ones. Counts are integers on made-up samples (exact).
"""

from __future__ import annotations

import copy
import inspect
import math
import tomllib
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from pcbf_rt import config
from pcbf_rt.errors import ConfigError
from pcbf_rt.models import acc, hocbf, lmi, rover_spec
from pcbf_rt.models.builtin import ACC, ACC_CAUSAL, LMI, MODELS, RATE_KEY
from pcbf_rt.signals import Constant, from_config
from pcbf_rt.symbolic import Model

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def _builder_defaults(make: Any) -> dict[str, Any]:
    return {n: p.default for n, p in inspect.signature(make).parameters.items()
            if p.default is not inspect.Parameter.empty}


def _leader(**data: Any) -> dict[str, Any]:
    return {"leader": from_config("leader", data)}


def test_the_registry_of_built_in_models() -> None:
    assert set(MODELS) == {"acc", "acc_causal", "lmi", "hocbf_acc", "rover"}
    assert MODELS["hocbf_acc"] is hocbf.SPEC and MODELS["rover"] is rover_spec.ROVER
    for name, spec in MODELS.items():
        assert spec.name == name and spec.origin == "built-in" and spec.summary
    assert (ACC.figure, ACC_CAUSAL.figure, LMI.figure) == ("acc", "acc", "lmi")


@pytest.mark.parametrize(("spec", "make", "keys"), [
    (ACC, acc.make_model, ("mu", "gamma_h", "gamma_rho", "v_max", "u_max")),
    (ACC_CAUSAL, acc.make_model, ("mu", "gamma_h", "gamma_rho", "v_max", "u_max", "a_max")),
    (LMI, lmi.make_model, ("mu", "gamma_h", "gamma_R", "n_refine", "predict", "lqr_Q",
                           "lqr_R", "b0", "sampled", "rate_limit")),
])
def test_the_model_table_defaults_are_the_builders_defaults(spec: Any, make: Any,
                                                            keys: tuple[str, ...]) -> None:
    table = spec.params.validate({}, "model")
    assert tuple(table) == keys
    defaults = _builder_defaults(make)
    for key in keys:
        assert table[key] == defaults[key], key


def test_the_acc_build_passes_the_table_and_the_leader_on() -> None:
    params = ACC.params.validate({"u_max": 2.0, "v_max": 3.0, "mu": 0.3}, "model")
    model = ACC.build(params, _leader(kind="constant", position=20.0))
    assert isinstance(model, Model) and model.name == "acc" and model.mu == 0.3
    assert model.state_names == ("p", "v") and model.param_names == ("p0", "v0")
    assert model.measured_inputs == []  # the look-ahead form: d(t) is known
    assert model.polytope is not None
    assert model.polytope.bounds_of(0) == (-2.0, 2.0)  # |u| ≤ u_max
    assert ACC.input_bounds is not None and ACC.input_bounds(params) == (-2.0, 2.0)


def test_the_causal_acc_measures_range_and_range_rate() -> None:
    params = ACC_CAUSAL.params.validate({"a_max": 2.0}, "model")
    signals = _leader(kind="linear", start=3.0, speed=0.5)
    model = ACC_CAUSAL.build(params, signals)
    assert model.name == "acc_causal"
    assert [w.name for w in model.measured_inputs] == ["d", "d_dot"]
    assert model.measured_inputs[1].rate == (-2.0, 2.0)  # the declared |d̈| ≤ a_max
    assert ACC_CAUSAL.measured is not None
    w = ACC_CAUSAL.measured(params, signals)
    np.testing.assert_array_equal(w(4.0), [3.0 + 0.5 * 4.0, 0.5])
    assert ACC_CAUSAL.recorded is not None
    assert ACC_CAUSAL.recorded(params, signals)["d"](2.0) == 4.0


@pytest.mark.parametrize(("leader", "key", "rate"), [
    ({"kind": "linear", "start": 2.0, "speed": -1.0}, "speed", -1.0),
    ({"kind": "piecewise_linear", "times": [0.0, 8.0], "positions": [10.0, 2.0]}, "positions",
     -1.0),
    ({"kind": "sinusoid", "d0": 5.0, "speed": 0.5, "amplitude": 1.0, "omega": 2.0}, "speed",
     -1.5),
])
def test_a_leader_moving_backwards_names_the_key_that_decides_it(leader: dict, key: str,
                                                                 rate: float) -> None:
    assert RATE_KEY[leader["kind"]] == key
    params = ACC.params.validate({}, "model")
    assert ACC.check is not None
    found = ACC.check(params, _leader(**leader), 15.0)
    assert found == (f"signals.leader.{key}", None,
                     f"the leader moves backwards (min ḋ = {rate:.4g} m/s on [0, 15] s); the "
                     f"theory needs ḋ ≥ 0 (paper §4.1 rule 3)")
    with (CONFIGS / "acc_sudden_stop.toml").open("rb") as fh:
        raw = tomllib.load(fh)
    raw["signals"]["leader"] = copy.deepcopy(leader)
    with pytest.raises(ConfigError) as err:
        config.parse(raw, "x.toml")
    shown = str(leader[key]).replace("'", '"')
    assert str(err.value).startswith(f"x.toml: signals.leader.{key} = {shown}: the leader "
                                     f"moves backwards")


@pytest.mark.parametrize("leader", [
    {"kind": "constant", "position": 5.0},
    {"kind": "linear", "start": 2.0, "speed": 0.0},
    {"kind": "piecewise_linear", "times": [0.0, 8.0], "positions": [2.0, 10.0]},
    {"kind": "sinusoid", "d0": 5.0, "speed": 2.0, "amplitude": 1.0, "omega": 2.0},
])
def test_a_leader_that_never_moves_backwards_is_accepted(leader: dict) -> None:
    assert ACC.check is not None and ACC.check(ACC.params.validate({}, "model"),
                                               _leader(**leader), 15.0) is None


def _samples(p: list[float], v: list[float], u: list[float]) -> SimpleNamespace:
    return SimpleNamespace(t=np.arange(len(p), dtype=float), x=np.c_[p, v],
                           u=np.array(u, dtype=float).reshape(-1, 1))


def test_acc_violations_use_the_limits_table_else_the_model_table() -> None:
    """Leader at d = 5; samples: p = 6 (past d), v = −1, v = 3.5, |u| = 1.5 (and a NaN input
    of the final sample, skipped)."""
    traj = _samples([0.0, 6.0, 1.0, 2.0, 3.0], [0.0, 1.0, -1.0, 3.5, 0.5],
                    [0.0, 0.0, 1.5, 0.0, math.nan])
    signals = {"leader": Constant(5.0)}
    params = ACC.params.validate({}, "model")  # v_max = 4, u_max = 1
    assert ACC.violations is not None
    limits = ACC.limits.validate({}, "limits")
    assert limits == {"v_max": None, "u_max": None, "tol": 1e-9}
    assert ACC.violations(traj, params, signals, limits) == {
        "p<=d": 1, "v>=0": 1, "v<=vmax": 0, "|u|<=umax": 1}
    tight = ACC.limits.validate({"v_max": 3.0, "u_max": 2.0}, "limits")
    assert ACC.violations(traj, params, signals, tight) == {
        "p<=d": 1, "v>=0": 1, "v<=vmax": 1, "|u|<=umax": 0}
    loose = ACC.limits.validate({"tol": 1.5}, "limits")
    assert ACC.violations(traj, params, signals, loose) == {
        "p<=d": 0, "v>=0": 0, "v<=vmax": 0, "|u|<=umax": 0}


def test_the_lmi_build_passes_every_key_on() -> None:
    params = LMI.params.validate({"n_refine": 4, "predict": False, "b0": 1e-3,
                                  "lqr_Q": [[2.0, 0.0], [0.0, 1.0]], "lqr_R": [[0.5]]},
                                 "model")
    model = LMI.build(params, {})
    assert isinstance(model, Model) and model.name == "lmi"
    assert model.lmi_refine == 4 and model.lmi_predict is False
    assert [L.name for L in model.lmis] == ["R1", "R2", "R3"]
    P0, K0 = lmi.lqr(np.array([[2.0, 0.0], [0.0, 1.0]]), np.array([[0.5]]))
    np.testing.assert_allclose(model.k0, [1e-3, P0[0, 0], P0[0, 1], P0[1, 1], *np.ravel(K0)],
                               rtol=0, atol=1e-12)  # the same LQR solve on the same data
    default = LMI.build(LMI.params.validate({}, "model"), {})
    assert default.k0[0] == 1e-6 and default.lmi_refine == 10
    assert LMI.input_bounds is not None and LMI.input_bounds(params) == (-1.0, 1.0)


def test_the_lmi_reference_default_is_the_papers_and_its_limits_are_counted() -> None:
    ref = LMI.signals.validate({}, "signals")["reference"]
    assert ref == {"kind": "sinusoid", "offset": 0.5, "amplitudes": (1.0,), "omegas": (6.0,),
                   "phases": None}
    assert LMI.limits.validate({}, "limits") == {"tol": 1e-9}
    traj = _samples([0.0, 1.5, -1.0, 0.2], [0.0, 0.0, 0.0, 0.0], [2.0, 0.0, -1.0, math.nan])
    assert LMI.violations is not None
    params = LMI.params.validate({}, "model")
    assert LMI.violations(traj, params, {}, {"tol": 1e-9}) == {"|x1|<=1": 1, "|u|<=1": 1}


def test_bad_model_values_are_one_line_naming_the_key() -> None:
    for spec, data, message in (
            (ACC, {"gamma_h": 0.5}, "model.gamma_h = 0.5: must be ≥ 1"),
            (ACC, {"mu": 0}, "model.mu = 0: must be > 0"),
            (ACC_CAUSAL, {"a_max": -1.0}, "model.a_max = -1.0: must be > 0"),
            (LMI, {"n_refine": -1}, "model.n_refine = -1: must be ≥ 0"),
            (LMI, {"lqr_Q": [[1.0]]}, "model.lqr_Q = [[1.0]]: expected a 2×2 matrix"),
            (LMI, {"predict": 1}, "model.predict = 1: expected a boolean")):
        with pytest.raises(ConfigError) as err:
            spec.params.validate(data, "model")
        assert str(err.value).startswith(message), (str(err.value), message)
