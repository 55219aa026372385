"""The models of the newer benchmark scenarios, built with the public symbolic API only.

* :func:`leash_model`: ``examples/leash.py`` (a single integrator on a leash of length 1 to
  an anchor k that slides on the rail 0 ≤ k_x ≤ 3, |k_y| ≤ 0.5), rebuilt declaration by
  declaration so the harness does not depend on the examples folder being installed;
* :func:`unicycle_model` and :func:`unicycle_reference`: ``examples/unicycle.py`` likewise;
* :func:`point_robot_model`: cbfpy's point-robot obstacle demo (3-D double integrator, one
  obstacle barrier of relative degree 1 and six box walls of relative degree 2, α(h) = 3h)
  written as a PCBF-QP: the box walls enter as cbfpy turns them into relative-degree-1
  barriers, h = ḣ₂ + h₂; the obstacle state z_obs = (position, velocity) is a measured input
  declared constant over a step (rate 0), as cbfpy's QP takes it (it is an argument of the
  filter call); one scalar parameter k is pinned at 0 by the two ρ rows k ≥ 0 and −k ≥ 0, and
  no barrier reads it, so k̇ = 0 and the QP is cbfpy's CBF-QP in u. The barrier rows are the
  plain continuous-time rows (``sample_exact=False``), as cbfpy's are.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.symbolic import Model

LEASH_GOAL = (6.0, 2.0)
"""The go-to-goal target of the leash example [m]."""
OBSTACLE_RADIUS = 0.25
ROBOT_RADIUS = 0.25
LOOKAHEAD = 2.0
"""cbfpy demo: the obstacle barrier's look-ahead time [s]."""
PADDING = 0.1
"""cbfpy demo: the obstacle barrier's padding [m]."""
BOX = 1.0
"""cbfpy demo: the box |p_i| ≤ 1 [m]."""
POINT_ROBOT_GAIN = 3.0
"""cbfpy demo: α(h) = 3h for every barrier (α₂ of the box walls is the identity)."""
POINT_ROBOT_MU = 1e3
"""Weight of the pinned parameter's rate (any value gives k̇ = 0; large keeps it decoupled)."""


def leash_model() -> Model:
    """The model of ``examples/leash.py`` (same declarations in the same order)."""
    m = Model("leash", mu=0.5, alpha=2.0, alpha_rho=1.0)
    x = m.state("x", "y")
    u = m.input("vx", "vy", lo=-1.0, hi=1.0)
    k = m.param("anchor_x", "anchor_y", init=(0.0, 0.0))
    m.dynamics(u)
    m.barrier("leash", 1.0**2 - ca.sumsqr(x - k))
    m.rho("rail_start", k[0])
    m.rho("rail_end", 3.0 - k[0])
    m.rho("rail_low", 0.5 + k[1])
    m.rho("rail_high", 0.5 - k[1])
    return m


def leash_reference(t: float, x: FloatArray) -> FloatArray:
    """The example's go-to-goal reference clip(goal − x, −1, 1), shape (2,)."""
    return np.clip(np.array(LEASH_GOAL) - x, -1.0, 1.0)


def _centre(t: ca.SX) -> ca.SX:
    return 0.8 * ca.vertcat(ca.cos(0.4 * t), ca.sin(0.4 * t))


def unicycle_model() -> Model:
    """The model of ``examples/unicycle.py`` (same declarations in the same order)."""
    m = Model("unicycle", mu=1.0, alpha=5.0, alpha_rho=2.0)
    px, py, th = ca.vertsplit(m.state("px", "py", "theta"))
    v, om = ca.vertsplit(m.input("v", "omega", lo=(-1.0, -3.0), hi=(1.0, 3.0)))
    k = m.param("cx", "cy", init=(0.8, 0.0))
    m.dynamics(ca.vertcat(v * ca.cos(th), v * ca.sin(th), om))
    look = ca.vertcat(px, py) + 0.2 * ca.vertcat(ca.cos(th), ca.sin(th))
    m.barrier("keep_out", ca.sumsqr(look - k) - 1.0)
    m.rho("covers_obstacle", (1.0 - 0.5) ** 2 - ca.sumsqr(k - _centre(m.t)))
    return m


def unicycle_reference(t: float, x: FloatArray) -> FloatArray:
    """The example's go-to-goal u_ref = (v, ω): goal (3, 0) and (−3, 0) by turns of 10 s."""
    goal = np.array([3.0, 0.0]) if int(t // 10.0) % 2 == 0 else np.array([-3.0, 0.0])
    e = goal - x[:2]
    err = (math.atan2(e[1], e[0]) - x[2] + math.pi) % (2.0 * math.pi) - math.pi
    return np.array([np.clip(np.linalg.norm(e) * math.cos(err), -1.0, 1.0),
                     np.clip(2.0 * err, -3.0, 3.0)])


def obstacle_barrier(p: ca.SX, v: ca.SX, po: ca.SX, vo: ca.SX) -> ca.SX:
    """Cbfpy demo's obstacle barrier: distance − look-ahead closing distance − radii − pad."""
    d = ca.norm_2(po - p)
    closing = ca.dot(vo - v, (p - po) / d)
    return d - closing * LOOKAHEAD - OBSTACLE_RADIUS - ROBOT_RADIUS - PADDING


def point_robot_model() -> Model:
    """Cbfpy's point-robot obstacle demo as a PCBF-QP with a pinned parameter (module doc)."""
    m = Model("cbfpy_point_robot", mu=POINT_ROBOT_MU, alpha=POINT_ROBOT_GAIN, alpha_rho=1.0)
    z = m.state("px", "py", "pz", "vx", "vy", "vz")
    inf = math.inf
    u = m.input("fx", "fy", "fz", lo=-inf, hi=inf)  # the demo leaves the force unbounded
    k = m.param("pinned", init=0.0)
    m.dynamics(ca.vertcat(z[3:], u))  # unit mass
    obs = [m.measured(name, rate=(0.0, 0.0))
           for name in ("ox", "oy", "oz", "ovx", "ovy", "ovz")]
    p, v = z[:3], z[3:]
    po, vo = ca.vertcat(*obs[:3]), ca.vertcat(*obs[3:])
    m.barrier("obstacle", obstacle_barrier(p, v, po, vo), sample_exact=False)
    for i, axis in enumerate("xyz"):  # h₂ = 1 − p_i and p_i + 1 as ḣ₂ + h₂
        m.barrier(f"{axis}_max", -v[i] + (BOX - p[i]), sample_exact=False)
    for i, axis in enumerate("xyz"):
        m.barrier(f"{axis}_min", v[i] + (p[i] + BOX), sample_exact=False)
    m.rho("pin_lo", k[0])
    m.rho("pin_hi", -k[0])
    return m


def point_robot_target(t: float) -> FloatArray:
    """The PD target of the point-robot scenario: a slow circle partly outside the box [m].

    The robot, from rest at the origin, chases it, is stopped by the walls where it leaves the
    box and must pass the obstacle each lap.
    """
    return np.array([1.4 * math.cos(0.5 * t), 1.4 * math.sin(0.5 * t), 0.6 * math.sin(0.3 * t)])


OBSTACLE = (0.6, 0.6, 0.0, 0.0, 0.0, 0.0)
"""The obstacle state z_obs = (position, velocity) of the point-robot scenario: it stands in
the robot's way (the demo's obstacle is dragged with the mouse; standing still, the QP's
reading of z_obs as constant over a step is exact)."""


def point_robot_reference(t: float, x: FloatArray) -> FloatArray:
    """Cbfpy demo's PD controller u = −Kp(p − p_des) − Kd(v − v_des), Kp = Kd = 1, v_des = 0."""
    return -(x[:3] - point_robot_target(t)) - x[3:]
