"""Sweep values (pcbf_rt/sweep/values.py): compiling value descriptions and drawing them.

Draws use seeded NumPy generators; a value drawn into a case must equal the same calls made
on an equal generator (exactly), and every malformed description is one ConfigError line
naming where it is.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pcbf_rt.errors import ConfigError
from pcbf_rt.sweep.keypath import parse
from pcbf_rt.sweep.values import (
    ArrayOf,
    Choice,
    Drawer,
    Literal,
    TableOf,
    Uniform,
    compile_value,
    draws,
)

W = '[random] "model.mu"'


def _place(raw, path: str = "model.mu", seed: int = 3, tree: dict | None = None) -> dict:
    tree = tree if tree is not None else {"model": {"gain": 2.0}}
    Drawer(tree).place(compile_value(raw, W), parse(path), np.random.default_rng(seed))
    return tree


def test_compiled_forms() -> None:
    assert compile_value(0.5, W) == Literal(0.5) and not draws(Literal(0.5))
    assert compile_value({"dist": "uniform", "low": 1, "high": 2}, W) == Uniform(1.0, 2.0)
    c = compile_value({"dist": "choice", "values": [1, 2, 3], "weights": [1, 1, 2]}, W)
    assert isinstance(c, Choice) and c.weights == (0.25, 0.25, 0.5) and draws(c)
    t = compile_value({"a": 1, "b": [2, {"expr": "model.gain"}]}, W)
    assert isinstance(t, TableOf) and isinstance(dict(t.items)["b"], ArrayOf) and not draws(t)
    assert draws(compile_value({"repeat": 2, "each": {"expr": "uniform(0, 1)"}}, W))


def test_draws_follow_the_stream() -> None:
    rng = np.random.default_rng(3)
    assert _place({"dist": "uniform", "low": 1, "high": 2})["model"]["mu"] == rng.uniform(1, 2)
    rng = np.random.default_rng(3)
    expect = math.exp(rng.uniform(math.log(0.1), math.log(10.0)))
    got = _place({"dist": "log_uniform", "low": 0.1, "high": 10.0})["model"]["mu"]
    assert got == expect
    rng = np.random.default_rng(3)
    pick = int(rng.choice(2, p=[0.5, 0.5]))
    got = _place({"dist": "choice", "values": [{"v": 1}, {"v": 2}]})["model"]["mu"]
    assert got == {"v": pick + 1}


def test_tables_build_in_order_and_repeats_see_i() -> None:
    tree = _place({"speed": 3.0, "twice": {"expr": "signals.leader.speed * 2"}},
                  path="signals.leader")
    assert tree["signals"]["leader"] == {"speed": 3.0, "twice": 6.0}
    tree = _place({"repeat": {"expr": "model.gain + 1"}, "each": {"expr": "10 * i"}},
                  path="initial.x")
    assert tree["initial"]["x"] == [0, 10, 20]
    tree = _place([1.0, {"expr": "initial.x[0] + 1"}], path="initial.x")
    assert tree["initial"]["x"] == [1.0, 2.0]


def test_a_nested_repeat_length_sees_the_outer_i() -> None:
    """A triangle: row i has i + 1 entries (the inner length is evaluated with the outer i)."""
    tree = _place({"repeat": 3, "each": {"repeat": {"expr": "i + 1"}, "each": 0.0}},
                  path="initial.x")
    assert tree["initial"]["x"] == [[0.0], [0.0, 0.0], [0.0, 0.0, 0.0]]


def test_reading_a_value_not_drawn_yet_fails() -> None:
    from pcbf_rt.sweep.expr import ExprError

    with pytest.raises(ExprError, match=r"initial\.x\[1\] is not set"):
        _place([{"expr": "initial.x[1] + 1"}, 2.0], path="initial.x")


@pytest.mark.parametrize(("n", "ok"), [(0, True), (2.0, True), (-1, False), (1.5, False),
                                       (True, False)])
def test_repeat_lengths_are_integers(n, ok: bool) -> None:
    raw = {"repeat": n, "each": 0.0}
    if ok:
        assert _place(raw, path="initial.x")["initial"]["x"] == [0.0] * int(n)
    else:
        with pytest.raises(ConfigError, match=rf"^initial\.x: repeat = {n!r}: expected an "
                                              r"integer ≥ 0$"):
            _place(raw, path="initial.x")


@pytest.mark.parametrize(("raw", "message"), [
    ({"dist": "normal", "low": 0, "high": 1}, "model.mu\".dist = 'normal': unknown "
                                              "distribution; allowed: uniform, log_uniform, "
                                              "choice"),
    ({"dist": "uniform", "low": 2, "high": 1}, "model.mu\": low = 2 > high = 1"),
    ({"dist": "uniform", "low": 0}, "model.mu\".high: missing required key"),
    ({"dist": "uniform", "low": 0, "high": 1, "mean": 0},
     "model.mu\".mean: unknown key; allowed keys: dist, low, high"),
    ({"dist": "uniform", "low": "0", "high": 1}, "model.mu\".low = '0': expected a finite "
                                                 "number"),
    ({"dist": "log_uniform", "low": 0, "high": 1}, "model.mu\".low = 0: log_uniform needs "
                                                   "0 < low ≤ high"),
    ({"dist": "choice", "values": []}, "model.mu\".values: expected a non-empty array of values"),
    ({"dist": "choice", "values": [1, 2], "weights": [1]},
     "model.mu\".weights: expected an array of 2 numbers (one per value)"),
    ({"dist": "choice", "values": [1, 2], "weights": [0, 0]},
     "model.mu\".weights = [0, 0]: must be ≥ 0 with a positive sum"),
    ({"dist": "uniform", "expr": "1"}, "model.mu\": a value has one of dist, expr, repeat, "
                                       "not dist and expr"),
    ({"repeat": 2}, "model.mu\".each: missing required key"),
])
def test_malformed_values_name_where(raw, message: str) -> None:
    with pytest.raises(ConfigError) as err:
        compile_value(raw, W)
    assert str(err.value) == '[random] "' + message
