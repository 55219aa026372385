"""Fixed-step closed-loop simulation (design §5).

Every dt the filter is called once; the plant is integrated with classic RK4 under zero-order
hold of u (time-varying plant data is evaluated inside the RK4 stages), and the filter advances
its own parameter k. One row is recorded per sample, including the final one (whose input
columns are NaN because no input is applied after it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.errors import ProblemError
from pcbf_rt.filter import SafetyFilter

Plant = Callable[[float, FloatArray, FloatArray], FloatArray]


@dataclass
class Trajectory:
    """A recorded closed-loop run; row i is sample i at time t[i].

    Attributes:
        t: Sample times [s], shape (N+1,).
        x: States, shape (N+1, n).
        k: Parameters before the step, shape (N+1, n_k).
        u_ref: Reference inputs, shape (N+1, m) (NaN in the last row).
        u: Filtered inputs, shape (N+1, m) (NaN in the last row).
        kdot: Parameter velocities, shape (N+1, n_kd) (NaN in the last row).
        pieces: Barrier piece values h_j, shape (N+1, n_pieces).
        h: Composite barrier min_j h_j, shape (N+1,).
        rho: Parameter constraint values ρ_i, shape (N+1, n_rho).
        status: Step status per sample ('' in the last row).
        solve_us: Solver wall time per step in [µs] (NaN in the last row).
        slack: Slack used per step (0 unless relaxed).
        guard_scale: Fraction of the k-step kept by the guard.
        deadline_missed: Whether the step missed its iteration/time budget (False last row).
        iterations: Solver iterations of the step, all solves summed (0 in the last row).
        reports: Numbers reported by row blocks (LMI eigenvalues, …), shape (N+1, n_reports)
            (NaN in the last row).
        state_names: Names of x's columns.
        param_names: Names of k's columns.
        input_names: Names of u's columns.
        piece_names: Names of the barrier pieces.
        rho_names: Names of the parameter constraints.
        report_names: Names of the report columns.
    """

    t: FloatArray
    x: FloatArray
    k: FloatArray
    u_ref: FloatArray
    u: FloatArray
    kdot: FloatArray
    pieces: FloatArray
    h: FloatArray
    rho: FloatArray
    status: list[str]
    solve_us: FloatArray
    slack: FloatArray
    guard_scale: FloatArray
    deadline_missed: np.ndarray
    iterations: np.ndarray
    reports: FloatArray
    state_names: tuple[str, ...]
    param_names: tuple[str, ...]
    input_names: tuple[str, ...]
    piece_names: tuple[str, ...]
    rho_names: tuple[str, ...]
    report_names: tuple[str, ...]

    @property
    def steps(self) -> int:
        """Number of filter calls (samples − 1)."""
        return len(self.t) - 1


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


def simulate(
    flt: SafetyFilter,
    x0: Any,
    horizon: float,
    u_ref: Callable[[float], Any],
    *,
    plant: Plant | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Trajectory:
    """Run the filter in closed loop for ``horizon`` seconds from ``x0``.

    The filter keeps its current parameter (call ``flt.reset(k0)`` first for a fresh run).

    Args:
        flt: The safety filter; its ``dt`` is the step.
        x0: Initial state, shape (n,).
        horizon: Final time [s] (> 0); the number of steps is round(horizon / dt).
        u_ref: Reference input as a function of time → shape (m,) or scalar.
        plant: Plant right-hand side (t, x, u) → ẋ; the problem's f(x) + g(x)u by default.
        progress: Called as ``progress(step, steps)`` after each step.

    Returns:
        The recorded trajectory.
    """
    problem = flt.problem
    dt = flt.dt
    if not (math.isfinite(horizon) and horizon > 0):
        raise ProblemError(f"horizon must be finite and > 0 [s], got {horizon!r}")
    steps = max(1, round(horizon / dt))
    if plant is None:
        def plant(t: float, x: FloatArray, u: FloatArray) -> FloatArray:
            return problem.xdot(x, u)
    n, m = problem.n_x, problem.n_u
    n_k, n_kd = problem.space.dim, problem.space.tangent_dim
    n_pieces, n_rho = len(problem.barrier), len(problem.rho)
    N = steps + 1
    nan = math.nan
    traj = Trajectory(
        t=np.arange(N, dtype=np.float64) * dt, x=np.full((N, n), nan), k=np.full((N, n_k), nan),
        u_ref=np.full((N, m), nan), u=np.full((N, m), nan), kdot=np.full((N, n_kd), nan),
        pieces=np.full((N, n_pieces), nan), h=np.full(N, nan), rho=np.full((N, n_rho), nan),
        status=[""] * N, solve_us=np.full(N, nan), slack=np.zeros(N), guard_scale=np.ones(N),
        deadline_missed=np.zeros(N, dtype=bool), iterations=np.zeros(N, dtype=np.int64),
        reports=np.full((N, len(flt.report_names)), nan),
        state_names=tuple(problem.state_names or ()),
        param_names=tuple(problem.param_names or ()),
        input_names=tuple(problem.input_names or ()),
        piece_names=tuple(p.name for p in problem.barrier),
        rho_names=tuple(c.name for c in problem.rho),
        report_names=flt.report_names)
    x = np.array(x0, dtype=np.float64).reshape(n)
    for i in range(steps):
        t = float(traj.t[i])
        ur = np.broadcast_to(np.asarray(u_ref(t), dtype=np.float64), (m,))
        u = flt(x, ur, t)
        rec = flt.last
        assert rec is not None
        traj.x[i] = x
        traj.k[i] = rec.k
        traj.u_ref[i] = ur
        traj.u[i] = u
        traj.kdot[i] = rec.kdot
        traj.pieces[i] = rec.pieces
        traj.h[i] = rec.h
        traj.rho[i] = rec.rho
        traj.status[i] = rec.status.value
        traj.solve_us[i] = rec.solve_time * 1e6
        traj.slack[i] = rec.slack
        traj.guard_scale[i] = rec.guard_scale
        traj.deadline_missed[i] = rec.deadline_missed
        traj.iterations[i] = rec.iterations
        traj.reports[i] = rec.reports
        x = rk4_step(plant, t, x, u, dt)
        if progress is not None:
            progress(i + 1, steps)
    t_end = float(traj.t[-1])
    traj.x[-1] = x
    traj.k[-1] = flt.k
    traj.h[-1] = flt.barrier.evaluate(x, traj.k[-1], t_end, traj.pieces[-1])
    flt.rho_rows.evaluate(traj.k[-1], t_end, traj.rho[-1])
    return traj
