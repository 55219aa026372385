"""Randomized safety campaigns (bounded in the default suite; the long run is documented).

Adaptive cruise, every run: no violation of p ≤ d, 0 ≤ v ≤ 4, |u| ≤ 1 (to 1e-9); ρ ≥ −1e-12
at every sample (the guard's rounding tolerance); h ≥ −0.1·dt; and no relaxed step.
LMI example, every run: λ_min(R_i) ≥ −1e-12, |x1| ≤ 1, |u| ≤ 1, no relaxed step.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pcbf_rt.campaign import (
    LEADER_KINDS,
    main,
    random_acc_case,
    random_lmi_case,
    run_acc_case,
    run_lmi_case,
)


@settings(max_examples=80, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(min_value=0, max_value=2**32 - 1))
def test_random_acc_runs_are_safe(seed: int) -> None:
    case = random_acc_case(np.random.default_rng(seed))
    res = run_acc_case(case)
    assert res.ok, (case, res)


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(min_value=0, max_value=2**32 - 1))
def test_random_lmi_references_are_safe(seed: int) -> None:
    """λ_min(R_i) ≥ 0 at every sample, |x1| ≤ 1, |u| ≤ 1, for random sinusoid-sum u_ref."""
    case = random_lmi_case(np.random.default_rng(seed))
    res = run_lmi_case(case)
    assert res.ok, (case, res)


@pytest.mark.parametrize("kind", LEADER_KINDS)
def test_every_leader_kind_is_covered(kind: str) -> None:
    rng = np.random.default_rng(7)
    cases = [c for c in (random_acc_case(rng) for _ in range(200)) if c.leader_kind == kind]
    assert cases
    for case in cases[:5]:
        res = run_acc_case(case)
        assert res.ok, (case, res)


@pytest.mark.parametrize("model", ["acc", "lmi"])
def test_campaign_command(model: str, capsys, tmp_path) -> None:
    """The command prints its summary and writes it with the machine and every version."""
    path = tmp_path / "campaign.json"
    assert main(["--model", model, "--runs", "3", "--seed", "3", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    assert '"runs": 3' in out and '"failures": 0' in out
    rec = json.loads(path.read_text())
    assert rec["summary"]["runs"] == 3 and rec["failures"] == []
    machine = rec["machine"]
    assert machine["cores"] and machine["python"] and machine["cpu_model"]
    assert machine["versions"]["daqp"] and machine["versions"]["numpy"]
    # taken when the runs start (git state of the code that ran), load also at the end
    assert set(machine["git"]) == {"commit", "dirty"}
    assert len(machine["load_average_start"]) == len(machine["load_average_end"]) == 3
