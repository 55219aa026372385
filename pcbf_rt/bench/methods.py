"""The methods measured side by side, by name: ``<family>:<solver>[:<variant>]``.

=========================  ===================================================================
family                     what is timed per control step
=========================  ===================================================================
``pcbf_rt:native``         the library's filter call ``flt(x, u_ref, t)`` on the native engine
                           (``engine="native"``: the step is one compiled C call, DAQP inside
                           it); ``:norefine`` / ``:nopredict`` as below
``pcbf_rt:<backend>``      the same call on the Python engine (``engine="python"``) with
                           backend daqp, osqp, proxsuite or piqp; ``pcbf_rt:daqp:norefine`` is
                           the LMI cut QP without refinement rounds, ``pcbf_rt:daqp:nopredict``
                           without the predicted cut (``predict=False``)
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

The leash, unicycle and point-robot scenarios offer the library's engines and backends and
their floors (:mod:`pcbf_rt.bench.hand_examples`, :mod:`pcbf_rt.bench.hand_point_robot`). A
native method also yields the step's own time measured inside C (:attr:`Method.native_out`).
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
NATIVE = "pcbf_rt:native"
"""The library on its native engine (DAQP in the compiled step)."""
_LIBRARY = (NATIVE, *(f"pcbf_rt:{b}" for b in _BACKENDS))
ACC_METHODS = (*_LIBRARY, "floor:daqp",
               *(f"qpsolvers:{s}" for s in _QPSOLVERS), "qpsolvers:osqp:builtin",
               "cvxpy:OSQP", "cvxpy:OSQP:builtin")
"""Every method of the adaptive-cruise scenarios, in report order."""
LMI_METHODS = (*_LIBRARY, f"{NATIVE}:norefine", f"{NATIVE}:nopredict",
               "pcbf_rt:daqp:norefine", "pcbf_rt:daqp:nopredict", "floor:daqp",
               "floor:daqp:norefine", "floor:daqp:nopredict",
               *(f"qpsolvers:{s}" for s in _QPSOLVERS), "qpsolvers:osqp:builtin",
               "cvxpy:CLARABEL", "cvxpy:SCS", "sdp:clarabel", "sdp:cvxpy-clarabel",
               "sdp:cvxpy-scs")
"""Every method of the LMI scenario, in report order."""
EXAMPLE_METHODS = (*_LIBRARY, "floor:daqp")
"""Every method of the leash and unicycle scenarios, in report order."""
POINT_ROBOT_METHODS = (*EXAMPLE_METHODS, "cbfpy")
"""Every method of the cbfpy point-robot scenario, in report order (``cbfpy`` only where
cbfpy is installed: :func:`unavailable`)."""
ENV: dict[str, dict[str, str]] = {"builtin": {"OSQP_ALGEBRA_BACKEND": "builtin"}}
"""Process environment a variant needs (such methods run in their own worker process)."""
REFERENCE = "pcbf_rt:daqp"
"""The method every other method's closed-loop u is compared with (the Python engine)."""
SCENARIO_ENV = {"cbfpy_point_robot": "cbfpy"}
"""Scenarios whose every method runs in the process of one method's environment, so that
ratios to that method are measured in one process (cbfpy needs its demos' environment)."""


def methods_for(example: str) -> tuple[str, ...]:
    """The method names of an example (every one, installed or not)."""
    return {"acc": ACC_METHODS, "lmi": LMI_METHODS,
            "cbfpy_point_robot": POINT_ROBOT_METHODS}.get(example, EXAMPLE_METHODS)


def native_missing() -> str | None:
    """Why the native engine cannot run here (None if it can: a C compiler, DAQP's C API)."""
    from pcbf_rt.backends import daqp_c
    from pcbf_rt.native.build import compiler

    if compiler() is None:
        return "no C compiler (set CC or install cc/gcc/clang)"
    if not daqp_c.available():
        return f"DAQP's C interface is not one the engine knows ({', '.join(daqp_c.SUPPORTED)})"
    return None


def native_indices() -> tuple[int, int]:
    """Where a native step's results hold its own time [ns] and its solve loop's [s]."""
    try:
        from pcbf_rt.native import results
    except ImportError:
        from pcbf_rt.native import engine

        return engine.OUT_STEP_NS, engine.OUT_SOLVE_TIME  # type: ignore[attr-defined]
    return results.STEP_NS, results.SOLVE_TIME


def variant_of(name: str) -> str:
    """The variant suffix of a method name (``""``, ``":norefine"``, ``":nopredict"``)."""
    parts = name.split(":")
    return f":{parts[2]}" if len(parts) > 2 and parts[2] in ("norefine", "nopredict") else ""


def unavailable(name: str) -> str | None:
    """Why method ``name`` cannot run on this machine (None if it can)."""
    if name.startswith(NATIVE):
        return native_missing()
    if name == "cbfpy":
        from pcbf_rt.bench.hand_point_robot import cbfpy_missing

        return cbfpy_missing()
    return None


def env_of(name: str, scenario: str | None = None) -> dict[str, str]:
    """Environment variables the method's worker process needs (empty for most).

    Args:
        name: Method name.
        scenario: The scenario it is measured on: in a :data:`SCENARIO_ENV` scenario every
            method but the ``:builtin`` variants gets that method's environment.
    """
    shared = SCENARIO_ENV.get(scenario or "")
    if shared is not None and not name.endswith(":builtin"):
        name = shared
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
        native_out: The native step's results array (``engine.OUT_*``), read after each call
            for the step's own time inside C; None for other methods.
        info: Free-form facts about the method (the engine's description).
    """

    name: str
    step: StepFn
    reset: Callable[[], None]
    ok: Callable[[], bool]
    filter: SafetyFilter | None = None
    predicted: Callable[[], FloatArray] | None = None
    native_out: FloatArray | None = None
    info: dict[str, Any] = field(default_factory=dict)


def _library(name: str, flt: SafetyFilter) -> Method:
    def ok() -> bool:
        last = flt.last
        return last is not None and last.status.value == "optimal"

    nat = flt._native
    return Method(name, flt, flt.reset, ok, flt, flt.predicted_state,
                  None if nat is None else nat.out, {"engine": flt.engine})


def library_filter(sc: BenchScenario, backend: str, engine: str, variant: str = "",
                   ) -> SafetyFilter:
    """The library's filter of scenario ``sc`` (``variant`` ``:norefine`` or ``:nopredict``).

    Args:
        sc: The scenario.
        backend: QP backend name.
        engine: ``"native"`` or ``"python"``.
        variant: ``""``, ``":norefine"`` (no refinement rounds) or ``":nopredict"``.
    """
    rounds = 0 if variant == ":norefine" else None
    problem = sc.problem(predict=False) if variant == ":nopredict" else sc.problem()
    return SafetyFilter(problem, backend=backend, dt=sc.dt, max_refine_rounds=rounds,
                        engine=engine)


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
        native = solver == "native"
        flt = library_filter(sc, "daqp" if native else solver,
                             "native" if native else "python", variant_of(name))
        return _library(name, flt)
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
