"""Scenario signals: values, exact rates, monotonicity, and the from-config factory."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pcbf_rt.errors import ProblemError
from pcbf_rt.signals import (
    LEADER_KINDS,
    REFERENCE_KINDS,
    Constant,
    Linear,
    Minimum,
    PiecewiseConstant,
    PiecewiseLinear,
    SinusoidRamp,
    SinusoidSum,
    from_config,
    leader_is_monotone,
)

LEADERS = {
    "constant": {"kind": "constant", "position": 20.0},
    "linear": {"kind": "linear", "start": 2.0, "speed": 2.0},
    "piecewise_linear": {"kind": "piecewise_linear", "times": [0.0, 8.0],
                         "positions": [2.0, 10.0]},
    "sinusoid": {"kind": "sinusoid", "d0": 4.0, "speed": 1.5, "amplitude": 0.5, "omega": 2.0},
}
REFERENCES = {
    "constant": {"kind": "constant", "value": 1.0},
    "sinusoid": {"kind": "sinusoid", "offset": 0.5, "amplitudes": [1.0, 0.3],
                 "omegas": [6.0, 2.0], "phases": [0.0, 1.0]},
    "piecewise_constant": {"kind": "piecewise_constant", "times": [0.0, 1.0],
                           "values": [1.0, -0.5]},
}


def central(f, t: float, eps: float = 1e-6) -> float:
    return (f(t + eps) - f(t - eps)) / (2 * eps)


def test_every_documented_kind_has_an_example() -> None:
    assert set(LEADERS) == set(LEADER_KINDS)
    assert set(REFERENCES) == set(REFERENCE_KINDS)


@pytest.mark.parametrize("kind", sorted(LEADERS))
def test_leader_rate_is_the_derivative_of_the_same_definition(kind: str) -> None:
    sig = from_config("leader", LEADERS[kind])
    for t in (0.3, 1.7, 4.2, 7.9, 9.5, 13.0):
        assert sig.rate(t) == pytest.approx(central(sig.value, t), abs=1e-6)
    assert leader_is_monotone(sig, 15.0)


@pytest.mark.parametrize("kind", sorted(REFERENCES))
def test_reference_kinds(kind: str) -> None:
    sig = from_config("reference", REFERENCES[kind])
    assert math.isfinite(sig.value(0.7))


def test_sudden_stop_knots_equal_min_of_ramp_and_stop() -> None:
    knots = from_config("leader", LEADERS["piecewise_linear"])
    paper = Minimum(Linear(2.0, 1.0), Constant(10.0))
    for i in range(1501):
        t = 0.01 * i
        assert knots.value(t) == pytest.approx(paper.value(t), abs=1e-12)
        assert knots.rate(t) == paper.rate(t)


def test_values_of_each_kind() -> None:
    assert from_config("leader", LEADERS["linear"]).value(3.0) == 8.0
    sin = from_config("leader", LEADERS["sinusoid"])
    assert sin.value(1.0) == pytest.approx(4.0 + 1.5 + 0.5 * math.sin(2.0))
    ref = from_config("reference", REFERENCES["sinusoid"])
    assert ref.value(0.5) == pytest.approx(0.5 + math.cos(3.0) + 0.3 * math.cos(2.0))
    assert ref.rate(0.5) == pytest.approx(central(ref.value, 0.5), abs=1e-6)
    pc = from_config("reference", REFERENCES["piecewise_constant"])
    assert (pc.value(-1.0), pc.value(0.5), pc.value(1.0), pc.value(9.0)) == (1.0, 1.0, -0.5, -0.5)
    no_phase = from_config("reference", {"kind": "sinusoid", "offset": 0.5, "amplitudes": [1.0],
                                         "omegas": [6.0]})
    assert no_phase.value(0.2) == pytest.approx(0.5 + math.cos(1.2))


def test_backwards_leaders_are_detected() -> None:
    assert not leader_is_monotone(Linear(0.0, -1.0), 5.0)
    assert not leader_is_monotone(PiecewiseLinear((0.0, 1.0, 2.0), (0.0, 2.0, 1.0)), 5.0)
    assert not leader_is_monotone(SinusoidRamp(0.0, 0.5, 1.0, 2.0), 15.0)
    assert leader_is_monotone(SinusoidRamp(0.0, 2.0, 1.0, 2.0), 15.0)


def test_unknown_role_kind_and_missing_key() -> None:
    with pytest.raises(ProblemError, match="allowed: constant, linear, piecewise_linear"):
        from_config("leader", {"kind": "ramp"})
    with pytest.raises(ProblemError, match="unknown signal role"):
        from_config("disturbance", {"kind": "constant"})
    with pytest.raises(ProblemError, match="needs key 'speed'"):
        from_config("leader", {"kind": "linear", "start": 0.0})
    with pytest.raises(ProblemError, match="increase strictly"):
        PiecewiseLinear((0.0, 0.0), (1.0, 2.0))
    with pytest.raises(ProblemError, match="equally many"):
        SinusoidSum(0.0, (1.0,), ())
    with pytest.raises(ProblemError, match="equally many"):
        PiecewiseConstant((0.0,), (1.0, 2.0))


finite = st.floats(-10.0, 10.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(d0=finite, speed=st.floats(0.0, 5.0), amp=st.floats(-2.0, 2.0),
       omega=st.floats(0.1, 10.0), t=st.floats(0.0, 20.0))
def test_sinusoid_leader_rate_and_monotonicity(d0: float, speed: float, amp: float,
                                               omega: float, t: float) -> None:
    sig = from_config("leader", {"kind": "sinusoid", "d0": d0, "speed": speed,
                                 "amplitude": amp, "omega": omega})
    assert sig.rate(t) == pytest.approx(central(sig.value, t, 1e-5), abs=1e-5)
    # Over a horizon longer than a period the exact condition is speed ≥ |a·ω|.
    assert leader_is_monotone(sig, 20.0 + 2 * math.pi / omega) == (speed >= abs(amp * omega))
    # On any horizon the minimum rate is exact (compare with dense sampling).
    horizon = t + 0.01
    sampled = min(sig.rate(horizon * i / 4000) for i in range(4001))
    grid = omega * horizon / 4000  # phase between samples: sampling misses at most ~½·grid²
    assert sig.min_rate(horizon) == pytest.approx(sampled, abs=abs(amp * omega) * grid**2 + 1e-9)
    assert sig.min_rate(horizon) <= sampled + 1e-12


@settings(max_examples=60, deadline=None)
@given(steps=st.lists(st.tuples(st.floats(0.05, 3.0), st.floats(-1.0, 3.0)), min_size=1,
                      max_size=6), t=st.floats(-1.0, 20.0))
def test_piecewise_linear_rate_and_monotonicity(steps: list[tuple[float, float]],
                                                t: float) -> None:
    times, positions = [0.0], [1.0]
    for dt, dd in steps:
        times.append(times[-1] + dt)
        positions.append(positions[-1] + dd)
    sig = from_config("leader", {"kind": "piecewise_linear", "times": times,
                                 "positions": positions})
    if all(abs(t - tk) > 1e-4 for tk in times):
        assert sig.rate(t) == pytest.approx(central(sig.value, t, 1e-6), abs=1e-5)
    rising = all(b >= a for a, b in itertools.pairwise(positions))
    assert leader_is_monotone(sig, times[-1] + 1.0) == rising
