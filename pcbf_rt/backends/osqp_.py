"""OSQP backend: sparse ADMM, set up once with the compiler's fixed CSC pattern.

Each step calls ``update(q, l, u, Ax)`` with A's values gathered in CSC order (explicit zeros
kept, design §2) and solves with ``raise_error=False``; OSQP warm-starts primal and dual from
its previous iterate.

Accuracy strategy (measured on the adaptive-cruise replays, see ``docs/design.md``): near a
final stop the h0 and ρ1 rows intersect at an angle of order v + dt, and ADMM at tight
tolerances (1e-6…1e-8) hit the iteration limit on a third of the steps whatever rho, scaling or
adaptive-rho interval. ADMM to a loose tolerance (1e-3) followed by *polishing* (an exact
solve on the detected active set) converged on every step and matched the exact solution to
1e-12. So: loose ADMM + polishing; when polishing does not succeed (no active set found, or
the polished point is rejected) ADMM continues warm at a 100× tighter tolerance and polishes
again, down to ``SolverOptions.eps``. On the LMI example's nearly parallel refinement cuts
polishing still fails often, and on stressed settings many steps end in the slack fallback
(fewer than with a single tight ADMM re-solve; docs/lmi.md §7) — use DAQP or PIQP for LMI
problems. Ruiz scaling is off: it makes ADMM need several times more iterations on these rows.
OSQP prints "Polishing not needed" from C even when not verbose; file descriptor 1 is
redirected to /dev/null around each solve so a control loop's stdout stays clean.
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp

from pcbf_rt.backends._quiet import SilencedOutput
from pcbf_rt.backends.base import Backend, QpStatus
from pcbf_rt.compiler import QpData

_S = osqp.SolverStatus
_STATUS = {
    int(_S.OSQP_SOLVED): QpStatus.SOLVED,
    int(_S.OSQP_SOLVED_INACCURATE): QpStatus.ERROR,
    int(_S.OSQP_PRIMAL_INFEASIBLE): QpStatus.INFEASIBLE,
    int(_S.OSQP_PRIMAL_INFEASIBLE_INACCURATE): QpStatus.INFEASIBLE,
    int(_S.OSQP_MAX_ITER_REACHED): QpStatus.MAX_ITER,
    int(_S.OSQP_TIME_LIMIT_REACHED): QpStatus.TIME_LIMIT,
}


_LOOSE_EPS = 1e-3


class OsqpBackend(Backend):
    """Warm-started OSQP with the compiled fixed pattern."""

    name = "osqp"

    def _setup(self, qp: QpData) -> None:
        self._quiet = SilencedOutput((1,), self.options.quiet)
        self._Ax = np.zeros(qp.csc_gather.size)
        qp.csc_data(self._Ax)
        P = sp.csc_matrix(np.triu(qp.P))
        A = sp.csc_matrix((self._Ax.copy(), qp.csc_indices, qp.csc_indptr), shape=qp.A.shape)
        solver = osqp.OSQP()
        opts = self.options
        self._loose = max(_LOOSE_EPS, opts.eps)
        with self._quiet:
            solver.setup(P=P, q=qp.q, A=A, l=qp.lo, u=qp.hi, verbose=False,
                         eps_abs=self._loose, eps_rel=self._loose, max_iter=opts.max_iter,
                         polishing=True, polish_refine_iter=10, delta=1e-9, scaling=0,
                         warm_starting=True, time_limit=opts.time_limit or 1e10)
        self._solver = solver

    def _solve(self) -> QpStatus:
        qp = self.qp
        assert qp is not None
        qp.check_pattern()
        qp.csc_data(self._Ax)
        solver = self._solver
        solver.update(q=qp.q, l=qp.lo, u=qp.hi, Ax=self._Ax)
        with self._quiet:
            res = solver.solve(raise_error=False)
        iterations = int(res.info.iter)
        status = _STATUS.get(int(res.info.status_val), QpStatus.ERROR)
        eps = self._loose
        while (status is QpStatus.SOLVED and int(res.info.status_polish) != 1
               and eps > self.options.eps):
            # tighten ADMM and polish again: a better iterate identifies the active set
            eps = max(eps * 1e-2, self.options.eps)
            solver.update_settings(eps_abs=eps, eps_rel=eps)
            with self._quiet:
                res = solver.solve(raise_error=False)
            iterations += int(res.info.iter)
            status = _STATUS.get(int(res.info.status_val), QpStatus.ERROR)
        if eps != self._loose:
            solver.update_settings(eps_abs=self._loose, eps_rel=self._loose)
        self.iterations = iterations
        if status is QpStatus.SOLVED:
            self.z[:] = res.x
        return status

    def reset_warm_start(self) -> None:
        """Cold start: zero primal and dual iterates."""
        qp = self.qp
        if qp is not None:
            self._solver.warm_start(x=np.zeros(qp.n_z), y=np.zeros(qp.n_rows))

    @staticmethod
    def version() -> str:
        """Installed OSQP version."""
        from importlib.metadata import version

        return version("osqp")
