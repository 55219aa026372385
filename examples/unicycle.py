"""A unicycle keeps its look-ahead point out of a disk that follows an orbiting obstacle.

State (px, py, θ), inputs v ∈ [−1, 1] m/s and ω ∈ [−3, 3] rad/s. The look-ahead point
p_l = (px, py) + 0.2 (cos θ, sin θ) stays outside a keep-out disk of radius 1 centred at the
parameter k ∈ R², and ρ(k, t) = (1 − 0.5)² − ‖k − c(t)‖² ≥ 0 keeps the real obstacle (radius
0.5, centre c(t) = 0.8 (cos 0.4t, sin 0.4t)) inside the keep-out disk — a time-varying ρ
whose ∂ρ/∂t takes both signs. No derivative and no sampled-data margin is written by hand:
the filter keeps h ≥ 0 and ρ ≥ 0 at every sample by its one-step check (docs/sampled.md).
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


def figure(traj, path: str) -> None:
    """Save the closed loop as a PNG.

    Left: the look-ahead point's path, the keep-out disk and the obstacle at a few times.
    Right: h and ρ over time with their zero line.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    x = traj.x
    look = x[:, :2] + 0.2 * np.column_stack([np.cos(x[:, 2]), np.sin(x[:, 2])])
    ax.plot(look[:, 0], look[:, 1], lw=1.2, color="C0", label="look-ahead point $p_l$")
    phi = np.linspace(0.0, 2.0 * math.pi, 200)
    for i, t in enumerate((2.0, 5.0, 8.5, 14.0)):
        j = round(t / 0.01)
        c = 0.8 * np.array([math.cos(0.4 * t), math.sin(0.4 * t)])
        k = traj.k[j]
        ax.plot(k[0] + np.cos(phi), k[1] + np.sin(phi), "--", color="C1", lw=0.9,
                label="keep-out disk (radius 1 at k)" if i == 0 else None)
        ax.fill(c[0] + 0.5 * np.cos(phi), c[1] + 0.5 * np.sin(phi), color="C3", alpha=0.35,
                label="obstacle (radius 0.5 at c(t))" if i == 0 else None)
        ax.plot(*look[j], "o", color="C0", ms=4)
        ax.annotate(f"t = {t:g} s", look[j], textcoords="offset points", xytext=(4, 6),
                    fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="lower left", fontsize=8)
    bx.plot(traj.t, traj.h, label="h [m²]")
    bx.plot(traj.t, traj.rho[:, 0], label="ρ [m²]")
    bx.axhline(0.0, color="k", lw=0.8, label="safe-set limit (0)")
    bx.set_yscale("symlog", linthresh=1e-3)
    bx.set_ylim(bottom=-1e-3)
    bx.set_xlabel("t [s]")
    bx.set_ylabel("value (symlog)")
    bx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    import sys

    flt = SafetyFilter(model(), dt=0.01)
    traj = simulate(flt, [-3.0, 0.0, 0.0], 40.0, goal_reference)
    print(f"steps={traj.steps} min h={traj.h.min():.3g} min rho={traj.rho.min():.3g} "
          f"unsafe={int((~traj.safe).sum())} statuses={sorted(set(traj.status[:-1]))}")
    if len(sys.argv) > 1:  # python examples/unicycle.py docs/figures/unicycle.png
        figure(traj, sys.argv[1])
