"""DAQP's C API through ctypes (pcbf_rt/backends/daqp_c.py), driven directly.

Tested: the mirrored settings struct reads DAQP's defaults field for field as ``daqp.Model``
reports them (a layout check independent of the module's own); a workspace solves into the
caller's buffer without copying, reports the objective and iterations, and sees in-place
changes of every buffer; the answer is ``daqp.solve``'s up to rounding; exit flags for an
infeasible problem and an exhausted iteration budget; ``rows_hold`` against NumPy's test; a
non-convex Hessian is refused at setup.
"""

from __future__ import annotations

from importlib.metadata import version

import daqp
import numpy as np
import pytest

from pcbf_rt.backends import daqp_c

pytestmark = pytest.mark.skipif(not daqp_c.available(),
                                reason=f"no mirrored layout for daqp {version('daqp')}")


def _workspace(H: np.ndarray, f: np.ndarray, A: np.ndarray, hi: np.ndarray, lo: np.ndarray,
               z: np.ndarray, iter_limit: int = 100) -> daqp_c.DaqpWorkspace:
    return daqp_c.DaqpWorkspace(H, f, A, hi, lo, z, iter_limit=iter_limit, primal_tol=1e-8,
                                time_limit=0.0)


def _problem() -> tuple[np.ndarray, ...]:
    """min ½zᵀHz + fᵀz, H = [[4, 1], [1, 2]], f = (−1, −6); z0 ≤ 0.5, −1 ≤ z0 + z1 ≤ 1.5."""
    H = np.array([[4.0, 1.0], [1.0, 2.0]])
    f = np.array([-1.0, -6.0])
    A = np.array([[1.0, 0.0], [1.0, 1.0]])
    lo = np.array([-np.inf, -1.0])
    hi = np.array([0.5, 1.5])
    return H, f, A, hi, lo


def test_the_mirrored_settings_read_daqps_defaults_field_for_field() -> None:
    settings = daqp_c.Settings()
    daqp_c._LIBS[0].daqp_default_settings(settings)
    model = daqp.Model().settings
    mirrored = {name: getattr(settings, name) for name, _ in daqp_c.Settings._fields_}
    assert mirrored == model
    assert version("daqp") in daqp_c.SUPPORTED


def test_a_solve_writes_into_the_callers_buffer_and_matches_daqp_solve() -> None:
    H, f, A, hi, lo = _problem()
    z = np.zeros(2)
    ws = _workspace(H, f, A, hi, lo, z)
    address = z.ctypes.data
    assert ws.solve() == 1
    assert ws.z is z and z.ctypes.data == address  # written in place, no copy
    x, fval, flag, _ = daqp.solve(H, f, A, hi, lo, np.zeros(2, dtype=np.int32))
    # daqp.solve sets up with its own defaults (primal_tol 1e-6): the same working set, so
    # the same answer up to rounding (last-bit differences seen)
    assert flag == 1
    np.testing.assert_allclose(z, x, rtol=0, atol=1e-12)
    assert ws.fval == pytest.approx(fval, abs=1e-12)
    assert ws.fval == pytest.approx(0.5 * z @ H @ z + f @ z, abs=1e-14)  # ½zᵀHz + fᵀz
    assert ws.iterations >= 1
    ws.close()


def test_in_place_changes_of_every_buffer_are_seen() -> None:
    H, f, A, hi, lo = _problem()
    z = np.zeros(2)
    ws = _workspace(H, f, A, hi, lo, z)
    assert ws.solve() == 1
    np.testing.assert_allclose(z, [-0.875, 2.375], rtol=0, atol=1e-12)  # rounding only
    f[:] = [-8.0, 1.0]
    A[1, :] = [-2.0, 1.0]
    lo[1], hi[1] = -1.5, np.inf
    assert ws.solve() == 1
    want, *_ = daqp.solve(H, f, A, hi, lo, np.zeros(2, dtype=np.int32))
    np.testing.assert_allclose(z, [0.5, -0.5], rtol=0, atol=1e-12)
    np.testing.assert_allclose(z, want, rtol=0, atol=1e-12)  # warm vs cold: rounding only
    ws.close()


def test_exit_flags_for_infeasibility_and_the_iteration_budget() -> None:
    H, f, A, hi, lo = _problem()
    z = np.zeros(2)
    ws = _workspace(H, f, A, hi, lo, z)
    lo[0] = 1.0  # 1 ≤ z0 ≤ 0.5
    assert ws.solve() == -1
    ws.close()
    H, f, A, hi, lo = _problem()
    short = _workspace(H, f, A, hi, lo, np.zeros(2), iter_limit=1)
    assert short.solve() == -4  # DAQP_EXIT_ITERLIMIT: one row to add takes more than one
    short.close()


def test_rows_hold_agrees_with_numpy() -> None:
    H, f, A, hi, lo = _problem()
    z = np.zeros(2)
    ws = _workspace(H, f, A, hi, lo, z)
    assert ws.solve() == 1
    assert ws.rows_hold(1e-12)
    z[:] = [0.5 + 1e-3, 0.0]  # row 0 broken by 1e-3
    for tol in (1e-4, 2e-3, 1e-4):  # the tolerance is cached: it must follow changes
        numpy_says = bool(np.all((lo - tol <= A @ z) & (A @ z <= hi + tol)))
        assert ws.rows_hold(tol) is numpy_says is (tol > 1e-3)
    ws.close()


def test_a_non_convex_hessian_is_refused_at_setup() -> None:
    _, f, A, hi, lo = _problem()
    with pytest.raises(RuntimeError, match=r"^daqp setup returned exit flag -5$"):
        _workspace(np.diag([1.0, -1.0]), f, A, hi, lo, np.zeros(2))

