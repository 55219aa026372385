"""The step record (pcbf_rt/record.py): every named view, its shape, and its independence.

Model: ẋ = u (2 states), two pieces, two parameter constraints, one measured input. The
record's views must have the documented shapes, h must be the smallest piece, k⁺ must be
k + guard_scale·dt·k̇ (to 1 ulp of k: the product may round differently from the sum the
filter forms), and a record must keep its numbers after later steps on either engine.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from pcbf_rt import InfeasiblePolicy, Model, ProblemError, SafetyFilter, StepStatus


def _model() -> Model:
    m = Model("rec", mu=0.5, alpha=2.0, alpha_rho=1.0)
    x = m.state("px", "py")
    u = m.input("vx", "vy", lo=-1.0, hi=1.0)
    k = m.param("ax", "ay", "r", init=(0.0, 0.0, 1.0))
    c = m.measured("c", bounds=(-5.0, 5.0), rate=(-0.1, 0.1))
    m.dynamics(u)
    m.barrier("leash", k[2] ** 2 - ca.sumsqr(x - k[:2]))
    m.barrier("wall", c + 2.0 - x[0])
    m.rho("r_min", k[2] - 0.5)
    m.rho("r_max", 1.5 - k[2])
    return m


def test_views_have_the_documented_shapes_and_values() -> None:
    flt = SafetyFilter(_model(), dt=0.01)
    u = flt([0.3, -0.2], [1.0, 0.5], 0.25, [0.5])
    r = flt.last
    assert r.t == 0.25
    assert r.x.tolist() == [0.3, -0.2] and r.u_ref.tolist() == [1.0, 0.5]
    assert r.w.tolist() == [0.5] and r.u.tolist() == u.tolist()
    assert r.k.tolist() == [0.0, 0.0, 1.0]
    assert r.kdot.shape == (3,) and r.k_next.shape == (3,)
    assert r.pieces.tolist() == pytest.approx([1.0 - 0.13, 2.5 - 0.3], abs=1e-15)
    assert r.h == min(r.pieces.tolist())
    assert r.imposed.dtype == bool and r.imposed.shape == (2,)
    assert r.rho.tolist() == [0.5, 0.5]
    assert r.margins.ndim == 1 and r.reports.shape == (0,)
    assert r.status is StepStatus.OPTIMAL and r.safe and r.guard_scale == 1.0
    assert r.solves >= 1 and r.solve_time >= 0.0 and r.error == ""
    step = r.k + r.guard_scale * 0.01 * r.kdot
    assert np.abs(r.k_next - step).max() <= np.spacing(1.0)
    assert flt.k.tolist() == r.k_next.tolist()


def test_a_record_keeps_its_numbers_after_later_steps() -> None:
    flt = SafetyFilter(_model(), dt=0.01)
    x = np.array([0.3, -0.2])
    flt(x, [1.0, 0.5], 0.0, [0.5])
    first = flt.last
    kept = first.data.copy()
    for i in range(1, 20):
        x = flt.predicted_state()
        flt(x, [1.0, 0.5], i * 0.01, [0.5])
    assert flt.last is not first and flt.last.t == pytest.approx(0.19)
    assert first.data.tolist() == kept.tolist() and first.t == 0.0
    assert flt.last.x.tolist() != first.x.tolist()


def test_status_and_policy_values() -> None:
    assert [s.value for s in StepStatus] == ["optimal", "relaxed", "hold", "unsafe"]
    assert [p.value for p in InfeasiblePolicy] == ["slack", "hold", "raise"]
    with pytest.raises(ProblemError, match="'drop' unknown; allowed: slack, hold, raise"):
        SafetyFilter(_model(), dt=0.01, infeasible="drop")
    flt = SafetyFilter(_model(), dt=0.01, infeasible=InfeasiblePolicy.HOLD)
    assert flt.policy is InfeasiblePolicy.HOLD
