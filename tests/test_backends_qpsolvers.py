"""The generic qpsolvers backend (pcbf_rt/backends/qpsolvers_.py).

Tested: an unknown solver name is refused listing the installed ones; the backend's name and
version; two-sided rows split into one-sided ones and infinite sides dropped, so each solver
reaches the exact minimiser (tests/reference_qp.py) of a QP with a two-sided row, one-sided
rows and a row free on both sides; being stateless, an in-place change is seen; an
infeasible QP maps to INFEASIBLE; the shared tolerance maps onto each solver's option names.
"""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
from reference_qp import solve_reference

from pcbf_rt.backends import QpStatus, SolverOptions
from pcbf_rt.backends.qpsolvers_ import QpsolversBackend, _tolerances
from pcbf_rt.compiler import QpData
from pcbf_rt.errors import BackendError

# quadprog is an exact active-set method (rounding only, 1e-16 measured); clarabel, osqp
# (polished), piqp and proxqp are asked for eps = 1e-9 and land within 2e-10 of the minimiser
# here (proxqp 8e-11 measured).
SOLVERS = [("quadprog", 1e-12), ("clarabel", 1e-9), ("osqp", 1e-9), ("piqp", 1e-8),
           ("proxqp", 1e-9)]


def _qp() -> QpData:
    """Rows z0 ≤ 0.5, −1 ≤ z0 + z1 ≤ 1.5, −z0 + z1 ≥ −2 and a row free on both sides."""
    qp = QpData(np.array([[4.0, 1.0], [1.0, 2.0]]), np.ones((4, 2), bool))
    qp.q[:] = [-1.0, -6.0]
    qp.A[:] = [[1.0, 0.0], [1.0, 1.0], [-1.0, 1.0], [3.0, -1.0]]
    qp.lo[:] = [-np.inf, -1.0, -2.0, -np.inf]
    qp.hi[:] = [0.5, 1.5, np.inf, np.inf]
    return qp


def test_an_unknown_solver_is_refused_listing_the_installed_ones() -> None:
    with pytest.raises(BackendError) as info:
        QpsolversBackend("gurobi_not_here")
    installed = ", ".join(sorted(qpsolvers.available_solvers))
    assert str(info.value) == (f"qpsolvers solver 'gurobi_not_here' is not available; "
                               f"installed: {installed}")


def test_name_and_version() -> None:
    be = QpsolversBackend("quadprog", SolverOptions(eps=1e-7))
    assert be.name == "qpsolvers:quadprog" and be.solver_name == "quadprog"
    assert be.options.eps == 1e-7
    assert be.version() == f"qpsolvers {qpsolvers.__version__}"


@pytest.mark.parametrize(("solver", "tol"), SOLVERS)
def test_each_solver_reaches_the_exact_minimiser_and_sees_changes(solver: str,
                                                                  tol: float) -> None:
    qp = _qp()
    be = QpsolversBackend(solver)
    be.setup(qp)
    assert be.solve() is QpStatus.SOLVED and be.error == ""
    np.testing.assert_allclose(be.z, [-0.875, 2.375], rtol=0, atol=tol)
    qp.lo[1] = 1.2  # the two-sided row's lower side, now above the unconstrained optimum
    qp.hi[1] = 1.3
    qp.q[:] = [10.0, 10.0]  # pushes z down: the lower side becomes the active one
    ref = solve_reference(qp.P, qp.q, qp.A, qp.lo, qp.hi)
    assert ref is not None and abs(ref.sum() - 1.2) <= 1e-15
    assert be.solve() is QpStatus.SOLVED
    np.testing.assert_allclose(be.z, ref, rtol=0, atol=tol)


@pytest.mark.parametrize("solver", ["quadprog", "clarabel"])
def test_an_infeasible_qp_maps_to_infeasible(solver: str) -> None:
    qp = QpData(2.0 * np.eye(1), np.ones((1, 1), bool))
    qp.A[:] = [[1.0]]
    qp.lo[:], qp.hi[:] = [1.0], [-1.0]  # 1 ≤ u ≤ −1
    be = QpsolversBackend(solver)
    be.setup(qp)
    assert be.solve() is QpStatus.INFEASIBLE
    assert be.error == f"qpsolvers:{solver} returned status infeasible"


def test_the_shared_tolerance_maps_onto_each_solvers_names() -> None:
    assert _tolerances("osqp", 1e-7) == {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True}
    assert _tolerances("piqp", 1e-7) == {"eps_abs": 1e-7, "eps_rel": 1e-12}
    clarabel = _tolerances("clarabel", 1e-6)
    assert clarabel["tol_feas"] == 1e-6
    assert clarabel["tol_gap_abs"] == clarabel["tol_gap_rel"] == pytest.approx(1e-9, rel=1e-12)
    assert _tolerances("quadprog", 1e-7) == {}  # exact solvers take no tolerance
