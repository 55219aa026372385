"""The declarative TOML schema (pcbf_rt/schema.py): values, errors, defaults, typo hints.

Every failure is one ConfigError line ``path = value: reason`` naming the key path and the bad
value; messages are compared in full.
"""

from __future__ import annotations

import math

import pytest

from pcbf_rt.errors import ConfigError
from pcbf_rt.schema import (
    Boolean,
    Integer,
    Key,
    Matrix,
    Number,
    Numbers,
    Table,
    Tagged,
    Text,
    render,
)


def _error(spec, value, path: str = "s.k") -> str:
    with pytest.raises(ConfigError) as err:
        spec.validate(value, path)
    return str(err.value)


def test_number_bounds_and_types() -> None:
    spec = Number(gt=0.0, le=2.0)
    assert spec.validate(1, "s.dt") == 1.0 and type(spec.validate(1, "s.dt")) is float
    assert spec.validate(2.0, "s.dt") == 2.0
    assert spec.describe() == "number > 0, ≤ 2"
    assert _error(spec, 0.0, "s.dt") == "s.dt = 0.0: must be > 0"
    assert _error(spec, 2.5, "s.dt") == "s.dt = 2.5: must be ≤ 2"
    assert _error(spec, True, "s.dt") == "s.dt = true: expected a number > 0, ≤ 2, got boolean"
    assert _error(spec, "1", "s.dt") == 's.dt = "1": expected a number > 0, ≤ 2, got string'
    assert _error(spec, math.inf, "s.dt") == "s.dt = Infinity: must be finite; allowed: number " \
                                             "> 0, ≤ 2"
    assert _error(Number(ge=1.0), 0.5) == "s.k = 0.5: must be ≥ 1"


def test_integer_and_boolean() -> None:
    assert Integer(ge=0).validate(0, "n") == 0
    assert _error(Integer(ge=0), -1) == "s.k = -1: must be ≥ 0"
    assert _error(Integer(), 1.0) == "s.k = 1.0: expected an integer, got float"
    assert _error(Integer(), False) == "s.k = false: expected an integer, got boolean"
    assert Boolean().validate(False, "b") is False
    assert _error(Boolean(), 0) == "s.k = 0: expected a boolean (true or false), got integer"


def test_text_choices_suggest_the_closest() -> None:
    spec = Text(choices=("daqp", "osqp", "piqp"), what="backend")
    assert spec.validate("osqp", "s.backend") == "osqp"
    assert _error(spec, "dapq", "s.backend") == ('s.backend = "dapq": unknown backend; did you '
                                                'mean "daqp"? allowed: daqp, osqp, piqp')
    assert _error(spec, "gurobi", "s.backend") == ('s.backend = "gurobi": unknown backend; '
                                                  'allowed: daqp, osqp, piqp')
    pat = Text(pattern=r"[a-z]+", pattern_doc="lower-case word")
    assert pat.describe() == "string (lower-case word)"
    assert _error(pat, "Abc") == 's.k = "Abc": must be a lower-case word'


def test_numbers_lengths_order_and_entry_paths() -> None:
    spec = Numbers(length=2, names=("p", "v"))
    assert spec.validate([1, 2.5], "s.x0") == (1.0, 2.5)
    assert spec.describe() == "array of 2 numbers (p, v)"
    assert _error(spec, [1.0], "s.x0") == ("s.x0 = [1.0]: has 1 entry; the model needs array "
                                           "of 2 numbers (p, v)")
    assert _error(spec, [1.0, "a"], "s.x0") == 's.x0[1] = "a": expected a number, got string'
    inc = Numbers(increasing=True, min_length=2)
    assert _error(inc, [0.0, 1.0, 1.0]) == "s.k = [0.0, 1.0, 1.0]: must increase strictly"
    assert _error(inc, [0.0]) == ("s.k = [0.0]: has 1 entry; allowed: array of ≥ 2 numbers, "
                                  "strictly increasing")
    assert _error(Numbers(), 3.0) == "s.k = 3.0: expected an array of ≥ 1 numbers, got float"


def test_matrix_shape() -> None:
    spec = Matrix(2, 2)
    assert spec.validate([[1, 0], [0, 1]], "W") == ((1.0, 0.0), (0.0, 1.0))
    assert _error(spec, [[1, 0]], "W") == ("W = [[1, 0]]: expected a 2×2 matrix (array of 2 "
                                           "arrays of 2 numbers)")
    assert _error(spec, [[1, 0], [0, math.nan]], "W") == ("W[1][1] = NaN: must be finite; "
                                                          "allowed: number")


def _table() -> Table:
    def dt_below_horizon(t):
        return ("dt", "must be below horizon") if t["dt"] >= t["horizon"] else None

    inner = Table((Key("gain", Number(gt=0.0), "gain [1/s]", 1.0),))
    return Table((Key("dt", Number(gt=0.0), "step [s]"),
                  Key("horizon", Number(gt=0.0), "length [s]", 10.0),
                  Key("alpha", inner, "class-K")), checks=(dt_below_horizon,))


def test_tables_fill_defaults_and_report_keys() -> None:
    t = _table()
    assert t.validate({"dt": 0.1}, "scenario") == {"dt": 0.1, "horizon": 10.0,
                                                   "alpha": {"gain": 1.0}}
    assert _error(t, {"dt": 0.1, "horizn": 2.0}, "scenario") == (
        "scenario.horizn: unknown key in scenario; did you mean 'horizon'? allowed keys: dt, "
        "horizon, alpha")
    assert _error(t, {"horizon": 2.0}, "scenario") == (
        "scenario.dt: missing required key; expected number > 0 — step [s]")
    assert _error(t, {"dt": 1.0, "alpha": {"gain": -1}}, "scenario") == (
        "scenario.alpha.gain = -1: must be > 0")
    assert _error(t, {"dt": 20.0}, "scenario") == "scenario.dt = 20.0: must be below horizon"
    assert _error(t, [1], "scenario") == "scenario = [1]: expected a table, got array"
    assert t.reference("scenario") == [
        ("scenario.dt", "number > 0", "required", "step [s]"),
        ("scenario.horizon", "number > 0", "10.0", "length [s]"),
        ("scenario.alpha", "table", "", "class-K"),
        ("scenario.alpha.gain", "number > 0", "1.0", "gain [1/s]"),
    ]


def test_tagged_tables_choose_keys_by_kind() -> None:
    spec = Tagged({"constant": Table((Key("value", Number(), "value"),)),
                   "ramp": Table((Key("rate", Number(), "slope"),))}, what="signal kind")
    assert spec.validate({"kind": "ramp", "rate": 2}, "leader") == {"kind": "ramp", "rate": 2.0}
    assert _error(spec, {"rate": 1.0}, "leader") == ("leader.kind: missing required key; "
                                                     "expected one of constant, ramp")
    assert _error(spec, {"kind": "rmp"}, "leader") == ('leader.kind = "rmp": unknown signal '
                                                      'kind; did you mean "ramp"? allowed: '
                                                      'constant, ramp')
    assert _error(spec, {"kind": "ramp", "value": 1.0}, "leader") == (
        "leader.value: unknown key in leader; allowed keys: kind, rate")


def test_render_is_compact_and_bounded() -> None:
    assert render("a") == '"a"' and render([1, 2.5]) == "[1, 2.5]"
    long = render(list(range(100)))
    assert len(long) == 70 and long.endswith("…")
    assert render({1, 2}) == '"{1, 2}"'  # not JSON: its text, never an exception
