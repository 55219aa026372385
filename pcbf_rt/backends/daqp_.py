"""DAQP backend: dual active-set solver through its reusable ``daqp.Model`` (the default).

All rows are passed as general constraints (no simple bounds), so the row layout is the
compiler's. DAQP keeps its working set between solves, which is its warm start.
"""

from __future__ import annotations

import daqp
import numpy as np

from pcbf_rt.backends.base import Backend, QpStatus
from pcbf_rt.compiler import QpData

# DAQP exit flags (daqp/include/constants.h).
_STATUS = {1: QpStatus.SOLVED, 2: QpStatus.SOLVED, -1: QpStatus.INFEASIBLE,
           -2: QpStatus.ERROR, -3: QpStatus.ERROR, -4: QpStatus.MAX_ITER,
           -5: QpStatus.ERROR, -6: QpStatus.ERROR, -7: QpStatus.TIME_LIMIT}


class DaqpBackend(Backend):
    """Warm-started DAQP ``Model`` (setup once, update, solve).

    Attributes:
        cold_retries: Solves restarted cold after DAQP returned NaN (see :meth:`_solve`).
    """

    name = "daqp"

    def _setup(self, qp: QpData) -> None:
        self.cold_retries = 0
        self._sense = np.zeros(qp.n_rows, dtype=np.int32)
        self._new_model(qp)

    def _new_model(self, qp: QpData) -> None:
        model = daqp.Model()
        flag, _ = model.setup(qp.P, qp.q, qp.A, qp.hi, qp.lo, self._sense)
        if flag < 0:
            raise RuntimeError(f"daqp setup returned exit flag {flag}")
        settings = model.settings
        settings["iter_limit"] = self.options.max_iter
        # 1e-9 made DAQP cycle (exit −2) on the nearly parallel LMI refinement cuts; 1e-8
        # solved the same QPs (measured, docs/lmi.md)
        settings["primal_tol"] = 1e-8
        if self.options.time_limit > 0:
            settings["time_limit"] = self.options.time_limit
        model.settings = settings
        self._model = model
        self._update, self._solve_model = model.update, model.solve
        self._update_args = (None, qp.q, qp.A, None, qp.lo)

    def _solve(self) -> QpStatus:
        # The model keeps pointers to qp's own buffers (setup copies nothing that is already
        # contiguous float64), so one bounds argument refreshes both sides (update mask bit
        # 8); positional arguments skip keyword parsing (0.3 µs of 1.3 measured).
        self._update(*self._update_args)
        x, fval, flag, info = self._solve_model()
        if fval != fval:
            # DAQP 0.11 returns NaN with exit flag 1 when a bound of a row in its working set
            # has become ±inf since the last solve (e.g. a min-barrier piece switched off):
            # start cold from the current data (measured on a 2-row QP; tests/test_fastpath.py)
            qp = self.qp
            assert qp is not None
            self.cold_retries += 1
            self._new_model(qp)
            x, fval, flag, info = self._solve_model()
        self.iterations = int(info["iterations"])
        status = _STATUS.get(int(flag), QpStatus.ERROR)
        if status is QpStatus.SOLVED:
            self.z[:] = x
        return status

    def reset_warm_start(self) -> None:
        """Rebuild the model so no working set carries over."""
        if self.qp is not None:
            self._new_model(self.qp)

    @staticmethod
    def version() -> str:
        """Installed DAQP version."""
        from importlib.metadata import version

        return version("daqp")
