"""Randomized safety campaigns (bounded in the default suite; the long run is documented).

Adaptive cruise, every run: no violation of p ≤ d, 0 ≤ v ≤ 4, |u| ≤ 1 (to 1e-9); ρ ≥ −1e-8
at every sample (``campaign.RHO_TOL``: the guard's tolerance with DAQP, which it does not
backtrack for); h ≥ −0.1·dt; and no relaxed step.
LMI example, every run: λ_min(R_i) ≥ −1e-8, |x1| ≤ 1, |u| ≤ 1, no relaxed step.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pcbf_rt.campaign import (
    LEADER_KINDS,
    AccCase,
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


def test_guard_does_not_backtrack_for_a_solvers_row_accuracy() -> None:
    """ProxSuite, campaign seed 7 run 114: ρ3 = v_max − v0 sits at 0 for seconds.

    Each ProxSuite answer misses the ρ3 row by ≈ 1e-10 (within its 1e-9 tolerance), so ρ3
    drifted to −1e-12; with an absolute guard tolerance of 1e-12 the guard then halved 11
    k-steps (down to 1/512), which shrank the barrier's k-terms too, and h0 fell to −0.031
    against an allowance of −0.1·dt = −1e-3. DAQP on the same case: h0 ≥ 3.2e-3, no halving.
    """
    case = AccCase("sinusoid", (13.038925301687488, 0.5389105433406352, 1.9270754728075254,
                                0.06606740867991112),
                   "piecewise", (2.23189375250034, -1.572892562718733, 1.9725096418538621),
                   (8.556735588355185, 1.1411900299667017), (4.2714111030287185,
                                                             3.8032588398044815),
                   0.34639636035655724, 8.019521635002581, 4.225927243985607, 0.01,
                   8.92716089825404, "proxsuite")
    res = run_acc_case(case)
    assert res.ok, res
    # as DAQP's (3.194e-3): the answers agree to the solvers' accuracy once the guard keeps out
    assert res.min_h == pytest.approx(run_acc_case(replace(case, backend="daqp")).min_h,
                                      abs=1e-8)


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
