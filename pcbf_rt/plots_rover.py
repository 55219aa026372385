"""Figures of the rover in clutter (docs/rover.md): the field, the path and D_h(k).

matplotlib is imported only when a figure is drawn; figures are built on
:class:`matplotlib.figure.Figure` directly (no pyplot state, no GUI backend).

* :func:`rover_figure`: the discs, the filtered path (and, if given, the unfiltered reference
  path), and the position projection of D_h(k) — the ellipse p1² + 4p2² ≤ a(b)² in q's frame —
  drawn at intervals and coloured by time; below it the clearance min_j ‖p − o_j‖ − r_j and b.
* :func:`rover_animation`: a GIF of the set moving with the rover (matplotlib's PillowWriter),
  with the hyperplane of the nearest disc.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.models.rover import EPS, Field, ellipse_radius
from pcbf_rt.stepper import Trajectory

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

DPI = 120
"""Resolution of the PNG [dots per inch]."""


def ellipse(k: FloatArray, eps: float = EPS, points: int = 96) -> FloatArray:
    """Boundary of D_h(k)'s position projection in the world frame, shape (points, 2) [m].

    Args:
        k: The parameter (b, q_x, q_y, q_c, q_s, …), shape (n_k,).
        eps: ε of V.
        points: Number of boundary points.
    """
    a = float(ellipse_radius(max(float(k[0]), 0.0), eps))
    s = np.linspace(0.0, 2.0 * math.pi, points)
    p = np.stack([a * np.cos(s), 0.5 * a * np.sin(s)], axis=1)
    c, sn = k[3], k[4]
    R = np.array([[c, -sn], [sn, c]])
    out: FloatArray = p @ R.T + k[1:3]
    return out


def _field(ax: Axes, field: Field, goal: FloatArray, start: FloatArray) -> None:
    from matplotlib.patches import Circle

    for j, o in enumerate(field.centres):
        ax.add_patch(Circle((float(o[0]), float(o[1])), field.radius, color="0.55", zorder=1,
                            label="obstacles" if j == 0 else None))
    ax.plot(*start, "o", color="tab:green", ms=6, label="start", zorder=5)
    ax.plot(*goal, "*", color="tab:red", ms=11, label="goal", zorder=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x1 [m]")
    ax.set_ylabel("x2 [m]")
    lo = np.minimum(field.centres.min(axis=0), np.minimum(goal, start)) - 0.8
    hi = np.maximum(field.centres.max(axis=0), np.maximum(goal, start)) + 0.8
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])


def rover_figure(traj: Trajectory, field: Field, goal: FloatArray, *, every: float = 2.0,
                 reference_path: FloatArray | None = None, title: str = "") -> Figure:
    """The field, the path and D_h(k) every ``every`` seconds; clearance and b below.

    Args:
        traj: The closed-loop trajectory (x: (T, 4), k: (T, n_k)).
        field: The obstacles.
        goal: The goal point [m], shape (2,).
        every: Interval between drawn sets [s].
        reference_path: Positions of the unfiltered reference law, shape (T', 2), or None.
        title: Figure title.

    Returns:
        The figure.
    """
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 7.5), dpi=DPI, layout="constrained")
    if title:
        fig.suptitle(title, fontsize=10)
    top, bottom = fig.subplots(2, 1, height_ratios=(2.6, 1.0))
    goal = np.asarray(goal, dtype=float)
    _field(top, field, goal, traj.x[0, :2])
    t_end = float(traj.t[-1])
    cmap = colormaps["viridis"]
    dt = float(traj.t[1] - traj.t[0]) if traj.t.size > 1 else 1.0
    stride = max(1, round(every / dt))
    for i in range(0, traj.t.size, stride):
        e = ellipse(traj.k[i])
        top.plot(e[:, 0], e[:, 1], color=cmap(traj.t[i] / max(t_end, 1e-9)), lw=0.9,
                 zorder=3, label="D_h(k) (position)" if i == 0 else None)
    if reference_path is not None:
        top.plot(reference_path[:, 0], reference_path[:, 1], color="tab:orange", lw=1.1,
                 ls=(0, (4, 2)), label="u_ref alone (no filter)", zorder=2)
    top.plot(traj.x[:, 0], traj.x[:, 1], color="tab:blue", lw=1.6, label="filtered path",
             zorder=4)
    top.legend(loc="upper left", fontsize=8, ncols=3)
    clearance = field.clearance(traj.x[:, :2])
    bottom.plot(traj.t, clearance, color="tab:blue", label="min_j ‖p − o_j‖ − r_j [m]")
    bottom.plot(traj.t, traj.k[:, 0], color="tab:purple", label="b")
    bottom.axhline(0.0, color="tab:red", lw=0.8, label="0")
    bottom.set_xlabel("t [s]")
    bottom.set_ylim(-0.1, max(1.0, float(np.nanmax(traj.k[:, 0])) + 0.1))
    bottom.legend(loc="upper right", fontsize=8, ncols=3)
    return fig


def write_figure(fig: Figure, path: Path) -> Path:
    """Save ``fig`` as a PNG at ``path`` (folders created); returns the path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path


def rover_animation(traj: Trajectory, field: Field, goal: FloatArray, path: Path, *,
                    frames: int = 80, fps: int = 12, dpi: int = 60) -> Path:
    """Write a GIF of D_h(k) moving with the rover, and the nearest disc's hyperplane.

    Args:
        traj: The closed-loop trajectory.
        field: The obstacles.
        goal: The goal point [m], shape (2,).
        path: The GIF file.
        frames: Number of frames (evenly spaced samples).
        fps: Frames per second.
        dpi: Resolution [dots per inch] (the file size grows with its square).

    Returns:
        The path written.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 4.2), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    goal = np.asarray(goal, dtype=float)
    _field(ax, field, goal, traj.x[0, :2])
    ax.plot(traj.x[:, 0], traj.x[:, 1], color="tab:blue", lw=0.6, alpha=0.4)
    (trail,) = ax.plot([], [], color="tab:blue", lw=1.6)
    (outline,) = ax.plot([], [], color="tab:purple", lw=1.4, label="D_h(k) (position)")
    (plane,) = ax.plot([], [], color="tab:red", lw=1.0, ls="--", label="nearest hyperplane")
    (body,) = ax.plot([], [], "o", color="tab:blue", ms=4)
    stamp = ax.text(0.01, 0.97, "", transform=ax.transAxes, va="top", fontsize=8)
    ax.legend(loc="lower right", fontsize=7)
    idx = np.linspace(0, traj.t.size - 1, frames).round().astype(int)
    span = 2.0 * float(np.ptp(ax.get_xlim()))

    def draw(f: int) -> list[Artist]:
        i = int(idx[f])
        k, p = traj.k[i], traj.x[i, :2]
        e = ellipse(k)
        outline.set_data(e[:, 0], e[:, 1])
        trail.set_data(traj.x[: i + 1, 0], traj.x[: i + 1, 1])
        body.set_data([p[0]], [p[1]])
        j = int(np.argmin(np.linalg.norm(field.centres - p, axis=1)))
        n = k[5 + 3 * j: 7 + 3 * j]
        c = k[7 + 3 * j]
        foot, along = c * n, np.array([-n[1], n[0]])
        ends = np.stack([foot - span * along, foot + span * along])
        plane.set_data(ends[:, 0], ends[:, 1])
        stamp.set_text(f"t = {traj.t[i]:.1f} s   b = {k[0]:.3f}")
        return [outline, trail, body, plane, stamp]

    path.parent.mkdir(parents=True, exist_ok=True)
    FuncAnimation(fig, draw, frames=len(idx), blit=False).save(
        str(path), writer=PillowWriter(fps=fps))
    return path
