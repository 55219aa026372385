"""Failure semantics (design §6): infeasible steps, solver faults, deadlines, bad inputs.

Tests marked FAULT INJECTION use tests/faults.py, which wraps a real backend and makes it fail
on chosen solves; nothing else is mocked.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import BACKENDS
from faults import FakeClock, FaultyBackend

from pcbf_rt import (
    InputPolytope,
    PcbfError,
    Problem,
    SafetyFilter,
    ScalarParamConstraint,
    SmoothPiece,
    StepStatus,
)
from pcbf_rt.backends import QpStatus
from pcbf_rt.models import acc

FAULT_STEPS = {150, 400, 401, 700, 1050}  # includes two in a row and one near the final stop


def _wall_problem(alpha: float = 10.0) -> Problem:
    """ẋ = u, |u| ≤ 1, h = k − x, k ≤ 2 (ρ): from x = 3 the QP is infeasible (needs u ≤ −10)."""
    piece = SmoothPiece("wall", value=lambda x, k, t: k[0] - x[0],
                        grad_x=lambda x, k, t: np.array([-1.0]),
                        grad_k=lambda x, k, t: np.array([1.0]))
    rho = ScalarParamConstraint("k_max", value=lambda k, t: 2.0 - k[0],
                                grad_k=lambda k, t: np.array([-1.0]))
    return Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                   inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[piece], rho=[rho],
                   alpha=alpha, k0=[2.0])


def test_hold_policy_applies_the_best_braking_input_with_frozen_parameter() -> None:
    flt = SafetyFilter(_wall_problem(), dt=0.01, infeasible="hold")
    u = flt([3.0], [1.0], 0.0)
    rec = flt.last
    assert rec.status is StepStatus.HOLD and rec.qp_status is QpStatus.INFEASIBLE
    assert not rec.safe  # x = 3 is outside D_h(k) = {x ≤ 2}
    assert u[0] == pytest.approx(-1.0) and np.array_equal(rec.kdot, [0.0])
    # best rate −u − α(h) + ... : row −u ≥ 10 at u = −1 falls short by 9
    assert rec.slack == pytest.approx(9.0)
    assert np.array_equal(flt.k, [2.0])


@pytest.mark.parametrize("policy", ["slack", "hold"])
def test_fallback_recovers_from_outside_the_safe_set(policy: str) -> None:
    # x = 3, k = 2: h = −1 and the row needs u ≤ −2, infeasible until h ≥ −½
    flt = SafetyFilter(_wall_problem(alpha=2.0), dt=0.01, infeasible=policy)
    x = np.array([3.0])
    statuses, hs, qp = [], [], []
    for i in range(300):
        u = flt(x, [1.0], i * 0.01)
        statuses.append(flt.last.status)
        qp.append(flt.last.qp_status)
        hs.append(flt.last.h)
        x = x + 0.01 * u
    fallback = StepStatus.RELAXED if policy == "slack" else StepStatus.HOLD
    assert statuses[0] is fallback  # started outside D_h(k), where the QP is infeasible
    # the QP becomes feasible again, but the samples stay outside D_h(k) (h < 0): reported
    assert qp[-1] is QpStatus.SOLVED and statuses[-1] is StepStatus.UNSAFE
    assert StepStatus.OPTIMAL not in statuses
    # h recovers monotonically; once feasible, ḣ ≥ −α·h (α = 2) lets it approach 0 like
    # −½·e^{−2(t − ½)}: −3.4e-3 at t = 3 s
    assert np.all(np.diff(hs) > 0) and -4e-3 <= hs[-1] < 0.0


def _run_with_faults(backend, steps: int = 1500):
    sc = acc.SCENARIOS["sudden_stop"]
    flt = SafetyFilter(acc.make_model(sc.leader), backend=backend, dt=0.01)
    x = np.array(sc.x0)
    recs = []
    for i in range(steps):
        flt(x, [1.0], i * 0.01)
        recs.append(flt.last)
        x = flt.predicted_state()
    return sc, flt, recs


@pytest.mark.parametrize("mode", ["status", "nan", "exception", "violate"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_solver_faults_fall_back_and_never_poison_later_steps(backend: str, mode: str) -> None:
    """FAULT INJECTION: the wrapped real backend fails on FAULT_STEPS."""
    faulty = FaultyBackend(backend, {s + 1 for s in FAULT_STEPS}, mode)
    _, _, recs = _run_with_faults(faulty)
    _, _, clean = _run_with_faults(backend)
    for i, (rec, ref) in enumerate(zip(recs, clean, strict=True)):
        if i in FAULT_STEPS:
            assert rec.status is StepStatus.RELAXED and rec.qp_status is QpStatus.ERROR
            assert rec.error  # the failure is described, not hidden
            # a failed solve of a feasible QP: the exact-penalty relaxation returns its
            # solution (zero slack), so the applied input is still the safe optimum
            assert rec.slack <= 1e-9 and abs(rec.u[0] - ref.u[0]) <= 1e-5
        else:
            assert rec.status is StepStatus.OPTIMAL
        assert abs(rec.u[0]) <= 1.0 + 1e-9 and rec.rho.min() >= 0.0
    assert faulty.resets >= len(FAULT_STEPS)  # each failure dropped the warm start


@pytest.mark.parametrize("backend", BACKENDS)
def test_deadline_misses_are_reported(backend: str) -> None:
    """FAULT INJECTION: one solve takes 5 ms against a 1 ms per-call deadline, on an injected
    clock (only that solve advances it), so the count does not depend on the machine's load."""
    clock = FakeClock()
    faulty = FaultyBackend(backend, {11}, "slow", sleep=0.005, clock=clock)
    sc = acc.SCENARIOS["sudden_stop"]
    flt = SafetyFilter(acc.make_model(sc.leader), backend=faulty, dt=0.01, deadline=1e-3,
                       clock=clock)
    x = np.array(sc.x0)
    missed, times = [], []
    for i in range(20):
        flt(x, [1.0], i * 0.01)
        missed.append(flt.last.deadline_missed)
        times.append(flt.last.solve_time)
        x = flt.predicted_state()
    assert missed[10] and sum(missed) == 1
    assert times[10] == pytest.approx(0.005) and sum(times) == pytest.approx(0.005)


def test_iteration_budget_miss_is_reported_and_falls_back() -> None:
    from pcbf_rt import SolverOptions

    sc = acc.SCENARIOS["sudden_stop"]
    flt = SafetyFilter(acc.make_model(sc.leader), backend="osqp", dt=0.01,
                       solver_options=SolverOptions(max_iter=1))
    flt([0.0, 0.0], [1.0], 0.0)
    rec = flt.last
    assert rec.qp_status is QpStatus.MAX_ITER and rec.deadline_missed
    assert rec.status is StepStatus.RELAXED and abs(rec.u[0]) <= 1.0


@pytest.mark.parametrize("backend", BACKENDS)
def test_faults_in_measurements_leave_the_loop_safe(backend: str) -> None:
    """FAULT INJECTION: corrupted measurements of the causal cruise (NaN in x, a NaN range,
    a negative range rate, which the model declares impossible) on chosen steps.

    The loop does what a zero-order-hold actuator does on a dropped sample: it keeps the
    previous input for that step. Every failed call must raise the library's error without
    touching the filter, and the next good call must bring the run back: ρ ≥ 0 throughout
    (k is the filter's own state), p ≤ d, and h back to ≥ 0 within a second of each fault
    (a held input is not filtered for that step, so h may dip meanwhile).
    """
    sc = acc.SCENARIOS["stopped_leader"]
    flt = SafetyFilter(acc.make_model(None), backend=backend, dt=0.01)
    x = np.array(sc.x0)
    u = np.array([0.0])
    faults, ps, rhos, hs = [], [], [], []
    for i in range(1500):
        t = i * 0.01
        x_meas, w = x.copy(), acc.measured(sc.leader, t)
        if i in (200, 900):
            x_meas[0] = np.nan
        if i == 500:
            w[0] = np.nan
        if i == 1300:
            w[1] = -0.2
        k_before = flt.k
        try:
            u = flt(x_meas, [1.0], t, w)
            # after a dropped sample the held input may leave D_h(k) for a while: said so
            assert flt.last.status is (StepStatus.OPTIMAL if flt.last.safe
                                       else StepStatus.UNSAFE)
        except PcbfError as exc:
            faults.append((i, type(exc).__name__, exc.argument))
            assert np.array_equal(flt.k, k_before)
        pieces, rho, _ = flt.values(x, flt.k, t, acc.measured(sc.leader, t))
        rhos.append(rho.min())
        hs.append(pieces.min())
        x = np.array([x[0] + 0.01 * x[1] + 0.5e-4 * u[0], x[1] + 0.01 * u[0]])
        ps.append(x[0])
    assert [(i, kind, arg) for i, kind, arg in faults] == [
        (200, "InputError", "x"), (500, "InputError", "w"), (900, "InputError", "x"),
        (1300, "InputError", "w")]
    assert max(ps) <= 20.0 and min(rhos) >= -1e-12
    for i, *_ in faults:
        assert max(hs[i + 1:i + 101]) >= 0.0
    assert min(hs[-100:]) >= 0.0


@pytest.mark.parametrize("which", ["first", "last", "all"])
def test_refinement_defers_verification_to_the_answer_it_keeps(which: str) -> None:
    """FAULT INJECTION on the LMI example: solves of one refining step return a point
    breaking |u| ≤ 1 with a success status. Intermediate answers are not verified (only their
    k̇ feeds the next cut, valid for any direction); the answer kept always is."""
    from pcbf_rt.models import lmi

    dt, steps = 0.005, 200
    problem = lmi.make_model()

    def run(flt: SafetyFilter) -> list:
        x, recs = np.array(lmi.X0), []
        for i in range(steps):
            u = flt(x, [0.5 + np.cos(6.0 * i * dt)], i * dt)
            recs.append(flt.last)
            x = np.array([x[0] + dt * x[1] + 0.5 * dt * dt * u[0], x[1] + dt * u[0]])
        return recs

    clean = run(SafetyFilter(problem, dt=dt))
    step = next(i for i, r in enumerate(clean) if i > 20 and r.solves >= 3)
    first, n = sum(r.solves for r in clean[:step]) + 1, clean[step].solves
    fail_at = {"first": {first}, "last": {first + n - 1}, "all": set(range(first, first + n))}
    faulty = FaultyBackend("daqp", fail_at[which], "violate")
    recs = run(SafetyFilter(problem, backend=faulty, dt=dt))
    for i, (rec, ref) in enumerate(zip(recs, clean, strict=True)):
        assert abs(rec.u[0]) <= 1.0 + 1e-9  # a violating point is never applied
        if i == step and which != "first":
            assert rec.status is StepStatus.RELAXED and "violates" in rec.error
            assert abs(rec.u[0] - ref.u[0]) <= 1e-5  # the relaxation of a feasible QP
        elif i <= step:
            # a bad intermediate answer is refined away: the step ends as if nothing happened
            assert rec.status is StepStatus.OPTIMAL and np.array_equal(rec.u, ref.u), i
        else:
            assert rec.status is StepStatus.OPTIMAL
