"""The exact reference QP solver (tests/reference_qp.py) is exact, and agrees with scipy.

Exactness is checked on QPs whose minimiser is a known rational (thirds, fifths, a bound of
0.1): the fractions must be equal, and the float answer must be that rational correctly
rounded to float64 — both with no tolerance. Agreement with an independent solver
(scipy's SLSQP) on random QPs is to 1e-6, SLSQP's own accuracy at ``ftol=1e-12`` on these
well-conditioned 3-variable problems.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from reference_qp import solve_reference, solve_reference_exact, solve_reference_near
from scipy.optimize import minimize

INF = np.inf


def test_unconstrained_minimiser_is_exact() -> None:
    # min ½·3‖z‖² − (1, 2)·z: z = (1/3, 2/3), not representable in binary
    P, q = 3.0 * np.eye(2), np.array([-1.0, -2.0])
    A, lo, hi = np.array([[1.0, 0.0]]), np.array([-10.0]), np.array([10.0])
    assert solve_reference_exact(P, q, A, lo, hi) == [Fraction(1, 3), Fraction(2, 3)]
    assert solve_reference(P, q, A, lo, hi).tolist() == [1 / 3, 2 / 3]


def test_projection_onto_an_active_row_is_exact() -> None:
    # min ‖z − (1, 1)‖² s.t. z0 + 2 z1 ≤ 1: z = (1, 1) − (2/5)(1, 2) = (3/5, 1/5)
    P, q = 2.0 * np.eye(2), np.array([-2.0, -2.0])
    A, lo, hi = np.array([[1.0, 2.0]]), np.array([-INF]), np.array([1.0])
    assert solve_reference_exact(P, q, A, lo, hi) == [Fraction(3, 5), Fraction(1, 5)]
    z = solve_reference(P, q, A, lo, hi)
    assert z.tolist() == [float(Fraction(3, 5)), float(Fraction(1, 5))]


def test_a_non_dyadic_bound_is_taken_at_its_float_value_exactly() -> None:
    # min ‖z‖² s.t. z0 − z1 ≥ 0.1 (the float 0.1 = b, a dyadic rational): z = (b/2, −b/2)
    b = Fraction(0.1)
    P, q = 2.0 * np.eye(2), np.zeros(2)
    A, lo, hi = np.array([[1.0, -1.0]]), np.array([0.1]), np.array([INF])
    assert solve_reference_exact(P, q, A, lo, hi) == [b / 2, -b / 2]


def test_infeasible_qp_has_no_minimiser() -> None:
    P, q = np.eye(1), np.zeros(1)
    A = np.array([[1.0], [1.0]])
    assert solve_reference(P, q, A, np.array([1.0, -INF]), np.array([INF, -1.0])) is None


def _random_qp(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    M = rng.normal(size=(3, 3))
    P = M @ M.T + 0.5 * np.eye(3)
    q = rng.normal(size=3)
    A = rng.normal(size=(5, 3))
    lo = np.where(rng.random(5) < 0.7, -rng.random(5), -INF)
    hi = np.where(rng.random(5) < 0.5, rng.random(5), INF)
    return P, q, A, lo, hi


@pytest.mark.parametrize("seed", range(8))
def test_random_qps_agree_with_scipy(seed: int) -> None:
    P, q, A, lo, hi = _random_qp(np.random.default_rng(seed))  # z = 0 is always feasible
    z = solve_reference(P, q, A, lo, hi)
    assert z is not None
    cons = [{"type": "ineq", "fun": lambda v, i=i: A[i] @ v - lo[i]}
            for i in range(5) if np.isfinite(lo[i])]
    cons += [{"type": "ineq", "fun": lambda v, i=i: hi[i] - A[i] @ v}
             for i in range(5) if np.isfinite(hi[i])]
    ref = minimize(lambda v: 0.5 * v @ P @ v + q @ v, np.zeros(3), jac=lambda v: P @ v + q,
                   constraints=cons, method="SLSQP", options={"ftol": 1e-12, "maxiter": 500})
    assert ref.success
    assert np.abs(z - ref.x).max() <= 1e-6
    # a guess far from the answer only reorders the search: the same exact point
    assert solve_reference_near(P, q, A, lo, hi, np.full(3, 50.0)).tolist() == z.tolist()
