"""The OSQP backend (pcbf_rt/backends/osqp_.py) on a small strictly convex QP.

Tested: loose ADMM followed by polishing reaches the exact minimiser (tests/reference_qp.py);
an in-place update of q, A's values and the bounds is seen by the warm solve; a value written
outside A's fixed pattern is an error naming it; infeasible and unbounded QPs map to
INFEASIBLE and ERROR, and the solve after a failure is right again; a row whose bounds cross
is refused at setup; OSQP's text stays off stdout unless ``quiet=False``.

The QP: min ½zᵀPz + qᵀz, P = [[4, 1], [1, 2]], rows z0 ≤ 0.5, −1 ≤ z0 + z1 ≤ 1.5 and
−z0 + z1 ≥ −2 (minimiser (−0.875, 2.375)); after the update two other rows are active.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from reference_qp import solve_reference
from small_qps import infeasible, strictly_convex, unbounded

from pcbf_rt.backends import QpStatus, SolverOptions
from pcbf_rt.backends.osqp_ import OsqpBackend
from pcbf_rt.compiler import QpData
from pcbf_rt.errors import SolverError

# Polishing solves the KKT system of the detected active set directly: the answer is exact
# up to rounding (0 measured on this QP) although ADMM stops at 1e-3; 1e-9 would still fail
# an unpolished ADMM answer, which is off by about eps_abs.
POLISHED = 1e-9


def test_polishing_reaches_the_exact_minimiser() -> None:
    qp = strictly_convex()
    be = OsqpBackend()
    be.setup(qp)
    assert be.solve() is QpStatus.SOLVED and be.error == ""
    np.testing.assert_allclose(be.z, [-0.875, 2.375], rtol=0, atol=POLISHED)
    assert be.iterations > 0


def test_an_in_place_update_is_seen_by_the_warm_solve() -> None:
    qp = strictly_convex()
    be = OsqpBackend()
    be.setup(qp)
    assert be.solve() is QpStatus.SOLVED
    qp.q[:] = [-8.0, 1.0]
    qp.A[2, :] = [-2.0, 1.0]  # new values inside the fixed pattern
    qp.lo[2] = -1.5
    assert be.solve() is QpStatus.SOLVED
    ref = solve_reference(qp.P, qp.q, qp.A, qp.lo, qp.hi)
    np.testing.assert_allclose(be.z, ref, rtol=0, atol=POLISHED)
    np.testing.assert_allclose(be.z, [0.5, -0.5], rtol=0, atol=POLISHED)


def test_a_value_outside_the_fixed_pattern_is_an_error_naming_it() -> None:
    qp = strictly_convex()
    be = OsqpBackend()
    be.setup(qp)
    qp.A[0, 1] = 1.0  # row 0's pattern is column 0 only
    assert be.solve() is QpStatus.ERROR
    assert be.error.startswith("ProblemError: row 0 wrote outside its declared pattern at "
                               "row 0, column 1"), be.error


def test_infeasible_maps_to_infeasible_and_the_next_solve_recovers() -> None:
    qp = infeasible()
    be = OsqpBackend(SolverOptions(max_iter=200))
    be.setup(qp)
    assert be.solve() is QpStatus.INFEASIBLE
    assert be.error == "osqp returned status infeasible"
    qp.lo[0], qp.hi[1] = -1.0, 1.0
    assert be.solve() is QpStatus.SOLVED
    assert abs(be.z[0] - 0.3) <= POLISHED


def test_an_unbounded_qp_is_an_error() -> None:
    """P singular and z1 free: the cost −z1 decreases without bound (dual infeasible)."""
    qp = unbounded()
    be = OsqpBackend(SolverOptions(max_iter=200))
    be.setup(qp)
    assert be.solve() is QpStatus.ERROR
    assert be.error == "osqp returned status error"


def test_crossed_bounds_are_refused_at_setup() -> None:
    qp = QpData(2.0 * np.eye(1), np.ones((1, 1), bool))
    qp.A[:] = [[1.0]]
    qp.lo[:], qp.hi[:] = [1.0], [-1.0]
    with pytest.raises(SolverError, match=r"^osqp: setup failed: "):
        OsqpBackend().setup(qp)


def test_a_cold_restart_gives_the_same_answer() -> None:
    qp = strictly_convex()
    be = OsqpBackend()
    be.setup(qp)
    assert be.solve() is QpStatus.SOLVED
    first = be.z.copy()
    be.reset_warm_start()
    assert be.solve() is QpStatus.SOLVED
    np.testing.assert_allclose(be.z, first, rtol=0, atol=POLISHED)


_QUIET_SCRIPT = """
import numpy as np
from pcbf_rt.backends import SolverOptions
from pcbf_rt.backends.osqp_ import OsqpBackend
from pcbf_rt.compiler import QpData
qp = QpData(2.0 * np.eye(1), np.ones((1, 1), bool))
qp.q[:] = [-0.6]
qp.A[:] = [[1.0]]
qp.lo[:], qp.hi[:] = -1.0, 1.0
for quiet in (True, False):
    be = OsqpBackend(SolverOptions(quiet=quiet))
    be.setup(qp)
    print(f"quiet={quiet}", flush=True)
    print(be.solve().value, flush=True)
"""


def test_osqps_text_stays_off_stdout_when_quiet() -> None:
    """An interior optimum: OSQP prints "Polishing not needed" on each polish attempt.

    Run in a child process: OSQP writes through the interpreter's stdout, which pytest's
    capture replaces, so only a process of its own shows what reaches descriptor 1.
    """
    run = subprocess.run([sys.executable, "-c", _QUIET_SCRIPT], capture_output=True,
                         text=True, timeout=120, check=True)
    quiet, loud = run.stdout.split("quiet=False\n")
    assert quiet == "quiet=True\nsolved\n"
    assert "Polishing not needed" in loud and loud.endswith("solved\n")
