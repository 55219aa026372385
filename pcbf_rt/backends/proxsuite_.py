"""ProxSuite backend: dense ProxQP, initialised once, updated and warm-started each step.

``check_duality_gap`` is on (without it ProxQP reported "solved" with a duality gap of 0.17 on
the LMI problem) and ``max_iter`` is bounded (default settings took seconds to give up on an
infeasible step). After a failed solve the next one starts cold, never from the failed result.
"""

from __future__ import annotations

import proxsuite

from pcbf_rt.backends.base import Backend, QpStatus
from pcbf_rt.compiler import QpData

_P = proxsuite.proxqp
_STATUS = {
    _P.QPSolverOutput.PROXQP_SOLVED: QpStatus.SOLVED,
    _P.QPSolverOutput.PROXQP_MAX_ITER_REACHED: QpStatus.MAX_ITER,
    _P.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE: QpStatus.INFEASIBLE,
    _P.QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: QpStatus.INFEASIBLE,
    _P.QPSolverOutput.PROXQP_DUAL_INFEASIBLE: QpStatus.ERROR,
    _P.QPSolverOutput.PROXQP_NOT_RUN: QpStatus.ERROR,
}


class ProxsuiteBackend(Backend):
    """Warm-started dense ProxQP."""

    name = "proxsuite"

    def _setup(self, qp: QpData) -> None:
        solver = _P.dense.QP(qp.n_z, 0, qp.n_rows)
        s = solver.settings
        s.eps_abs = self.options.eps
        s.eps_rel = 0.0
        s.check_duality_gap = True
        s.eps_duality_gap_abs = self.options.eps
        s.eps_duality_gap_rel = 0.0
        # bounded: default settings took seconds to give up on an infeasible step; 300 rather
        # than 1,000 halved the LMI stress run (31.9 s vs 74.1 s) and relaxed fewer steps
        s.max_iter = min(self.options.max_iter, 300)
        s.verbose = False
        s.initial_guess = _P.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        solver.init(qp.P, qp.q, None, None, qp.A, qp.lo, qp.hi)
        self._solver = solver
        self._cold = True

    def _solve(self) -> QpStatus:
        qp = self.qp
        assert qp is not None
        solver = self._solver
        warm = not self._cold
        if self._cold:
            solver.settings.initial_guess = _P.InitialGuess.NO_INITIAL_GUESS
        solver.update(g=qp.q, C=qp.A, l=qp.lo, u=qp.hi)
        solver.solve()
        if self._cold:
            solver.settings.initial_guess = _P.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self._cold = False
        res = solver.results
        self.iterations = int(res.info.iter)
        status = _STATUS.get(res.info.status, QpStatus.ERROR)
        if status is QpStatus.MAX_ITER and warm:
            # the previous step's duals can be a bad guess when rows change meaning (LMI
            # refinement cuts, min-pieces switching): one cold retry before giving up
            # (LMI example with μ = 0.001, dt = 1e-3: 234 → 10 fallback steps of 2,500)
            solver.settings.initial_guess = _P.InitialGuess.NO_INITIAL_GUESS
            solver.solve()
            solver.settings.initial_guess = _P.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            res = solver.results
            self.iterations += int(res.info.iter)
            status = _STATUS.get(res.info.status, QpStatus.ERROR)
        if status is QpStatus.SOLVED:
            self.z[:] = res.x
        return status

    def reset_warm_start(self) -> None:
        """Make the next solve start without an initial guess."""
        self._cold = True

    @staticmethod
    def version() -> str:
        """Installed ProxSuite version."""
        from importlib.metadata import version

        return version("proxsuite")
