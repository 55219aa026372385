"""Measured inputs in the rows (pcbf_rt/symbolic/measured.py): worst rates and next ranges.

ẋ = u, h = c − x with c measured, α = 1. With declared rate bounds ċ ∈ [−½, ½] the row takes
the worst rate, −u − ½ ≥ −h, so at h = ½ a reference u = 1 is cut to u = 0; with the rate
itself measured (ċ = d) the row is −u + d ≥ −h, u = h + d. Tolerance 1e-8 on u: the one-step
check's tolerance ε·dt = 1e-9 plus DAQP's row accuracy. Next ranges are compared exactly
(values chosen so that the sums are exact in binary: dt = 0.125).
"""

from __future__ import annotations

import math

import casadi as ca
import pytest

from pcbf_rt import Model, ProblemError, SafetyFilter, simulate
from pcbf_rt.symbolic.measured import next_range, rate_term


def _wall(rate) -> tuple[Model, ca.SX]:
    m = Model("wall", mu=1.0, alpha=1.0)
    x = m.state("x")
    u = m.input("u", lo=-1.0, hi=1.0)
    m.param("k")
    c = m.measured("c", bounds=(0.0, 1.25), rate=rate)
    if isinstance(rate, str):
        m.measured(rate, bounds=(-1.0, 1.0), rate=(-2.0, 2.0))
    m.dynamics(u)
    m.barrier("h", c - x[0])
    return m, c


@pytest.mark.parametrize("sample_exact", [False, True])
def test_declared_rate_bounds_give_the_worst_rate(sample_exact: bool) -> None:
    flt = SafetyFilter(_wall((-0.5, 0.5))[0], dt=0.01, sample_exact=sample_exact)
    u = flt([0.5], [1.0], 0.0, [1.0])
    assert abs(u[0] - 0.0) <= 1e-8


def test_a_measured_rate_enters_the_row_as_measured() -> None:
    flt = SafetyFilter(_wall("d")[0], dt=0.01, sample_exact=False)
    u = flt([0.5], [1.0], 0.0, [1.0, -0.3])
    assert abs(u[0] - 0.2) <= 1e-8
    u = flt([0.5], [1.0], 0.01, [1.0, 0.25])
    assert abs(u[0] - 0.75) <= 1e-8


def test_the_one_step_check_takes_the_worst_next_value() -> None:
    """With ḋ ∈ [−2, 2] the worst c⁺ is c + dt·d − ½dt²·2, so h⁺ ≥ (1 − dt)·h needs
    u ≤ h + d − dt = 0.19; the check meets it to its tolerance ε = 1e-7 (bound 2e-7)."""
    flt = SafetyFilter(_wall("d")[0], dt=0.01)
    u = flt([0.5], [1.0], 0.0, [1.0, -0.3])
    assert abs(u[0] - 0.19) <= 2e-7 and flt.last.rounds >= 1


@pytest.mark.parametrize("speed", [-0.5, 0.0, 0.3])
def test_a_wall_moving_within_its_declared_rate_is_kept(speed: float) -> None:
    """Any c(t) with |ċ| ≤ ½ keeps h ≥ 0 at every sample (to 1e-9, the solver's accuracy)."""
    flt = SafetyFilter(_wall((-0.5, 0.5))[0], dt=0.01)
    traj = simulate(flt, [0.5], 0.8, lambda t: 1.0, measured=lambda t: [1.0 + speed * t])
    assert traj.h.min() >= -1e-9 and traj.safe.all()


def _range(m: Model, c: ca.SX, values: dict[str, float]) -> tuple[float, float]:
    lo, hi = next_range(m, c)
    syms = [w.sym for w in m.measured_inputs] + [m.dt]
    fn = ca.Function("r", syms, [lo, hi])
    args = [values[w.name] for w in m.measured_inputs] + [values["dt"]]
    return tuple(float(v) for v in fn(*args))


def test_next_range_with_rate_bounds() -> None:
    m, c = _wall((-0.5, 0.5))
    assert _range(m, c, {"c": 1.0, "dt": 0.125}) == (1.0 - 0.0625, 1.0 + 0.0625)
    # the value's own bounds [0, 1.25] cut the range
    assert _range(m, c, {"c": 1.25, "dt": 0.125}) == (1.25 - 0.0625, 1.25)


def test_next_range_with_a_measured_rate() -> None:
    """c + dt·d + ½dt²·[−2, 2], within c + dt·[−1, 1] and within [0, 1.25]."""
    m, c = _wall("d")
    lo, hi = _range(m, c, {"c": 1.0, "d": 0.5, "dt": 0.125})
    assert (lo, hi) == (1.0 + 0.0625 - 0.015625, 1.0 + 0.0625 + 0.015625)
    lo, hi = _range(m, c, {"c": 0.5, "d": 1.0, "dt": 0.125})  # the rate's bound cuts
    assert (lo, hi) == (0.5 + 0.125 - 0.015625, 0.5 + 0.125)
    lo, hi = _range(m, c, {"c": 1.25, "d": -1.0, "dt": 0.125})
    assert (lo, hi) == (1.25 - 0.125, 1.25 - 0.125 + 0.015625)


def test_an_unbounded_input_has_an_unbounded_range_and_needs_a_rate() -> None:
    m = Model("free")
    x = m.state("x")
    u = m.input("u", lo=-1.0, hi=1.0)
    m.param("k")
    c = m.measured("c")
    m.dynamics(u)
    m.barrier("h", c - x[0])
    assert _range(m, c, {"c": 1.0, "dt": 0.1}) == (-math.inf, math.inf)
    with pytest.raises(ProblemError, match="measured input 'c', whose rate is not declared"):
        rate_term(m, c - x[0], "piece 'h'")
    with pytest.raises(ProblemError, match=r"^h depends on measured input 'c'"):
        SafetyFilter(m, dt=0.01)
    assert float(ca.DM(rate_term(m, x[0] ** 2, "piece"))) == 0.0  # no w: no rate term


def test_a_rate_must_name_a_measured_input() -> None:
    m = Model("bad")
    x = m.state("x")
    u = m.input("u", lo=-1.0, hi=1.0)
    m.param("k")
    c = m.measured("c", rate="cdot")
    m.dynamics(u)
    m.barrier("h", c - x[0])
    with pytest.raises(ProblemError, match="its rate 'cdot' is not a measured input; "
                                           "measured inputs: c"):
        SafetyFilter(m, dt=0.01)
