"""The README's user-defined example (examples/leash.py) runs, stays safe, and checks out."""

from __future__ import annotations

import re
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np

from pcbf_rt import simulate
from pcbf_rt.jacobian import check_jacobians

ROOT = Path(__file__).resolve().parents[1]


def test_readme_embeds_the_example_verbatim() -> None:
    readme = (ROOT / "README.md").read_text()
    example = (ROOT / "examples" / "leash.py").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    body = example.split('"""', 2)[2].strip()
    assert any(body in block for block in blocks), "README must show examples/leash.py"


def test_example_runs_as_a_script() -> None:
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "leash.py")],
                         capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.startswith("status=optimal")


def test_example_is_safe_and_its_derivatives_check_out() -> None:
    ns = runpy.run_path(str(ROOT / "examples" / "leash.py"))
    model, flt = ns["m"], ns["flt"]
    # a reference pushing the robot out of the leash along the rail's diagonal: h must stay
    # ≥ 0 at every sample with no hand-derived margin (the one-step check; h loses at most
    # ε·dt per step, ε = 1e-7, so it settles no lower than −ε/α = −5e-8)
    goal = np.array([6.0, 2.0])
    flt.reset()
    traj = simulate(flt, [0.0, 0.0], 10.0, lambda t: goal / np.linalg.norm(goal),
                    plant=lambda t, x, u: u)
    assert traj.h.min() >= -5e-8 and traj.rho.min() >= -5e-8 and traj.safe.all()
    assert set(traj.status[:-1]) == {"optimal"}
    assert traj.k[-1, 0] > 2.5  # the anchor slid along the rail towards the goal
    assert traj.rounds.sum() > 0  # the check had to tighten the leash row
    # with u_ref = 0 nothing moves: the filter passes u_ref through and k stays at k0
    flt.reset()
    still = simulate(flt, [0.5, -0.2], 2.0, lambda t: np.zeros(2), plant=lambda t, x, u: u)
    assert np.all(still.u[:-1] == 0.0) and np.all(still.k == 0.0)
    assert np.all(still.x == [0.5, -0.2]) and still.rounds.sum() == 0
    rng = np.random.default_rng(3)
    for _ in range(20):
        for check in check_jacobians(model, rng.normal(size=2), rng.normal(size=2), 0.0):
            assert check.ok, check
