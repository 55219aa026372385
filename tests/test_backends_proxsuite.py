"""The ProxSuite backend (pcbf_rt/backends/proxsuite_.py) on a small strictly convex QP.

Tested: the minimiser (tests/reference_qp.py) to the solver's tolerance; an in-place update
of q, A and the bounds is seen by the warm solve; the settings the backend chose (duality-gap
check, bounded iterations, warm start from the previous result); an infeasible QP is not
"solved" and the solve after it starts cold and is right; an unbounded QP is an error.

The QP: min ½zᵀPz + qᵀz, P = [[4, 1], [1, 2]], rows z0 ≤ 0.5, −1 ≤ z0 + z1 ≤ 1.5 and
−z0 + z1 ≥ −2 (minimiser (−0.875, 2.375)); after the update two other rows are active.
"""

from __future__ import annotations

import numpy as np
import proxsuite
import pytest
from reference_qp import solve_reference
from small_qps import infeasible, strictly_convex, unbounded, update

from pcbf_rt.backends import QpStatus, SolverOptions
from pcbf_rt.backends.proxsuite_ import ProxsuiteBackend

# ProxQP stops when residuals and the duality gap are below eps = 1e-9 (absolute); with
# P's condition number ≈ 2.6 the error in z is of that order (2e-10 measured): 1e-8.
TOL = 1e-8


def test_the_minimiser_to_the_solvers_tolerance() -> None:
    be = ProxsuiteBackend()
    be.setup(strictly_convex())
    assert be.solve() is QpStatus.SOLVED and be.error == ""
    np.testing.assert_allclose(be.z, [-0.875, 2.375], rtol=0, atol=TOL)


def test_an_in_place_update_is_seen_by_the_warm_solve() -> None:
    qp = strictly_convex()
    be = ProxsuiteBackend()
    be.setup(qp)
    assert be.solve() is QpStatus.SOLVED
    update(qp)
    assert be.solve() is QpStatus.SOLVED
    ref = solve_reference(qp.P, qp.q, qp.A, qp.lo, qp.hi)
    np.testing.assert_allclose(be.z, ref, rtol=0, atol=TOL)
    np.testing.assert_allclose(be.z, [0.5, -0.5], rtol=0, atol=TOL)


@pytest.mark.parametrize(("max_iter", "expected"), [(4000, 300), (50, 50)])
def test_settings_check_the_gap_and_bound_the_iterations(max_iter: int, expected: int) -> None:
    be = ProxsuiteBackend(SolverOptions(eps=1e-7, max_iter=max_iter))
    be.setup(strictly_convex())
    s = be._solver.settings
    assert s.max_iter == expected  # at most 300 whatever the shared budget
    assert s.check_duality_gap and s.eps_duality_gap_abs == 1e-7 and s.eps_abs == 1e-7
    assert s.eps_rel == 0.0 and not s.verbose
    assert s.initial_guess == proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT


def test_an_infeasible_qp_is_not_solved_and_the_next_solve_starts_cold() -> None:
    qp = infeasible()
    be = ProxsuiteBackend(SolverOptions(max_iter=100))
    be.setup(qp)
    status = be.solve()
    # ProxQP may prove infeasibility or run out of iterations; it must never say solved
    assert status in (QpStatus.INFEASIBLE, QpStatus.MAX_ITER)
    assert be.error == f"proxsuite returned status {status.value}"
    assert be._cold  # the failed iterate is never a warm start
    qp.lo[0], qp.hi[1] = -1.0, 1.0
    assert be.solve() is QpStatus.SOLVED
    assert abs(be.z[0] - 0.3) <= TOL
    assert not be._cold


def test_an_unbounded_qp_is_an_error() -> None:
    """P singular and z1 free: the cost −z1 decreases without bound (dual infeasible)."""
    qp = unbounded()
    be = ProxsuiteBackend(SolverOptions(max_iter=200))
    be.setup(qp)
    assert be.solve() is QpStatus.ERROR
    assert be.error == "proxsuite returned status error"
