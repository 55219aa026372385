"""SafetyFilter: the step record, bad inputs, user-function failures, policies, guard, reset."""

from __future__ import annotations

import math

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
    simulate,
)
from pcbf_rt.backends import QpStatus
from pcbf_rt.backends.base import Backend, make_backend
from pcbf_rt.filter import GUARD_TOL
from pcbf_rt.models import acc
from pcbf_rt.stepper import rk4_step


def _acc_filter(backend: str = "daqp") -> SafetyFilter:
    return SafetyFilter(acc.make_problem(acc.SCENARIOS["sudden_stop"].leader), backend=backend,
                        dt=0.01)


def _drive(flt: SafetyFilter, x: np.ndarray, start: int, steps: int) -> tuple[np.ndarray, list]:
    out = []
    for i in range(start, start + steps):
        t = i * 0.01
        u = flt(x, [1.0], t)
        out.append((u.copy(), flt.last.iterations, flt.last.k.copy()))
        x = rk4_step(lambda t, x, u: flt.problem.xdot(x, u), t, x, u, 0.01)
    return x, out


def test_step_record_contents() -> None:
    flt = _acc_filter()
    u = flt([0.0, 0.0], [1.0], 0.0)
    rec = flt.last
    assert rec is not None and np.array_equal(rec.u, u)
    assert rec.status is StepStatus.OPTIMAL and rec.qp_status is QpStatus.SOLVED
    assert rec.pieces.shape == (3,) and rec.rho.shape == (3,)
    assert rec.h == pytest.approx(min(0.25, 0.0, 0.25))
    assert list(rec.imposed) == [True, True, True]  # h1 = 0 is the smallest piece at t = 0
    # ρ1 = d(0) − (p0 + ½v0²) = 2 − (−0.25 + 0.5), ρ2 = v0, ρ3 = 4 − v0
    assert rec.rho.tolist() == [1.75, 1.0, 3.0]
    assert rec.kdot.shape == (2,) and rec.iterations >= 1 and rec.solves == 1
    assert rec.solve_time > 0.0 and rec.guard_scale == 1.0 and rec.slack == 0.0
    k_next = np.empty(2)
    flt.problem.space.retract(rec.k, 0.01 * rec.kdot, k_next)
    assert np.array_equal(flt.k, rec.k_next) and np.allclose(k_next, rec.k_next)


BAD_CALLS = [
    ("x", lambda flt, x, t: flt([np.nan, 0.0], [1.0], t)),
    ("x", lambda flt, x, t: flt([np.inf, 0.0], [1.0], t)),
    ("x", lambda flt, x, t: flt([0.0, 0.0, 0.0], [1.0], t)),
    ("x", lambda flt, x, t: flt("state", [1.0], t)),
    ("u_ref", lambda flt, x, t: flt(x, [np.nan], t)),
    ("u_ref", lambda flt, x, t: flt(x, [-np.inf], t)),
    ("u_ref", lambda flt, x, t: flt(x, [1.0, 2.0], t)),
    ("t", lambda flt, x, t: flt(x, [1.0], math.nan)),
    ("t", lambda flt, x, t: flt(x, [1.0], t - 0.5)),
    ("t", lambda flt, x, t: flt(x, [1.0], "now")),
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
    faulty = Faulty(good_value if which == "value" else good_grad, {4}, fault)
    if which == "value":
        problem = _scalar_problem(faulty)
    else:
        if fault == "nan":
            faulty.good = good_grad
            faulty.fault = "nan"
        problem = _scalar_problem(good_value, grad_x=faulty)
    flt = SafetyFilter(problem, dt=0.01)
    ref = SafetyFilter(_scalar_problem(good_value), dt=0.01)
    x = np.array([0.0])
    for i in range(3):
        flt(x, [1.0], i * 0.01)
        ref(x, [1.0], i * 0.01)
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
    # x = 2 is outside D_h = {x ≤ k} with k ≤ 2 pinned: with α = 10 the row needs u ≤ −10.
    problem = _scalar_problem(lambda x, k, t: k[0] - x[0], alpha=10.0)
    flt = SafetyFilter(problem, dt=0.01, infeasible="raise", k0=[2.0])
    with pytest.raises(InfeasibleError, match="not solved"):
        flt([3.0], [1.0], 0.0)
    assert np.array_equal(flt.k, [2.0]) and flt.last is None


def test_infeasible_step_slack_policy_reports_the_relaxation() -> None:
    problem = _scalar_problem(lambda x, k, t: k[0] - x[0], alpha=10.0)
    flt = SafetyFilter(problem, dt=0.01, k0=[2.0])
    u = flt([3.0], [1.0], 0.0)
    rec = flt.last
    assert rec.status is StepStatus.RELAXED and rec.qp_status is not QpStatus.SOLVED
    assert u[0] == pytest.approx(-1.0, abs=1e-7)  # the best it can do: brake fully
    # the barrier row −u + k̇ ≥ 10 with u ≥ −1 and k̇ ≤ ρ-row bound 0: slack ≈ 9
    assert rec.slack == pytest.approx(9.0, abs=1e-5)
    # the parameter constraint k ≤ 2 still holds, to the guard's tolerance: DAQP may miss
    # the ρ row by its primal tolerance 1e-8 (measured k⁺ − 2 = 8.4e-11 = dt·8.4e-9)
    assert flt.guard_tol == pytest.approx(1e-12 + 1e-8)
    assert rec.k_next[0] - 2.0 <= flt.guard_tol


def test_unknown_policy_lists_allowed() -> None:
    with pytest.raises(ProblemError, match="allowed: slack, hold, raise"):
        _acc_filter().__class__(acc.make_problem(acc.SCENARIOS["sudden_stop"].leader),
                                infeasible="ignore")
    with pytest.raises(ProblemError, match="dt"):
        SafetyFilter(acc.make_problem(acc.SCENARIOS["sudden_stop"].leader), dt=0.0)


def _guard_problem() -> Problem:
    # ẋ = u, h = k − x (x must stay below k), ρ = 1 − k² (k ≤ 1), u_ref pushes x up.
    piece = SmoothPiece("below", value=lambda x, k, t: k[0] - x[0],
                        grad_x=lambda x, k, t: np.array([-1.0]),
                        grad_k=lambda x, k, t: np.array([1.0]))
    rho = ScalarParamConstraint("k_le_1", value=lambda k, t: 1.0 - k[0] ** 2,
                                grad_k=lambda k, t: np.array([-2.0 * k[0]]))
    return Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                   inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[piece], rho=[rho],
                   mu=0.01, alpha=1.0, alpha_rho=10.0, k0=[0.5])


@pytest.mark.parametrize("guard", [True, False])
def test_sample_exact_guard_keeps_rho_nonnegative(guard: bool) -> None:
    flt = SafetyFilter(_guard_problem(), dt=0.2, guard=guard)
    traj = simulate(flt, [0.0], 6.0, lambda t: 1.0)
    if guard:
        # k settles on ρ = 0, where rounding and the solver's row accuracy move ρ a little
        # either way: the guard accepts margins above −τ (τ = GUARD_TOL + row_tol, DAQP's
        # primal tolerance 1e-8) rather than halving steps for them
        assert flt.guard_tol == pytest.approx(GUARD_TOL + 1e-8)
        assert traj.rho.min() >= -flt.guard_tol
        assert np.any(traj.guard_scale[:-1] < 1.0)  # it had to act
    else:  # the Euler k-step alone crosses ρ = 0 by far more than rounding
        assert traj.rho.min() < -1e-4  # measured −4.0e-4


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


def test_two_filters_of_one_problem_do_not_share_rows() -> None:
    """Blocks bind to their filter's buffers: each filter compiles its own copy."""
    from pcbf_rt.models import lmi

    for problem in (acc.make_problem(acc.SCENARIOS["sudden_stop"].leader), lmi.make_problem()):
        alone = SafetyFilter(problem, dt=0.01)
        a, b = SafetyFilter(problem, dt=0.01), SafetyFilter(problem, dt=0.01)
        x = np.zeros(problem.n_x)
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
        self.z = self.inner.z.copy()  # a new buffer: ctx.z can no longer share it
        return status

    def reset_warm_start(self) -> None:
        self.inner.reset_warm_start()


def test_blocks_read_the_solution_whether_or_not_the_backend_keeps_its_buffer() -> None:
    """The filter lets blocks read the backend's ``z`` as ``ctx.z`` (no copy per refinement
    round) and copies when a backend replaces its buffer: on the LMI replay (refinement on
    most steps) both give the same records bit for bit as plain DAQP, before and after
    ``reset()``."""
    from pcbf_rt.bench.scenarios import all_scenarios

    sc = all_scenarios()["lmi_double_integrator"]
    plain = SafetyFilter(sc.problem(), "daqp", dt=sc.dt)
    fresh = SafetyFilter(sc.problem(), _FreshBufferDaqp(), dt=sc.dt)
    assert plain._ctx.z is plain.backend.z
    for _ in range(2):
        xs = [np.zeros(2), np.zeros(2)]
        for i, r in enumerate(sc.references()):
            recs = []
            for j, flt in enumerate((plain, fresh)):
                u = flt(xs[j], r, i * sc.dt)
                xs[j] = sc.plant(xs[j], float(u[0]))
                recs.append(flt.last)
            assert np.array_equal(recs[0].data, recs[1].data)
            assert recs[0].solves == recs[1].solves
        assert fresh._ctx.z is not fresh.backend.z
        for flt in (plain, fresh):
            flt.reset()
        assert plain._ctx.z is plain.backend.z
