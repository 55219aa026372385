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
    u_ref = goal / np.linalg.norm(goal)
    flt.reset()
    traj = simulate(flt, [0.0, 0.0], 10.0, lambda t: u_ref, plant=lambda t, x, u: u)
    assert traj.h.min() >= -5e-8 and traj.rho.min() >= -5e-8 and traj.safe.all()
    assert set(traj.status[:-1]) == {"optimal"}
    assert traj.k[-1, 0] > 2.5  # the anchor slid along the rail towards the goal
    assert traj.rounds.sum() > 0  # the check had to tighten the leash row
    # the QP's minimiser is (u_ref, k̇ = 0) exactly when that point meets the leash row
    # −2(x − k)·(u − k̇) ≥ −α·h (α = 2; the rail rows hold at k̇ = 0 while ρ ≥ 0): there u is
    # u_ref to rounding (1e-15: DAQP's unconstrained step −P⁻¹q on entries of size 1), and
    # everywhere else the filter must change it
    x, k, u, h = traj.x[:-1], traj.k[:-1], traj.u[:-1], traj.h[:-1]
    free = ((x - k) @ u_ref) < h
    moved = np.abs(u - u_ref).max(axis=1)
    assert free.sum() >= 50 and (~free).sum() >= 500
    assert moved[free].max() <= 1e-15 and moved[~free].min() > 1e-3
    # a reference that never meets the leash row (the robot heads for the anchor): u = u_ref
    # at every step, the anchor is never moved (any k̇ ≠ 0 would only add μ‖k̇‖²), and x and h
    # follow x0 + t·u_ref and R² − ‖x‖² (1e-15: rounding of the plant's RK4 sums)
    flt.reset()
    back = np.array([-0.1, 0.05])
    calm = simulate(flt, [0.5, -0.2], 2.0, lambda t: back, plant=lambda t, x, u: u)
    assert np.abs(calm.u[:-1] - back).max() <= 1e-15 and np.all(calm.k == 0.0)
    assert np.abs(calm.x - ([0.5, -0.2] + calm.t[:, None] * back)).max() <= 1e-15
    assert np.abs(calm.h - (1.0 - (calm.x**2).sum(axis=1))).max() <= 1e-15
    assert calm.h[-1] > calm.h[0] + 0.15 and calm.rounds.sum() == 0
    rng = np.random.default_rng(3)
    for _ in range(20):
        for check in check_jacobians(model, rng.normal(size=2), rng.normal(size=2), 0.0):
            assert check.ok, check
