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
    """Warm-started DAQP ``Model`` (setup once, update, solve)."""

    name = "daqp"

    def _setup(self, qp: QpData) -> None:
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

    def _solve(self) -> QpStatus:
        qp = self.qp
        assert qp is not None
        model = self._model
        model.update(f=qp.q, A=qp.A, bupper=qp.hi, blower=qp.lo)
        x, _, flag, info = model.solve()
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
