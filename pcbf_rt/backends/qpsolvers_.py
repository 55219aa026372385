"""Generic backend through qpsolvers: any installed solver, set up from scratch every call.

This is the generic path and the naive baseline the benchmarks compare against; it has no
warm start. Two-sided rows are split into one-sided ones, infinite sides dropped.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import qpsolvers

from pcbf_rt.backends._quiet import SilencedOutput
from pcbf_rt.backends.base import Backend, QpStatus
from pcbf_rt.compiler import QpData
from pcbf_rt.errors import BackendError


class QpsolversBackend(Backend):
    """Stateless qpsolvers call for solver ``solver_name``."""

    def __init__(self, solver_name: str, options: object = None) -> None:
        if solver_name not in qpsolvers.available_solvers:
            raise BackendError(f"qpsolvers solver {solver_name!r} is not available; installed: "
                               f"{', '.join(sorted(qpsolvers.available_solvers))}")
        super().__init__(options)  # type: ignore[arg-type]
        self.solver_name = solver_name
        self.name = f"qpsolvers:{solver_name}"

    def _setup(self, qp: QpData) -> None:
        # some solvers print from C on every call (OSQP's polishing notice, HiGHS' banner)
        self._quiet = SilencedOutput((1,), self.options.quiet)

    def _solve(self) -> QpStatus:
        qp = self.qp
        assert qp is not None
        up = np.isfinite(qp.hi)
        dn = np.isfinite(qp.lo)
        G = np.vstack([qp.A[up], -qp.A[dn]])
        h = np.concatenate([qp.hi[up], -qp.lo[dn]])
        problem = qpsolvers.Problem(qp.P, qp.q, G, h)
        with warnings.catch_warnings(), self._quiet:
            # qpsolvers warns on every call (dense→sparse conversions, OSQP's raise_error
            # default, solver statuses); the outcome is reported through the status instead
            warnings.simplefilter("ignore")
            sol = qpsolvers.solve_problem(problem, solver=self.solver_name,
                                          **_tolerances(self.solver_name, self.options.eps))
        if not sol.found or sol.x is None:
            return QpStatus.INFEASIBLE
        self.z[:] = sol.x
        return QpStatus.SOLVED

    def version(self) -> str:  # type: ignore[override]
        """Version of qpsolvers and the chosen solver."""
        return f"qpsolvers {qpsolvers.__version__}"


def _tolerances(solver: str, eps: float) -> dict[str, Any]:
    """Map the shared tolerance onto each solver's own option names."""
    table: dict[str, dict[str, Any]] = {
        "osqp": {"eps_abs": eps, "eps_rel": eps, "polishing": True},
        "proxqp": {"eps_abs": eps, "eps_rel": 0.0},
        "piqp": {"eps_abs": eps, "eps_rel": 1e-12},
        # interior point: the gap tolerances decide how close u gets to an active bound
        "clarabel": {"tol_gap_abs": 1e-3 * eps, "tol_gap_rel": 1e-3 * eps, "tol_feas": eps},
    }
    return table.get(solver, {})
