"""Fixed-step closed-loop simulation (docs/sampled.md).

Every dt the filter is called once; the plant is integrated with classic RK4 under zero-order
hold of u (time-varying plant data is evaluated inside the RK4 stages), and the filter advances
its own parameter k. One row is recorded per sample, including the final one (whose input
columns are NaN because no input is applied after it). A long run can be recorded in chunks
handed to a callback (the CLI streams them to disk), so memory does not grow with the horizon.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.errors import ProblemError
from pcbf_rt.filter import SafetyFilter

Plant = Callable[[float, FloatArray, FloatArray], FloatArray]


@dataclass
class Trajectory:
    """A recorded closed-loop run (or a chunk of one); row i is the sample at time t[i].

    Attributes:
        t: Sample times [s], shape (N,).
        x: States, shape (N, n).
        k: Parameters before the step, shape (N, n_k).
        w: Measured inputs, shape (N, n_w).
        u_ref: Reference inputs, shape (N, m) (NaN in the final sample).
        u: Filtered inputs, shape (N, m) (NaN in the final sample).
        kdot: Parameter velocities, shape (N, n_kd) (NaN in the final sample).
        pieces: Barrier piece values h_j, shape (N, n_pieces).
        h: Composite barrier min_j h_j, shape (N,).
        rho: Parameter constraint values ρ_i, shape (N, n_rho).
        safe: Whether the sample is inside the safe set to the filter's safe_tol, shape (N,).
        status: Step status per sample ('' in the final sample).
        solve_us: Solver wall time per step in [µs] (NaN in the final sample).
        slack: Slack used per step (0 unless relaxed).
        guard_scale: Fraction of the k-step kept by the guard.
        deadline_missed: Whether the step missed its iteration/time budget.
        iterations: Solver iterations of the step, all solves summed.
        rounds: Sample-exact re-solves of the step.
        reports: Numbers reported by row blocks, shape (N, n_reports) (NaN in the final sample).
        signals: Scenario signals per sample by name (e.g. the leader position ``d``).
        state_names: Names of x's columns.
        param_names: Names of k's columns.
        input_names: Names of u's columns.
        measured_names: Names of w's columns.
        piece_names: Names of the barrier pieces.
        rho_names: Names of the parameter constraints.
        report_names: Names of the report columns.
        first: Index of this chunk's first sample in the whole run (0 unless chunked).
        last_chunk: Whether the chunk ends with the run's final sample.
        engine: Which engine ran the filter and why (``SafetyFilter.engine``).
    """

    t: FloatArray
    x: FloatArray
    k: FloatArray
    w: FloatArray
    u_ref: FloatArray
    u: FloatArray
    kdot: FloatArray
    pieces: FloatArray
    h: FloatArray
    rho: FloatArray
    safe: np.ndarray
    status: list[str]
    solve_us: FloatArray
    slack: FloatArray
    guard_scale: FloatArray
    deadline_missed: np.ndarray
    iterations: np.ndarray
    rounds: np.ndarray
    reports: FloatArray
    signals: dict[str, FloatArray]
    state_names: tuple[str, ...]
    param_names: tuple[str, ...]
    input_names: tuple[str, ...]
    measured_names: tuple[str, ...]
    piece_names: tuple[str, ...]
    rho_names: tuple[str, ...]
    report_names: tuple[str, ...]
    first: int = 0
    last_chunk: bool = True
    engine: str = ""
    _n: int = field(default=0, repr=False)

    @property
    def steps(self) -> int:
        """Number of filter calls recorded (samples − 1 for a whole run)."""
        return len(self.t) - 1 if self.last_chunk else len(self.t)

    @classmethod
    def empty(cls, flt: SafetyFilter, rows: int, signal_names: tuple[str, ...] = ()
              ) -> Trajectory:
        """Allocate a trajectory of ``rows`` samples for ``flt``'s problem."""
        L = flt.layout
        nan = math.nan

        def full(*shape: int) -> FloatArray:
            return np.full((rows, *shape), nan)

        return cls(
            t=full(), x=full(L.n_x), k=full(L.n_k), w=full(L.n_w), u_ref=full(L.n_u),
            u=full(L.n_u), kdot=full(L.n_kd), pieces=full(len(L.piece_names)), h=full(),
            rho=full(len(L.rho_names)), safe=np.ones(rows, dtype=bool), status=[""] * rows,
            solve_us=full(), slack=np.zeros(rows), guard_scale=np.ones(rows),
            deadline_missed=np.zeros(rows, dtype=bool), iterations=np.zeros(rows, np.int64),
            rounds=np.zeros(rows, np.int64), reports=full(len(flt.report_names)),
            signals={n: full() for n in signal_names}, state_names=L.state_names,
            param_names=L.param_names, input_names=L.input_names,
            measured_names=L.measured_names, piece_names=L.piece_names,
            rho_names=L.rho_names, report_names=flt.report_names, engine=flt.engine)

    def trimmed(self, n: int) -> Trajectory:
        """The first ``n`` samples (views)."""
        return self._map(lambda a: a[:n], self.status[:n])

    def _map(self, cut: Callable[[Any], Any], status: list[str]) -> Trajectory:
        """The same trajectory with ``cut`` applied to every per-sample array."""
        return Trajectory(
            t=cut(self.t), x=cut(self.x), k=cut(self.k), w=cut(self.w), u_ref=cut(self.u_ref),
            u=cut(self.u), kdot=cut(self.kdot), pieces=cut(self.pieces), h=cut(self.h),
            rho=cut(self.rho), safe=cut(self.safe), status=status,
            solve_us=cut(self.solve_us), slack=cut(self.slack),
            guard_scale=cut(self.guard_scale), deadline_missed=cut(self.deadline_missed),
            iterations=cut(self.iterations), rounds=cut(self.rounds), reports=cut(self.reports),
            signals={k: cut(v) for k, v in self.signals.items()},
            state_names=self.state_names, param_names=self.param_names,
            input_names=self.input_names, measured_names=self.measured_names,
            piece_names=self.piece_names, rho_names=self.rho_names,
            report_names=self.report_names, first=self.first, last_chunk=self.last_chunk,
            engine=self.engine)


def rk4_step(plant: Plant, t: float, x: FloatArray, u: FloatArray, dt: float) -> FloatArray:
    """One classic Runge–Kutta 4 step of ẋ = plant(t, x, u) with u held constant.

    Args:
        plant: Right-hand side (t [s], x (n,), u (m,)) → ẋ (n,).
        t: Start time [s].
        x: Start state, shape (n,).
        u: Held input, shape (m,).
        dt: Step [s].

    Returns:
        The state at t + dt, shape (n,).
    """
    k1 = plant(t, x, u)
    k2 = plant(t + 0.5 * dt, x + 0.5 * dt * k1, u)
    k3 = plant(t + 0.5 * dt, x + 0.5 * dt * k2, u)
    k4 = plant(t + dt, x + dt * k3, u)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _feedback(fn: Callable[..., Any]) -> bool:
    """Whether a reference or measurement function takes (t, x) rather than (t)."""
    try:
        params = [p for p in inspect.signature(fn).parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)
                  and p.default is p.empty]
    except (TypeError, ValueError):
        return False
    return len(params) >= 2


def simulate(
    flt: SafetyFilter,
    x0: Any,
    horizon: float,
    u_ref: Callable[..., Any],
    *,
    measured: Callable[..., Any] | None = None,
    plant: Plant | None = None,
    signals: dict[str, Callable[[float], float]] | None = None,
    progress: Callable[[int, int], None] | None = None,
    chunk: int | None = None,
    on_chunk: Callable[[Trajectory], None] | None = None,
) -> Trajectory:
    """Run the filter in closed loop for ``horizon`` seconds from ``x0``.

    The filter keeps its current parameter (call ``flt.reset()`` first for a fresh run).

    Args:
        flt: The safety filter; its ``dt`` is the step.
        x0: Initial state, shape (n,).
        horizon: Final time [s] (> 0); the number of steps is round(horizon / dt).
        u_ref: Reference input as a function of t, or of (t, x) → shape (m,) or scalar.
        measured: The measured inputs w as a function of t or (t, x) (models with w).
        plant: Plant right-hand side (t, x, u) → ẋ; by default the model itself, whose RK4
            step under the applied u the filter has just computed (its prediction x̂⁺).
        signals: Scenario signals recorded per sample (columns of the trajectory).
        progress: Called as ``progress(step, steps)`` after each step.
        chunk: Record at most this many samples at a time (needs ``on_chunk``).
        on_chunk: Receives each full chunk (and the last, partial one); the call then
            returns that last chunk.

    Returns:
        The recorded trajectory (the last chunk when chunked).
    """
    dt = flt.dt
    if not (math.isfinite(horizon) and horizon > 0):
        raise ProblemError(f"horizon must be finite and > 0 [s], got {horizon!r}")
    steps = max(1, round(horizon / dt))
    L = flt.layout
    sigs = signals or {}
    rows = steps + 1 if chunk is None else max(1, min(int(chunk), steps + 1))
    traj = Trajectory.empty(flt, rows, tuple(sigs))
    ref_x, meas_x = _feedback(u_ref), measured is not None and _feedback(measured)
    x = np.array(x0, dtype=np.float64).reshape(L.n_x)
    j = 0
    for i in range(steps + 1):
        t = i * dt
        w = None
        if measured is not None:
            w = np.asarray(measured(t, x) if meas_x else measured(t), dtype=np.float64)
        traj.t[j] = t
        traj.x[j] = x
        for name, fn in sigs.items():
            traj.signals[name][j] = fn(t)
        if i == steps:
            _final(flt, traj, j, x, t, w)
            j += 1
            break
        ur = np.broadcast_to(np.asarray(u_ref(t, x) if ref_x else u_ref(t), dtype=np.float64),
                             (L.n_u,))
        u = flt(x, ur, t, w)
        rec = flt.last
        assert rec is not None
        if w is not None:
            traj.w[j] = w
        traj.k[j] = rec.k
        traj.u_ref[j] = ur
        traj.u[j] = u
        traj.kdot[j] = rec.kdot
        traj.pieces[j] = rec.pieces
        traj.h[j] = rec.h
        traj.rho[j] = rec.rho
        traj.safe[j] = rec.safe
        traj.status[j] = rec.status.value
        traj.solve_us[j] = rec.solve_time * 1e6
        traj.slack[j] = rec.slack
        traj.guard_scale[j] = rec.guard_scale
        traj.deadline_missed[j] = rec.deadline_missed
        traj.iterations[j] = rec.iterations
        traj.rounds[j] = rec.rounds
        traj.reports[j] = rec.reports
        # the model's own RK4 step (the filter's prediction x̂⁺, same formula) unless a plant
        x = flt.predicted_state() if plant is None else rk4_step(plant, t, x, u, dt)
        j += 1
        if progress is not None:
            progress(i + 1, steps)
        if j == rows and on_chunk is not None:
            traj.last_chunk = False
            on_chunk(traj)
            traj = Trajectory.empty(flt, rows, tuple(sigs))
            traj.first = i + 1
            j = 0
    out = traj.trimmed(j)
    out.last_chunk = True
    if on_chunk is not None:
        on_chunk(out)
    return out


def _final(flt: SafetyFilter, traj: Trajectory, j: int, x: FloatArray, t: float,
           w: FloatArray | None) -> None:
    """The final sample: no step, only the state's values at the last k."""
    k = flt.k
    if w is not None:
        traj.w[j] = w
    traj.k[j] = k
    pieces, rho, margin = flt.values(x, k, t, w)
    traj.pieces[j] = pieces
    traj.h[j] = float(pieces.min())
    traj.rho[j] = rho
    traj.safe[j] = margin >= -flt.safe_tol


def pick(traj: Trajectory, idx: list[int]) -> Trajectory:
    """The samples ``idx`` of ``traj`` (copies)."""
    out = traj._map(lambda a: a[idx], [traj.status[i] for i in idx])
    out.first, out.last_chunk = traj.first, traj.last_chunk
    return out


def concat(parts: list[Trajectory]) -> Trajectory:
    """Chunks of one run joined back into one trajectory (in order)."""
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    fields = ("t", "x", "k", "w", "u_ref", "u", "kdot", "pieces", "h", "rho", "safe", "solve_us",
              "slack", "guard_scale", "deadline_missed", "iterations", "rounds", "reports")
    joined: dict[str, Any] = {f: np.concatenate([getattr(p, f) for p in parts]) for f in fields}
    return Trajectory(
        **joined, status=[s for p in parts for s in p.status],
        signals={k: np.concatenate([p.signals[k] for p in parts]) for k in first.signals},
        state_names=first.state_names, param_names=first.param_names,
        input_names=first.input_names, measured_names=first.measured_names,
        piece_names=first.piece_names, rho_names=first.rho_names,
        report_names=first.report_names, first=first.first, last_chunk=parts[-1].last_chunk,
        engine=first.engine)
