"""cbfpy's point-robot obstacle demo: its hand-written floor and cbfpy's own filter.

The QP (:func:`pcbf_rt.bench.problems.point_robot_model`), z = (u, k̇) with u ∈ R³ the force
(unit mass) and k the pinned parameter, cost ‖u − u_ref‖² + μ‖k̇‖², α(h) = 3h; with
p, v the robot's position and velocity and (p_o, v_o) the obstacle's:

* rows 0–2: u unbounded (the demo sets no force limit), kept as rows (−∞, ∞);
* row 3, the obstacle, h = d − T·rᵀn − 0.6 with d = ‖p − p_o‖, n = (p − p_o)/d, r = v_o − v,
  T = 2 s: ∂h/∂v = T·n and ∂h/∂p = n − T·(r − (rᵀn)n)/d, so the row is
  T·nᵀu ≥ −(∂h/∂p)ᵀv − 3h;
* rows 4–6, the walls p_i ≤ 1 as h = −v_i + (1 − p_i): −u_i ≥ v_i − 3h;
* rows 7–9, the walls p_i ≥ −1 as h = v_i + (p_i + 1): u_i ≥ −v_i − 3h;
* rows 10, 11, the pin: k̇ ≥ −k and −k̇ ≥ k (exact under k⁺ = k + dt·k̇: no margin);

the plain continuous-time rows, as cbfpy writes them (no sample-exact margins). The guard keeps
±k⁺ ≥ −τ, which k̇ = 0 always does.

:class:`CbfpyFilter` is the demo's configuration (``CBFConfig`` with the demo's f, g, h_1, h_2
and α) and its jitted ``CBF.safety_filter`` call. Two settings differ from the demo, so that
it solves the same QP to the same accuracy: ``relax_qp=False`` (the hard CBF-QP; the demo
relaxes every row with a penalty) and ``solver_tol=1e-9`` (the demo's 1e-6 left u up to 4e-4
from the QP's answer). cbfpy wants JAX in 64-bit mode with single-threaded Eigen and BLAS;
its method runs in a process with the demo's environment (:data:`CBFPY_ENV`).
"""

from __future__ import annotations

import importlib.util
import math
from typing import Any

import numpy as np

from pcbf_rt.bench import problems as P
from pcbf_rt.bench.hand_base import TAU, WarmDaqp
from pcbf_rt.constraints.base import FloatArray

CBFPY_ENV = {"XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false", "OPENBLAS_NUM_THREADS": "1",
             "JAX_ENABLE_X64": "True", "JAX_PLATFORMS": "cpu"}
"""The environment cbfpy's demos set before importing JAX."""
CBFPY_TOL = 1e-9
"""cbfpy's solver tolerance here (module doc)."""


def cbfpy_missing() -> str | None:
    """Why the ``cbfpy`` method cannot run here (None when cbfpy is installed)."""
    if importlib.util.find_spec("cbfpy") is None:
        return "cbfpy is not installed (pip install 'pcbf_rt[peers]')"
    return None


class PointRobotFloor:
    """``floor:daqp`` of the point-robot scenario (module doc)."""

    def __init__(self, dt: float) -> None:
        """Allocate the rows once (the constant entries written here)."""
        self.dt = dt
        n = 12
        self.H = np.diag([2.0, 2.0, 2.0, 2.0 * P.POINT_ROBOT_MU])
        self.q = np.zeros(4)
        A = self.A = np.zeros((n, 4))
        self.lo = np.full(n, -math.inf)
        self.hi = np.full(n, math.inf)
        for i in range(3):
            A[i, i] = 1.0
            A[4 + i, i] = -1.0
            A[7 + i, i] = 1.0
        A[10, 3], A[11, 3] = 1.0, -1.0
        self.qp = WarmDaqp(self.H, self.q, A, self.lo, self.hi)
        self.reset()

    def reset(self) -> None:
        """Back to k = 0 with a cold solver."""
        self.k = 0.0
        self.qp.new()

    def __call__(self, x: FloatArray, u_ref: FloatArray, t: float, w: FloatArray
                 ) -> FloatArray:
        """One filter step at state x (6,) and obstacle state w (6,); returns z (4,)."""
        px, py, pz, vx, vy, vz = x.tolist()
        ox, oy, oz, ovx, ovy, ovz = w.tolist()
        T, g = P.LOOKAHEAD, P.POINT_ROBOT_GAIN
        ex, ey, ez = px - ox, py - oy, pz - oz
        d = math.sqrt(ex * ex + ey * ey + ez * ez)
        nx, ny, nz = ex / d, ey / d, ez / d
        rx, ry, rz = ovx - vx, ovy - vy, ovz - vz
        rn = rx * nx + ry * ny + rz * nz
        h = d - T * rn - (P.OBSTACLE_RADIUS + P.ROBOT_RADIUS + P.PADDING)
        c = T / d
        hpx, hpy, hpz = (nx - c * (rx - rn * nx), ny - c * (ry - rn * ny),
                         nz - c * (rz - rn * nz))
        A, lo = self.A, self.lo
        A[3, :3] = (T * nx, T * ny, T * nz)
        lo[3] = -(hpx * vx + hpy * vy + hpz * vz) - g * h
        b = P.BOX
        lo[4] = vx - g * (-vx + (b - px))
        lo[5] = vy - g * (-vy + (b - py))
        lo[6] = vz - g * (-vz + (b - pz))
        lo[7] = -vx - g * (vx + (px + b))
        lo[8] = -vy - g * (vy + (py + b))
        lo[9] = -vz - g * (vz + (pz + b))
        k = self.k
        lo[10], lo[11] = -k, k
        ur = u_ref.tolist()
        self.q[:3] = (-2.0 * ur[0], -2.0 * ur[1], -2.0 * ur[2])
        z = self.qp.solve()
        kd = float(z[3])
        s = 1.0
        for _ in range(30):  # the guard; k̇ = 0 passes at once
            kn = k + self.dt * (s * kd)
            if min(kn, -kn) >= -TAU:
                break
            s *= 0.5
        else:
            kn = k
        self.k = kn
        return z


class CbfpyFilter:
    """cbfpy's own filter of the demo (module doc); ``step(x, u_ref, t, w)`` → u (3,)."""

    def __init__(self) -> None:
        """Build the demo's configuration and CBF, and compile its jitted call once."""
        import jax.numpy as jnp
        from cbfpy import CBF, CBFConfig

        class PointRobotObstacleConfig(CBFConfig):  # the demo's, two settings changed
            def __init__(self) -> None:
                self.mass = 1.0
                self.robot_radius = P.ROBOT_RADIUS
                self.obstacle_radius = P.OBSTACLE_RADIUS
                super().__init__(n=6, m=3, init_args=(jnp.array(P.OBSTACLE),),
                                 relax_qp=False, solver_tol=CBFPY_TOL)

            def f(self, z: Any, *args: Any, **kwargs: Any) -> Any:
                A = jnp.block([[jnp.zeros((3, 3)), jnp.eye(3)],
                               [jnp.zeros((3, 3)), jnp.zeros((3, 3))]])
                return A @ z

            def g(self, z: Any, *args: Any, **kwargs: Any) -> Any:
                return jnp.block([[jnp.zeros((3, 3))], [jnp.eye(3) / self.mass]])

            def h_1(self, z: Any, z_obs: Any, **kwargs: Any) -> Any:
                pos, vel, pos_o, vel_o = z[:3], z[3:], z_obs[:3], z_obs[3:]
                dist = jnp.linalg.norm(pos_o - pos)
                direction = (pos - pos_o) / dist
                closing = (vel_o - vel).T @ direction
                return jnp.array([dist - closing * P.LOOKAHEAD - self.obstacle_radius
                                  - self.robot_radius - P.PADDING])

            def h_2(self, z: Any, z_obs: Any, **kwargs: Any) -> Any:
                pos_max = jnp.array([P.BOX, P.BOX, P.BOX])
                pos_min = -pos_max
                return jnp.concatenate([pos_max - z[:3], z[:3] - pos_min])

            def alpha(self, h: Any, *args: Any, **kwargs: Any) -> Any:
                return P.POINT_ROBOT_GAIN * h

        self.cbf = CBF.from_config(PointRobotObstacleConfig())
        self._filter = self.cbf.safety_filter
        self.step(np.zeros(6), np.zeros(3), 0.0, np.array(P.OBSTACLE))  # jit compile

    def step(self, x: FloatArray, u_ref: FloatArray, t: float, w: FloatArray) -> FloatArray:
        """Cbfpy's filter call on NumPy inputs, its answer back as a NumPy array."""
        return np.asarray(self._filter(x, u_ref, w))

    def reset(self) -> None:
        """Nothing to reset: cbfpy's filter is stateless."""
