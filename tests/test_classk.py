"""Class-K functions (pcbf_rt/classk.py): the linear default, user callables, and their checks.

The rows of a callable Problem are read from the compiled QP: the barrier row of ẋ = u,
h = 1 − x is −u ≥ −α(h) and the parameter row of ρ = k is k̇ ≥ −α_ρ(ρ), so their lower
bounds are −α(h) and −α_ρ(ρ) exactly (one evaluation, no arithmetic after it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pcbf_rt import InputPolytope, Linear, Problem, ProblemError, SafetyFilter, SmoothPiece
from pcbf_rt.classk import as_class_k
from pcbf_rt.constraints.param import ScalarParamConstraint


@pytest.mark.parametrize("gamma", [0.0, -1.0, math.nan, math.inf])
def test_linear_gain_must_be_finite_and_positive(gamma: float) -> None:
    with pytest.raises(ProblemError, match=f"gamma must be finite and > 0, got {gamma!r}"):
        Linear(gamma)


def test_linear_evaluates_gamma_times_y() -> None:
    a = Linear(2.5)
    assert a(0.4) == 2.5 * 0.4 and a(-1.0) == -2.5 and a(0.0) == 0.0


def test_as_class_k_turns_gains_into_linear_and_keeps_callables() -> None:
    assert as_class_k(3, "alpha") == Linear(3.0)
    assert isinstance(as_class_k(3, "alpha").gamma, float)
    lin = Linear(0.5)
    assert as_class_k(lin, "alpha") is lin

    def cubic(y: float) -> float:
        return y**3

    assert as_class_k(cubic, "alpha") is cubic


@pytest.mark.parametrize(("value", "message"), [
    (0, "alpha: gain must be finite and > 0, got 0"),
    (-2.0, "alpha: gain must be finite and > 0, got -2.0"),
    (math.inf, "alpha: gain must be finite and > 0, got inf"),
    (True, "alpha: expected a positive gain or a callable, got True"),
    ("2", "alpha: expected a positive gain or a callable, got '2'"),
    (None, "alpha: expected a positive gain or a callable, got None"),
])
def test_bad_class_k_values_name_what_and_the_value(value, message: str) -> None:
    with pytest.raises(ProblemError, match=f"^{message}$"):
        as_class_k(value, "alpha")


def _problem(alpha, alpha_rho) -> Problem:
    piece = SmoothPiece("h", lambda x, k, t: 1.0 - x[0], lambda x, k, t: np.array([-1.0]),
                        lambda x, k, t: np.zeros(1))
    rho = ScalarParamConstraint("k_pos", lambda k, t: k[0], lambda k, t: np.array([1.0]))
    return Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                   inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[piece],
                   rho=[rho], alpha=alpha, alpha_rho=alpha_rho, k0=[0.3])


def test_both_class_k_functions_shape_their_rows() -> None:
    flt = SafetyFilter(_problem(lambda y: y**3, lambda y: 4.0 * y * abs(y)), dt=0.01,
                       sample_exact=False)
    flt([0.5], [0.0], 0.0)
    start = flt.qp.row_of("model").start
    assert flt.qp.lo[start] == -(0.5**3)
    assert flt.qp.lo[start + 1] == -(4.0 * 0.3 * 0.3)


def test_only_linear_gains_are_bounded_by_dt() -> None:
    """γ·dt ≤ 1 is checked for Linear gains; a callable α has no gain to check."""
    with pytest.raises(ProblemError, match=r"alpha = 200.* γ·dt = 2 > 1"):
        SafetyFilter(_problem(200.0, 1.0), dt=0.01)
    with pytest.raises(ProblemError, match=r"alpha_rho = 150"):
        SafetyFilter(_problem(1.0, 150.0), dt=0.01)
    p = _problem(lambda y: 200.0 * y, 1.0)
    assert p.gains() == (("alpha_rho", 1.0),)
    SafetyFilter(p, dt=0.01)  # compiles
