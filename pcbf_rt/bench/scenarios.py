"""The benchmark scenarios: closed loops replayed call by call.

=============================  ================================================================
scenario                       closed loop
=============================  ================================================================
``acc_*``                      the paper's three adaptive-cruise scenarios (§4.1), u_ref = 1;
                               ``acc_sinusoid_leader`` and ``acc_stop_and_go`` as their shipped
                               configs (leader and u_ref signals, horizon)
``lmi_double_integrator``      the §4.2 LMI example, u_ref = 0.5 + cos 6t, dt = 0.005;
                               ``lmi_step_reference`` and ``lmi_two_tone`` as their shipped
                               configs (u_ref, horizon; LQR weights of k(0))
``leash``                      ``examples/leash.py``: go-to-goal clip(goal − x, −1, 1), goal
                               (6, 2), 1000 steps, plant x⁺ = x + dt·u
``unicycle``                   ``examples/unicycle.py``: its go-to-goal reference, x0 = (−3, 0,
                               0), 4000 steps, plant the model's RK4 step (the filter's
                               ``predicted_state()``)
``cbfpy_point_robot``          cbfpy's point-robot obstacle demo (:mod:`pcbf_rt.bench.problems`)
                               with its PD controller chasing a target that circles partly
                               outside the box, 2000 steps, exact plant
=============================  ================================================================

The double-integrator plants step exactly under a held u (x1⁺ = x1 + dt·x2 + ½dt²u,
x2⁺ = x2 + dt·u), the map the model's RK4 step computes up to rounding. Step sizes and horizons
of the paper's examples are those of the shipped configs (``configs/``): every shipped scenario
(not the sweeps) is a benchmark scenario. The signals of the configs' own scenarios are
:data:`CONFIG_SIGNALS` (built with :func:`pcbf_rt.signals.from_config`, as the config loader
does).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.symbolic import Model

Reference = Callable[[float, FloatArray], FloatArray]
"""u_ref(t, x) → shape (m,)."""


@dataclass(frozen=True)
class BenchScenario:
    """One closed-loop replay.

    Attributes:
        name: Scenario name.
        example: The problem family (``acc``, ``lmi``, ``leash``, ``unicycle``,
            ``cbfpy_point_robot``), which decides the methods.
        dt: Control period [s].
        steps: Filter calls in one whole replay.
        problem: Builds the library's symbolic model (keyword arguments: the LMI example's
            ``make_model`` settings, e.g. ``predict=False``).
        u_ref: Reference input u_ref(t, x), shape (m,).
        x0: Initial state, shape (n,).
        plant: One plant step x⁺ = plant(x, u) under a held u.
        predicted: Step the plant with the method's own x̂⁺ (``predicted_state()``, the
            model's RK4 step) where the method has one; ``plant`` is the same map otherwise.
        feedback: Whether u_ref reads x (else it is computed for every step before timing).
        measured: The measured inputs w(t) passed to every call, if the model has any.
        leader: Leader position d(t) as a plain function (adaptive cruise only), for the
            hand-written methods; equal to the library signal's value.
    """

    name: str
    example: str
    dt: float
    steps: int
    problem: Callable[..., Model]
    u_ref: Reference
    x0: tuple[float, ...]
    plant: Callable[[FloatArray, FloatArray], FloatArray]
    predicted: bool = False
    feedback: bool = False
    measured: Callable[[float], FloatArray] | None = None
    leader: Callable[[float], float] | None = None

    @property
    def n_u(self) -> int:
        """Number of inputs."""
        return int(np.asarray(self.u_ref(0.0, np.array(self.x0))).size)

    def references(self, steps: int | None = None) -> list[FloatArray] | None:
        """u_ref at every step (None for a feedback reference, computed in the loop)."""
        if self.feedback:
            return None
        n = self.steps if steps is None else steps
        x0 = np.array(self.x0)
        return [np.asarray(self.u_ref(i * self.dt, x0), dtype=np.float64) for i in range(n)]

    def inputs(self, steps: int | None = None) -> list[FloatArray] | None:
        """The measured inputs w at every step (None without measured inputs)."""
        if self.measured is None:
            return None
        n = self.steps if steps is None else steps
        return [np.asarray(self.measured(i * self.dt), dtype=np.float64) for i in range(n)]


def double_integrator(dt: float) -> Callable[[FloatArray, FloatArray], FloatArray]:
    """The exact one-step map of ẋ1 = x2, ẋ2 = u (scalar u) under held u."""
    def plant(x: FloatArray, u: FloatArray) -> FloatArray:
        a = float(u[0])
        return np.array([x[0] + x[1] * dt + 0.5 * a * dt * dt, x[1] + a * dt])

    return plant


def point_mass(dt: float) -> Callable[[FloatArray, FloatArray], FloatArray]:
    """The exact one-step map of the 3-D double integrator p̈ = u under held u."""
    def plant(x: FloatArray, u: FloatArray) -> FloatArray:
        p, v = x[:3], x[3:]
        return np.concatenate([p + dt * v + 0.5 * dt * dt * u, v + dt * u])

    return plant


def _constant(value: float) -> Reference:
    ref = np.array([value])
    return lambda t, x: ref


def _acc(name: str, leader: Callable[[float], float]) -> BenchScenario:
    from pcbf_rt.models import acc

    sc = acc.SCENARIOS[name]

    def problem() -> Model:
        return acc.make_model(sc.leader)

    return BenchScenario(f"acc_{name}", "acc", 0.01, round(sc.horizon / 0.01), problem,
                         _constant(1.0), sc.x0, double_integrator(0.01), leader=leader)


def _lmi() -> BenchScenario:
    from pcbf_rt.models import lmi

    def problem(**kw: Any) -> Model:
        return lmi.make_model(**kw)

    def u_ref(t: float, x: FloatArray) -> FloatArray:
        return np.array([0.5 + math.cos(6.0 * t)])

    return BenchScenario("lmi_double_integrator", "lmi", 0.005, round(lmi.HORIZON / 0.005),
                         problem, u_ref, lmi.X0, double_integrator(0.005))


def _leash() -> BenchScenario:
    from pcbf_rt.bench import problems

    def plant(x: FloatArray, u: FloatArray) -> FloatArray:
        return x + 0.01 * u

    return BenchScenario("leash", "leash", 0.01, 1000, problems.leash_model,
                         problems.leash_reference, (0.0, 0.0), plant, feedback=True)


def _unicycle() -> BenchScenario:
    from pcbf_rt.bench import hand_examples, problems

    def plant(x: FloatArray, u: FloatArray) -> FloatArray:
        return np.array(hand_examples.unicycle_rk4(tuple(x.tolist()), float(u[0]),
                                                   float(u[1]), 0.01))

    return BenchScenario("unicycle", "unicycle", 0.01, 4000, problems.unicycle_model,
                         problems.unicycle_reference, (-3.0, 0.0, 0.0), plant,
                         predicted=True, feedback=True)


def _point_robot() -> BenchScenario:
    from pcbf_rt.bench import problems

    w = np.array(problems.OBSTACLE)
    return BenchScenario("cbfpy_point_robot", "cbfpy_point_robot", 0.01, 2000,
                         problems.point_robot_model, problems.point_robot_reference,
                         (0.0,) * 6, point_mass(0.01), feedback=True, measured=lambda t: w)


def _stopped(t: float) -> float:
    return 20.0


def _constant_speed(t: float) -> float:
    return 2.0 + 2.0 * t


def _sudden_stop(t: float) -> float:
    return min(2.0 + 1.0 * t, 10.0)


CONFIG_SIGNALS: dict[str, dict[str, dict[str, Any]]] = {
    "acc_sinusoid_leader": {
        "leader": {"kind": "sinusoid", "d0": 4.0, "speed": 1.5, "amplitude": 0.5,
                   "omega": 2.0},
        "reference": {"kind": "sinusoid", "offset": 0.5, "amplitudes": [0.8, 0.3],
                      "omegas": [1.5, 4.0], "phases": [0.0, 1.0]}},
    "acc_stop_and_go": {
        "leader": {"kind": "piecewise_linear", "times": [0.0, 4.0, 7.0, 10.0, 13.0, 17.0, 20.0],
                   "positions": [3.0, 9.0, 9.0, 12.0, 12.0, 20.0, 26.0]},
        "reference": {"kind": "piecewise_constant", "times": [0.0, 6.0, 12.0, 18.0],
                      "values": [1.0, 0.4, 1.0, -0.2]}},
    "lmi_step_reference": {
        "reference": {"kind": "piecewise_constant", "times": [0.0, 0.8, 1.6, 2.4, 3.2],
                      "values": [1.2, -0.4, 0.9, -1.2, 0.6]}},
    "lmi_two_tone": {
        "reference": {"kind": "sinusoid", "offset": 0.8, "amplitudes": [1.5, 0.6],
                      "omegas": [3.0, 9.0], "phases": [0.0, 0.5]}},
}
"""The ``[signals]`` tables of the shipped configs built here (equal to ``configs/``)."""
CONFIG_HORIZONS = {"acc_sinusoid_leader": 20.0, "acc_stop_and_go": 24.0,
                   "lmi_step_reference": 4.0, "lmi_two_tone": 5.0}
"""Their horizons [s] (``scenario.horizon``)."""
LMI_TWO_TONE_Q = ((4.0, 0.0), (0.0, 1.0))
"""``lmi_two_tone``'s LQR state weight of k(0) (``model.lqr_Q``; the others use I)."""


def _signal_reference(role_table: dict[str, Any]) -> Reference:
    from pcbf_rt.signals import from_config

    sig = from_config("reference", role_table)
    return lambda t, x: np.array([sig.value(t)])


def _acc_config(name: str) -> BenchScenario:
    from pcbf_rt.models import acc
    from pcbf_rt.signals import from_config

    leader = from_config("leader", CONFIG_SIGNALS[name]["leader"])

    def problem() -> Model:
        return acc.make_model(leader)

    return BenchScenario(name, "acc", 0.01, round(CONFIG_HORIZONS[name] / 0.01), problem,
                         _signal_reference(CONFIG_SIGNALS[name]["reference"]), (0.0, 0.0),
                         double_integrator(0.01), leader=leader.value)


def _lmi_config(name: str, lqr_q: Any = None) -> BenchScenario:
    from pcbf_rt.models import lmi

    def problem(**kw: Any) -> Model:
        return lmi.make_model(lqr_Q=None if lqr_q is None else np.array(lqr_q), **kw)

    return BenchScenario(name, "lmi", 0.005, round(CONFIG_HORIZONS[name] / 0.005), problem,
                         _signal_reference(CONFIG_SIGNALS[name]["reference"]), lmi.X0,
                         double_integrator(0.005))


def all_scenarios() -> dict[str, BenchScenario]:
    """Every benchmark scenario by name (module doc)."""
    out = [_acc("stopped_leader", _stopped), _acc("constant_speed_leader", _constant_speed),
           _acc("sudden_stop", _sudden_stop), _acc_config("acc_sinusoid_leader"),
           _acc_config("acc_stop_and_go"), _lmi(), _lmi_config("lmi_step_reference"),
           _lmi_config("lmi_two_tone", LMI_TWO_TONE_Q), _leash(), _unicycle(), _point_robot()]
    return {s.name: s for s in out}


SCENARIO_NAMES = ("acc_stopped_leader", "acc_constant_speed_leader", "acc_sudden_stop",
                  "acc_sinusoid_leader", "acc_stop_and_go", "lmi_double_integrator",
                  "lmi_step_reference", "lmi_two_tone", "leash", "unicycle",
                  "cbfpy_point_robot")
"""Names accepted by ``--scenario``."""
