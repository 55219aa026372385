"""The same scenario and backend give bit-identical trajectories, in one process and across."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import BACKENDS

SCRIPT = """
import hashlib, sys
from pcbf_rt import SafetyFilter, simulate
from pcbf_rt.models import acc
sc = acc.SCENARIOS["sudden_stop"]
for _ in range(2):
    h = hashlib.sha256()
    flt = SafetyFilter(acc.make_model(sc.leader), backend=sys.argv[1], dt=0.01)
    tr = simulate(flt, sc.x0, sc.horizon, lambda t: 1.0)
    for a in (tr.x, tr.k, tr.u, tr.kdot, tr.pieces, tr.rho, tr.slack, tr.guard_scale):
        h.update(a.tobytes())
    h.update(",".join(tr.status).encode())
    print(h.hexdigest())
"""


def _digests(backend: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", SCRIPT, backend], capture_output=True,
                         text=True, check=True, timeout=300)
    return out.stdout.split()


@pytest.mark.parametrize("backend", BACKENDS)
def test_bit_identical_within_and_across_processes(backend: str) -> None:
    a = _digests(backend)
    b = _digests(backend)
    assert len(a) == 2
    assert a[0] == a[1]  # twice in one process
    assert a == b  # and in another process


@pytest.mark.parametrize("example", ["acc", "lmi"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_reset_replays_a_fresh_filter_bit_for_bit(backend: str, example: str) -> None:
    """``reset()`` sets the solver up again: OSQP's adapted step size and PIQP's internal
    state do not survive it (they did when reset only dropped the warm start: 9.6e-5 and
    4.1e-7 on the LMI example)."""
    import numpy as np

    from pcbf_rt import SafetyFilter, simulate
    from pcbf_rt.models import acc, lmi

    if example == "acc":
        sc = acc.SCENARIOS["sudden_stop"]
        problem, dt, x0, horizon = acc.make_model(sc.leader), 0.01, sc.x0, 4.0
    else:
        problem, dt, x0, horizon = lmi.make_model(), 0.005, lmi.X0, 1.0

    def ref(t: float) -> float:
        return 0.5 + float(np.cos(6.0 * t))

    used = SafetyFilter(problem, backend=backend, dt=dt)
    simulate(used, x0, horizon, ref)
    used.reset()
    again = simulate(used, x0, horizon, ref)
    fresh = simulate(SafetyFilter(problem, backend=backend, dt=dt), x0, horizon, ref)
    assert np.array_equal(again.u, fresh.u, equal_nan=True)
    assert np.array_equal(again.k, fresh.k)
