"""What the filter does when the PCBF-QP of a step cannot be solved (design §6).

Policies, chosen at compile time (:class:`~pcbf_rt.record.InfeasiblePolicy`):

* ``slack``: solve the exact-penalty ℓ1 relaxation (:mod:`pcbf_rt.relax`) — zero slack, and
  the PCBF-QP's own solution, whenever the PCBF-QP is feasible; status ``relaxed``.
* ``hold``: k̇ = 0 and the input maximising the worst barrier rate over U,
  u* = argmax_{u∈U} min_j (a_j·u − lo_j) over the imposed barrier rows (Proposition 1 shows
  (u*, 0) is feasible whenever x ∈ D_h(k), k ∈ D_ρ); status ``hold``, the reported slack is
  max(0, −τ*), how far the best input falls short of the barrier condition.
* ``raise``: :class:`~pcbf_rt.errors.InfeasibleError`, the filter state unchanged.

Both fallback problems are solved cold by an independent solver (DAQP for the relaxation,
HiGHS for the hold LP) whatever the main backend: a failure is not retried with the solver
that just failed.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pcbf_rt.backends.base import Backend, QpStatus, SolverOptions, make_backend
from pcbf_rt.compiler import CompiledQP
from pcbf_rt.constraints.base import FloatArray, IntArray
from pcbf_rt.errors import InfeasibleError
from pcbf_rt.record import InfeasiblePolicy, StepStatus
from pcbf_rt.relax import SlackQP


class Fallback:
    """The fallback solvers of one compiled QP.

    Attributes:
        policy: The policy applied on failed steps.
        backend_name: Solver of the slack relaxation.
    """

    def __init__(self, qp: CompiledQP, policy: InfeasiblePolicy, backend_name: str,
                 options: SolverOptions | None, barrier_rows: IntArray,
                 input_rows: IntArray, rho_rows: IntArray | None = None) -> None:
        """Prepare the fallback for ``qp`` (the relaxation is compiled on first use).

        Args:
            qp: The main compiled QP.
            policy: Fallback policy.
            backend_name: Backend solving the slack relaxation (validated here).
            options: Solver options for that backend.
            barrier_rows: Indices of the barrier pieces' rows in ``qp``.
            input_rows: Indices of the input polytope's rows in ``qp``.
            rho_rows: Indices of the parameter constraints' rows, whose slack the relaxation
                weighs ``RHO_PRIORITY`` times more (:mod:`pcbf_rt.relax`).
        """
        make_backend(backend_name)  # fail at compile time on an unknown name
        self.qp = qp
        self.policy = policy
        self.backend_name = backend_name
        # the main solve's budget (max_iter / time_limit) is what may have made it fail: the
        # last line of defence runs with default budgets and the user's other settings
        base = options or SolverOptions()
        self.options = replace(base, max_iter=SolverOptions().max_iter, time_limit=0.0)
        self._slack_qp = SlackQP(qp, heavy_rows=rho_rows)
        self._solver: Backend | None = None
        self._z = np.zeros(qp.n_z)
        self._barrier_rows = np.asarray(barrier_rows, dtype=np.int64)
        self._input_rows = np.asarray(input_rows, dtype=np.int64)

    def reset(self) -> None:
        """Forget any warm start of the fallback solver."""
        if self._solver is not None:
            self._solver.reset_warm_start()

    def solve(self, t: float, qp_status: QpStatus, error: str) -> tuple[FloatArray, float,
                                                                           int, StepStatus]:
        """Apply the policy to the current step.

        Args:
            t: Time of the step [s] (for messages).
            qp_status: Status of the failed main solve.
            error: The main solver's error text.

        Returns:
            (z, slack, iterations, status) with z of shape (n_z,).

        Raises:
            InfeasibleError: Policy ``raise``, or the fallback itself failed.
        """
        why = f"{qp_status.value}{'; ' + error if error else ''}"
        if self.policy is InfeasiblePolicy.RAISE:
            raise InfeasibleError(f"PCBF-QP not solved at t={t} ({why})")
        if self.policy is InfeasiblePolicy.HOLD:
            return self._hold(t, why)
        return self._relax(t, why)

    def _relax(self, t: float, why: str) -> tuple[FloatArray, float, int, StepStatus]:
        self._slack_qp.sync()
        if self._solver is None:
            self._solver = make_backend(self.backend_name, self.options)
            self._solver.setup(self._slack_qp)
        else:
            # always cold: relaxed steps are rare and far apart, and a warm-started DAQP can
            # return wrong points on this degenerate QP
            self._solver.reset_warm_start()
        solver = self._solver
        status = solver.solve()
        if status is not QpStatus.SOLVED:
            raise InfeasibleError(f"PCBF-QP not solved at t={t} ({why}) and its slack "
                                  f"relaxation failed too ({status.value}"
                                  f"{'; ' + solver.error if solver.error else ''})")
        nz = self.qp.n_z
        np.copyto(self._z, solver.z[:nz])
        return self._z, self._slack_qp.slack(solver.z), solver.iterations, StepStatus.RELAXED

    def _hold(self, t: float, why: str) -> tuple[FloatArray, float, int, StepStatus]:
        from scipy.optimize import linprog  # rare path; keeps import time of the CLI low

        qp = self.qp
        m = qp.layout.n_u
        rows = self._barrier_rows[np.isfinite(qp.lo[self._barrier_rows])]
        rows = rows[np.any(qp.A[rows, :m] != 0.0, axis=1)]
        # variables (u, τ): maximise τ s.t. a_j·u − τ ≥ lo_j (imposed barrier rows), u ∈ U
        cost = np.zeros(m + 1)
        cost[m] = -1.0
        G = [np.hstack([-qp.A[rows, :m], np.ones((rows.size, 1))])]
        h = [-qp.lo[rows]]
        for r in self._input_rows:
            a = np.append(qp.A[r, :m], 0.0)
            if np.isfinite(qp.hi[r]):
                G.append(a[None, :])
                h.append(np.array([qp.hi[r]]))
            if np.isfinite(qp.lo[r]):
                G.append(-a[None, :])
                h.append(np.array([-qp.lo[r]]))
        bounds = [(None, None)] * m + [(None, 1e6)]
        res = linprog(cost, A_ub=np.vstack(G), b_ub=np.concatenate(h), bounds=bounds,
                      method="highs")
        if res.status != 0:
            raise InfeasibleError(f"PCBF-QP not solved at t={t} ({why}) and the hold fallback "
                                  f"failed too: {res.message}")
        self._z[:] = 0.0
        self._z[:m] = res.x[:m]
        tau = float(res.x[m])
        return self._z, max(0.0, -tau), int(res.nit), StepStatus.HOLD

