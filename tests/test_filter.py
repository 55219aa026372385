"""SafetyFilter: the step record, bad inputs, user-function failures, policies, reset.

The sample-exact rows and the guard have their own files (test_sampled.py, test_guard.py).
"""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest
from conftest import BACKENDS

from pcbf_rt import (
    InfeasibleError,
    InputError,
    InputPolytope,
    ModelError,
    Problem,
    ProblemError,
    SafetyFilter,
    ScalarParamConstraint,
    SmoothPiece,
    StepStatus,
    UnsafeError,
)
from pcbf_rt.backends import QpStatus
from pcbf_rt.backends.base import Backend, make_backend
from pcbf_rt.models import acc, lmi
from pcbf_rt.record import StepRecord


def _acc_filter(backend: str = "daqp") -> SafetyFilter:
    return SafetyFilter(acc.make_model(acc.SCENARIOS["sudden_stop"].leader), backend=backend,
                        dt=0.01)


def _drive(flt: SafetyFilter, x: np.ndarray, start: int, steps: int) -> tuple[np.ndarray, list]:
    out = []
    for i in range(start, start + steps):
        u = flt(x, [1.0], i * 0.01)
        out.append((u.copy(), flt.last.iterations, flt.last.k.copy()))
        x = flt.predicted_state()
    return x, out


def test_step_record_contents() -> None:
    flt = _acc_filter()
    u = flt([0.0, 0.0], [1.0], 0.0)
    rec = flt.last
    assert rec is not None and np.array_equal(rec.u, u) and np.shares_memory(u, rec.data)
    assert type(rec) is StepRecord and rec == StepRecord(**rec._asdict())
    assert rec.status is StepStatus.OPTIMAL and rec.qp_status is QpStatus.SOLVED and rec.safe
    assert rec.pieces.shape == (3,) and rec.rho.shape == (3,)
    assert rec.h == pytest.approx(min(0.25, 0.0, 0.25))
    assert list(rec.imposed) == [True, True, True]  # h1 = 0 is the smallest piece at t = 0
    # ρ1 = d(0) − (p0 + ½v0²) = 2 − (−0.25 + 0.5), ρ2 = v0, ρ3 = 4 − v0
    assert rec.rho.tolist() == [1.75, 1.0, 3.0]
    assert rec.kdot.shape == (2,) and rec.iterations >= 1 and rec.solves == 1
    assert rec.solve_time > 0.0 and rec.guard_scale == 1.0 and rec.slack == 0.0
    assert rec.x.tolist() == [0.0, 0.0] and rec.u_ref.tolist() == [1.0] and rec.w.size == 0
    # the model's retraction (p0 + ξa − ½ξb², v0 + ξb) with ξ = dt·k̇
    a, b = 0.01 * rec.kdot
    assert rec.k_next.tolist() == [-0.25 + a - 0.5 * b * b, 1.0 + b]
    assert np.array_equal(flt.k, rec.k_next)


def test_records_are_snapshots_not_live_views() -> None:
    flt = SafetyFilter(acc.make_model(acc.SCENARIOS["stopped_leader"].leader), dt=0.01)
    x = np.array([0.0, 0.0])
    records, copies = [], []
    for i in range(50):
        flt(x, np.array([1.0]), i * 0.01)
        rec = flt.last
        records.append(rec)
        copies.append((rec.u.copy(), rec.k.copy(), rec.k_next.copy(), rec.kdot.copy(),
                       rec.pieces.copy(), rec.rho.copy()))
        x = flt.predicted_state()
    for rec, (u, k, k_next, kdot, pieces, rho) in zip(records, copies, strict=True):
        assert np.array_equal(rec.u, u) and np.array_equal(rec.k, k)
        assert np.array_equal(rec.k_next, k_next) and np.array_equal(rec.kdot, kdot)
        assert np.array_equal(rec.pieces, pieces) and np.array_equal(rec.rho, rho)
    for a, b in itertools.pairwise(records):
        assert np.array_equal(a.k_next, b.k)  # k advances through the snapshots
    assert records[0].imposed.dtype == bool


def test_inputs_of_every_accepted_form_give_the_same_step() -> None:
    leader = acc.SCENARIOS["stopped_leader"].leader
    forms = [(np.array([1.0, 0.5]), np.array([0.3]), 0.0),      # the inline fast path
             ([1.0, 0.5], [0.3], 0),                              # lists, int time
             (np.array([1.0, 0.5], dtype=np.float32), 0.3, np.float64(0.0)),
             ((1.0, 0.5), np.array(0.3), 0.0)]                    # tuple and 0-d
    outs = []
    for x, u, t in forms:
        flt = SafetyFilter(acc.make_model(leader), dt=0.01)
        outs.append((flt(x, u, t).copy(), flt.k))
    assert float(np.float32(0.5)) == 0.5  # the float32 form is exact here: the same call
    for u, k in outs[1:]:
        assert np.array_equal(u, outs[0][0]) and np.array_equal(k, outs[0][1])


BAD_CALLS = [
    ("x", lambda flt, x, t: flt([np.nan, 0.0], [1.0], t)),
    ("x", lambda flt, x, t: flt([np.inf, 0.0], [1.0], t)),
    ("x", lambda flt, x, t: flt([0.0, 0.0, 0.0], [1.0], t)),
    ("x", lambda flt, x, t: flt("state", [1.0], t)),
    ("u_ref", lambda flt, x, t: flt(x, [np.nan], t)),
    ("u_ref", lambda flt, x, t: flt(x, [-np.inf], t)),
    ("u_ref", lambda flt, x, t: flt(x, [1.0, 2.0], t)),
    ("t", lambda flt, x, t: flt(x, [1.0], math.nan)),
    ("t", lambda flt, x, t: flt(x, [1.0], math.inf)),
    ("t", lambda flt, x, t: flt(x, [1.0], t - 0.5)),
    ("t", lambda flt, x, t: flt(x, [1.0], "now")),
    ("w", lambda flt, x, t: flt(x, [1.0], t, [1.0])),
]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("argument", "call"), BAD_CALLS)
def test_bad_input_raises_and_leaves_state_unchanged(backend: str, argument: str, call) -> None:
    a, b = _acc_filter(backend), _acc_filter(backend)
    x = np.array([0.0, 0.0])
    xa, _ = _drive(a, x, 0, 300)
    xb, _ = _drive(b, x, 0, 300)
    k_before = a.k
    with pytest.raises(InputError) as err:
        call(a, xa, 300 * 0.01)
    assert err.value.argument == argument and argument in str(err.value)
    assert np.array_equal(a.k, k_before)
    # identical continuation, iteration for iteration: k and the warm start were untouched
    _, outa = _drive(a, xa, 300, 100)
    _, outb = _drive(b, xb, 300, 100)
    for (ua, ia, ka), (ub, ib, kb) in zip(outa, outb, strict=True):
        assert np.array_equal(ua, ub) and ia == ib and np.array_equal(ka, kb)


@pytest.mark.parametrize(("w", "expect"), [
    (None, "required: the measured inputs (d, d_dot)"),
    ([20.0], "must have shape (2,)"),
    ([20.0, math.nan], "must be finite"),
    ([20.0, -0.5], "d_dot = -0.5 is outside its declared bounds [0, inf]"),
])
def test_bad_measured_inputs_are_named_and_leave_state_unchanged(w, expect: str) -> None:
    flt = SafetyFilter(acc.make_model(None), dt=0.01)
    flt(np.zeros(2), 1.0, 0.0, [20.0, 0.0])
    k, last = flt.k, flt.last
    with pytest.raises(InputError, match=re.escape(expect)) as err:
        flt(np.zeros(2), 1.0, 0.01, w)
    assert err.value.argument == "w"
    assert np.array_equal(flt.k, k) and flt.last is last


def test_a_finite_state_whose_sum_overflows_is_accepted() -> None:
    """The inline check sums the entries; an overflowing sum is re-checked entry by entry."""
    piece = SmoothPiece("level", value=lambda x, k, t: 1.0 + k[0],
                        grad_x=lambda x, k, t: np.zeros(2),
                        grad_k=lambda x, k, t: np.array([1.0]))
    flt = SafetyFilter(Problem(f=lambda x: np.zeros(2), g=lambda x: np.eye(2), n_x=2,
                               inputs=InputPolytope.box([-1.0, -1.0], [1.0, 1.0]),
                               params=1, barrier=[piece], k0=[0.0]), dt=0.01)
    big = np.array([1.7e308, 1.7e308])
    assert not math.isfinite(sum(big.tolist()))
    flt(big, np.array([0.0, 0.0]), 0.0)  # must not raise: every entry is finite
    assert flt.last is not None


def _scalar_problem(value, grad_x=None, grad_k=None, *, alpha: float = 1.0) -> Problem:
    """1-D integrator ẋ = u, |u| ≤ 1, with one user barrier piece and k ∈ R."""
    piece = SmoothPiece("wall", value=value,
                        grad_x=grad_x or (lambda x, k, t: np.array([-1.0])),
                        grad_k=grad_k or (lambda x, k, t: np.array([1.0])))
    rho = ScalarParamConstraint("k_max", value=lambda k, t: 2.0 - k[0],
                                grad_k=lambda k, t: np.array([-1.0]))
    return Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                   inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[piece], rho=[rho],
                   mu=1.0, alpha=alpha, k0=[1.0])


class Faulty:
    """A user callable that misbehaves on chosen calls (fault injection, no solver mocked)."""

    def __init__(self, good, bad_calls: set[int], fault: str) -> None:
        self.good, self.bad_calls, self.fault, self.calls = good, bad_calls, fault, 0

    def __call__(self, *args):
        self.calls += 1
        if self.calls in self.bad_calls:
            if self.fault == "raise":
                raise RuntimeError("sensor dropout")
            if self.fault == "nan":
                return np.nan
            if self.fault == "shape":
                return np.zeros(3)
        return self.good(*args)


@pytest.mark.parametrize("fault", ["raise", "nan", "shape"])
@pytest.mark.parametrize("which", ["value", "grad_x"])
def test_user_function_failure_names_the_constraint(fault: str, which: str) -> None:
    good_value = lambda x, k, t: k[0] - x[0]  # noqa: E731
    good_grad = lambda x, k, t: np.array([-1.0])  # noqa: E731
    faulty = Faulty(good_value if which == "value" else good_grad, set(), fault)
    problem = (_scalar_problem(faulty) if which == "value"
               else _scalar_problem(good_value, grad_x=faulty))
    flt = SafetyFilter(problem, dt=0.01)
    ref = SafetyFilter(_scalar_problem(good_value), dt=0.01)
    x = np.array([0.0])
    for i in range(3):
        flt(x, [1.0], i * 0.01)
        ref(x, [1.0], i * 0.01)
    faulty.bad_calls = {faulty.calls + 1}  # the first call of the next step
    k_before = flt.k
    with pytest.raises(ModelError) as err:
        flt(x, [1.0], 0.03)
    assert err.value.constraint == "wall" and "wall" in str(err.value)
    assert np.array_equal(flt.k, k_before)
    for i in range(3, 10):  # the next good calls continue exactly as if nothing happened
        assert np.array_equal(flt(x, [1.0], i * 0.01), ref(x, [1.0], i * 0.01))
        assert np.array_equal(flt.k, ref.k)


def test_dynamics_failure_is_named() -> None:
    problem = _scalar_problem(lambda x, k, t: k[0] - x[0])
    problem.f = lambda x: np.array([np.nan])
    with pytest.raises(ModelError, match=r"dynamics\.f"):
        SafetyFilter(problem, dt=0.01)([0.0], [0.0], 0.0)


def test_infeasible_step_raise_policy_keeps_state() -> None:
    # x = 0.5 inside D_h = {x ≤ k}, k = 0.5 pinned by k ≤ 0.5 (ρ = 0): with α = 10 and u_ref
    # = 1 the QP is feasible; the solver is starved so that it fails.
    from pcbf_rt import SolverOptions

    problem = _scalar_problem(lambda x, k, t: k[0] - x[0], alpha=10.0)
    flt = SafetyFilter(problem, "osqp", dt=0.01, infeasible="raise",
                       solver_options=SolverOptions(max_iter=1))
    with pytest.raises(InfeasibleError, match="not solved"):
        flt([0.5], [1.0], 0.0)
    assert np.array_equal(flt.k, [1.0]) and flt.last is None


def test_a_start_outside_the_safe_set_is_reported_on_the_first_call() -> None:
    """x = 3 with k = 2 pinned: h = −1. The record says so (``safe`` false, the status that of
    the relaxation, never ``optimal``); it brakes as hard as it can; ``raise`` raises there."""
    problem = _scalar_problem(lambda x, k, t: k[0] - x[0], alpha=10.0)
    flt = SafetyFilter(problem, dt=0.01, k0=[2.0])
    u = flt([3.0], [1.0], 0.0)
    rec = flt.last
    assert rec.status is StepStatus.RELAXED and not rec.safe  # never "optimal"
    assert rec.qp_status is not QpStatus.SOLVED  # infeasible: the slack QP was used
    assert u[0] == pytest.approx(-1.0, abs=1e-7)  # the best it can do: brake fully
    # the barrier row −u + k̇ ≥ 10 with u ≥ −1 and k̇ ≤ 0 (ρ row at ρ = 0): slack ≈ 9
    assert rec.slack == pytest.approx(9.0, abs=1e-5)
    assert rec.k_next[0] - 2.0 <= flt.guard_tol  # k ≤ 2 still holds, to the guard's τ
    strict = SafetyFilter(problem, dt=0.01, k0=[2.0], infeasible="raise")
    with pytest.raises(UnsafeError, match=r"outside the safe set: wall = -1, .*safe_tol"):
        strict([3.0], [1.0], 0.0)
    assert strict.last is None and np.array_equal(strict.k, [2.0])


def test_unknown_policy_dt_and_gains_are_checked_at_compile_time() -> None:
    model = acc.make_model(acc.SCENARIOS["sudden_stop"].leader)
    with pytest.raises(ProblemError, match="allowed: slack, hold, raise"):
        SafetyFilter(model, infeasible="ignore")
    with pytest.raises(ProblemError, match="dt"):
        SafetyFilter(model, dt=0.0)
    # γ_h = 5: dt = 0.25 gives γ·dt = 1.25 > 1, where φ⁺ ≥ (1 − γ·dt)φ no longer keeps φ ≥ 0
    with pytest.raises(ProblemError, match=r"alpha = 5 with dt = 0.25: γ·dt = 1.25 > 1.*0\.2 s"):
        SafetyFilter(model, dt=0.25)
    with pytest.raises(ProblemError, match=r"gamma of LMI 'R1' = 5"):
        SafetyFilter(lmi.make_model(gamma_h=1.0), dt=0.25)
    with pytest.raises(ProblemError, match="safe_tol"):
        SafetyFilter(model, safe_tol=0.0)
    assert SafetyFilter(model, dt=0.2).dt == 0.2


def test_reset_restores_initial_behaviour() -> None:
    flt = _acc_filter()
    x = np.array([0.0, 0.0])
    _, first = _drive(flt, x, 0, 50)
    with pytest.raises(InputError, match="k0"):
        flt.reset([1.0, np.nan])
    flt.reset()
    _, again = _drive(flt, x, 0, 50)
    for (ua, _, ka), (ub, _, kb) in zip(first, again, strict=True):
        assert np.array_equal(ua, ub) and np.array_equal(ka, kb)
    flt.reset([0.0, 2.0])
    assert np.array_equal(flt.k, [0.0, 2.0])


def test_two_filters_of_one_model_do_not_share_buffers() -> None:
    """Each filter has its own evaluator, QP and snapshot buffers."""
    for model in (acc.make_model(acc.SCENARIOS["sudden_stop"].leader), lmi.make_model()):
        alone = SafetyFilter(model, dt=0.01)
        a, b = SafetyFilter(model, dt=0.01), SafetyFilter(model, dt=0.01)
        x = np.zeros(2)
        for i in range(50):
            ua = a(x, [1.0], i * 0.01)
            b(x + 0.1, [-1.0], i * 0.01)  # interleaved calls on a different state
            assert np.array_equal(ua, alone(x, [1.0], i * 0.01))


class _FreshBufferDaqp(Backend):
    """Real DAQP behind a backend that hands out a new solution array at every solve."""

    def __init__(self) -> None:
        self.inner = make_backend("daqp")
        super().__init__(self.inner.options)
        self.name = "fresh-buffer:daqp"

    def _setup(self, qp) -> None:
        self.inner.setup(qp)

    def _solve(self) -> QpStatus:
        status = self.inner.solve(verify=False)
        self.iterations = self.inner.iterations
        self.z = self.inner.z.copy()  # a new buffer every time
        return status

    def reset_warm_start(self) -> None:
        self.inner.reset_warm_start()


def test_a_backend_that_replaces_its_buffer_still_delivers_every_answer() -> None:
    """The filter hands the backend its record buffer for the answer; a backend that assigns
    a new array instead is copied back (Backend.solve): on the LMI replay (refinement on most
    steps) the records equal plain DAQP's bit for bit, before and after ``reset()``."""
    plain = SafetyFilter(lmi.make_model(), "daqp", dt=0.005, engine="python")
    fresh = SafetyFilter(lmi.make_model(), _FreshBufferDaqp(), dt=0.005)
    ref = lmi.reference().value
    for _ in range(2):
        xs = [np.zeros(2), np.zeros(2)]
        for i in range(200):
            recs = []
            for j, flt in enumerate((plain, fresh)):
                flt(xs[j], ref(i * 0.005), i * 0.005)
                xs[j] = flt.predicted_state()
                recs.append(flt.last)
            assert np.array_equal(recs[0].data, recs[1].data)
            assert recs[0].solves == recs[1].solves
        for flt in (plain, fresh):
            flt.reset()


@pytest.mark.parametrize("direct", [True, False], ids=["c-api", "model"])
def test_daqp_reads_upper_bounds_in_place_and_survives_bounds_turning_infinite(
        direct: bool) -> None:
    """The DAQP backend refreshes both bound vectors in place; it must still see hi.

    The last step makes a bound of the warm working set +inf, on which DAQP 0.11 returns NaN
    with a success flag; the backend must retry cold rather than report a failure.
    """
    from pcbf_rt.backends.daqp_ import DaqpBackend
    from pcbf_rt.compiler import QpData

    qp = QpData(np.diag([2.0, 2.0]), np.ones((2, 2), dtype=bool))
    qp.A[:] = np.eye(2)
    qp.q[:] = [-4.0, -4.0]  # unconstrained optimum (2, 2)
    be = DaqpBackend(direct=direct)
    be.setup(qp)
    assert be.direct is direct
    assert be.solve().value == "solved" and np.allclose(be.z, [2.0, 2.0])
    qp.hi[:] = [1.0, 0.5]
    assert be.solve().value == "solved" and np.allclose(be.z, [1.0, 0.5], atol=1e-12)
    qp.lo[:] = [1.5, -math.inf]
    qp.hi[:] = [math.inf, 0.25]
    assert be.solve().value == "solved" and np.allclose(be.z, [2.0, 0.25], atol=1e-12)
    assert be.cold_retries == 1
