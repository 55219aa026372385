"""A unicycle keeps its look-ahead point out of a disk that follows an orbiting obstacle.

State (px, py, θ), inputs v ∈ [−1, 1] m/s and ω ∈ [−3, 3] rad/s. The look-ahead point
p_l = (px, py) + 0.2 (cos θ, sin θ) stays outside a keep-out disk of radius 1 centred at the
parameter k ∈ R², and ρ(k, t) = (1 − 0.5)² − ‖k − c(t)‖² ≥ 0 keeps the real obstacle (radius
0.5, centre c(t) = 0.8 (cos 0.4t, sin 0.4t)) inside the keep-out disk — a time-varying ρ
whose ∂ρ/∂t takes both signs. No derivative and no sampled-data margin is written by hand:
the filter keeps h ≥ 0 and ρ ≥ 0 at every sample by its one-step check (docs/design.md §5).
A go-to-goal reference shuttles between (−3, 0) and (3, 0) every 10 s.
"""

import math

import casadi as ca
import numpy as np

from pcbf_rt import Model, SafetyFilter, simulate


def centre(t):
    """The obstacle's centre c(t) [m] (floats or a CasADi expression of t)."""
    return 0.8 * ca.vertcat(ca.cos(0.4 * t), ca.sin(0.4 * t))


def model() -> Model:
    """The unicycle PCBF-QP (module doc)."""
    m = Model("unicycle", mu=1.0, alpha=5.0, alpha_rho=2.0)
    px, py, th = ca.vertsplit(m.state("px", "py", "theta"))
    v, om = ca.vertsplit(m.input("v", "omega", lo=(-1.0, -3.0), hi=(1.0, 3.0)))
    k = m.param("cx", "cy", init=(0.8, 0.0))              # k(0) = c(0)
    m.dynamics(ca.vertcat(v * ca.cos(th), v * ca.sin(th), om))
    look = ca.vertcat(px, py) + 0.2 * ca.vertcat(ca.cos(th), ca.sin(th))
    m.barrier("keep_out", ca.sumsqr(look - k) - 1.0)
    m.rho("covers_obstacle", (1.0 - 0.5) ** 2 - ca.sumsqr(k - centre(m.t)))
    return m


def goal_reference(t: float, x: np.ndarray) -> np.ndarray:
    """Go-to-goal u_ref: the goal switches between (3, 0) and (−3, 0) every 10 s."""
    goal = np.array([3.0, 0.0]) if int(t // 10.0) % 2 == 0 else np.array([-3.0, 0.0])
    e = goal - x[:2]
    err = (math.atan2(e[1], e[0]) - x[2] + math.pi) % (2.0 * math.pi) - math.pi
    return np.array([np.clip(np.linalg.norm(e) * math.cos(err), -1.0, 1.0),
                     np.clip(2.0 * err, -3.0, 3.0)])


if __name__ == "__main__":
    flt = SafetyFilter(model(), dt=0.01)
    traj = simulate(flt, [-3.0, 0.0, 0.0], 40.0, goal_reference)
    print(f"steps={traj.steps} min h={traj.h.min():.3g} min rho={traj.rho.min():.3g} "
          f"unsafe={int((~traj.safe).sum())} statuses={sorted(set(traj.status[:-1]))}")
