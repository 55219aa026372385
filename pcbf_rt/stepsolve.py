"""One step's solves: the warm solve, LMI refinement and sample-exact rounds, the fallback.

:meth:`StepSolver.solve` solves the compiled QP as its buffers stand, then alternates
refinement rounds until nothing changes or the round budget is spent: the LMI block adds cuts
where λ_min(Ṙ(k̇*) + γ_R R) < −tol (docs/lmi.md), and, once the LMIs are satisfied, the
one-step function checks the sample-exact conditions and replaces violated rows by their cuts
(:mod:`pcbf_rt.sampled`). A first solve that fails under carried sample-exact margins is
repeated without them. Only the answer kept is verified against every row. A failed solve
goes to the fallback policy (:mod:`pcbf_rt.fallback`), whose answer is copied into the
solution buffer.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from pcbf_rt.backends.base import Backend, QpStatus
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.constraints.lmi import LmiRows
from pcbf_rt.fallback import Fallback
from pcbf_rt.record import StepStatus
from pcbf_rt.sampled import ROUNDS, SampleExact


class StepSolver:
    """The solve loop of one filter (module doc).

    After :meth:`solve` its attributes describe the step (no object is built per call).

    Attributes:
        status: OPTIMAL, RELAXED or HOLD.
        qp_status: Outcome of the last main solve.
        iterations: Solver iterations, all solves.
        solves: Number of solves.
        slack: Slack of the fallback (0 when OPTIMAL).
        error: Solver error text ('' when solved).
        missed: An iteration or time budget was hit.
        solve_time: Wall time of the solves [s].
        fresh: Whether the one-step outputs are at the kept answer already.
    """

    def __init__(self, backend: Backend, fallback: Fallback, z: FloatArray, n_u: int,
                 lmi: LmiRows | None, sample_exact: SampleExact | None,
                 evaluate_next: Callable[[], None], max_rounds: int,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        """Bind the parts.

        Args:
            backend: The main solver (writes its answers into ``z``).
            fallback: The policy for failed solves.
            z: The solution buffer (u, k̇), shape (n_z,).
            n_u: Number of inputs (k̇ is ``z[n_u:]``).
            lmi: The LMI block, if any.
            sample_exact: The sample-exact margins, if any row is checked.
            evaluate_next: Evaluates the one-step outputs at ``z``.
            max_rounds: Most re-solves per step (refinement and sample-exact together).
            clock: Time source of ``solve_time`` [s] (tests inject one).
        """
        self.backend, self.fallback, self.z = backend, fallback, z
        self.lmi, self.se, self._next = lmi, sample_exact, evaluate_next
        self.max_rounds = max_rounds
        self._clock = clock
        self._kdot = z[n_u:]
        self._refining = lmi is not None or sample_exact is not None
        self.status, self.qp_status = StepStatus.OPTIMAL, QpStatus.SOLVED
        self.iterations = self.solves = 0
        self.slack, self.error, self.missed, self.solve_time = 0.0, "", False, 0.0
        self.fresh = False

    def solve(self, t: float) -> None:
        """Solve the step (module doc); the answer is in the solution buffer.

        Args:
            t: Time of the step [s] (for the fallback's messages).

        Raises:
            InfeasibleError: The policy is ``raise`` and the QP failed.
        """
        backend, lmi, se = self.backend, self.lmi, self.se
        t0 = self._clock()
        fresh = False
        solves = 1
        if se is not None:
            se.begin(self._next)
        status = backend.solve(not self._refining)
        iterations = backend.iterations
        if status is not QpStatus.SOLVED and se is not None and se.drop():
            status = backend.solve(not self._refining)  # again without carried margins
            iterations += backend.iterations
            solves += 1
        if status is QpStatus.SOLVED and self._refining:
            for _ in range(self.max_rounds):
                changed = lmi.refine(self._kdot) if lmi is not None else False
                if not changed and se is not None:
                    self._next()
                    fresh = True
                    changed = se.tighten()
                if not changed:
                    break
                status = backend.solve(verify=False)
                fresh = False
                iterations += backend.iterations
                solves += 1
                if status is not QpStatus.SOLVED and se is not None and se.drop():
                    status = backend.solve(verify=False)  # the cuts without carried margins
                    iterations += backend.iterations
                    solves += 1
                if status is not QpStatus.SOLVED:
                    break
            if status is QpStatus.SOLVED:  # the answer kept, against every row
                status = backend.verify()
        self.qp_status = status
        self.missed = status is QpStatus.MAX_ITER or status is QpStatus.TIME_LIMIT
        if status is QpStatus.SOLVED:
            self.status, self.slack, self.error = StepStatus.OPTIMAL, 0.0, ""
        else:
            self.error = backend.error
            z, self.slack, extra, self.status = self.fallback.solve(t, status, self.error)
            np.copyto(self.z, z)
            iterations += extra
            solves += 1
            fresh = False
        self.iterations, self.solves, self.fresh = iterations, solves, fresh
        self.solve_time = self._clock() - t0


def default_rounds(lmi: LmiRows | None, sample_exact: SampleExact | None) -> int:
    """The default round budget: the LMI block's refinement rounds plus the sample-exact ones."""
    return (lmi.refine_rounds if lmi is not None else 0) + (ROUNDS if sample_exact else 0)
