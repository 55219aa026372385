"""PIQP backend: dense interior-point solver, set up once and updated each step.

PIQP needs Fortran-ordered matrices: the compiler's C-ordered rows are copied into a
preallocated Fortran buffer. Infinite bounds are passed as ±inf: a large finite stand-in
(1e20) made PIQP treat the row as a real distant bound and hit its iteration limit. Rows
unbounded on both sides (inactive min-pieces) make PIQP print a notice on every update, so
updates and solves run with stdout and stderr silenced. Interior-point iterates stop short of
bounds when u_ref sits exactly on one (by 5.9e-5 at t = 0 of the adaptive-cruise example,
whatever eps_abs/eps_rel); checking the duality gap to 1e-12 brings that to 5e-7 in 15
iterations. That tight gap can stall at a degenerate vertex: at the adaptive cruise's standstill
on the leader's stopping point (h0 = ρ1 = v = 0) it stayed at 2e-12…1.4e-9 for all 250
iterations while the iterate was within 3e-11 of DAQP's answer, so every such step would go
to the relaxation. An iteration-limited solve that meets PIQP's own default tolerances
(residuals and gap ≤ 1e-8: PIQP with its defaults would have stopped there) is therefore
accepted, still through the row check. That leaves almost none of these steps to the
relaxation, and the answers accepted this way agree with DAQP's to a few 1e-11. The 250
iterations are still spent on such steps.
"""

from __future__ import annotations

import numpy as np
import piqp

from pcbf_rt.backends._quiet import SilencedOutput
from pcbf_rt.backends.base import Backend, QpStatus
from pcbf_rt.compiler import QpData

_PIQP_DEFAULT_TOL = 1e-8
"""PIQP's default eps_abs and eps_duality_gap_abs: an iteration-limited solve that meets them
(PIQP with its defaults would have called it solved) is accepted (module doc)."""

_STATUS = {
    piqp.PIQP_SOLVED: QpStatus.SOLVED,
    piqp.PIQP_MAX_ITER_REACHED: QpStatus.MAX_ITER,
    piqp.PIQP_PRIMAL_INFEASIBLE: QpStatus.INFEASIBLE,
    piqp.PIQP_DUAL_INFEASIBLE: QpStatus.ERROR,
    piqp.PIQP_NUMERICS: QpStatus.ERROR,
    piqp.PIQP_UNSOLVED: QpStatus.ERROR,
    piqp.PIQP_INVALID_SETTINGS: QpStatus.ERROR,
}


class PiqpBackend(Backend):
    """Dense PIQP (setup once, update)."""

    name = "piqp"

    def _setup(self, qp: QpData) -> None:
        self._quiet = SilencedOutput((1, 2), self.options.quiet)
        self._G = np.asfortranarray(qp.A)
        solver = piqp.DenseSolver()
        s = solver.settings
        s.verbose = False
        s.eps_abs = self.options.eps
        s.eps_rel = 1e-12
        s.check_duality_gap = True
        s.eps_duality_gap_abs = 1e-3 * self.options.eps
        s.eps_duality_gap_rel = 1e-14
        s.max_iter = min(self.options.max_iter, 250)
        with self._quiet:
            solver.setup(np.asfortranarray(qp.P), qp.q, None, None, self._G, qp.lo, qp.hi,
                         None, None)
        self._solver = solver

    def _solve(self) -> QpStatus:
        qp = self.qp
        assert qp is not None
        np.copyto(self._G, qp.A)
        solver = self._solver
        with self._quiet:
            solver.update(None, qp.q, None, None, self._G, qp.lo, qp.hi, None, None)
            status = _STATUS.get(solver.solve(), QpStatus.ERROR)
        res = solver.result
        info = res.info
        self.iterations = int(info.iter)
        if status is QpStatus.MAX_ITER:  # converged to PIQP's own default tolerances (doc)
            eps = max(self.options.eps, _PIQP_DEFAULT_TOL)
            if info.primal_res <= eps and info.dual_res <= eps and info.duality_gap <= eps:
                status = QpStatus.SOLVED
        if status is QpStatus.SOLVED:
            self.z[:] = res.x
        return status

    @staticmethod
    def version() -> str:
        """Installed PIQP version."""
        from importlib.metadata import version

        return version("piqp")
