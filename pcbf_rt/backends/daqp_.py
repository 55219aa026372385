"""DAQP backend: the dual active-set solver, warm-started (the default backend).

All rows are passed as general constraints (no simple bounds), so the row layout is the
compiler's. DAQP keeps its working set between solves, which is its warm start.
"""

from __future__ import annotations

import daqp
import numpy as np

from pcbf_rt.backends import daqp_c
from pcbf_rt.backends.base import Backend, QpStatus, SolverOptions
from pcbf_rt.compiler import QpData

PRIMAL_TOL = 1e-8
"""1e-9 makes DAQP cycle (exit −2) on the nearly parallel LMI refinement cuts; 1e-8 solves the
same QPs (docs/lmi.md §2)."""

# DAQP exit flags (daqp/include/constants.h). 4 (DAQP_EXIT_OPTIMAL_INEXACT): optimal, found
# after cycling with the rounding level as the add tolerance, a hard row possibly missed by more
# than primal_tol — accepted only through the answer check against every row (verify_tol), which
# every kept answer passes (``Backend.solve`` / ``verify``). The slack relaxation of a failed
# OSQP step can end with 4 (docs/lmi.md §7), which must not count as an error.
_STATUS = {1: QpStatus.SOLVED, 2: QpStatus.SOLVED, 4: QpStatus.SOLVED, -1: QpStatus.INFEASIBLE,
           -2: QpStatus.ERROR, -3: QpStatus.ERROR, -4: QpStatus.MAX_ITER,
           -5: QpStatus.ERROR, -6: QpStatus.ERROR, -7: QpStatus.TIME_LIMIT}


class DaqpBackend(Backend):
    """Warm-started DAQP (setup once, update, solve).

    DAQP's C functions are called directly (:mod:`pcbf_rt.backends.daqp_c`) when its layout
    validates for the installed version, else through ``daqp.Model``; both run the same C
    code on the same buffers (tests/test_daqp_direct.py compares them bit for bit).

    Attributes:
        cold_retries: Solves restarted cold after DAQP returned NaN (see :meth:`_solve`).
        direct: Whether the C path is in use.
    """

    name = "daqp"

    def __init__(self, options: SolverOptions | None = None, *, direct: bool = True) -> None:
        """Create an un-setup backend.

        Args:
            options: Shared solver options.
            direct: Use DAQP's C API where available (False forces ``daqp.Model``).
        """
        super().__init__(options)
        self.want_direct = direct
        self.direct = False
        self._work: daqp_c.DaqpWorkspace | None = None

    def _setup(self, qp: QpData) -> None:
        self.cold_retries = 0
        self._stale = False
        self._sense = np.zeros(qp.n_rows, dtype=np.int32)
        self._new_model(qp)

    def _new_model(self, qp: QpData) -> None:
        if self.want_direct and daqp_c.available():
            old = getattr(self, "_work", None)
            if old is not None:
                old.close()
            try:
                self._work = daqp_c.DaqpWorkspace(
                    qp.P, qp.q, qp.A, qp.hi, qp.lo, self.z, iter_limit=self.options.max_iter,
                    primal_tol=PRIMAL_TOL, time_limit=self.options.time_limit)
            except RuntimeError:
                self._work = None
            else:
                self.direct = True
                return
        self.direct = False
        model = daqp.Model()
        flag, _ = model.setup(qp.P, qp.q, qp.A, qp.hi, qp.lo, self._sense)
        if flag < 0:
            raise RuntimeError(f"daqp setup returned exit flag {flag}")
        settings = model.settings
        settings["iter_limit"] = self.options.max_iter
        settings["primal_tol"] = PRIMAL_TOL
        if self.options.time_limit > 0:
            settings["time_limit"] = self.options.time_limit
        model.settings = settings
        self._model = model
        self._update, self._solve_model = model.update, model.solve
        self._update_args = (None, qp.q, qp.A, None, qp.lo)

    def _solve(self) -> QpStatus:
        if self._stale:  # the warm start was dropped: set up again from this step's data
            qp = self.qp
            assert qp is not None
            self._stale = False
            self._new_model(qp)
        flag = self._solve_current()
        if flag is None:
            # DAQP 0.11 returns NaN with exit flag 1 when a bound of a row in its working set
            # has become ±inf since the last solve (e.g. a min-barrier piece switched off):
            # set it up again from the current data and solve cold (tests/test_filter.py shows
            # it on a 2-row QP)
            qp = self.qp
            assert qp is not None
            self.cold_retries += 1
            self._new_model(qp)
            flag = self._solve_current()
        return QpStatus.ERROR if flag is None else _STATUS.get(flag, QpStatus.ERROR)

    def _solve_current(self) -> int | None:
        """Update and solve the current model; DAQP's exit flag, or None if fval is NaN."""
        if self.direct:
            work = self._work
            assert work is not None
            flag = work.solve()  # the solution lands in self.z
            if work.fval != work.fval:
                return None
            self.iterations = work.iterations
            return flag
        # The model keeps pointers to qp's own buffers (setup copies nothing that is already
        # contiguous float64), so one bounds argument refreshes both sides (update mask bit
        # 8); positional arguments skip keyword parsing, a sizeable share of the call.
        self._update(*self._update_args)
        x, fval, flag, info = self._solve_model()
        if fval != fval:
            return None
        self.iterations = int(info["iterations"])
        if int(flag) > 0:
            self.z[:] = x
        return int(flag)

    def _rows_hold(self, tol: float) -> bool:
        # DAQP's own loop over the rows in C, several times faster than the base class's
        work = self._work
        if self.direct and work is not None:
            return work.rows_hold(tol)
        return super()._rows_hold(tol)

    @property
    def row_tol(self) -> float:
        """DAQP's primal tolerance: a row violated by less is not added to the working set."""
        return max(PRIMAL_TOL, self.options.eps)

    def reset_warm_start(self) -> None:
        """Drop the working set: the next solve sets DAQP up again from its own data.

        Not now: the data of a failed step may be one DAQP's setup itself rejects (a lower bound
        above an upper bound after a tightening), and the next step's data will differ.
        """
        self._stale = True

    @staticmethod
    def version() -> str:
        """Installed DAQP version."""
        from importlib.metadata import version

        return version("daqp")
