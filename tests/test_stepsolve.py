"""One step's solves (pcbf_rt/stepsolve.py): the round budget, the solve count, the fallback.

The leash example (examples/leash.py) needs sample-exact rounds on a few steps: every step
then makes 1 + rounds solves (no LMI, no failed solve), never more rounds than the budget
``max_refine_rounds``. A QP made infeasible on purpose (ẋ = u ∈ [½, 1], h = 1 − x, α = 1, at
h = 0.1: u ≤ 0.1) goes to the policy: the ℓ1 relaxation (RELAXED) or the hold input (HOLD),
both u = ½ with slack ½ − 0.1 = 0.4, one extra solve. Tolerance 1e-6 on u and slack: the
relaxation's exact penalty is solved to DAQP's accuracy, scaled by its penalty weight.
"""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt import (
    InputPolytope,
    Problem,
    SafetyFilter,
    SmoothPiece,
    StepStatus,
)
from pcbf_rt.backends import QpStatus

ROOT = Path(__file__).resolve().parents[1]


def _leash_steps(budget: int | None) -> list:
    model = runpy.run_path(str(ROOT / "examples" / "leash.py"))["m"]
    flt = SafetyFilter(model, dt=0.01, max_refine_rounds=budget)
    u_ref = np.array([6.0, 2.0]) / np.linalg.norm([6.0, 2.0])
    x = np.zeros(2)
    out = []
    for i in range(1000):
        u = flt(x, u_ref, i * 0.01)
        out.append(flt.last)
        x = x + 0.01 * u
    return out


@pytest.mark.parametrize("budget", [None, 0, 1])
def test_each_round_is_one_more_solve_within_the_budget(budget: int | None) -> None:
    recs = _leash_steps(budget)
    assert all(r.status is StepStatus.OPTIMAL for r in recs)
    assert all(r.solves == 1 + r.rounds for r in recs)
    rounds = [r.rounds for r in recs]
    if budget == 0:
        assert max(rounds) == 0
    else:
        assert 1 <= max(rounds) <= (budget or 6)  # by default 6 sample-exact rounds


def _infeasible(policy: str) -> SafetyFilter:
    piece = SmoothPiece("wall", lambda x, k, t: 1.0 - x[0], lambda x, k, t: np.array([-1.0]),
                        lambda x, k, t: np.zeros(1))
    p = Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                inputs=InputPolytope.box(0.5, 1.0), params=1, barrier=[piece])
    return SafetyFilter(p, dt=0.01, infeasible=policy, sample_exact=False)


@pytest.mark.parametrize(("policy", "status"), [("slack", StepStatus.RELAXED),
                                                ("hold", StepStatus.HOLD)])
def test_a_failed_solve_goes_to_the_policy(policy: str, status: StepStatus) -> None:
    flt = _infeasible(policy)
    u = flt([0.9], [1.0], 0.0)
    r = flt.last
    assert r.status is status and r.qp_status is QpStatus.INFEASIBLE
    assert r.solves == 2 and "infeasible" in r.error
    assert abs(u[0] - 0.5) <= 1e-6 and abs(r.slack - 0.4) <= 1e-6
    if policy == "hold":
        assert r.kdot.tolist() == [0.0]
    # the next feasible step is solved normally again (h = 0.6: u ≤ 0.6 meets u ≥ ½)
    u = flt([0.4], [1.0], 0.01)
    assert flt.last.status is StepStatus.OPTIMAL and flt.last.solves == 1
    assert abs(u[0] - 0.6) <= 1e-9 and flt.last.slack == 0.0 and flt.last.error == ""
