"""The PIQP backend (pcbf_rt/backends/piqp_.py) on a small strictly convex QP.

Tested: the minimiser (tests/reference_qp.py) to the solver's tolerance; an in-place update
of q, A (copied into PIQP's Fortran buffer) and the bounds is seen by the next solve; the
settings the backend chose; a row unbounded on both sides is accepted and PIQP's notice about
it stays off stdout/stderr unless ``quiet=False``; infeasible and unbounded QPs map to
INFEASIBLE and ERROR.

The QP: min ½zᵀPz + qᵀz, P = [[4, 1], [1, 2]], rows z0 ≤ 0.5, −1 ≤ z0 + z1 ≤ 1.5 and
−z0 + z1 ≥ −2 (minimiser (−0.875, 2.375)); after the update two other rows are active.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference_qp import solve_reference
from small_qps import infeasible, strictly_convex, unbounded, update

from pcbf_rt.backends import QpStatus, SolverOptions
from pcbf_rt.backends.piqp_ import PiqpBackend
from pcbf_rt.compiler import QpData

# An interior point stops short of active bounds by about the duality gap, which the backend
# drives to 1e-3·eps = 1e-12 (1.2e-12 measured in z): 1e-9.
TOL = 1e-9


def test_the_minimiser_to_the_solvers_tolerance() -> None:
    be = PiqpBackend()
    be.setup(strictly_convex())
    assert be.solve() is QpStatus.SOLVED and be.error == ""
    np.testing.assert_allclose(be.z, [-0.875, 2.375], rtol=0, atol=TOL)
    assert be.iterations > 0


def test_an_in_place_update_is_seen_by_the_next_solve() -> None:
    qp = strictly_convex()
    be = PiqpBackend()
    be.setup(qp)
    assert be.solve() is QpStatus.SOLVED
    update(qp)
    assert be.solve() is QpStatus.SOLVED
    assert np.array_equal(be._G, qp.A) and be._G.flags.f_contiguous
    ref = solve_reference(qp.P, qp.q, qp.A, qp.lo, qp.hi)
    np.testing.assert_allclose(be.z, ref, rtol=0, atol=TOL)


@pytest.mark.parametrize(("max_iter", "expected"), [(4000, 250), (30, 30)])
def test_settings_bound_the_iterations_and_tighten_the_gap(max_iter: int, expected: int) -> None:
    be = PiqpBackend(SolverOptions(eps=1e-7, max_iter=max_iter))
    be.setup(strictly_convex())
    s = be._solver.settings
    assert s.max_iter == expected  # at most 250 whatever the shared budget
    assert s.eps_abs == 1e-7 and s.check_duality_gap
    assert s.eps_duality_gap_abs == pytest.approx(1e-10, rel=1e-12)  # 1e-3·eps
    assert not s.verbose


@pytest.mark.parametrize("quiet", [True, False])
def test_a_row_free_on_both_sides_is_accepted_and_its_notice_silenced(
        quiet: bool, capfd: pytest.CaptureFixture[str]) -> None:
    qp = QpData(2.0 * np.eye(1), np.ones((2, 1), bool))
    qp.q[:] = [-0.6]  # min (u − 0.3)²
    qp.A[:] = [[1.0], [1.0]]
    qp.lo[:] = [-1.0, -np.inf]
    qp.hi[:] = [1.0, np.inf]  # row 1: an inactive min-piece
    be = PiqpBackend(SolverOptions(quiet=quiet))
    be.setup(qp)
    capfd.readouterr()
    assert be.solve() is QpStatus.SOLVED
    assert abs(be.z[0] - 0.3) <= TOL
    cap = capfd.readouterr()
    text = cap.out + cap.err
    assert ("infinity" in text) is not quiet, text


def test_an_infeasible_qp_maps_to_infeasible_and_the_next_solve_recovers() -> None:
    qp = infeasible()
    be = PiqpBackend()
    be.setup(qp)
    assert be.solve() is QpStatus.INFEASIBLE
    assert be.error == "piqp returned status infeasible"
    qp.lo[0], qp.hi[1] = -1.0, 1.0
    assert be.solve() is QpStatus.SOLVED and abs(be.z[0] - 0.3) <= TOL


def test_an_unbounded_qp_is_an_error() -> None:
    """P singular and z1 free: the cost −z1 decreases without bound (dual infeasible)."""
    qp = unbounded()
    be = PiqpBackend(SolverOptions(max_iter=200))
    be.setup(qp)
    assert be.solve() is QpStatus.ERROR
    assert be.error == "piqp returned status error"
