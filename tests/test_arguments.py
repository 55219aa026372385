"""Argument checks of a filter call (pcbf_rt/arguments.py): t, vectors and measured inputs.

Every failure raises InputError naming the argument (``err.argument``) and leaves the output
buffer untouched; every accepted value is copied exactly (no tolerance: copies are exact).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pcbf_rt import InputError, Model, SafetyFilter
from pcbf_rt.arguments import check_measured, check_time, check_vector
from pcbf_rt.constraints.base import flat_view

SENTINEL = -7.25


@pytest.mark.parametrize("t", [0.5, 1, np.float32(0.5), np.float64(2.0), "3.5"])
def test_check_time_accepts_what_float_accepts(t) -> None:
    out = check_time(t, 0.5)
    assert type(out) is float and out == float(t)


@pytest.mark.parametrize(("t", "message"), [
    ("soon", "t: must be a finite float [s], got 'soon'"),
    (None, "t: must be a finite float [s], got None"),
    (math.nan, "t: must be finite, got nan"),
    (math.inf, "t: must be finite, got inf"),
    (0.25, "t: went backwards: 0.25 < previous 0.5"),
])
def test_check_time_rejects_and_names_t(t, message: str) -> None:
    with pytest.raises(InputError) as err:
        check_time(t, 0.5)
    assert str(err.value) == message and err.value.argument == "t"


def test_equal_time_is_not_backwards() -> None:
    assert check_time(0.5, 0.5) == 0.5 and check_time(-1e300, -math.inf) == -1e300


@pytest.mark.parametrize("value", [np.array([1.0, -2.0]), [1.0, -2.0], (1, -2),
                                   np.array([[1.0, -2.0]])[0], np.array([1, -2], np.int32)])
@pytest.mark.parametrize("fast", [False, True])
def test_check_vector_copies_valid_vectors(value, fast: bool) -> None:
    out = np.full(2, SENTINEL)
    vals = check_vector(value, 2, "x", out, flat_view(out) if fast else None)
    assert vals == [1.0, -2.0] and out.tolist() == [1.0, -2.0]


def test_a_scalar_is_a_vector_of_one() -> None:
    out = np.full(1, SENTINEL)
    assert check_vector(0.75, 1, "u_ref", out) == [0.75] and out[0] == 0.75
    assert check_vector(np.array(0.5), 1, "u_ref", out) == [0.5] and out[0] == 0.5


def test_finite_values_whose_sum_overflows_are_accepted() -> None:
    out = np.zeros(2)
    assert check_vector(np.array([1e308, 1e308]), 2, "x", out, flat_view(out)) == [1e308] * 2
    assert out.tolist() == [1e308, 1e308]


@pytest.mark.parametrize(("value", "message"), [
    (np.array([1.0, np.nan]), r"x: must be finite, got \[1.0, nan\]"),
    ([1.0, -np.inf], r"x: must be finite, got \[1.0, -inf\]"),
    (np.array([1.0, 2.0, 3.0]), r"x: must have shape \(2,\), got \(3,\)"),
    (np.ones((2, 2)), r"x: must have shape \(2,\), got \(2, 2\)"),
    (np.ones((1, 2)), r"x: must have shape \(2,\), got \(1, 2\)"),
    ("ab", r"x: must be a float vector of shape \(2,\), got 'ab'"),
    ([1.0, None], r"x: must be finite, got \[1.0, nan\]"),  # None converts to nan
])
@pytest.mark.parametrize("fast", [False, True])
def test_check_vector_rejects_and_leaves_out_untouched(value, message: str, fast: bool) -> None:
    out = np.full(2, SENTINEL)
    with pytest.raises(InputError, match=f"^{message}") as err:
        check_vector(value, 2, "x", out, flat_view(out) if fast else None)
    assert err.value.argument == "x" and out.tolist() == [SENTINEL, SENTINEL]


def _measured_model(with_w: bool = True) -> Model:
    m = Model("follow", mu=1.0, alpha=1.0)
    x = m.state("x")
    u = m.input("u", lo=-1.0, hi=1.0)
    m.param("k", init=0.0)
    c = m.measured("c", bounds=(0.0, 10.0), rate=(-1.0, 1.0)) if with_w else 5.0
    m.dynamics(u)
    m.barrier("h", c - x[0])
    return m


def test_check_measured_copies_and_checks_bounds() -> None:
    layout = SafetyFilter(_measured_model(), dt=0.01).layout
    out, scratch = np.full(1, SENTINEL), np.zeros(1)
    check_measured([2.5], layout, out, scratch)
    assert out.tolist() == [2.5]
    check_measured(10.0, layout, out, scratch)  # bounds are closed
    assert out.tolist() == [10.0]
    for bad, message in ((None, "w: required: the measured inputs (c)"),
                         ([10.5], "w: c = 10.5 is outside its declared bounds [0, 10]"),
                         ([-1e-9], "w: c = -1e-09 is outside its declared bounds [0, 10]"),
                         ([1.0, 2.0], "w: must have shape (1,), got (2,)"),
                         ([math.nan], "w: must be finite, got [nan]")):
        with pytest.raises(InputError) as err:
            check_measured(bad, layout, out, scratch)
        assert str(err.value) == message and err.value.argument == "w"
        assert out.tolist() == [10.0]


def test_a_model_without_measured_inputs_refuses_w() -> None:
    flt = SafetyFilter(_measured_model(with_w=False), dt=0.01)
    out = np.zeros(0)
    with pytest.raises(InputError, match=r"^w: the model 'follow' has no measured inputs; omit w$"):
        check_measured([1.0], flt.layout, out, out)
    with pytest.raises(InputError, match="no measured inputs"):
        flt([0.0], [0.0], 0.0, [1.0])
