"""The embeddable safety filter: compile once, one call per control step (paper Problem 2).

flt = SafetyFilter(problem, backend="daqp", dt=0.01)
u = flt(x, u_ref, t)     # solves eq. (9), advances k by dt, returns the safe input
flt.last                 # StepRecord of that call
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import replace
from typing import Any

import numpy as np

from pcbf_rt.arguments import check_time, check_vector
from pcbf_rt.backends.base import Backend, QpStatus, SolverOptions, make_backend
from pcbf_rt.compiler import CompiledQP
from pcbf_rt.constraints.barrier import MinBarrier
from pcbf_rt.constraints.base import FloatArray, Layout, RowBlock, StepContext, flat_view
from pcbf_rt.constraints.inputs import InputRows
from pcbf_rt.constraints.param import ParamRows
from pcbf_rt.errors import ProblemError
from pcbf_rt.fallback import Fallback
from pcbf_rt.kstep import GUARD_TOL, KStep
from pcbf_rt.problem import Problem
from pcbf_rt.record import InfeasiblePolicy, RecordSpec, StepRecord, StepStatus

__all__ = ["GUARD_TOL", "PHASES", "SafetyFilter"]

_INF = math.inf
_tuple_new = tuple.__new__
_clock = time.perf_counter


PHASES = ("checks", "dynamics", "rows", "solver", "guard", "record")
"""The parts of one call timed by :meth:`SafetyFilter.record_phases`: input checks; f(x) and
g(x) (only when a block reads them); row filling (every block's model evaluation — pieces, ρ,
R(k) — and rows, the finiteness check, q); the solver (solves with their verification,
refinement rounds, fallback); the blocks' reports, the retraction and the sample-exact guard;
and the record."""


class SafetyFilter(KStep):
    """PCBF-QP safety filter with a compiled, warm-started QP.

    Attributes:
        problem: The problem definition.
        dt: Control period in [s].
        qp: The compiled QP (buffers of the current step).
        backend: The warm-started solver backend.
        last: Record of the last successful call (None before the first).
    """

    def __init__(
        self,
        problem: Problem,
        backend: str | Backend = "daqp",
        dt: float = 0.01,
        *,
        k0: Any = None,
        infeasible: str | InfeasiblePolicy = InfeasiblePolicy.SLACK,
        solver_options: SolverOptions | None = None,
        guard: bool = True,
        max_refine_rounds: int | None = None,
        fallback_backend: str = "daqp",
        deadline: float | None = None,
    ) -> None:
        """Compile ``problem`` and set the backend up once.

        Args:
            problem: The PCBF-QP problem.
            backend: ``daqp`` (default), ``osqp``, ``proxsuite``, ``piqp``,
                ``qpsolvers:<solver>``, or a not-yet-set-up :class:`Backend` instance.
            dt: Control period in [s] (> 0); the step's k-update and sampled-data rows use it.
            k0: Initial parameter, shape (n_k,); the problem's ``k0`` by default.
            infeasible: Policy when the QP cannot be solved: ``"slack"`` (default),
                ``"hold"`` or ``"raise"`` (see :mod:`pcbf_rt.fallback`).
            solver_options: Shared tolerance / iteration / time budget.
            guard: Keep every parameter constraint ≥ 0 at every sample by backtracking the
                k-step (design §5).
            max_refine_rounds: Upper bound on re-solves requested by blocks' ``refine`` per
                step; by default the sum of the blocks' ``refine_rounds``.
            fallback_backend: Solver of the slack relaxation on failed steps. DAQP by default
                whatever the main backend: a failure is not retried with the solver that just
                failed, and on this degenerate QP (many slacks at their bound, a large linear
                penalty) OSQP and ProxSuite were measured failing cold on 4 % and 3 % of the
                steps of a replay and PIQP on some, DAQP on none.
            deadline: Per-call solver time budget [s]; a call whose solves take longer is
                reported (``StepRecord.deadline_missed``). Solvers that support a time
                limit (DAQP, OSQP) also get it, unless ``solver_options`` sets one.

        Raises:
            ProblemError: For invalid dt or policy.
            BackendError: For an unknown backend name.
        """
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ProblemError(f"dt must be finite and > 0 [s], got {dt!r}")
        try:
            self.policy = InfeasiblePolicy(infeasible)
        except ValueError:
            allowed = ", ".join(p.value for p in InfeasiblePolicy)
            raise ProblemError(f"infeasible policy {infeasible!r} unknown; allowed: "
                               f"{allowed}") from None
        self.problem = problem
        self.dt = float(dt)
        space = problem.space
        self.layout = Layout(problem.n_x, problem.n_u, space.dim, space.tangent_dim)
        # Blocks are bound to this filter's buffers and pieces may keep per-step state, so the
        # filter compiles its own copy (one deepcopy keeps cross-references between pieces,
        # constraints and blocks): two filters of one Problem never share rows.
        pieces, rho, extra = copy.deepcopy((problem.barrier, problem.rho, problem.blocks))
        self.barrier = MinBarrier(pieces, problem.alpha_fn)
        self.rho_rows = ParamRows(rho, problem.alpha_rho_fn)
        blocks: list[RowBlock] = [InputRows(problem.inputs), self.barrier, self.rho_rows,
                                  *extra]
        self._refining = [b for b in blocks if type(b).refine is not RowBlock.refine]
        self._has_refining = bool(self._refining)
        self._reporting = [b for b in blocks if b.report_names]
        self.report_names: tuple[str, ...] = tuple(n for b in self._reporting
                                                   for n in b.report_names)
        # one snapshot buffer per step: the record's arrays are views of its copy, and
        # k, k_next, piece values, ρ values and reports live in it in place
        n_pieces, n_rho = len(self.barrier.pieces), len(self.rho_rows.constraints)
        self._spec = spec = RecordSpec.make(problem.n_u, space.tangent_dim, space.dim,
                                            n_pieces, n_rho, len(self.report_names))
        self._snap = snap = np.zeros(spec.size)
        self._u_slice = spec.u
        self._z_view = snap[:self.layout.n_z]
        self._z_view_bytes = self._z_view.data.cast("B")
        self._z_src: FloatArray | None = None  # the backend's buffer while shared (_share_z)
        self._z_src_bytes = self._z_view_bytes
        self._kdot_view = snap[spec.kdot]
        self.barrier.use_buffers(snap[spec.pieces], snap[spec.imposed])
        self.rho_rows.use_buffer(snap[spec.rho])
        self._report_views: list[FloatArray] = []
        off = spec.reports.start
        for b in self._reporting:
            self._report_views.append(snap[off:off + len(b.report_names)])
            off += len(b.report_names)
        self.qp = CompiledQP(self.layout, blocks, problem.W, problem.mu, problem.V)
        self._q_diag, self._q_flat = self.qp.reference_weights()
        self._q_w0 = self._q_diag[0] if self._q_diag is not None and problem.n_u == 1 else None
        live = self.qp.fill_blocks
        self._guarded = [b for b in live if type(b).guard_margin is not RowBlock.guard_margin]
        self._check_guard = False
        self.guard = guard
        self.max_refine_rounds = (sum(b.refine_rounds for b in blocks)
                                  if max_refine_rounds is None else max_refine_rounds)
        if deadline is not None and not (math.isfinite(deadline) and deadline > 0):
            raise ProblemError(f"deadline must be finite and > 0 [s], got {deadline!r}")
        self.deadline = math.inf if deadline is None else float(deadline)
        if deadline is not None and (solver_options is None or not solver_options.time_limit):
            solver_options = replace(solver_options or SolverOptions(), time_limit=deadline)
        if isinstance(backend, Backend):
            self.backend = backend
            self.backend_name = backend.name
        else:
            self.backend = make_backend(backend, solver_options)
            self.backend_name = backend
        self.backend.setup(self.qp)
        self._bind_guard(self.backend.row_tol)
        qp = self.qp  # the buffers as compiled: reset() restores them before a new setup
        self._qp_initial = (qp.A.copy(), qp.lo.copy(), qp.hi.copy(), qp.q.copy())
        self.fallback = Fallback(self.qp, self.policy, fallback_backend, solver_options)
        self._ctx = ctx = StepContext(self.layout, self.dt)
        self._share_z()
        self._bind_k_step(space, snap[spec.k], snap[spec.k_next])
        self._k[:] = problem.check_k(problem.k0 if k0 is None else k0, "k0")
        ctx.k = self._k  # the step's k is read in place (never written by blocks)
        self._uref = np.zeros(problem.n_u)
        self._uref_flat = flat_view(self._uref)
        self._x_flat = flat_view(ctx.x)
        self._n_x, self._n_u = problem.n_x, problem.n_u
        self._t_last = -math.inf
        self._marks: list[int] | None = None
        self.last: StepRecord | None = None

    # ------------------------------------------------------------------ state
    @property
    def guard(self) -> bool:
        """Whether the sample-exact guard backtracks the k-step (design §5)."""
        return self._guard

    @guard.setter
    def guard(self, on: bool) -> None:
        self._guard = bool(on)
        self._check_guard = self._guard and bool(self._guarded)

    @property
    def blocks(self) -> tuple[RowBlock, ...]:
        """The compiled row blocks of this filter, in row order (the filter's own copies)."""
        return self.qp.blocks

    def block(self, name: str) -> RowBlock:
        """The compiled row block called ``name`` (e.g. ``"lmi"``, ``"barrier"``, ``"rho"``).

        Raises:
            KeyError: Naming the allowed block names.
        """
        for b in self.qp.blocks:
            if b.name == name:
                return b
        raise KeyError(f"no block {name!r}; blocks: {', '.join(b.name for b in self.qp.blocks)}")

    @property
    def k(self) -> FloatArray:
        """Current parameter (a copy), shape (n_k,)."""
        return self._k.copy()

    def reset(self, k0: Any = None) -> None:
        """Restart from parameter ``k0`` (the problem's default if None) as a fresh filter.

        The QP buffers return to their compiled state and the solver is set up again
        (``Backend.reset``), so a replay after ``reset()`` repeats a fresh filter's bit for bit
        on the QP backends (daqp, osqp, proxsuite, piqp; the exact-SDP backend keeps its
        conic model, updated in place).

        Args:
            k0: New parameter, shape (n_k,).

        Raises:
            InputError: If ``k0`` has the wrong shape or is not finite (state unchanged).
        """
        k = self.problem.check_k(self.problem.k0 if k0 is None else k0, "k0")
        self._k[:] = k
        self._k_next[:] = k
        self._t_last = -math.inf
        self.last = None
        for block in self.qp.blocks:
            block.reset()
        for buf, initial in zip((self.qp.A, self.qp.lo, self.qp.hi, self.qp.q),
                                self._qp_initial, strict=True):
            np.copyto(buf, initial)
        self.backend.reset()
        self._share_z()
        self.fallback.reset()

    def _share_z(self) -> None:
        """Let the blocks read the backend's solution buffer as ``ctx.z`` (no copy per solve).

        Only the filter writes ``ctx.z`` otherwise (a fallback answer, before the reports), and
        a backend overwrites its ``z`` at its next solve. A backend that replaces its buffer
        breaks the identity, and the filter then copies as before.
        """
        z = self.backend.z
        if isinstance(z, np.ndarray) and z.shape == (self.layout.n_z,) and z.dtype == np.float64:
            self._ctx.z = z
            if z.flags.c_contiguous:  # the record's copy of z as one byte copy
                self._z_src, self._z_src_bytes = z, z.data.cast("B")

    # --------------------------------------------------------------- checking
    def record_phases(self, marks: list[int] | None) -> None:
        """Append ``time.perf_counter_ns()`` stamps to ``marks`` during each call (or stop).

        A call appends len(:data:`PHASES`) + 1 stamps: before the input checks, then after
        each phase. For benchmarks (``pcbf_rt.bench.breakdown``); costs nothing when off.

        Args:
            marks: The list to append to, or None to stop recording.
        """
        self._marks = marks

    # ------------------------------------------------------------------- step
    def __call__(self, x: Any, u_ref: Any, t: float) -> FloatArray:
        """Filter ``u_ref`` at state ``x`` and time ``t``; advance k by one step.

        Args:
            x: State, shape (n,).
            u_ref: Reference input, shape (m,) (a scalar when m = 1).
            t: Time in [s]; must not decrease between calls.

        Returns:
            The safe input u, shape (m,) (also ``self.last.u``).

        Raises:
            InputError: Bad x, u_ref or t; the filter state (k, warm start) is unchanged.
            ModelError: A user function failed, naming the constraint; state unchanged.
            InfeasibleError: The QP failed and the policy is ``"raise"``; state unchanged.
        """
        marks = self._marks
        if marks is not None:
            marks.append(time.perf_counter_ns())
        ctx = self._ctx
        qp = self.qp
        # a float t in order needs no call
        if type(t) is float and self._t_last <= t < _INF:
            tf = t
        else:
            tf = check_time(t, self._t_last)
        xs = check_vector(x, self._n_x, "x", ctx.x, self._x_flat)
        us = check_vector(u_ref, self._n_u, "u_ref", self._uref, self._uref_flat)
        ctx.xs = xs
        ctx.ks = self._k.tolist()
        ctx.t = tf
        if marks is not None:
            marks.append(time.perf_counter_ns())
        if qp.uses_dynamics:
            problem = self.problem
            ctx.fx[:] = problem.drift(ctx.x)
            ctx.gx[:] = problem.input_matrix(ctx.x)
        if marks is not None:
            marks.append(time.perf_counter_ns())
        qp.fill(ctx)
        if self._q_w0 is not None:  # one input: q[0] = −2W·u_ref
            self._q_flat[0] = self._q_w0 * us[0]
        elif self._q_diag is not None:  # q = −2W·u_ref for diagonal W, item by item
            qf = self._q_flat
            for i, (w, u) in enumerate(zip(self._q_diag, us, strict=True)):
                qf[i] = w * u
        else:
            qp.set_reference(self._uref)
        if marks is not None:
            marks.append(time.perf_counter_ns())

        backend = self.backend
        t0 = _clock()
        refining = self._has_refining
        qp_status = backend.solve(not refining)
        iterations = backend.iterations
        solves = 1
        if qp_status is QpStatus.SOLVED and refining:
            if ctx.z is not backend.z:  # blocks read the answer from ctx.z (see _share_z)
                np.copyto(ctx.z, backend.z)
            for _ in range(self.max_refine_rounds):
                changed = False
                for block in self._refining:
                    changed = block.refine(ctx) or changed
                if not changed:
                    break
                qp_status = backend.solve(verify=False)
                iterations += backend.iterations
                solves += 1
                if qp_status is not QpStatus.SOLVED:
                    break
                if ctx.z is not backend.z:
                    np.copyto(ctx.z, backend.z)
            if qp_status is QpStatus.SOLVED:  # the answer kept, against every row
                qp_status = backend.verify()
        error = backend.error
        slack = 0.0
        missed = qp_status is QpStatus.MAX_ITER or qp_status is QpStatus.TIME_LIMIT
        if qp_status is QpStatus.SOLVED:
            z = backend.z
            status = StepStatus.OPTIMAL
        else:
            z, slack, extra, status = self.fallback.solve(tf, qp_status, error)
            iterations += extra
            solves += 1
        solve_time = _clock() - t0
        missed = missed or solve_time > self.deadline
        if marks is not None:
            marks.append(time.perf_counter_ns())

        if self._reporting:
            if ctx.z is not z:  # shared with the backend (_share_z): already the answer
                np.copyto(ctx.z, z)
            for block, view in zip(self._reporting, self._report_views, strict=True):
                block.report(view)
        if z is self._z_src:
            self._z_view_bytes[:] = self._z_src_bytes
        else:
            self._z_view[:] = z
        scale = self._advance_k(self._kdot_view, tf)
        if marks is not None:
            marks.append(time.perf_counter_ns())
        data = self._snap.copy()
        # StepRecord's fields in order, without the NamedTuple's Python-level __new__
        record = _tuple_new(StepRecord, (tf, data, self._spec, status, qp_status,
                                         self.barrier.h, slack, iterations, solves,
                                         solve_time, scale, error, missed))
        self._k_bytes[:] = self._k_next_bytes
        self._t_last = tf
        self.last = record
        if marks is not None:
            marks.append(time.perf_counter_ns())
        return data[self._u_slice]  # record.u
