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
    flt = SafetyFilter(acc.make_problem(sc.leader), backend=sys.argv[1], dt=0.01)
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
