"""Shared fixtures: the backends under test and closed-loop runs of the shipped examples."""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt import SafetyFilter, simulate
from pcbf_rt.models import acc

sys.path.insert(0, str(Path(__file__).parent))

if os.environ.get("PYTHONDONTWRITEBYTECODE"):
    # The suite starts many Python subprocesses (the CLI, examples, exports, sweeps); with
    # bytecode writing off, each would compile every pcbf_rt module it imports again (an
    # editable install has no precompiled modules). The first one writes them, as Python
    # does by default, and the rest read them. (A PYTHONPYCACHEPREFIX would move every
    # installed package's bytecode out of reach too, and compile all of it once more.)
    del os.environ["PYTHONDONTWRITEBYTECODE"]

BACKENDS = ("daqp", "osqp", "proxsuite", "piqp")
STEP_SIZES = (0.01, 0.001)


def backend_step_sizes() -> list:
    """(backend, dt) pairs: every backend at dt = 0.01 and DAQP at dt = 0.001 in the default run.

    The other backends at dt = 0.001 replay 20,000 steps each through a Python-driven solver
    (2–8 s a replay); they run with the long tests, which `.ci/run` runs too.
    """
    return [pytest.param(b, dt, marks=pytest.mark.long if dt < 0.005 and b != "daqp" else ())
            for b in BACKENDS for dt in STEP_SIZES]


@functools.cache
def acc_run(scenario: str, backend: str, dt: float):
    """Closed-loop replay of a published adaptive-cruise scenario (cached for the test run)."""
    sc = acc.SCENARIOS[scenario]
    flt = SafetyFilter(acc.make_model(sc.leader), backend=backend, dt=dt)
    traj = simulate(flt, sc.x0, sc.horizon, lambda t: 1.0)
    return sc, traj


def leader_positions(sc, traj) -> np.ndarray:
    return np.array([sc.leader.value(float(t)) for t in traj.t])
