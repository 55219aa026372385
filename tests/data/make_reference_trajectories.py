"""Record the shipped scenarios' filtered inputs as a parity reference for the test suite.

    python tests/data/make_reference_trajectories.py

Writes ``reference_trajectories.npz``: for every shipped config and dt in (0.01, 0.001), the
safe input u of every step (``<config>@<dt>:u``, shape (steps,)) and the parameter k at every
10th sample (``<config>@<dt>:k``), plus the commit and a clean-tree flag of the code that
produced them. ``tests/test_parity.py`` replays the same scenarios and compares.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np

from pcbf_rt.config import load

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent


def main() -> None:
    out: dict[str, object] = {}
    for path in sorted((ROOT / "configs").glob("*.toml")):
        for dt in (0.01, 0.001):
            traj = load(path, dt=dt).run()
            key = f"{path.stem}@{dt:g}"
            out[f"{key}:u"] = traj.u[:-1, 0]
            out[f"{key}:k"] = traj.k[::10]
    git = ["git", "-C", str(ROOT)]
    out["commit"] = subprocess.check_output([*git, "rev-parse", "HEAD"], text=True).strip()
    out["clean"] = not subprocess.check_output([*git, "status", "--porcelain", "pcbf_rt"],
                                               text=True).strip()
    np.savez_compressed(HERE / "reference_trajectories.npz", **out)


if __name__ == "__main__":
    main()
