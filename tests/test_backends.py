"""Every backend gives the exact solution (independent active-set reference) at every step.

The reference (tests/reference_qp.py) verifies the KKT conditions of each step's QP in exact
rational arithmetic; the QP being strictly convex, that point is the unique solution, and the
reference returns it correctly rounded, so the agreement tolerance is the backends' alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import BACKENDS, backend_step_sizes
from reference_qp import solve_reference_near

from pcbf_rt import BackendError, SafetyFilter, SolverOptions
from pcbf_rt.backends import QpStatus, make_backend
from pcbf_rt.compiler import CompiledQP
from pcbf_rt.constraints.base import Layout
from pcbf_rt.constraints.inputs import InputPolytope, InputRows
from pcbf_rt.models import acc

# 1e-5 is the agreement every backend must reach. PIQP (interior point) stops short of
# a bound that u_ref sits on exactly; with the duality-gap check its worst gap on these
# replays stays below 1e-6, so it meets the same target.
AGREE = 1e-5


@pytest.mark.parametrize(("backend", "dt"), backend_step_sizes())
@pytest.mark.parametrize("scenario", sorted(acc.SCENARIOS))
def test_backend_matches_exact_reference(scenario: str, backend: str, dt: float) -> None:
    stride = 1 if dt >= 0.005 else 5  # every step at 0.01, every fifth of 20,000 at 0.001
    sc = acc.SCENARIOS[scenario]
    flt = SafetyFilter(acc.make_model(sc.leader), backend=backend, dt=dt)
    x = np.array(sc.x0)
    worst = 0.0
    for i in range(round(sc.horizon / dt)):
        t = i * dt
        u = flt(x, [1.0], t)
        if i % stride == 0:
            qp = flt.qp
            z = solve_reference_near(qp.P, qp.q, qp.A, qp.lo, qp.hi, flt.backend.z)
            worst = max(worst, abs(float(z[0] - u[0])))
        x = flt.predicted_state()
    assert worst <= AGREE, worst


def _tiny_qp(lo_u: float, hi_u: float) -> CompiledQP:
    layout = Layout(n_x=1, n_u=1, n_k=1, n_kd=1)
    rows = InputRows(InputPolytope(np.array([[1.0], [1.0]]), np.array([lo_u, -np.inf]),
                                   np.array([np.inf, hi_u])))
    qp = CompiledQP(layout, [rows], np.eye(1), 1.0, np.eye(1))
    qp.q[0] = -2.0 * 0.3  # q = −2W·u_ref with u_ref = 0.3
    return qp


@pytest.mark.parametrize("backend", [*BACKENDS, "qpsolvers:quadprog", "qpsolvers:clarabel"])
def test_status_mapping(backend: str) -> None:
    feasible = _tiny_qp(-1.0, 1.0)
    be = make_backend(backend)
    be.setup(feasible)
    assert be.solve() is QpStatus.SOLVED
    assert be.z[0] == pytest.approx(0.3, abs=1e-6)
    infeasible = _tiny_qp(1.0, -1.0)  # u ≥ 1 and u ≤ −1
    be = make_backend(backend, SolverOptions(max_iter=200))
    be.setup(infeasible)
    status = be.solve()
    assert status is not QpStatus.SOLVED
    assert status in (QpStatus.INFEASIBLE, QpStatus.MAX_ITER, QpStatus.ERROR)


def test_unknown_backend_lists_the_allowed_names() -> None:
    with pytest.raises(BackendError, match=r"'gurobi'.*daqp, osqp, proxsuite, piqp"):
        make_backend("gurobi")
    with pytest.raises(BackendError, match="not available"):
        make_backend("qpsolvers:nonexistent")


@pytest.mark.parametrize("name", ["quadprog", "clarabel", "osqp"])
def test_qpsolvers_backend_matches_daqp(name: str) -> None:
    sc = acc.SCENARIOS["sudden_stop"]
    ref = SafetyFilter(acc.make_model(sc.leader), backend="daqp", dt=0.01)
    gen = SafetyFilter(acc.make_model(sc.leader), backend=f"qpsolvers:{name}", dt=0.01)
    x = np.array(sc.x0)
    for i in range(0, 1500):
        t = i * 0.01
        u_ref = ref(x, [1.0], t)
        if i % 25 == 0:
            gen.reset(ref.last.k)
            u_gen = gen(x, [1.0], t)
            # clarabel/osqp through qpsolvers run from scratch at default-ish accuracy
            assert abs(u_gen[0] - u_ref[0]) <= 1e-5, (i, u_gen, u_ref)
        x = ref.predicted_state()


def test_daqp_inexact_optimum_is_accepted_through_the_row_check() -> None:
    """A recorded slack relaxation (44 variables, 78 rows: the §4.2 example with μ = 0.001 at
    dt = 1e-3, the step where OSQP's answer missed an LMI cut) on which DAQP 0.11 cycles and
    returns exit flag 4, DAQP_EXIT_OPTIMAL_INEXACT. Treated as an error it would make the
    relaxation fail (InfeasibleError); the backend accepts it because its answer holds every
    row to verify_tol, and the point is the optimum: cost within 1e-4 (relative) of
    Clarabel's interior-point answer (9e-6 on this QP: DAQP stops at the rounding level after
    cycling, Clarabel at a 1e-8 gap)."""
    import qpsolvers

    from pcbf_rt.compiler import QpData

    data = np.load(Path(__file__).with_name("data") / "daqp_inexact_slack_qp.npz")
    qp = QpData(data["P"], np.ones(data["A"].shape, dtype=bool))
    for name in ("q", "A", "lo", "hi"):
        getattr(qp, name)[...] = data[name]
    backend = make_backend("daqp")
    backend.setup(qp)
    assert backend.solve() is QpStatus.SOLVED, backend.error
    z = backend.z
    Az, tol = qp.A @ z, SolverOptions().verify_tol  # the backend's acceptance test
    assert np.all(Az >= qp.lo - tol * (1 + np.abs(qp.lo)))
    assert np.all(Az <= qp.hi + tol * (1 + np.abs(qp.hi)))
    lo_rows, hi_rows = np.isfinite(qp.lo), np.isfinite(qp.hi)
    G = np.vstack([-qp.A[lo_rows], qp.A[hi_rows]])
    h = np.concatenate([-qp.lo[lo_rows], qp.hi[hi_rows]])
    ref = qpsolvers.solve_qp(sp.csc_matrix(qp.P), qp.q, sp.csc_matrix(G), h, solver="clarabel")
    assert ref is not None
    cost = float(0.5 * z @ qp.P @ z + qp.q @ z)
    ref_cost = float(0.5 * ref @ qp.P @ ref + qp.q @ ref)
    assert abs(cost - ref_cost) <= 1e-4 * abs(ref_cost), (cost, ref_cost)


def test_piqp_accepts_an_iteration_limited_answer_that_meets_its_usual_tolerances() -> None:
    """A recorded adaptive-cruise QP at a degenerate standstill (a case of a randomized sweep:
    the follower stopped on the leader's stopping point, h0 = ρ1 = v = 0), on which PIQP's duality
    gap stalls at 2–10e-12 above the backend's 1e-12 target for all 250 iterations. The
    iterate meets PIQP's default tolerances (1e-8) in primal and dual residual and gap and is
    DAQP's answer to 1e-12 (2.3e-13 on this QP), so it is accepted; with a budget too small to
    converge it is not."""
    import daqp

    from pcbf_rt.compiler import QpData

    data = np.load(Path(__file__).with_name("data") / "piqp_standstill_qp.npz")
    qp = QpData(data["P"], np.ones(data["A"].shape, dtype=bool))
    for name in ("q", "A", "lo", "hi"):
        getattr(qp, name)[...] = data[name]
    exact, *_ = daqp.solve(qp.P, qp.q, qp.A, qp.hi, qp.lo, np.zeros(len(qp.lo), dtype=np.int32))
    backend = make_backend("piqp")
    backend.setup(qp)
    assert backend.solve() is QpStatus.SOLVED, backend.error
    assert backend.iterations == 250  # the limit: the tight gap target was never met
    assert np.abs(backend.z - exact).max() <= 1e-12
    short = make_backend("piqp", SolverOptions(max_iter=3))
    short.setup(qp)
    assert short.solve() is QpStatus.MAX_ITER
