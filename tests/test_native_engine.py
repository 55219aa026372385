"""The native engine's binding (pcbf_rt/native/engine.py): why a filter cannot run natively,
the pointer table and parameters handed to the runtime's init in the order ``csrc/step.c``
reads them, the error texts of a failed solve, and the handle's lifetime.

Filters are the ACC and leash models other tests build natively (their shared objects come
from the cache). Two tests inject faults, and say so: a cleared handle on DAQP's C functions,
and a non-contiguous QP buffer.
"""

from __future__ import annotations

import ctypes
import re
import time
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt import SafetyFilter
from pcbf_rt.backends import daqp_c
from pcbf_rt.backends.base import QpStatus
from pcbf_rt.backends.daqp_ import PRIMAL_TOL
from pcbf_rt.bench import problems
from pcbf_rt.models import acc
from pcbf_rt.native import engine
from pcbf_rt.native import results as R
from pcbf_rt.native.build import BuildError
from pcbf_rt.native.codegen import MODEL_FUNCTIONS, runtime_dir

CSRC = runtime_dir()


def _enum(path: Path, first: str) -> dict[str, int]:
    """The members of the C enum of ``path`` whose first member is ``first``, by value."""
    text = re.sub(r"/\*.*?\*/", "", path.read_text(encoding="utf-8"), flags=re.S)
    body = re.search(r"enum\s*\{\s*(" + first + r"\b[^}]*)\}", text)
    assert body is not None, first
    names = [item.split("=")[0].strip() for item in body.group(1).split(",") if item.strip()]
    return {name: i for i, name in enumerate(names)}


def _acc(**kw: object) -> SafetyFilter:
    flt = SafetyFilter(acc.make_model(acc.SCENARIOS["sudden_stop"].leader), dt=0.01, **kw)
    return flt


def _native_acc(**kw: object) -> SafetyFilter:
    flt = _acc(engine="native", **kw)
    assert flt._native is not None, flt.engine
    return flt


def _address(obj: object) -> int:
    value = ctypes.cast(obj, ctypes.c_void_p).value
    assert value is not None
    return value


def test_the_error_kinds_and_qp_statuses_are_the_headers_codes() -> None:
    """error_text and the records decode the C step's codes by these values."""
    header = CSRC / "pcbf.h"
    assert _enum(header, "ERR_NONE") == {"ERR_NONE": engine.ERR_NONE,
                                         "ERR_STATUS": engine.ERR_STATUS,
                                         "ERR_NONFINITE": engine.ERR_NONFINITE,
                                         "ERR_ROW": engine.ERR_ROW,
                                         "ERR_SETUP": engine.ERR_SETUP}
    qp = _enum(header, "QP_SOLVED")
    assert list(qp) == [f"QP_{s.name}" for s in engine.QP_STATUSES]
    assert set(engine.QP_STATUSES) == set(QpStatus)
    out = _enum(header, "OUT_QP_STATUS")
    assert out["OUT_SIZE"] == R.SIZE
    for name in ("ERR_KIND", "ERR_ROW", "ERR_VALUE", "ERR_FLAG", "STEP_NS", "SOLVE_TIME"):
        assert out[f"OUT_{name}"] == getattr(R, name), name


def test_unsupported_names_why_and_attach_refuses_with_that_reason() -> None:
    """A symbolic model on DAQP runs natively; another backend does not, and attach raises
    the same one-line reason before building anything."""
    assert engine.unsupported(_acc(engine="python")) is None
    other = _acc(backend="osqp", engine="python")
    why = engine.unsupported(other)
    assert why == "backend osqp (the native engine drives DAQP)"
    with pytest.raises(BuildError) as err:
        engine.attach(other, time.perf_counter)
    assert str(err.value) == why


def test_every_daqp_function_the_engine_passes_is_in_daqps_c_interface() -> None:
    assert daqp_c._LIBS is not None
    lib = daqp_c._LIBS[1]
    assert len(set(engine._DAQP_FUNCTIONS)) == len(engine._DAQP_FUNCTIONS) == 8
    for name in engine._DAQP_FUNCTIONS:
        assert _address(getattr(lib, name)), name


def test_the_pointer_table_is_in_the_order_the_runtime_reads_it() -> None:
    """Every slot of step.c's P_* table points at the buffer or function of its name."""
    flt = _native_acc()
    nat = flt._native
    assert nat is not None
    slot = _enum(CSRC / "step.c", "P_INP")
    assert len(nat._ptrs) == slot["P_COUNT"]
    ptrs = list(nat._ptrs)
    qp, out = flt.qp, flt._outputs
    buffers = {"P_INP": flt._snap, "P_A": qp.A, "P_LO": qp.lo, "P_HI": qp.hi, "P_Q": qp.q,
               "P_H": qp.P, "P_REC": out.rec, "P_LMI": out.lmi, "P_STATS": out.stats,
               "P_D": out.D, "P_E": out.E, "P_G": out.g, "P_KNEXT": out.k_next,
               "P_RNEXT": out.R_next, "P_XNEXT": out.x_next, "P_J": out.J,
               "P_REPORTS": flt._reports, "P_OUT": nat.out, "P_W_BOUNDS": nat._w_bounds}
    for name, arr in buffers.items():
        assert ptrs[slot[name]] == arr.ctypes.data, name
    assert ptrs[slot["P_CLOCK"]] is None  # time.perf_counter: the runtime's own clock
    assert daqp_c._LIBS is not None
    daqp = {"P_DAQP_UPDATE": "daqp_update_ldp", "P_DAQP_SOLVE": "daqp_solve",
            "P_DAQP_FIRST_VIOLATING": "daqp_first_violating", "P_DAQP_SETUP": "setup_daqp_main",
            "P_DAQP_ALLOC_SETTINGS": "allocate_daqp_settings",
            "P_DAQP_DEFAULT_SETTINGS": "daqp_default_settings",
            "P_DAQP_FREE_WORKSPACE": "free_daqp_workspace", "P_DAQP_FREE_LDP": "free_daqp_ldp"}
    for name, fn in daqp.items():
        assert ptrs[slot[name]] == _address(getattr(daqp_c._LIBS[1], fn)), name
    model = nat.model
    for kind in MODEL_FUNCTIONS:
        for suffix in ("", "_work"):
            got = ptrs[slot[f"P_FN_{kind.upper()}{suffix.upper()}"]]
            assert got == _address(getattr(model.lib, f"{model.prefix}{kind}{suffix}"))
    blas = [ptrs[slot[n]] for n in ("P_BLAS_DGEMM", "P_BLAS_DGEMV", "P_BLAS_DDOT")]
    assert all(blas) if nat.numpy_blas else blas == [None, None, None]


def test_the_results_view_and_the_measured_bounds_are_the_filters() -> None:
    """``out`` is the tail of the filter's snapshot (the record keeps it); the w bounds are
    the declared lows, then highs, then a sentinel."""
    flt = _native_acc()
    nat = flt._native
    assert nat is not None
    assert np.shares_memory(nat.out, flt._snap)
    assert nat.out.ctypes.data == flt._snap[flt._spec.results].ctypes.data
    assert nat.out.size == R.SIZE
    flt(np.zeros(2), np.array([1.0]), 0.0)
    assert int(nat.out[R.SOLVES]) == flt.last.solves >= 1
    assert engine.QP_STATUSES[int(nat.out[R.QP_STATUS])] is flt.last.qp_status
    assert nat._w_bounds.tolist() == [0.0]  # no measured inputs: only the sentinel


def test_the_parameters_are_the_filters_tolerances_limits_and_switches() -> None:
    slot = _enum(CSRC / "step.c", "PR_SAFE_TOL")
    flt = SafetyFilter(problems.leash_model(), dt=0.01, engine="native", infeasible="raise",
                       safe_tol=2e-6)
    nat = flt._native
    assert nat is not None and flt._se is not None
    params = list(nat._params)
    assert len(params) == slot["PR_COUNT"]
    opts = flt.backend.options
    want = {"PR_SAFE_TOL": 2e-6, "PR_SE_TOL": flt._se.tol, "PR_GUARD_TAU": flt.guard_tol,
            "PR_VERIFY_TOL": opts.verify_tol, "PR_PRIMAL_TOL": PRIMAL_TOL,
            "PR_TIME_LIMIT": opts.time_limit, "PR_ITER_LIMIT": float(opts.max_iter),
            "PR_MAX_ROUNDS": float(flt._solver.max_rounds), "PR_POLICY_RAISE": 1.0,
            "PR_GUARD_ENABLED": 1.0, "PR_LMI_TOL": 0.0}
    assert {name: params[slot[name]] for name in want} == want
    assert flt._se.tol > 0.0 and flt._solver.max_rounds > 0  # the leash checks its row
    relaxed = _native_acc(guard=False)
    assert relaxed._native is not None
    params = list(relaxed._native._params)
    assert params[slot["PR_POLICY_RAISE"]] == 0.0 and params[slot["PR_GUARD_ENABLED"]] == 0.0


def test_an_injected_clock_fills_the_clock_slot() -> None:
    ticks = iter(range(10**6))
    flt = _native_acc(clock=lambda: next(ticks) * 1e-3)
    nat = flt._native
    assert nat is not None and nat._clock_cb is not None
    slot = _enum(CSRC / "step.c", "P_INP")["P_CLOCK"]
    assert nat._ptrs[slot] == _address(nat._clock_cb)


@pytest.mark.parametrize(("kind", "row", "value", "flag", "text"), [
    (engine.ERR_ROW, 5, 3.25e-4, 0, "solution violates row 5 ('rho1') by 0.000325"),
    (engine.ERR_NONFINITE, 0, 0.0, 0, "solver returned a non-finite solution"),
    (engine.ERR_SETUP, 0, 0.0, 0, "daqp: the workspace did not set up again"),
    (engine.ERR_STATUS, 0, 0.0, 1, "daqp returned status infeasible"),
    (engine.ERR_STATUS, 0, 0.0, 2, "daqp returned status max_iter"),
])
def test_error_text_words_each_failure_as_the_daqp_backend(kind: int, row: int, value: float,
                                                           flag: int, text: str) -> None:
    """The results the C step writes after a failed solve, written here, and their text
    (backends/base.py words the same failures alike)."""
    flt = _native_acc()
    nat = flt._native
    assert nat is not None
    nat.out[R.ERR_KIND], nat.out[R.ERR_ROW] = kind, row
    nat.out[R.ERR_VALUE], nat.out[R.ERR_FLAG] = value, flag
    assert nat.error_text(flt.qp) == text


def test_freeing_the_handle_twice_or_never_set_is_harmless() -> None:
    nat = _native_acc()._native
    assert nat is not None and nat.handle is not None
    nat.__del__()
    assert nat.handle is None
    nat.__del__()  # already freed: nothing to do
    engine.NativeStep.__new__(engine.NativeStep).__del__()  # init never ran: no handle


def test_a_missing_daqp_interface_is_a_build_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fault injection: the module's handle on DAQP's C functions is cleared after the build,
    so binding (not the support check) meets it."""
    flt = _native_acc()
    nat = flt._native
    assert nat is not None
    monkeypatch.setattr(daqp_c, "_LIBS", None)
    with pytest.raises(BuildError, match="DAQP's C interface is not available"):
        engine.NativeStep(flt, nat.runtime, nat.model, time.perf_counter)
    assert engine.unsupported(flt) is not None and "C interface is not one the engine " \
        "knows" in str(engine.unsupported(flt))


def test_a_non_contiguous_buffer_is_refused_before_init() -> None:
    """Fault injection: one QP buffer of a filter is swapped for a strided view."""
    flt = _native_acc()
    nat = flt._native
    assert nat is not None
    strided = np.zeros(2 * flt.qp.lo.size)[::2]
    flt.qp.lo = strided
    with pytest.raises(BuildError, match="a buffer of the filter is not contiguous"):
        engine.NativeStep(flt, nat.runtime, nat.model, time.perf_counter)
