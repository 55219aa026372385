"""The rover's go-to-goal law (pcbf_rt/models/rover_reference.py): one law on floats and on
CasADi symbols, with the behaviour its docstring states."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from pcbf_rt.models.rover import Field
from pcbf_rt.models.rover_reference import goal_reference

FIELD = Field(np.array([[2.0, 0.0], [4.0, 1.0], [6.0, -1.0]]), 0.3)
GOAL = (10.0, 0.0)


def _states(n: int, seed: int) -> np.ndarray:
    """Random states outside every disc: (x1, x2, x3, x4)."""
    rng = np.random.default_rng(seed)
    x = np.column_stack([rng.uniform(-1, 11, 4 * n), rng.uniform(-3, 3, 4 * n),
                         rng.uniform(-1, 1, 4 * n), rng.uniform(-7, 7, 4 * n)])
    return x[FIELD.clearance(x[:, :2]) > 0.0][:n]


def test_the_traced_law_evaluates_as_the_float_law_bit_for_bit() -> None:
    """CasADi's evaluation of the traced law runs the same IEEE operations in the same order:
    equal, not merely close (what makes the export's u_ref round as Python's)."""
    ref = goal_reference(GOAL, FIELD)
    x = ca.SX.sym("x", 4)
    traced = ca.Function("u_ref", [x], [ref(0.0, x)])
    for s in _states(500, 1):
        assert np.array_equal(np.asarray(traced(s)).ravel(), ref(0.0, s)), s


def test_the_input_is_clipped_to_the_unit_box() -> None:
    ref = goal_reference(GOAL, FIELD, k_v=50.0, k_th=50.0)
    u = np.array([ref(0.0, s) for s in _states(500, 2)])
    assert np.all(np.abs(u) <= 1.0)
    assert np.any(np.abs(u) == 1.0)  # the clip is active somewhere with these gains


def test_far_from_every_disc_it_is_the_plain_point_tracking_law() -> None:
    """No disc within ``influence``: θ_e = wrap(atan2(g − p) − x4), v_d = min(v_cruise, k_d
    ‖g − p‖) max(cos θ_e, 0) (relative agreement 1e-14: the law normalises g − p first)."""
    ref = goal_reference(GOAL, FIELD)
    x = np.array([8.0, 2.0, 0.1, 0.5])
    e = np.subtract(GOAL, x[:2])
    err = (math.atan2(e[1], e[0]) - x[3] + math.pi) % (2 * math.pi) - math.pi
    v_d = min(0.6, 0.8 * math.hypot(*e)) * max(math.cos(err), 0.0)
    expect = [np.clip(2.0 * (v_d - x[2]), -1, 1), np.clip(2.0 * err, -1, 1)]
    assert ref(0.0, x) == pytest.approx(expect, rel=1e-14, abs=1e-15)


def test_near_a_disc_the_guidance_turns_towards_the_goals_side() -> None:
    """Heading straight at disc 0 from just before it, the push turns the heading command away
    from the centre line; with no push (k_rep = 0) it points straight on."""
    x = np.array([1.55, 0.01, 0.5, 0.0])  # 0.15 m from disc 0's edge, slightly above its axis
    straight = 2.0 * math.atan2(-0.01, 8.45)  # k_th θ_e towards the goal, x4 = 0
    assert goal_reference(GOAL, FIELD, k_rep=0.0)(0.0, x)[1] == pytest.approx(straight, rel=1e-12)
    assert goal_reference(GOAL, FIELD)(0.0, x)[1] > 0.5  # steers up, past the disc


def test_the_heading_gain_fades_at_the_goal() -> None:
    """Within 0.2 m of the goal u2 scales with ‖g − p‖/0.2; at the goal it is 0."""
    ref = goal_reference(GOAL, FIELD)
    assert ref(0.0, np.array([10.0, 0.0, 0.0, 2.0]))[1] == 0.0
    near = ref(0.0, np.array([9.95, 0.0, 0.0, 0.1]))[1]
    far = ref(0.0, np.array([9.0, 0.0, 0.0, 0.1]))[1]
    assert near == pytest.approx(far * 0.05 / 0.2, rel=1e-12)
