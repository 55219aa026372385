"""The hot path's shortcuts: fused ACC kernel, snapshot records, inline input checks, phases.

Every shortcut is checked against the path it replaces, bit for bit where the arithmetic is the
same (the fused kernel computes the per-piece formulas in the same order on the same floats).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from pcbf_rt import (
    InputError,
    InputPolytope,
    ModelError,
    Problem,
    ProblemError,
    SafetyFilter,
    ScalarParamConstraint,
    SmoothPiece,
)
from pcbf_rt.filter import PHASES
from pcbf_rt.models import acc
from pcbf_rt.models.acc_kernel import AccKernel
from pcbf_rt.signals import Signal
from pcbf_rt.stepper import rk4_step


def _pair(name: str, **kwargs) -> tuple[SafetyFilter, SafetyFilter]:
    leader = acc.SCENARIOS[name].leader
    return (SafetyFilter(acc.make_problem(leader, fused=True, **kwargs), dt=0.01),
            SafetyFilter(acc.make_problem(leader, fused=False, **kwargs), dt=0.01))


@pytest.mark.parametrize("name", sorted(acc.SCENARIOS))
def test_fused_kernel_replays_the_per_piece_path_bit_for_bit(name: str) -> None:
    fused, plain = _pair(name)
    assert "acc_kernel" in {b.name for b in fused.qp.fill_blocks}
    assert {b.name for b in plain.qp.fill_blocks} == {"barrier", "rho", "stopping_cut"}
    x = np.array([0.0, 0.0])
    for i in range(1500):  # the whole 15 s scenario
        t = i * 0.01
        u = fused(x, np.array([1.0]), t)
        v = plain(x, np.array([1.0]), t)
        a, b = fused.last, plain.last
        assert a is not None and b is not None
        # same rows, bounds and cost written, so the same QP and the same answer
        assert np.array_equal(fused.qp.A, plain.qp.A) and np.array_equal(fused.qp.lo, plain.qp.lo)
        assert np.array_equal(fused.qp.hi, plain.qp.hi) and np.array_equal(fused.qp.q, plain.qp.q)
        assert np.array_equal(u, v) and np.array_equal(a.k_next, b.k_next)
        assert np.array_equal(a.pieces, b.pieces) and np.array_equal(a.imposed, b.imposed)
        assert np.array_equal(a.rho, b.rho) and a.h == b.h and a.guard_scale == b.guard_scale
        x = rk4_step(lambda t, x, u: fused.problem.xdot(x, u), t, x, u, 0.01)


def test_fused_kernel_matches_on_random_states_and_parameters() -> None:
    """Rows at 2,000 random (x, k, t), including states outside the safe set."""
    rng = np.random.default_rng(7)
    fused, plain = _pair("sudden_stop", gamma_h=3.0, v_max=6.0)
    kf = next(b for b in fused.qp.fill_blocks if isinstance(b, AccKernel))
    for _ in range(2000):
        x = rng.uniform([-5.0, -1.0], [15.0, 6.0])
        k = rng.uniform([-5.0, -1.0], [15.0, 6.0])
        t = float(rng.uniform(0.0, 15.0))
        for flt in (fused, plain):
            flt.reset(k)
            ctx = flt._ctx
            np.copyto(ctx.x, x)
            ctx.xs, ctx.ks, ctx.t = x.tolist(), k.tolist(), t
            flt.qp.fill(ctx)
        assert np.array_equal(fused.qp.A, plain.qp.A) and np.array_equal(fused.qp.lo, plain.qp.lo)
        assert np.array_equal(fused.barrier.values, plain.barrier.values)
        assert np.array_equal(fused.barrier.imposed, plain.barrier.imposed)
        assert np.array_equal(fused.rho_rows.values, plain.rho_rows.values)
        k_next = rng.uniform([-5.0, -1.0], [15.0, 6.0])
        assert kf.guard_margin(k_next, t) == plain.rho_rows.guard_margin(k_next, t)


class _Broken(Signal):
    """A leader whose position turns NaN after t = 0.05 (a failing user signal)."""

    kind = "broken"

    def value(self, t: float) -> float:
        return 20.0 if t < 0.05 else math.nan

    def rate(self, t: float) -> float:
        return 0.0


def test_fused_kernel_names_a_failing_signal_like_the_per_piece_path() -> None:
    for fused in (True, False):
        flt = SafetyFilter(acc.make_problem(_Broken(), fused=fused), dt=0.01)
        x = np.array([0.0, 0.0])
        for i in range(4):
            flt(x, np.array([1.0]), i * 0.01)
        k = flt.k
        with pytest.raises(ModelError) as err:
            flt(x, np.array([1.0]), 0.05)
        assert err.value.constraint == "rho1", fused
        assert np.array_equal(flt.k, k)


def test_kernel_refuses_blocks_it_does_not_know() -> None:
    piece = SmoothPiece("wall", value=lambda x, k, t: k[0] - x[0],
                        grad_x=lambda x, k, t: np.array([-1.0]),
                        grad_k=lambda x, k, t: np.array([1.0]))
    rho = ScalarParamConstraint("k_max", value=lambda k, t: 2.0 - k[0],
                                grad_k=lambda k, t: np.array([-1.0]))
    base = dict(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[piece], rho=[rho],
                k0=[1.0])
    with pytest.raises(ProblemError, match="stopping_cut"):  # names what it fuses
        SafetyFilter(Problem(**base, blocks=[AccKernel()]), dt=0.01)


def test_records_are_snapshots_not_live_views() -> None:
    flt = SafetyFilter(acc.make_problem(acc.SCENARIOS["stopped_leader"].leader), dt=0.01)
    x = np.array([0.0, 0.0])
    records, copies = [], []
    for i in range(50):
        u = flt(x, np.array([1.0]), i * 0.01)
        rec = flt.last
        assert rec is not None and rec.u is not None and np.shares_memory(u, rec.data)
        records.append(rec)
        copies.append((rec.u.copy(), rec.k.copy(), rec.k_next.copy(), rec.kdot.copy(),
                       rec.pieces.copy(), rec.rho.copy()))
        x = rk4_step(lambda t, x, u: flt.problem.xdot(x, u), i * 0.01, x, u, 0.01)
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
        flt = SafetyFilter(acc.make_problem(leader), dt=0.01)
        outs.append((flt(x, u, t).copy(), flt.k))
    x32 = float(np.float32(0.5))
    assert x32 == 0.5  # the float32 form is exact here, so all four are the same call
    for u, k in outs[1:]:
        assert np.array_equal(u, outs[0][0]) and np.array_equal(k, outs[0][1])


@pytest.mark.parametrize(("argument", "x", "u", "t"), [
    ("x", np.array([np.nan, 0.0]), np.array([1.0]), 0.0),
    ("x", np.array([0.0, -np.inf]), np.array([1.0]), 0.0),
    ("u_ref", np.array([0.0, 0.0]), np.array([np.inf]), 0.0),
    ("u_ref", np.array([0.0, 0.0]), math.nan, 0.0),
    ("t", np.array([0.0, 0.0]), np.array([1.0]), math.inf),
])
def test_inline_checks_reject_non_finite_arrays(argument: str, x, u, t) -> None:
    flt = SafetyFilter(acc.make_problem(acc.SCENARIOS["stopped_leader"].leader), dt=0.01)
    with pytest.raises(InputError) as err:
        flt(x, u, t)
    assert err.value.argument == argument
    assert flt.last is None and np.array_equal(flt.k, [-0.25, 1.0])


def test_a_finite_state_whose_sum_overflows_is_accepted() -> None:
    """The inline check sums the entries; an overflowing sum is re-checked entry by entry."""
    flt = SafetyFilter(_integrator(), dt=0.01)
    big = np.array([1.7e308, 1.7e308])
    assert not math.isfinite(sum(big.tolist()))
    flt(big, np.array([0.0, 0.0]), 0.0)  # must not raise: every entry is finite
    assert flt.last is not None


def _integrator(calls: list[int] | None = None) -> Problem:
    """ẋ = u in R² with the always-true piece h = 1 + k (rows read f, g)."""
    def f(x):
        if calls is not None:
            calls.append(1)
        return np.zeros(2)

    piece = SmoothPiece("level", value=lambda x, k, t: 1.0 + k[0],
                        grad_x=lambda x, k, t: np.zeros(2),
                        grad_k=lambda x, k, t: np.array([1.0]))
    return Problem(f=f, g=lambda x: np.eye(2), n_x=2,
                   inputs=InputPolytope.box([-1.0, -1.0], [1.0, 1.0]),
                   params=1, barrier=[piece], k0=[0.0])


def test_dynamics_are_evaluated_only_when_a_block_reads_them() -> None:
    calls: list[int] = []
    flt = SafetyFilter(_integrator(calls), dt=0.01)
    assert flt.qp.uses_dynamics
    for i in range(5):
        flt(np.zeros(2), np.zeros(2), i * 0.01)
    assert len(calls) == 5
    acc_flt = SafetyFilter(acc.make_problem(acc.SCENARIOS["stopped_leader"].leader), dt=0.01)
    assert not acc_flt.qp.uses_dynamics  # exact one-step rows: f and g are never needed


def test_phase_stamps_cover_every_call() -> None:
    flt = SafetyFilter(acc.make_problem(acc.SCENARIOS["stopped_leader"].leader), dt=0.01)
    marks: list[int] = []
    flt.record_phases(marks)
    x = np.array([0.0, 0.0])
    for i in range(20):
        flt(x, np.array([1.0]), i * 0.01)
    flt.record_phases(None)
    flt(x, np.array([1.0]), 0.2)
    stamps = np.array(marks).reshape(20, len(PHASES) + 1)
    assert (np.diff(stamps, axis=1) >= 0).all() and (np.diff(stamps[:, 0]) > 0).all()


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


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_fused_acc_rows_skip_the_compiler_check_but_still_name_a_bad_signal(bad: float) -> None:
    """The fused kernel promises finite rows (``writes_finite``), so the compiler skips its
    finiteness check; a leader signal turning non-finite at t = 0.5 (read as d(t + dt) on the
    step before and d(t) on that step) must still raise ModelError naming the ρ block, with k
    and the warm start untouched: the run then continues bit for bit like a filter that was
    never called on those two steps. A non-linear class-K gain keeps the compiler's check."""
    from pcbf_rt.errors import ModelError

    sc = acc.SCENARIOS["stopped_leader"]

    def build(flaky: bool) -> SafetyFilter:
        problem = acc.make_problem(sc.leader)
        leader = problem.rho[0]
        good = leader.leader.value

        class Flaky(type(leader.leader)):  # type: ignore[misc]
            def value(self, t: float) -> float:
                return bad if flaky and abs(t - 0.5) < 1e-9 else good(t)

        leader.leader = Flaky(20.0)
        return SafetyFilter(problem, dt=0.01)

    flt, ref = build(True), build(False)
    assert not flt.qp._unchecked  # no block left for the compiler to check
    x = np.array(sc.x0)
    for i in range(120):
        t = i * 0.01
        if i in (49, 50):
            k_before = flt.k
            with pytest.raises(ModelError, match="rho"):  # the block or ρ1 itself
                flt(x, [1.0], t)
            assert np.array_equal(flt.k, k_before)
            continue
        u = flt(x, [1.0], t)
        assert np.array_equal(u, ref(x, [1.0], t))
        x = x + 0.01 * np.array([x[1], float(u[0])])

    problem = acc.make_problem(sc.leader)
    problem._alpha = lambda h: h + h**3  # a user's non-linear α (no public setter)
    assert SafetyFilter(problem, dt=0.01).qp._unchecked


def test_the_filter_builds_complete_step_records() -> None:
    """The filter builds StepRecord with tuple.__new__ (no NamedTuple __new__): the record must
    still have every field, in order, equal to the keyword-built one, and u is record.u."""
    from pcbf_rt.record import StepRecord

    sc = acc.SCENARIOS["stopped_leader"]
    flt = SafetyFilter(acc.make_problem(sc.leader), dt=0.01)
    u = flt(np.array(sc.x0), np.array([1.0]), 0.0)
    rec = flt.last
    assert type(rec) is StepRecord and len(rec) == len(StepRecord._fields)
    assert rec == StepRecord(**rec._asdict())
    assert np.array_equal(u, rec.u) and np.shares_memory(u, rec.data)
    assert isinstance(rec.iterations, int) and isinstance(rec.error, str)


def test_float_retractions_equal_the_array_ones() -> None:
    """``retract_floats`` (the filter's full-step fast path) returns exactly what ``retract``
    writes, for the adaptive cruise's retraction and Euclidean space, on 500 random steps."""
    from pcbf_rt.params import Euclidean

    rng = np.random.default_rng(5)
    for space in (acc.AccParameters(), Euclidean(6)):
        for _ in range(500):
            k = rng.normal(scale=10.0, size=space.dim)
            dk = rng.normal(scale=0.1, size=space.tangent_dim)
            out = np.zeros(space.dim)
            space.retract(k, dk, out)
            assert space.retract_floats(k.tolist(), dk.tolist()) == out.tolist()
