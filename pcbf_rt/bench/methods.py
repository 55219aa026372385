"""The methods measured side by side, by name: ``<family>:<solver>[:<variant>]``.

=========================  ===================================================================
family                     what is timed per control step
=========================  ===================================================================
``pcbf_rt:<backend>``      the library's compiled filter call ``flt(x, u_ref, t)`` (daqp,
                           osqp, proxsuite, piqp); ``pcbf_rt:daqp:norefine`` is the LMI cut QP
                           without refinement rounds, ``pcbf_rt:daqp:nopredict`` without the
                           predicted cut (``predict=False``)
``floor:daqp``             the same QP hand-written for this one problem against
                           ``daqp.Model`` (:mod:`pcbf_rt.bench.hand_acc`, ``hand_lmi``);
                           ``floor:daqp:norefine``, ``floor:daqp:nopredict`` likewise
``qpsolvers:<solver>``     the same hand-written rows, ``qpsolvers.solve_qp`` set up from
                           scratch every call (osqp, proxqp, piqp, daqp, quadprog, clarabel);
                           ``qpsolvers:osqp:builtin`` runs in a process with
                           ``OSQP_ALGEBRA_BACKEND=builtin``
``cvxpy:<solver>``         a parametrised cvxpy problem re-solved each step: the QP with OSQP
                           (adaptive cruise), the exact PSD constraints with CLARABEL or SCS
                           (LMI); ``cvxpy:OSQP:builtin`` as above
``sdp:<route>``            the library's exact-SDP reference filter
                           (:func:`pcbf_rt.sdp.exact_filter`): ``clarabel`` (Clarabel's own
                           API, in-place updates), ``cvxpy-clarabel``, ``cvxpy-scs``
``cbfpy``                  cbfpy's own jitted ``CBF.safety_filter`` call on the same states
                           (``cbfpy_point_robot`` only, where cbfpy is installed), in a process
                           with the environment cbfpy's demos set
=========================  ===================================================================

The leash, unicycle and point-robot scenarios offer the library's backends and their floors
(:mod:`pcbf_rt.bench.hand_examples`, :mod:`pcbf_rt.bench.hand_point_robot`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pcbf_rt.bench.scenarios import BenchScenario
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.filter import SafetyFilter

StepFn = Callable[..., Any]
"""``step(x, u_ref, t)``, or ``step(x, u_ref, t, w)`` with measured inputs."""

_QPSOLVERS = ("osqp", "proxqp", "piqp", "daqp", "quadprog", "clarabel")
_BACKENDS = ("daqp", "osqp", "proxsuite", "piqp")
ACC_METHODS = (*(f"pcbf_rt:{b}" for b in _BACKENDS), "floor:daqp",
               *(f"qpsolvers:{s}" for s in _QPSOLVERS), "qpsolvers:osqp:builtin",
               "cvxpy:OSQP", "cvxpy:OSQP:builtin")
"""Every method of the adaptive-cruise scenarios, in report order."""
LMI_METHODS = (*(f"pcbf_rt:{b}" for b in _BACKENDS), "pcbf_rt:daqp:norefine",
               "pcbf_rt:daqp:nopredict", "floor:daqp", "floor:daqp:norefine",
               "floor:daqp:nopredict", *(f"qpsolvers:{s}" for s in _QPSOLVERS),
               "qpsolvers:osqp:builtin", "cvxpy:CLARABEL", "cvxpy:SCS", "sdp:clarabel",
               "sdp:cvxpy-clarabel", "sdp:cvxpy-scs")
"""Every method of the LMI scenario, in report order."""
EXAMPLE_METHODS = (*(f"pcbf_rt:{b}" for b in _BACKENDS), "floor:daqp")
"""Every method of the leash and unicycle scenarios, in report order."""
POINT_ROBOT_METHODS = (*EXAMPLE_METHODS, "cbfpy")
"""Every method of the cbfpy point-robot scenario, in report order (``cbfpy`` only where
cbfpy is installed: :func:`unavailable`)."""
ENV: dict[str, dict[str, str]] = {"builtin": {"OSQP_ALGEBRA_BACKEND": "builtin"}}
"""Process environment a variant needs (such methods run in their own worker process)."""
REFERENCE = "pcbf_rt:daqp"
"""The method every other method's closed-loop u is compared with."""


def methods_for(example: str) -> tuple[str, ...]:
    """The method names of an example (every one, installed or not)."""
    return {"acc": ACC_METHODS, "lmi": LMI_METHODS,
            "cbfpy_point_robot": POINT_ROBOT_METHODS}.get(example, EXAMPLE_METHODS)


def unavailable(name: str) -> str | None:
    """Why method ``name`` cannot run on this machine (None if it can)."""
    if name == "cbfpy":
        from pcbf_rt.bench.hand_point_robot import cbfpy_missing

        return cbfpy_missing()
    return None


def env_of(name: str) -> dict[str, str]:
    """Environment variables the method's worker process needs (empty for most)."""
    if name == "cbfpy":
        from pcbf_rt.bench.hand_point_robot import CBFPY_ENV

        return dict(CBFPY_ENV)
    return dict(ENV.get(name.split(":")[-1], {}))


def all_names() -> tuple[str, ...]:
    """Every method name, in report order, without duplicates."""
    return tuple(dict.fromkeys((*ACC_METHODS, *LMI_METHODS, *POINT_ROBOT_METHODS)))


@dataclass
class Method:
    """A method bound to a scenario.

    Attributes:
        name: Method name.
        step: The timed callable (:data:`StepFn`); ``step(...)[:m]`` is u.
        reset: Restarts from the initial parameter with a cold solver (not timed).
        ok: Whether the last step was solved as intended (optimal; not timed).
        filter: The :class:`SafetyFilter` behind the method, if any.
        predicted: x̂⁺ of the last step (the model's RK4 step under its u), if the method
            computes it.
    """

    name: str
    step: StepFn
    reset: Callable[[], None]
    ok: Callable[[], bool]
    filter: SafetyFilter | None = None
    predicted: Callable[[], FloatArray] | None = None
    info: dict[str, Any] = field(default_factory=dict)


def _library(name: str, flt: SafetyFilter) -> Method:
    def ok() -> bool:
        last = flt.last
        return last is not None and last.status.value == "optimal"

    return Method(name, flt, flt.reset, ok, flt, flt.predicted_state)


def _hand(name: str, obj: Any) -> Method:
    return Method(name, obj, obj.reset, lambda: True,
                  predicted=getattr(obj, "predicted_state", None))


def make(name: str, sc: BenchScenario) -> Method:
    """Build method ``name`` for scenario ``sc`` (set-up cost is not timed).

    Raises:
        ValueError: For a name the scenario's example does not offer, listing the valid ones,
            or one that cannot run on this machine (saying why).
    """
    allowed = methods_for(sc.example)
    if name not in allowed:
        raise ValueError(f"method {name!r} is not defined for {sc.name}; allowed: "
                         f"{', '.join(allowed)}")
    why = unavailable(name)
    if why is not None:
        raise ValueError(f"method {name!r} cannot run here: {why}")
    parts = name.split(":")
    family, solver, variant = parts[0], parts[1] if len(parts) > 1 else "", parts[2:]
    if family == "pcbf_rt":
        rounds = 0 if variant == ["norefine"] else None
        problem = sc.problem(predict=False) if variant == ["nopredict"] else sc.problem()
        return _library(name, SafetyFilter(problem, backend=solver, dt=sc.dt,
                                           max_refine_rounds=rounds))
    if family == "sdp":
        from pcbf_rt.sdp import exact_filter

        return _library(name, exact_filter(sc.problem(), sc.dt, solver=solver))
    if sc.example == "acc":
        return _acc(name, family, solver, sc)
    if sc.example == "lmi":
        return _lmi(name, family, solver, variant, sc)
    if sc.example == "leash":
        from pcbf_rt.bench.hand_examples import LeashFloor

        return _hand(name, LeashFloor(sc.dt))
    if sc.example == "unicycle":
        from pcbf_rt.bench.hand_examples import UnicycleFloor

        return _hand(name, UnicycleFloor(sc.dt))
    from pcbf_rt.bench import hand_point_robot

    if family == "cbfpy":
        cbf = hand_point_robot.CbfpyFilter()
        return Method(name, cbf.step, cbf.reset, lambda: True)
    return _hand(name, hand_point_robot.PointRobotFloor(sc.dt))


def _acc(name: str, family: str, solver: str, sc: BenchScenario) -> Method:
    from pcbf_rt.bench import hand_acc

    assert sc.leader is not None
    if family == "floor":
        return _hand(name, hand_acc.AccFloor(sc.leader, sc.dt))
    if family == "qpsolvers":
        return _hand(name, hand_acc.AccQpsolvers(solver, sc.leader, sc.dt))
    return _hand(name, hand_acc.AccCvxpy(solver, sc.leader, sc.dt))


def _lmi(name: str, family: str, solver: str, variant: list[str], sc: BenchScenario
         ) -> Method:
    from pcbf_rt.bench import hand_lmi

    k0 = sc.problem().k0
    if family == "floor":
        return _hand(name, hand_lmi.LmiFloor(sc.dt, k0, refine=variant != ["norefine"],
                                             predict=variant != ["nopredict"]))
    if family == "qpsolvers":
        return _hand(name, hand_lmi.LmiQpsolvers(solver, sc.dt, k0))
    return _hand(name, hand_lmi.LmiCvxpy(solver, sc.dt, k0))
