"""The benchmark scenarios: the paper's closed loops, replayed call by call.

Both examples drive the double integrator ẋ1 = x2, ẋ2 = u. The plant step under a held u is
exact (x1⁺ = x1 + dt·x2 + ½dt²u, x2⁺ = x2 + dt·u), the same map the stepper's RK4 computes up to
rounding. Step sizes and horizons are those of the shipped configs (``configs/``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.problem import Problem


@dataclass(frozen=True)
class BenchScenario:
    """One closed-loop replay.

    Attributes:
        name: Scenario name (as the shipped config).
        example: ``"acc"`` (adaptive cruise, §4.1) or ``"lmi"`` (§4.2).
        dt: Control period [s].
        steps: Filter calls in one whole replay.
        problem: Builds the library problem (keyword arguments: the LMI example's
            ``make_problem`` settings, e.g. ``predict=False``).
        u_ref: Reference input u_ref(t).
        leader: Leader position d(t) written as a plain function (adaptive cruise only),
            for the hand-written methods; equal to the library signal's value.
    """

    name: str
    example: str
    dt: float
    steps: int
    problem: Callable[..., Problem]
    u_ref: Callable[[float], float]
    leader: Callable[[float], float] | None = None

    def references(self, steps: int | None = None) -> list[FloatArray]:
        """u_ref at every step as shape-(1,) arrays (computed before timing)."""
        n = self.steps if steps is None else steps
        return [np.array([self.u_ref(i * self.dt)]) for i in range(n)]

    def plant(self, x: FloatArray, u: float) -> FloatArray:
        """Exact one-step map of the double integrator under held ``u``."""
        dt = self.dt
        return np.array([x[0] + x[1] * dt + 0.5 * u * dt * dt, x[1] + u * dt])


def _acc(name: str, leader: Callable[[float], float]) -> BenchScenario:
    from pcbf_rt.models import acc

    sc = acc.SCENARIOS[name]

    def problem() -> Problem:
        return acc.make_problem(sc.leader)

    return BenchScenario(f"acc_{name}", "acc", 0.01, round(sc.horizon / 0.01), problem,
                         lambda t: 1.0, leader)


def _lmi() -> BenchScenario:
    from pcbf_rt.models import lmi

    def problem(**kw: Any) -> Problem:
        return lmi.make_problem(**kw)

    return BenchScenario("lmi_double_integrator", "lmi", 0.005, round(lmi.HORIZON / 0.005),
                         problem, lambda t: 0.5 + math.cos(6.0 * t))


def _stopped(t: float) -> float:
    return 20.0


def _constant_speed(t: float) -> float:
    return 2.0 + 2.0 * t


def _sudden_stop(t: float) -> float:
    return min(2.0 + 1.0 * t, 10.0)


def all_scenarios() -> dict[str, BenchScenario]:
    """Every benchmark scenario by name (the three §4.1 scenarios and the §4.2 one)."""
    out = [_acc("stopped_leader", _stopped), _acc("constant_speed_leader", _constant_speed),
           _acc("sudden_stop", _sudden_stop), _lmi()]
    return {s.name: s for s in out}


SCENARIO_NAMES = ("acc_stopped_leader", "acc_constant_speed_leader", "acc_sudden_stop",
                  "lmi_double_integrator")
"""Names accepted by ``--scenario``."""
