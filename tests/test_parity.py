"""The shipped scenarios replay the recorded reference trajectories (tests/data).

The reference holds, for every shipped config at dt = 0.01 and 0.001, the filtered input of
every step and the parameter at every 10th sample, recorded from a hand-built filter written
without the symbolic front end. The symbolic models must reproduce them to 1e-9 in u (and k):
the models are the same maths, so what is left is rounding, which stays orders of magnitude
below that over a whole replay (≤ 6.5e-10 on the adaptive cruise, 0 on the LMI).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pcbf_rt.config import load

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = np.load(ROOT / "tests" / "data" / "reference_trajectories.npz")
CASES = sorted({key.split(":")[0] for key in REFERENCE.files if ":" in key})
TOL = 1e-9


def test_the_reference_covers_every_scenario_of_the_paper() -> None:
    stems = {case.split("@")[0] for case in CASES}
    assert {"acc_stopped_leader", "acc_constant_speed_leader", "acc_sudden_stop",
            "lmi_double_integrator"} <= stems
    assert all((ROOT / "configs" / f"{stem}.toml").is_file() for stem in stems)


@pytest.mark.parametrize("case", CASES)
def test_replay_matches_the_reference(case: str) -> None:
    stem, dt = case.split("@")
    traj = load(ROOT / "configs" / f"{stem}.toml", dt=float(dt)).run()
    u_ref, k_ref = REFERENCE[f"{case}:u"], REFERENCE[f"{case}:k"]
    u, k = traj.u[:-1, 0], traj.k[::10]
    assert u.shape == u_ref.shape and k.shape == k_ref.shape
    assert np.max(np.abs(u - u_ref)) <= TOL
    assert np.max(np.abs(k - k_ref)) <= TOL
    assert set(traj.status[:-1]) == {"optimal"}
