"""The embeddable safety filter: compile once, one call per control step (paper Problem 2).

    flt = SafetyFilter(model, backend="daqp", dt=0.01)
    u = flt(x, u_ref, t)     # solves eq. (9), advances k by dt, returns the safe input
    flt.last                 # StepRecord of that call

One call: check the arguments; one evaluation writes every row, value and LMI matrix
(:mod:`pcbf_rt.evaluation`); the LMI block lays its eigen-cuts out; the warm-started solve
with its refinement and sample-exact rounds (:mod:`pcbf_rt.stepsolve`); the guard on k⁺
(:mod:`pcbf_rt.guard`); the record. On the native engine (:mod:`pcbf_rt.native`) everything
between the argument checks and the record is one compiled call on the same buffers.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from pcbf_rt.arguments import check_measured, check_time, check_vector
from pcbf_rt.backends.base import Backend, SolverOptions, make_backend
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.errors import InputError, NativeEngineWarning, ProblemError, UnsafeError
from pcbf_rt.filter_native import _OPTIMAL, NativeSteps
from pcbf_rt.filter_parts import compile_parts
from pcbf_rt.record import InfeasiblePolicy, StepRecord, StepStatus

__all__ = ["ENGINES", "SafetyFilter"]

_INF = math.inf
ENGINES = ("auto", "native", "python")
"""``auto``: native where it can run, else Python (saying why); ``native``: native or a
``ProblemError``; ``python``: the reference engine."""


class SafetyFilter(NativeSteps):
    """PCBF-QP safety filter with a compiled, warm-started QP.

    Attributes:
        layout: Dimensions and names of the problem (:class:`~pcbf_rt.evaluation.ModelLayout`).
        dt: Control period in [s].
        qp: The compiled QP (buffers of the current step).
        backend: The warm-started solver backend.
        safe_tol: Tolerance of the safe-set test of every sample [units of h, ρ, λ].
        engine: Which engine runs the step and why.
        last: Record of the last successful call (None before the first).
    """

    def __init__(
        self,
        problem: Any,
        backend: str | Backend = "daqp",
        dt: float = 0.01,
        *,
        k0: Any = None,
        infeasible: str | InfeasiblePolicy = InfeasiblePolicy.SLACK,
        solver_options: SolverOptions | None = None,
        guard: bool = True,
        sample_exact: bool = True,
        safe_tol: float = 1e-6,
        max_refine_rounds: int | None = None,
        fallback_backend: str = "daqp",
        deadline: float | None = None,
        clock: Callable[[], float] = time.perf_counter,
        engine: str | None = None,
    ) -> None:
        """Compile ``problem`` and set the backend up once.

        Args:
            problem: A symbolic :class:`~pcbf_rt.symbolic.Model` or a callable
                :class:`~pcbf_rt.problem.Problem`.
            backend: ``daqp`` (default), ``osqp``, ``proxsuite``, ``piqp``,
                ``qpsolvers:<solver>``, or a not-yet-set-up :class:`Backend` instance.
            dt: Control period in [s] (> 0); every γ of a linear class-K function must satisfy
                γ·dt ≤ 1 (the one-step conditions keep φ⁺ ≥ (1 − γ·dt)·φ ≥ 0).
            k0: Initial parameter, shape (n_k,); the problem's by default.
            infeasible: Policy when the QP cannot be solved: ``"slack"`` (default),
                ``"hold"`` or ``"raise"`` (see :mod:`pcbf_rt.fallback`); ``"raise"`` also
                raises :class:`~pcbf_rt.errors.UnsafeError` on a sample outside the safe set.
            solver_options: Shared tolerance / iteration / time budget.
            guard: Keep every parameter constraint ≥ −τ at every sample by backtracking the
                k-step (docs/sampled.md).
            sample_exact: Check the one-step conditions after each solve and tighten the
                default rows by the measured truncation (docs/sampled.md).
            safe_tol: A sample is inside the safe set if h, every ρ_i and every λ_min R_l are
                ≥ −safe_tol (> 0).
            max_refine_rounds: Most re-solves per step (LMI refinement and sample-exact
                rounds together); by default the LMI block's rounds plus 6.
            fallback_backend: Solver of the slack relaxation on failed steps (DAQP: a failure
                is not retried with the solver that just failed).
            deadline: Per-call solver time budget [s]; a call whose solves take longer is
                reported (``StepRecord.deadline_missed``). Solvers that support a time
                limit (DAQP, OSQP) also get it, unless ``solver_options`` sets one.
            clock: Time source of ``solve_time`` and the deadline, in [s]
                (``time.perf_counter``; a test injects its own).
            engine: ``auto`` (the native engine where a C compiler, DAQP's C interface and
                a symbolic model allow it, else Python with a ``NativeEngineWarning``
                naming why), ``native`` or ``python`` (:data:`ENGINES`; ``flt.engine`` says
                which runs and why). None: ``$PCBF_RT_ENGINE`` if set, else ``auto``.

        Raises:
            ProblemError: For an invalid problem, dt, policy, engine, or γ·dt > 1, or
                ``engine="native"`` where it cannot run.
            BackendError: For an unknown backend name.
        """
        if engine is None:
            engine = os.environ.get("PCBF_RT_ENGINE", "auto")
            if engine not in ENGINES:
                raise ProblemError(f"$PCBF_RT_ENGINE = {engine!r} unknown; allowed: "
                                   f"{', '.join(ENGINES)}")
        if engine not in ENGINES:
            raise ProblemError(f"engine {engine!r} unknown; allowed: {', '.join(ENGINES)}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ProblemError(f"dt must be finite and > 0 [s], got {dt!r}")
        try:
            self.policy = InfeasiblePolicy(infeasible)
        except ValueError:
            allowed = ", ".join(p.value for p in InfeasiblePolicy)
            raise ProblemError(f"infeasible policy {infeasible!r} unknown; allowed: "
                               f"{allowed}") from None
        if not (math.isfinite(safe_tol) and safe_tol > 0):
            raise ProblemError(f"safe_tol must be finite and > 0, got {safe_tol!r}")
        if deadline is not None and not (math.isfinite(deadline) and deadline > 0):
            raise ProblemError(f"deadline must be finite and > 0 [s], got {deadline!r}")
        self.dt = float(dt)
        self.safe_tol = float(safe_tol)
        self.deadline = _INF if deadline is None else float(deadline)
        if deadline is not None and (solver_options is None or not solver_options.time_limit):
            solver_options = replace(solver_options or SolverOptions(), time_limit=deadline)
        if isinstance(backend, Backend):
            self.backend, self.backend_name = backend, backend.name
        else:
            self.backend, self.backend_name = make_backend(backend, solver_options), backend
        compile_parts(self, problem, solver_options, fallback_backend, max_refine_rounds,
                      guard, sample_exact, clock)
        self._native = self._fast = None
        self.engine = "python: the reference engine (engine='python')"
        if engine != "python":
            self._attach_native(engine, clock)
        self._k0 = self._check_k(self.layout.k0 if k0 is None else k0, "k0")
        self.reset(self._k0)

    def _attach_native(self, engine: str, clock: Callable[[], float]) -> None:
        from pcbf_rt.native import pycall
        from pcbf_rt.native.build import BuildError
        from pcbf_rt.native.engine import attach, unsupported

        why = unsupported(self)
        if why is None:
            try:
                self._native = attach(self, clock)
                self._bind_native()
            except BuildError as exc:
                why = str(exc)
                if engine == "auto":
                    warnings.warn(f"pcbf_rt runs this filter on the Python engine: {why}",
                                  NativeEngineWarning, stacklevel=3)
        if self._native is None:
            if engine == "native":
                raise ProblemError(f"engine 'native' cannot run this filter: {why}")
            self.engine = f"python: {why}"
            return
        nat = self._native
        blas = "" if nat.numpy_blas else (
            "; NumPy's BLAS not found: products by the step's own loops, which may round "
            "differently from the Python engine")
        try:
            self._fast = pycall.bind(self)
            via = ""
        except BuildError as exc:
            via = f"; called through ctypes: {exc}"
        self.engine = f"native: one compiled call per step (model {nat.model.path}){blas}{via}"

    # ------------------------------------------------------------------ state
    @property
    def guard(self) -> bool:
        """Whether the sample-exact guard backtracks the k-step (docs/sampled.md)."""
        return self._guard.enabled

    @guard.setter
    def guard(self, on: bool) -> None:
        self._guard.enabled = bool(on)
        if self._native is not None:
            self._native.set_guard(bool(on))

    @property
    def guard_tol(self) -> float:
        """The guard's tolerance τ = 1e-12 + the backend's row accuracy."""
        return self._guard.tau

    @property
    def k(self) -> FloatArray:
        """Current parameter (a copy), shape (n_k,)."""
        return self._k.copy()

    def reset(self, k0: Any = None) -> None:
        """Restart from parameter ``k0`` (the filter's initial one if None) as a fresh filter.

        The QP buffers return to their compiled state, margins to zero and the solver is set
        up again, so a replay after ``reset()`` repeats a fresh filter's bit for bit.

        Raises:
            InputError: If ``k0`` has the wrong shape or is not finite (state unchanged).
        """
        k = self._k0 if k0 is None else self._check_k(k0, "k0")
        self._reset_parts()
        if self._native is not None:
            self._native.reset()
        self._k[:] = k
        self._t_last = -_INF
        self._last, self._last_raw = None, None

    @property
    def last(self) -> StepRecord | None:
        """Record of the last successful call (None before the first or after a reset)."""
        if self._last is None and self._last_raw is not None:
            self._last = self._native_record(*self._last_raw)
        return self._last

    def _check_k(self, k: Any, argument: str) -> FloatArray:
        n = self.layout.n_k
        arr = np.array(k, dtype=np.float64).reshape(-1) if np.ndim(k) <= 1 else None
        if arr is None or arr.shape != (n,):
            raise InputError(argument, f"must have shape ({n},), got {np.shape(k)}")
        if not np.isfinite(arr).all():
            raise InputError(argument, f"must be finite, got {arr.tolist()}")
        for i, j in self.layout.unit_pairs:  # rotations stay on SO(2) (symbolic/lie.py)
            if abs(arr[i] * arr[i] + arr[j] * arr[j] - 1.0) > 1e-9:
                names = self.layout.param_names
                raise InputError(argument, f"({names[i]}, {names[j]}) = ({float(arr[i])!r}, "
                                           f"{float(arr[j])!r}) is not a unit vector "
                                           "(a rotation)")
        return arr

    # ------------------------------------------------------------------- step
    def __call__(self, x: Any, u_ref: Any, t: float, w: Any = None) -> FloatArray:
        """Filter ``u_ref`` at state ``x``, time ``t`` and measured inputs ``w``; advance k.

        Args:
            x: State, shape (n,).
            u_ref: Reference input, shape (m,) (a scalar when m = 1).
            t: Time in [s]; must not decrease between calls.
            w: Measured inputs, shape (n_w,) (omit when the model has none).

        Returns:
            The safe input u, shape (m,) (also ``self.last.u``).

        Raises:
            InputError: Bad x, u_ref, t or w; the filter state (k, warm start) is unchanged.
            ModelError: The model's numbers are not finite, naming the declaration.
            InfeasibleError: The QP failed and the policy is ``"raise"``; state unchanged.
            UnsafeError: The sample is outside the safe set and the policy is ``"raise"``.
        """
        if type(t) is float and self._t_last <= t < _INF:
            tf = t
        else:
            tf = check_time(t, self._t_last)
        fast = self._fast
        if fast is not None:  # the native call as one builtin (pcbf_rt/native/pycall.py)
            data = fast(x, u_ref, tf, w)
            if data is not None:
                if type(data) is int:
                    return self._native_after(data, tf, x, u_ref, w)
                self._last, self._last_raw = None, (tf, data, _OPTIMAL, 0.0, "")
                self._t_last = tf
                return data[self._u_slice]
        if self._native is not None:
            return self._native_call(x, u_ref, tf, w)
        check_vector(x, self._n_x, "x", self._x, self._x_flat)
        check_vector(u_ref, self._n_u, "u_ref", self._uref, self._uref_flat)
        if self._n_w or w is not None:
            check_measured(w, self.layout, self._w, self._w_scratch)
        self._t[0] = tf
        self._eval_rows()
        margin, checksum = self._stats.tolist()
        if checksum - checksum != 0.0:  # not finite: name the declaration, or go on
            self._name_bad()
        if self._big_lmis:
            margin = min(margin, self._big_lam_min())
        safe = margin >= -self.safe_tol
        if not safe and self.policy is InfeasiblePolicy.RAISE:
            raise UnsafeError(self._unsafe_text(tf, margin))
        if self._lmi is not None:
            self._lmi.fill()
        solver = self._solver
        solver.solve(tf)
        if not solver.fresh:
            self._eval_next()
        scale, k_ok = self._guard.step()
        if self._lmi is not None:
            self._lmi.report(self._reports, self._kdot)
        status = solver.status
        if status is StepStatus.OPTIMAL and not (safe and k_ok):
            status = StepStatus.UNSAFE  # never "optimal" outside the safe set
        error = solver.error if k_ok else self._guard_text(solver.error)
        if self._se is not None and self._se.rounds and status is StepStatus.OPTIMAL:
            missed_by = self._se.shortfall()
            error = f"{error}; {missed_by}" if error and missed_by else error or missed_by
        missed = solver.missed or solver.solve_time > self.deadline
        data = self._snap.copy()  # the record holds this step's margins: carry after it
        if self._se is not None:
            self._se.carry(solver.status is StepStatus.OPTIMAL)
        record = StepRecord(tf, data, self._spec, status, solver.qp_status,
                            min(self._pieces.tolist()), solver.slack, solver.iterations,
                            solver.solves, solver.solve_time, scale, error, missed, safe,
                            self._se.rounds if self._se is not None else 0)
        self._k_bytes[:] = self._k_next_bytes
        self._t_last = tf
        self._last, self._last_raw = record, None
        return data[self._u_slice]

