"""A :class:`~pcbf_rt.filter.SafetyFilter` call on the native engine (:mod:`pcbf_rt.native`).

The call checks its arguments as the Python engine does — except the finiteness of a
correctly shaped float64 x, u_ref or w and the declared bounds of w, which the native step
checks in C (it returns ``STEP_BAD_INPUT`` and Python then names the argument) — writes them
into the input vector,
makes one native call, and keeps the snapshot (whose tail holds the step's results) for the
record, which ``SafetyFilter.last`` builds when it is read. The rare paths (naming a bad
number, raising, the fallback solve) run here in Python on the same buffers.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pcbf_rt.arguments import check_measured, check_vector
from pcbf_rt.backends.base import QpStatus
from pcbf_rt.constraints.base import FloatArray, flat_view
from pcbf_rt.errors import InputError, UnsafeError
from pcbf_rt.filter_parts import FilterParts
from pcbf_rt.native import results as R
from pcbf_rt.record import StepRecord, StepStatus
from pcbf_rt.sampled import shortfall_text

STEP_BAD_NUMBERS, STEP_UNSAFE_RAISE, STEP_FALLBACK, STEP_BAD_INPUT, STEP_FLAGGED = 1, 2, 3, 4, 5
"""The native step's non-zero outcomes (``csrc/pcbf.h``); ``STEP_FLAGGED``: done, and the
record needs more than the common case's words (``results.FLAG``)."""
QP_STATUSES = (QpStatus.SOLVED, QpStatus.INFEASIBLE, QpStatus.MAX_ITER, QpStatus.TIME_LIMIT,
               QpStatus.ERROR)
"""QpStatus by the native step's code."""
_F64 = np.dtype(np.float64)
_OPTIMAL = StepStatus.OPTIMAL  # looked up once: an enum member lookup is slow on the hot path


class NativeSteps(FilterParts):
    """The native engine's call, record and rare paths (module doc)."""

    _results: memoryview[float]
    _w_flat: memoryview[float]
    _t_flat: memoryview[float]
    _x_shape: tuple[int]
    _u_shape: tuple[int]
    _w_shape: tuple[int]

    def _bind_native(self) -> None:
        """Views the native call reads its results and argument shapes through."""
        self._results = flat_view(self._snap[self._spec.results])
        self._w_flat = flat_view(self._w)
        self._t_flat = flat_view(self._t)
        self._x_shape, self._u_shape = (self._n_x,), (self._n_u,)
        self._w_shape = (self._n_w,) if self._n_w else (-1,)  # no w: never the fast path

    def _native_call(self, x: Any, u_ref: Any, tf: float, w: Any) -> FloatArray:
        """The whole call after the time check (module doc)."""
        try:  # a float64 vector of the right length: copied as it is, checked in C
            self._x_flat[:] = x  # through the buffer protocol, no memoryview object made
        except (TypeError, ValueError, NotImplementedError):
            check_vector(x, self._n_x, "x", self._x, self._x_flat)
        try:
            self._uref_flat[:] = u_ref
        except (TypeError, ValueError, NotImplementedError):
            check_vector(u_ref, self._n_u, "u_ref", self._uref, self._uref_flat)
        if self._n_w or w is not None:
            try:
                if not self._n_w:
                    raise TypeError
                self._w_flat[:] = w
            except (TypeError, ValueError, NotImplementedError):
                check_measured(w, self.layout, self._w, self._w_scratch)
        self._t_flat[0] = tf
        nat = self._native
        assert nat is not None
        code = nat.step()
        if code:
            return self._native_after(code, tf, x, u_ref, w)
        data = self._snap.copy()
        self._last, self._last_raw = None, (tf, data, _OPTIMAL, 0.0, "")
        self._k_bytes[:] = self._k_next_bytes
        self._t_last = tf
        return data[self._u_slice]

    def _native_after(self, code: int, tf: float, x: Any, u_ref: Any, w: Any) -> FloatArray:
        """The rest of a call whose step returned ``code`` ≠ 0: its rare path, then the step."""
        status, slack, error = self._native_rare(code, tf, x, u_ref, w)
        if self._results[R.FLAG] > 0.0:
            status, error = self._native_flags(status, error)
        data = self._snap.copy()
        self._last, self._last_raw = None, (tf, data, status, slack, error)
        self._k_bytes[:] = self._k_next_bytes
        self._t_last = tf
        return data[self._u_slice]

    def _native_record(self, tf: float, data: FloatArray, status: StepStatus, slack: float,
                       error: str) -> StepRecord:
        """The record of a native call (built when ``last`` is read)."""
        o = data[self._spec.results].tolist()
        solve_time = o[R.SOLVE_TIME]
        return StepRecord(tf, data, self._spec, status, QP_STATUSES[int(o[R.QP_STATUS])],
                          o[R.H], slack, int(o[R.ITERATIONS]), int(o[R.SOLVES]), solve_time,
                          o[R.GUARD_SCALE], error,
                          o[R.MISSED] > 0.0 or solve_time > self.deadline, o[R.SAFE] > 0.0,
                          int(o[R.ROUNDS]))

    def _native_flags(self, status: StepStatus, error: str) -> tuple[StepStatus, str]:
        """Status and error text of a native step outside the safe set or short of exact."""
        res = self._results
        safe, k_ok, row = res[R.SAFE] > 0.0, res[R.K_OK] > 0.0, int(res[R.SHORT_ROW])
        if status is StepStatus.OPTIMAL and not (safe and k_ok):
            status = StepStatus.UNSAFE
        if not k_ok:
            error = self._guard_text(error)
        if row >= 0 and status is StepStatus.OPTIMAL:
            text = shortfall_text(self.layout.rows[row].owner, res[R.SHORT_VALUE],
                                  int(res[R.ROUNDS]))
            error = f"{error}; {text}" if error else text
        return status, error

    def _native_rare(self, code: int, tf: float, x: Any, u_ref: Any, w: Any
                     ) -> tuple[StepStatus, float, str]:
        """Name a bad argument or number, raise, or run the fallback solve."""
        nat = self._native
        assert nat is not None
        if code == STEP_BAD_INPUT:  # the same errors as the Python engine's checks
            scratch = np.empty(max(self._n_x, self._n_u))
            check_vector(x, self._n_x, "x", scratch[:self._n_x])
            check_vector(u_ref, self._n_u, "u_ref", scratch[:self._n_u])
            if self._n_w:
                check_measured(w, self.layout, self._w, self._w_scratch)
            raise InputError("x", "not finite")  # unreachable: C saw a non-finite value
        if code == STEP_BAD_NUMBERS:
            self._name_bad()  # raises, unless an overflowing sum of finite numbers
            code = nat.cont()
        if code == STEP_FALLBACK:
            qp_status = QP_STATUSES[int(self._results[R.QP_STATUS])]
            error = nat.error_text(self.qp)
            z, slack, extra, status = self.fallback.solve(tf, qp_status, error)
            np.copyto(self._solver.z, z)
            nat.finish(extra)
            return status, slack, error
        if code == STEP_UNSAFE_RAISE:
            raise UnsafeError(self._unsafe_text(tf, self._results[R.MARGIN]))
        return _OPTIMAL, 0.0, ""  # STEP_FLAGGED
