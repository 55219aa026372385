"""Shared fixtures: the backends under test and closed-loop runs of the shipped examples."""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np

from pcbf_rt import SafetyFilter, simulate
from pcbf_rt.models import acc

sys.path.insert(0, str(Path(__file__).parent))

BACKENDS = ("daqp", "osqp", "proxsuite", "piqp")
STEP_SIZES = (0.01, 0.001)


@functools.cache
def acc_run(scenario: str, backend: str, dt: float):
    """Closed-loop replay of a published adaptive-cruise scenario (cached for the test run)."""
    sc = acc.SCENARIOS[scenario]
    flt = SafetyFilter(acc.make_model(sc.leader), backend=backend, dt=dt)
    traj = simulate(flt, sc.x0, sc.horizon, lambda t: 1.0)
    return sc, traj


def leader_positions(sc, traj) -> np.ndarray:
    return np.array([sc.leader.value(float(t)) for t in traj.t])
