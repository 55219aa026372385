"""Figures of a replay, the counterparts of the paper's Figs. 3–5 (PNG via matplotlib's Agg).

matplotlib is imported only when a figure is drawn, and figures are built on
:class:`matplotlib.figure.Figure` directly (no pyplot state, no GUI backend).

* ``fig3.png`` (adaptive cruise): positions of ego and leader, velocity, input against
  u_ref and its bounds, h and ρ over time.
* ``fig4.png`` (LMI example): both eigenvalues of each R_i, h, and u against u_ref and its bounds.
* ``fig5.png`` (LMI example): phase portrait with the trajectory, the |x1| ≤ 1 bounds and the
  ellipses D_h(k) = {x : ½xᵀPx ≤ b} coloured by time.
* ``timeseries.png`` (any other model): states, inputs against u_ref, h and ρ over time.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pcbf_rt.config import Scenario
from pcbf_rt.stepper import Trajectory

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

DPI = 120
"""Resolution of the PNGs [dots per inch]."""


def _figure(rows: int, cols: int, title: str, size: tuple[float, float]) -> Figure:
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    fig.suptitle(title, fontsize=10)
    fig.subplots(rows, cols, squeeze=False)
    return fig


def _title(scenario: Scenario, what: str) -> str:
    text = f"{scenario.name}: {what}  (dt = {scenario.dt:g} s, {scenario.backend})"
    if scenario.description:
        text += "\n" + scenario.description
    return text


def _bounds(ax: Axes, lo: float, hi: float, label: str) -> None:
    ax.axhline(lo, color="k", ls="--", lw=0.8, label=label)
    ax.axhline(hi, color="k", ls="--", lw=0.8)


def _inputs(ax: Axes, traj: Trajectory, bounds: tuple[float, float] | None, j: int = 0) -> None:
    steps = traj.steps
    t = traj.t[:steps]
    if bounds is not None:  # drawn first and thin, so a reference on a bound stays visible
        _bounds(ax, bounds[0], bounds[1], "input bounds")
    ax.plot(t, traj.u_ref[:steps, j], color="tab:orange", ls=(0, (4, 2)), lw=2.4, alpha=0.9,
            label="u_ref", zorder=3)
    ax.step(t, traj.u[:steps, j], where="post", color="tab:blue", lw=1.3, label="u (filtered)",
            zorder=4)
    ax.set_ylabel(f"input {traj.input_names[j]}")
    ax.legend(loc="best", fontsize=8)


def _zero(ax: Axes) -> None:
    ax.axhline(0.0, color="tab:red", lw=0.8, label="0 (safe-set boundary)")


def acc_figure(scenario: Scenario, traj: Trajectory) -> Figure:
    """The counterpart of the paper's Fig. 3 for an adaptive-cruise run."""
    fig = _figure(2, 2, _title(scenario, "adaptive cruise (cf. paper Fig. 3)"), (11.0, 7.0))
    (a, b), (c, d) = fig.axes[0:2], fig.axes[2:4]
    t = traj.t
    dpos = traj.signals["d"] if "d" in traj.signals else np.array(
        [scenario.signals["leader"].value(float(ti)) for ti in t])
    p0, v0 = traj.k[:, 0], traj.k[:, 1]
    a.plot(t, traj.x[:, 0], color="tab:blue", label="ego p")
    a.plot(t, dpos, color="tab:red", label="leader d(t)")
    a.plot(t, p0 + 0.5 * v0 * v0, color="tab:green", ls=":", label="p0 + ½v0² (committed stop)")
    a.set_ylabel("position [m]")
    a.legend(loc="best", fontsize=8)

    v_max = float(scenario.params.get("v_max", np.nan))
    b.plot(t, traj.x[:, 1], color="tab:blue", label="v")
    b.plot(t, v0, color="tab:green", ls=":", label="v0 (parameter)")
    _bounds(b, 0.0, v_max, "0 ≤ v ≤ v_max")
    b.set_ylabel("velocity [m/s]")
    b.legend(loc="best", fontsize=8)

    _inputs(c, traj, scenario.model.input_bounds(scenario.params)
            if scenario.model.input_bounds else None)
    c.set_ylabel("input u [m/s²]")

    d.plot(t, traj.h, color="k", lw=1.4, label="h = min(h0, h1, h2) [m]")
    for i, name in enumerate(traj.rho_names):
        unit = "[m]" if name == "rho1" else "[m/s]"
        d.plot(t, traj.rho[:, i], lw=1.0, label=f"{name} {unit}")
    _zero(d)
    d.set_ylabel("h [m], ρ1 [m], ρ2, ρ3 [m/s] (symlog)")
    d.set_yscale("symlog", linthresh=1e-2)
    low = float(np.nanmin([np.nanmin(traj.h), np.nanmin(traj.rho)]))
    d.set_ylim(bottom=min(low * 1.5, -2e-3))
    d.legend(loc="best", fontsize=8)
    for ax in (c, d):
        ax.set_xlabel("t [s]")
    return fig


def _lmi_names(traj: Trajectory) -> list[str]:
    return [n[:-len(".eig0")] for n in traj.report_names if n.endswith(".eig0")]


def lmi_eigen_figure(scenario: Scenario, traj: Trajectory) -> Figure:
    """The counterpart of the paper's Fig. 4: eigenvalues of each R_i, h, u against u_ref."""
    lmis = _lmi_names(traj)
    panels = len(lmis) + 2
    cols = 2
    rows = (panels + 1) // cols
    fig = _figure(rows, cols, _title(scenario, "LMI example (cf. paper Fig. 4)"),
                  (11.0, 2.6 * rows + 0.8))
    axes = fig.axes
    steps = traj.steps
    t = traj.t[:steps]
    index = {n: j for j, n in enumerate(traj.report_names)}
    for ax, name in zip(axes, lmis, strict=False):
        j = 0
        while f"{name}.eig{j}" in index:
            ax.plot(t, traj.reports[:steps, index[f"{name}.eig{j}"]], lw=1.2,
                    label=f"λ{j}({name})" + (" = λ_min" if j == 0 else ""))
            j += 1
        _zero(ax)
        ax.set_yscale("symlog", linthresh=1e-3)  # λ_min near 0 stays readable
        ax.set_ylabel(f"eigenvalues of {name} (symlog)")
        ax.legend(loc="best", fontsize=8)
    ax_h = axes[len(lmis)]
    ax_h.plot(traj.t, traj.h, color="k", lw=1.2, label="h = b − ½xᵀPx")
    _zero(ax_h)
    ax_h.set_yscale("symlog", linthresh=1e-4)
    ax_h.set_ylabel("h (symlog)")
    ax_h.legend(loc="best", fontsize=8)
    _inputs(axes[len(lmis) + 1], traj, scenario.model.input_bounds(scenario.params)
            if scenario.model.input_bounds else None)
    spare = axes[panels:]
    if spare and "b" in traj.param_names:
        ax_b = spare[0]
        ax_b.plot(traj.t, traj.k[:, traj.param_names.index("b")], color="tab:purple",
                  label="b (level of D_h(k))")
        ax_b.set_ylabel("parameter b")
        ax_b.legend(loc="best", fontsize=8)
        panels += 1
        spare = spare[1:]
    for ax in spare:
        ax.set_visible(False)
    for ax in axes[max(0, panels - cols):panels]:
        ax.set_xlabel("t [s]")
    return fig


def _ellipse(b: float, P: np.ndarray, n: int = 200) -> np.ndarray:
    """Boundary points of {x : ½xᵀPx = b}, shape (n, 2) (empty if not an ellipse)."""
    lam, vec = np.linalg.eigh(0.5 * (P + P.T))
    if b <= 0 or lam.min() <= 0:
        return np.zeros((0, 2))
    theta = np.linspace(0.0, 2.0 * np.pi, n)
    circle = np.vstack([np.cos(theta), np.sin(theta)])
    return (vec @ (np.sqrt(2.0 * b / lam)[:, None] * circle)).T


def lmi_phase_figure(scenario: Scenario, traj: Trajectory, n_ellipses: int = 25) -> Figure:
    """The counterpart of the paper's Fig. 5: trajectory, |x1| ≤ 1, ellipses D_h(k) by time."""
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    from pcbf_rt.models import lmi

    fig = _figure(1, 1, _title(scenario, "phase portrait and D_h(k) (cf. paper Fig. 5)"),
                  (7.5, 6.5))
    ax = fig.axes[0]
    cmap = colormaps["viridis"]
    norm = Normalize(float(traj.t[0]), float(traj.t[-1]))
    for i in np.unique(np.linspace(0, len(traj.t) - 1, n_ellipses).round().astype(int)):
        b, P = lmi.ellipse(traj.k[i])
        pts = _ellipse(float(b), np.asarray(P, dtype=np.float64))
        if len(pts):
            ax.plot(pts[:, 0], pts[:, 1], color=cmap(norm(float(traj.t[i]))), lw=0.9)
    ax.plot(traj.x[:, 0], traj.x[:, 1], color="k", lw=1.6, label="trajectory x(t)")
    ax.axvline(-1.0, color="k", ls="--", lw=0.9, label="|x1| ≤ 1")
    ax.axvline(1.0, color="k", ls="--", lw=0.9)
    ax.set_xlabel("x1")
    ax.set_ylabel("x2")
    ax.set_xlim(-1.3, 1.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="t [s] (ellipse D_h(k(t)))")
    return fig


def generic_figure(scenario: Scenario, traj: Trajectory) -> Figure:
    """States, inputs against u_ref, and h, ρ over time: any model."""
    m = len(traj.input_names)
    fig = _figure(2 + m, 1, _title(scenario, scenario.model.name), (10.0, 2.4 * (2 + m) + 0.8))
    axes = fig.axes
    for i, name in enumerate(traj.state_names):
        axes[0].plot(traj.t, traj.x[:, i], lw=1.2, label=name)
    axes[0].set_ylabel("state x")
    axes[0].legend(loc="best", fontsize=8)
    bounds = scenario.model.input_bounds(scenario.params) if scenario.model.input_bounds else None
    for j in range(m):
        _inputs(axes[1 + j], traj, bounds, j)
    ax = axes[1 + m]
    ax.plot(traj.t, traj.h, color="k", lw=1.4, label="h = min_j h_j")
    for i, name in enumerate(traj.rho_names):
        ax.plot(traj.t, traj.rho[:, i], lw=1.0, label=name)
    _zero(ax)
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_ylabel("h, ρ (symlog)")
    ax.set_xlabel("t [s]")
    ax.legend(loc="best", fontsize=8)
    return fig


FIGURES: dict[str, tuple[tuple[str, Any], ...]] = {
    "acc": (("fig3.png", acc_figure),),
    "lmi": (("fig4.png", lmi_eigen_figure), ("fig5.png", lmi_phase_figure)),
    "generic": (("timeseries.png", generic_figure),),
}
"""Figure files drawn for each model figure kind (see ``ModelSpec.figure``)."""


def write_figures(scenario: Scenario, traj: Trajectory, out_dir: Path) -> list[Path]:
    """Draw the figures of ``scenario``'s model kind into ``out_dir``.

    Args:
        scenario: The scenario that ran.
        traj: Its trajectory.
        out_dir: Existing folder to write into.

    Returns:
        The PNG paths written.
    """
    paths = []
    for filename, draw in FIGURES[scenario.model.figure]:
        path = out_dir / filename
        fig = draw(scenario, traj)
        fig.savefig(path, dpi=DPI)
        paths.append(path)
    return paths
