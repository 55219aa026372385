"""The rover-in-clutter figure and animation (docs/rover.md).

    python benchmarks/rover_figure.py [--config configs/rover_clutter.toml] [--out docs/figures]

Replays the config, drives the same reference law without the filter for comparison, and
writes ``rover_clutter.png`` (field, both paths, D_h(k) every 2 s, clearance and b) and
``rover_clutter.gif`` (D_h(k) moving with the rover). Prints the run's numbers: steps, steps
not ``optimal``, min clearance of both paths, min h, min ρ, final distance to the goal.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pcbf_rt.config import load
from pcbf_rt.models.rover import unfiltered
from pcbf_rt.models.rover_spec import field_of
from pcbf_rt.plots_rover import rover_animation, rover_figure, write_figure

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    """Replay, print the numbers and write both files."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "rover_clutter.toml")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    args = ap.parse_args()
    sc = load(args.config)
    traj = sc.run()
    field, goal = field_of(sc.params), np.array(sc.params["goal"])
    free = unfiltered(sc.reference(), sc.x0, sc.steps, sc.dt)
    statuses = np.array(traj.status[:-1])
    print(f"{sc.name}: {traj.steps} steps, not optimal: {int((statuses != 'optimal').sum())}, "
          f"min clearance {field.clearance(traj.x[:, :2]).min():.4g} m "
          f"(u_ref alone: {field.clearance(free[:, :2]).min():.4g} m), "
          f"min h {traj.h.min():.3g}, min ρ {traj.rho.min():.3g}, "
          f"goal error {np.linalg.norm(traj.x[-1, :2] - goal):.3g} m")
    title = (f"{sc.name}: D_h(k) carried by q ∈ SE(2), every 2 s (dt = {sc.dt:g} s, "
             f"{sc.backend})")
    png = write_figure(rover_figure(traj, field, goal, reference_path=free[:, :2], title=title),
                       args.out / f"{sc.name}.png")
    gif = rover_animation(traj, field, goal, args.out / f"{sc.name}.gif")
    for p in (png, gif):
        print(f"  wrote {p} ({p.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
