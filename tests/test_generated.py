"""Randomized campaigns over user-style problems (pcbf_rt.generated).

Every sample is re-evaluated from the trajectory alone. What must hold, run by run: no sample
outside the safe set (h or ρ below −1e-6, the filter's ``safe_tol``) whose own step reported
``optimal``; none right after a step reported ``optimal`` (the one-step guarantee of
docs/sampled.md: the plant here is the model's own RK4 step, its assumption); and a run
that never met an infeasible step (``relaxed`` / ``hold``) stays inside the safe set at every
sample. The default suite runs a bounded number of cases through hypothesis; the long
campaign (≥ 2,000 runs) runs under the ``long`` marker.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pcbf_rt.generated import FAMILIES, MOTIONS, campaign, main, random_case, run_case


def _check(res) -> None:
    assert res.unsafe_optimal == 0
    assert res.unsafe_after_optimal == 0
    assert res.safe or res.infeasible


@settings(max_examples=20, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(min_value=0, max_value=2**32 - 1))
def test_random_user_problems_never_lose_safety_silently(seed: int) -> None:
    case = random_case(np.random.default_rng(seed))
    _check(run_case(case))


def test_the_generator_covers_every_family_motion_and_a_wide_range() -> None:
    rng = np.random.default_rng(0)
    cases = [random_case(rng) for _ in range(300)]
    assert {c.family for c in cases} == set(FAMILIES)
    assert {c.motion for c in cases} == set(MOTIONS)
    dts = [c.dt for c in cases]
    assert min(dts) < 0.005 and max(dts) > 0.045
    assert max(c.gain for c in cases) > 15  # references far outside U
    assert all(c.alpha * c.dt <= 1 and c.alpha_rho * c.dt <= 1 for c in cases)


def test_the_command_line_writes_a_summary_and_exits_0(tmp_path) -> None:
    out = tmp_path / "c.json"
    assert main(["--runs", "6", "--seed", "4", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    s = data["summary"]
    assert s["runs"] == 6 and s["samples"] > 6 and s["unsafe_optimal"] == 0
    assert data["machine"]  # the machine and code state the runs used


@pytest.mark.long
def test_long_campaign_of_user_problems() -> None:
    """2,000 seeded runs (≈ 3 minutes on two workers). At least 95 % stay safe at every
    sample: the others meet an infeasible step first (a few per cent, docs/sampled.md:
    double integrators closing on the obstacle faster than their α lets the barrier fall)."""
    out = campaign(2000, seed=0, workers=2)
    s = out["summary"]
    print(json.dumps(s))
    assert s["runs"] == 2000
    assert s["unsafe_optimal"] == 0 and s["unsafe_after_optimal"] == 0
    assert s["unsafe_feasible_runs"] == 0
    assert s["safe_runs"] >= 0.95 * s["runs"]
