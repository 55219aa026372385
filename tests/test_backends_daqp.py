"""The DAQP backend (pcbf_rt/backends/daqp_.py) on a small strictly convex QP.

Tested: both paths (DAQP's C API and ``daqp.Model``) reach the exact minimiser
(tests/reference_qp.py) and agree bit for bit; an in-place update of q, A and the bounds is
seen by the warm-started solve; an infeasible QP maps to INFEASIBLE and the next solve sets
DAQP up again; an unbounded and a non-convex QP; the solution buffer given at setup; the row
tolerance and the version.

The QP: min ½zᵀPz + qᵀz, P = [[4, 1], [1, 2]], rows z0 ≤ 0.5 (a variable bound),
−1 ≤ z0 + z1 ≤ 1.5 (two-sided) and −z0 + z1 ≥ −2, whose minimiser (−0.875, 2.375) has the
two-sided row active at its upper bound; after the update two other rows are active.
"""

from __future__ import annotations

from importlib.metadata import version

import numpy as np
import pytest
from reference_qp import solve_reference
from small_qps import infeasible, strictly_convex, unbounded, update

from pcbf_rt.backends import QpStatus, SolverOptions
from pcbf_rt.backends.daqp_ import PRIMAL_TOL, DaqpBackend
from pcbf_rt.compiler import QpData
from pcbf_rt.errors import SolverError

# An active-set solve factorises the 2x2 (or 3x3) KKT system of its working set: the answer
# carries rounding only (4e-16 measured); 1e-12 leaves room for another BLAS.
EXACT = 1e-12
PATHS = pytest.mark.parametrize("direct", [True, False], ids=["c-api", "model"])


def _reference(qp: QpData) -> np.ndarray:
    z = solve_reference(qp.P, qp.q, qp.A, qp.lo, qp.hi)
    assert z is not None
    return z


@PATHS
def test_both_paths_reach_the_exact_minimiser_and_agree_bit_for_bit(direct: bool) -> None:
    qp = strictly_convex()
    be = DaqpBackend(direct=direct)
    be.setup(qp)
    assert be.direct is direct
    assert be.solve() is QpStatus.SOLVED and be.error == ""
    np.testing.assert_allclose(be.z, [-0.875, 2.375], rtol=0, atol=EXACT)
    assert be.iterations >= 1  # the active row had to be added to the empty working set
    other = DaqpBackend(direct=not direct)
    other.setup(strictly_convex())
    assert other.solve() is QpStatus.SOLVED
    assert np.array_equal(be.z, other.z)  # the same C code on the same data


@PATHS
def test_an_in_place_update_is_seen_by_the_warm_solve(direct: bool) -> None:
    qp = strictly_convex()
    be = DaqpBackend(direct=direct)
    be.setup(qp)
    assert be.solve() is QpStatus.SOLVED
    update(qp)
    assert be.solve() is QpStatus.SOLVED
    ref = _reference(qp)
    np.testing.assert_allclose(be.z, ref, rtol=0, atol=EXACT)
    np.testing.assert_allclose(qp.A @ be.z, [0.5, 0.0, -1.5], rtol=0, atol=EXACT)
    cold = DaqpBackend(direct=direct)
    cold.setup(qp)
    assert cold.solve() is QpStatus.SOLVED
    np.testing.assert_allclose(be.z, cold.z, rtol=0, atol=EXACT)  # warm = cold answer


@PATHS
def test_an_infeasible_qp_maps_to_infeasible_and_the_next_solve_starts_again(
        direct: bool) -> None:
    qp = infeasible()
    be = DaqpBackend(direct=direct)
    be.setup(qp)
    assert be.solve() is QpStatus.INFEASIBLE
    assert be.error == "daqp returned status infeasible"
    qp.lo[0], qp.hi[1] = -1.0, 1.0
    assert be.solve() is QpStatus.SOLVED and be.error == ""
    assert be.direct is direct  # set up again on the same path
    assert abs(be.z[0] - 0.3) <= EXACT


def test_a_row_whose_bounds_cross_is_refused_at_setup() -> None:
    qp = QpData(2.0 * np.eye(1), np.ones((1, 1), bool))
    qp.A[:] = [[1.0]]
    qp.lo[:], qp.hi[:] = [1.0], [-1.0]
    with pytest.raises(SolverError, match=r"^daqp: setup failed: RuntimeError: daqp setup "
                                          r"returned exit flag -1$"):
        DaqpBackend().setup(qp)


def test_a_non_convex_hessian_is_refused_at_setup() -> None:
    qp = QpData(np.diag([1.0, -1.0]), np.eye(2, dtype=bool))
    qp.A[:] = np.eye(2)
    qp.lo[:], qp.hi[:] = -1.0, 1.0
    with pytest.raises(SolverError, match=r"^daqp: setup failed: .*exit flag -5$"):
        DaqpBackend().setup(qp)


def test_an_unbounded_qp_is_an_error() -> None:
    """P singular and z1 free: the cost −z1 decreases without bound."""
    qp = unbounded()
    be = DaqpBackend(SolverOptions(max_iter=200))
    be.setup(qp)
    assert be.solve() is QpStatus.ERROR
    assert be.error == "daqp returned status error"


@PATHS
def test_solutions_land_in_the_buffer_given_at_setup(direct: bool) -> None:
    qp = strictly_convex()
    out = np.full(2, np.nan)
    be = DaqpBackend(direct=direct)
    be.setup(qp, out=out)
    assert be.z is out
    assert be.solve() is QpStatus.SOLVED
    np.testing.assert_allclose(out, [-0.875, 2.375], rtol=0, atol=EXACT)
    with pytest.raises(SolverError, match=r"^daqp: the solution buffer must be 2 contiguous "
                                          r"float64$"):
        DaqpBackend(direct=direct).setup(strictly_convex(), out=np.zeros(3))


@PATHS
def test_a_dropped_warm_start_gives_the_same_answer(direct: bool) -> None:
    qp = strictly_convex()
    be = DaqpBackend(direct=direct)
    be.setup(qp)
    assert be.solve() is QpStatus.SOLVED
    first = be.z.copy()
    be.reset_warm_start()
    assert be.solve() is QpStatus.SOLVED
    assert np.array_equal(be.z, first)  # a cold start from the same data: the same factors


def test_row_tolerance_is_daqps_primal_tolerance_or_eps() -> None:
    assert DaqpBackend().row_tol == PRIMAL_TOL == 1e-8
    assert DaqpBackend(SolverOptions(eps=1e-6)).row_tol == 1e-6


def test_version_is_the_installed_daqp() -> None:
    assert DaqpBackend.version() == version("daqp")
