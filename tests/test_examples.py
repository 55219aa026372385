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
    problem, flt = ns["problem"], ns["flt"]
    flt.reset()
    goal = np.array([6.0, 2.0])
    traj = simulate(flt, [0.0, 0.0], 10.0, lambda t: np.zeros(2),
                    plant=lambda t, x, u: u)
    assert traj.h.min() >= 0.0 and traj.rho.min() >= 0.0
    flt.reset()
    traj = simulate(flt, [0.0, 0.0], 10.0, lambda t: goal / np.linalg.norm(goal),
                    plant=lambda t, x, u: u)
    # sampled_margin bounds the O(dt²) truncation, so h stays ≥ 0 at every sample
    assert traj.h.min() >= 0.0 and traj.rho.min() >= 0.0
    assert set(traj.status[:-1]) == {"optimal"}
    assert traj.k[-1, 0] > 2.5  # the anchor slid along the rail towards the goal
    rng = np.random.default_rng(3)
    for _ in range(20):
        for check in check_jacobians(problem, rng.normal(size=2), rng.normal(size=2), 0.0):
            assert check.ok, check
