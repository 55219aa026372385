"""Sweep files: their keys, key paths, values, expressions, and how cases are drawn.

Everything here runs in this process without a cluster. Statistical checks use fixed seeds and
state their tolerance in standard deviations of the estimate.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt.errors import ConfigError
from pcbf_rt.sweep import keypath
from pcbf_rt.sweep.cases import SAFE_SET, config_key, draft, resolve
from pcbf_rt.sweep.expr import Context, ExprError, compile_expression
from pcbf_rt.sweep.spec import load_sweep, parse_sweep
from pcbf_rt.sweep.values import Drawer, compile_value

ROOT = Path(__file__).resolve().parents[1]
BASE = {"base": "acc_sudden_stop"}


def plan_of(**tables):
    return parse_sweep({**BASE, **tables}, "s.toml", ROOT / "configs")


# --------------------------------------------------------------------------- key paths
def test_key_paths_parse_set_and_name_what_is_missing() -> None:
    p = keypath.parse("initial.x[1]")
    assert p.steps == ("initial", "x", 1) and p.root == "initial"
    tree = {"initial": {"x": [0.0, 0.0]}}
    keypath.assign(tree, p, 2.5)
    keypath.assign(tree, keypath.parse("filter.solver.eps"), 1e-7)  # tables made on the way
    assert tree == {"initial": {"x": [0.0, 2.5]}, "filter": {"solver": {"eps": 1e-7}}}
    with pytest.raises(ConfigError, match=r"initial.x has 2 entries"):
        keypath.assign(tree, keypath.parse("initial.x[2]"), 1.0)
    with pytest.raises(ConfigError, match=r"initial.k is not in the base config"):
        keypath.assign(tree, keypath.parse("initial.k[0]"), 1.0)
    with pytest.raises(ConfigError, match="not a table"):
        keypath.assign(tree, keypath.parse("filter.solver.eps.x"), 1.0)
    with pytest.raises(KeyError, match=r"initial\.y"):
        keypath.get(tree, keypath.parse("initial.y[0]"))
    for bad in ("", "a..b", "a.1b", "a[x]"):
        with pytest.raises(ConfigError):
            keypath.parse(bad)


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize(("data", "message"), [
    ({"bse": "x"}, r"s\.toml: bse: unknown key in the sweep file; did you mean 'base'\?"),
    ({"grid": {"model.mu": [0.1]}}, r"s\.toml: base: missing required key"),
    ({**BASE, "base": "nope"}, r"base = \"nope\": no such file .* shipped: acc_"),
    ({**BASE}, r"the sweep varies nothing"),
    ({**BASE, "grid": {"model": {"mu": [0.1]}}}, r"\[grid\] 'model': not a key path; write "
                                                 r"key paths quoted"),
    ({**BASE, "grid": {"modle.mu": [0.1]}}, r"unknown table 'modle'; did you mean 'model'\?"),
    ({**BASE, "grid": {"model.mu": []}}, r"expected a non-empty array"),
    ({**BASE, "random": {"samples": 2, "model.mu": {"dist": "normal"}}},
     r"\[random\] 'model.mu'.dist = 'normal': unknown distribution; allowed: uniform, "
     r"log_uniform, choice"),
    ({**BASE, "random": {"samples": 2, "model.mu": {"dist": "uniform", "low": 2, "high": 1}}},
     r"low = 2 > high = 1"),
    ({**BASE, "random": {"samples": 2, "model.mu": {"dist": "log_uniform", "low": 0,
                                                    "high": 1}}}, r"needs 0 < low"),
    ({**BASE, "random": {"samples": 2, "model.mu": {"dist": "choice", "values": [1, 2],
                                                    "weights": [1]}}},
     r"weights: expected an array of 2 numbers"),
    ({**BASE, "random": {"model.mu": {"dist": "uniform", "low": 0.1, "high": 1}}},
     r"\[random\] samples: missing required key"),
    ({**BASE, "random": {"samples": 2, "model.mu": {"expr": "__import__('os')"}}},
     r"the function '__import__' is not allowed"),
    ({**BASE, "random": {"samples": 2, "model.mu": {"expr": "x.y"}}},
     r"a key path not starting with scenario/initial"),
    ({**BASE, "random": {"samples": 2, "model.mu": {"expr": "1 +"}}}, r"invalid syntax"),
    ({**BASE, "grid": {"model.mu": [0.1]}, "random": {"samples": 1, "model.mu": 0.2}},
     r"'model.mu': given in both \[grid\] and \[random\]"),
    ({**BASE, "grid": {"model.mu": [0.1]}, "sweep": {"map": ["model.gamma_h"]}},
     r"'model.gamma_h' is not a varied key"),
    ({**BASE, "grid": {"model.mu": [0.1]}, "sweep": {"trajectories": "some"}},
     r"sweep.trajectories = \"some\": unknown choice"),
])
def test_a_bad_sweep_file_is_one_line_naming_the_key(data, message) -> None:
    with pytest.raises(ConfigError, match=message) as info:
        parse_sweep(data, "s.toml", ROOT / "configs")
    assert "\n" not in str(info.value)


def test_the_shipped_sweeps_read_and_their_first_case_is_valid() -> None:
    for path in sorted((ROOT / "configs" / "sweeps").glob("*.toml")):
        plan = load_sweep(path)
        case, scenario = resolve(plan, 0)
        assert scenario.name == f"{plan.name}-{case.key}"


# ------------------------------------------------------------------------ expressions
def _eval(text: str, tree=None, index=None, seed=0):
    ctx = Context(Drawer(tree or {}).lookup, np.random.default_rng(seed), index)
    return compile_expression(text, "t").evaluate(ctx)


def test_expressions_read_key_paths_and_compute() -> None:
    tree = {"initial": {"k": [1.0, 2.0]}, "vars": {"g": 0.5}, "signals": {"t": [0.0, 3.0]}}
    assert _eval("initial.k[0] + 0.5 * initial.k[1]**2 + vars.g", tree) == 3.5
    assert _eval("signals.t[i - 1] * 2 if i > 0 else -1", tree, index=2) == 6.0
    assert _eval("max(0, sqrt(4)) + len(initial.k) + pi * 0", tree) == 4.0
    assert _eval("(1 < 2) * 3 + (2 <= 1 or not False)", tree) == 4
    with pytest.raises(ExprError, match=r"vars\.h is not set"):
        _eval("vars.h", tree)
    with pytest.raises(ExprError, match="'i' is only defined inside a repeat"):
        _eval("i", tree)
    with pytest.raises(ExprError, match="ValueError: math domain error"):
        _eval("sqrt(-1)", tree)


def test_inline_draws_use_the_entry_stream_and_their_bounds() -> None:
    a = [_eval("uniform(2, 3)", seed=5) for _ in range(3)]
    assert a[0] == a[1] == a[2] and 2 <= a[0] < 3  # the same stream, the same draw
    v = _eval("log_uniform(1e-3, 1e3)", seed=1)
    assert 1e-3 <= v < 1e3
    with pytest.raises(ExprError, match="needs finite low ≤ high"):
        _eval("uniform(3, 2)")


# ----------------------------------------------------------------------------- values
def _draws(raw, n=4000, seed=0):
    node = compile_value(raw, "t")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        tree: dict = {"vars": {}}
        Drawer(tree).place(node, keypath.parse("vars.v"), rng)
        out.append(tree["vars"]["v"])
    return out


def test_distributions_stay_in_their_support_with_the_stated_shape() -> None:
    u = np.array(_draws({"dist": "uniform", "low": -1.0, "high": 3.0}))
    assert u.min() >= -1.0 and u.max() < 3.0
    # mean 1, sd of the mean (4/√12)/√4000 = 0.018: within 4 sd
    assert abs(u.mean() - 1.0) < 4 * 0.018
    lu = np.log10(_draws({"dist": "log_uniform", "low": 1e-2, "high": 1e2}))
    assert lu.min() >= -2 and lu.max() < 2 and abs(lu.mean()) < 4 * (4 / math.sqrt(12) / 63.2)
    c = _draws({"dist": "choice", "values": ["a", {"dist": "uniform", "low": 5, "high": 6}],
                "weights": [1, 3]})
    share = c.count("a") / len(c)
    assert abs(share - 0.25) < 4 * math.sqrt(0.25 * 0.75 / len(c))  # 4 sd of the share
    assert all(5 <= x < 6 for x in c if x != "a")


def test_tables_arrays_and_repeats_are_built_in_order() -> None:
    raw = {"kind": "piecewise_linear",
           "times": {"repeat": {"dist": "choice", "values": [3, 4]},
                     "each": {"expr": "0.0 if i == 0 else vars.v.times[i - 1] + 1"}},
           "positions": {"repeat": {"expr": "len(vars.v.times)"}, "each": {"expr": "i * 2"}}}
    for v in _draws(raw, n=20):
        n = len(v["times"])
        assert n in (3, 4) and v["times"] == [float(i) for i in range(n)]
        assert v["positions"] == [2 * i for i in range(n)]
    with pytest.raises(ConfigError, match="repeat = -1: expected an integer ≥ 0"):
        _draws({"repeat": -1, "each": 0}, n=1)


# ------------------------------------------------------------------------------ cases
def test_every_grid_point_gets_the_same_draws_of_a_sample() -> None:
    plan = plan_of(grid={"model.mu": [0.05, 0.1, 0.2]},
                   random={"samples": 4, "seed": 9,
                           "scenario.horizon": {"dist": "uniform", "low": 2, "high": 5}})
    assert plan.cases == 12
    for s in range(4):
        h = {draft(plan, g * 4 + s, np.random.default_rng(0))[1]["scenario.horizon"]
             for g in range(3)}
        assert len(h) == 1
    horizons = {draft(plan, s, np.random.default_rng(0))[1]["scenario.horizon"]
                for s in range(4)}
    assert len(horizons) == 4


def test_a_start_outside_the_safe_set_is_redrawn_and_counted() -> None:
    """x0 drawn freely: config.parse rejects starts with h < 0 (the words SAFE_SET), the
    start stream draws again, every other value stays as first drawn."""
    plan = plan_of(random={"samples": 6, "seed": 2,
                           "scenario.horizon": {"dist": "uniform", "low": 2, "high": 5},
                           "initial.x": [{"dist": "uniform", "low": -3, "high": 3},
                                         {"dist": "uniform", "low": 0, "high": 3}]})
    redrawn = 0
    for i in range(plan.cases):
        case, scenario = resolve(plan, i)
        redrawn += case.redraws_safe
        first = draft(plan, i, np.random.default_rng([2, i, 1]))[1]
        assert case.values["scenario.horizon"] == first["scenario.horizon"]
        pieces, rho, _ = scenario.make_filter().values(np.array(scenario.x0),
                                                       np.array(scenario.k0), 0.0)
        assert pieces.min() >= 0 and rho.min() >= 0
    assert redrawn > 0
    from pcbf_rt import config

    cfg = copy.deepcopy(plan.base_raw)
    cfg["initial"]["x"] = [5.0, 0.0]
    with pytest.raises(ConfigError, match=SAFE_SET):
        config.parse(cfg)


def test_require_redraws_and_gives_up_with_one_line() -> None:
    plan = plan_of(sweep={"max_redraws": 5},
                   random={"samples": 1, "initial.x[1]": {"dist": "uniform", "low": 0,
                                                          "high": 1},
                           "require": ["initial.x[1] > 2"]})
    with pytest.raises(ConfigError, match=r"case 0 \(initial.x\[1\]=.*\): no admissible start "
                                          r"in 6 redraws \(0 outside the safe set, 6 failing "
                                          r"require.*last: require\[0\]"):
        resolve(plan, 0)
    fixed = plan_of(grid={"model.mu": [0.1]}, random={"samples": 1, "vars.a": 1,
                                                      "require": ["vars.a > 2"]})
    with pytest.raises(ConfigError, match="no \\[random\\] entry under initial"):
        resolve(fixed, 0)


def test_a_case_error_names_the_case_and_its_values() -> None:
    plan = plan_of(grid={"model.gamma_h": [5.0, 0.5]})
    with pytest.raises(ConfigError) as info:
        resolve(plan, 1)
    assert str(info.value).startswith("s.toml: case 1 (model.gamma_h=0.5): model.gamma_h = 0.5:"
                                      " must be ≥ 1")
    plan = plan_of(random={"samples": 1, "model.mu": {"expr": "vars.nope"}})
    with pytest.raises(ConfigError, match=r"case 0 \(\): \[random\] 'model.mu': vars.nope is "
                                          r"not set"):
        resolve(plan, 0)


def test_the_case_key_is_a_hash_of_the_config_without_its_name() -> None:
    a = {"scenario": {"name": "x", "dt": 0.01}, "model": {"mu": 0.1}}
    b = {"model": {"mu": 0.1}, "scenario": {"dt": 0.01, "name": "y"}}
    assert config_key(a) == config_key(b)
    assert config_key(a) != config_key({**a, "model": {"mu": 0.1000001}})
