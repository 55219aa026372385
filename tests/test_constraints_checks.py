"""Checks of values returned by user callables (pcbf_rt/constraints/_checks.py).

Every failure is a ModelError naming the constraint and which of its functions failed;
accepted values come back exactly (float64, no copy when already float64).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pcbf_rt.constraints._checks import all_finite, call_array, call_scalar, first_bad_row
from pcbf_rt.errors import ModelError


def _raises(*_):
    raise KeyError("x")


def test_call_scalar_returns_a_float() -> None:
    assert call_scalar("h", "value", lambda a, b: a * b, 2.0, 3.0) == 6.0
    for value in (np.float64(0.25), np.array(0.25), 1):
        out = call_scalar("h", "value", lambda v=value: v)
        assert type(out) is float and out == float(value)


@pytest.mark.parametrize(("fn", "message"), [
    (_raises, "h: grad_t raised KeyError: 'x'"),
    (lambda: np.zeros(2), "h: grad_t must return a scalar, got shape (2,)"),
    (lambda: np.array([0.5]), "h: grad_t must return a scalar, got shape (1,)"),
    (lambda: "one", "h: grad_t must return a scalar, got shape None"),
    (lambda: math.nan, "h: grad_t returned a non-finite value nan"),
    (lambda: -math.inf, "h: grad_t returned a non-finite value -inf"),
])
def test_call_scalar_names_the_constraint_and_function(fn, message: str) -> None:
    with pytest.raises(ModelError) as err:
        call_scalar("h", "grad_t", fn)
    assert str(err.value) == message and err.value.constraint == "h"


def test_call_array_returns_float64_without_copying() -> None:
    a = np.array([1.0, 2.0])
    assert call_array("h", "grad_x", lambda: a, (2,)) is a
    out = call_array("h", "grad_x", lambda: [1, 2], (2,))
    assert out.dtype == np.float64 and out.tolist() == [1.0, 2.0]
    col = call_array("g", "g", lambda: np.ones((2, 1)), (2, 1))
    assert col.shape == (2, 1)
    scalar = call_array("h", "grad_k", lambda: 3.0, (1,))  # a scalar for shape (1,)
    assert scalar.shape == (1,) and scalar[0] == 3.0


@pytest.mark.parametrize(("fn", "shape", "message"), [
    (_raises, (2,), "h: grad_x raised KeyError: 'x'"),
    (lambda: np.zeros(3), (2,), "h: grad_x must return shape (2,), got (3,)"),
    (lambda: np.zeros((1, 2)), (2,), "h: grad_x must return shape (2,), got (1, 2)"),
    (lambda: np.zeros(2), (2, 1), "h: grad_x must return shape (2, 1), got (2,)"),
    (lambda: {"a": 1}, (2,), "h: grad_x must return a float array of shape (2,), got dict"),
    (lambda: [1.0, "b"], (2,), "h: grad_x must return a float array of shape (2,), got list"),
    (lambda: [1.0, math.inf], (2,), "h: grad_x returned non-finite values [1.0, inf]"),
])
def test_call_array_names_the_constraint_and_function(fn, shape, message: str) -> None:
    with pytest.raises(ModelError) as err:
        call_array("h", "grad_x", fn, shape)
    assert str(err.value) == message


def test_all_finite_is_exact_even_when_the_square_sum_overflows() -> None:
    assert all_finite(np.array([1e200, -1e200]))  # vdot overflows; every entry is finite
    assert not all_finite(np.array([1.0, math.nan]))
    assert not all_finite(np.array([1e200, math.inf]))
    assert all_finite(np.zeros(0))


def test_first_bad_row_finds_what_no_solver_may_see() -> None:
    A = np.ones((5, 2))
    lo, hi = np.zeros(5), np.ones(5)
    assert first_bad_row(A, lo, hi) is None
    lo[:] = -math.inf
    hi[:] = math.inf
    assert first_bad_row(A, lo, hi) is None  # unbounded rows are allowed
    for i, (what, value) in enumerate((("A", math.nan), ("lo", math.inf), ("hi", -math.inf),
                                       ("lo", math.nan), ("A", math.inf))):
        B, L, H = A.copy(), lo.copy(), hi.copy()
        target = {"A": B[i], "lo": L[i:i + 1], "hi": H[i:i + 1]}[what]
        target[0] = value
        assert first_bad_row(B, L, H) == i, (what, value)
