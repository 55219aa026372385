"""The LMI row block: eigen-cuts, refinement and reports (paper eq. 25; docs/lmi.md).

Generic in r and in the number of LMIs: random data of size 2–4 for the property tests (the
numbers an evaluator writes, set directly: tests/lmi_rows.py), and closed loops with LMIs
larger than 2×2 written as symbolic models (a triple-integrator version of §4.2 with three
3×3 LMIs, and the scaling benchmark's r×r ellipse).
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np
import pytest
import scipy.linalg
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lmi_rows import DataLmi, block_of, bound_block, rows_after, write_data

from pcbf_rt import (
    InputPolytope,
    LmiConstraint,
    Model,
    ModelError,
    Problem,
    SafetyFilter,
    SmoothPiece,
    simulate,
)
from pcbf_rt.backends.base import QpStatus, make_backend
from pcbf_rt.bench.synthetic import lmi_problem
from pcbf_rt.compiler import CompiledQP
from pcbf_rt.constraints.base import Layout
from pcbf_rt.constraints.lmi import DEFAULT_TOL, LmiRows, LmiSpec, default_n_refine
from pcbf_rt.constraints.lmi_small import sym_eig
from pcbf_rt.errors import ProblemError
from pcbf_rt.models import lmi
from pcbf_rt.symbolic.diffcheck import derivative_functions


def exact_matrix(c: DataLmi, gamma: float, kdot: np.ndarray) -> np.ndarray:
    """M = Ṙ(k̇) + γ_R R (eq. 25)."""
    dRt = 0.0 if c.dRt is None else c.dRt
    return np.tensordot(kdot, c.dR, axes=1) + dRt + gamma * c.R


def sym(rng: np.random.Generator, r: int, scale: float = 1.0) -> np.ndarray:
    X = rng.normal(scale=scale, size=(r, r))
    return X + X.T


@st.composite
def lmi_data(draw, singular: bool = True):
    """Random R ⪰ 0 (possibly singular), derivative data, ∂R/∂t ⪰ 0 (the theory's sign)."""
    seed = draw(st.integers(0, 2**32 - 1))
    r = draw(st.integers(2, 4))
    n_kd = draw(st.integers(1, 5))
    rank = draw(st.integers(0 if singular else r, r))
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(r, rank))
    R = G @ G.T + (0.0 if singular else 0.01) * np.eye(r)
    dR = np.array([sym(rng, r) for _ in range(n_kd)])
    H = rng.normal(size=(r, r)) * draw(st.sampled_from([0.0, 0.3]))
    gamma = draw(st.floats(0.1, 20.0))
    return DataLmi("R", R, dR, H @ H.T), gamma, rng


def feasible_kdot(c: DataLmi, gamma: float, rng: np.random.Generator) -> np.ndarray:
    """A random k̇ with Ṙ(k̇) + γR ⪰ 0: a random direction scaled inside the feasible set."""
    d = rng.normal(size=c.dR.shape[0])
    lo, hi = 0.0, 1.0
    while np.linalg.eigvalsh(exact_matrix(c, gamma, hi * d))[0] >= 0 and hi < 1e6:
        lo, hi = hi, 2 * hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.linalg.eigvalsh(exact_matrix(c, gamma, mid * d))[0] >= 0:
            lo = mid
        else:
            hi = mid
    return lo * rng.uniform(0.0, 1.0) * d


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lmi_data())
def test_cuts_are_a_relaxation_of_the_exact_lmi(data) -> None:
    """Every k̇ with Ṙ(k̇) + γR ⪰ 0 satisfies every eigen-cut and every refinement cut.

    A cut is ζᵀ(Ṙ(k̇) + γR)ζ ≥ 0 for a unit ζ, implied by the LMI; tolerance 1e-9·(1 + ‖M‖)
    covers rounding in eigh and in the row products.
    """
    c, gamma, rng = data
    n_kd = c.dR.shape[0]
    block = block_of([c], n_refine=4, tol=1e-12)
    _, A, lo, _ = bound_block(block, [c], gamma, n_kd)
    for _ in range(4):  # refinement cuts at random (mostly infeasible) points
        block.refine(rng.normal(scale=5.0, size=n_kd))
    for _ in range(5):
        kdot = feasible_kdot(c, gamma, rng)
        M = exact_matrix(c, gamma, kdot)
        assert np.linalg.eigvalsh(M)[0] >= -1e-12 * (1 + np.abs(M).max())
        active = np.isfinite(lo)
        residual = A[active, 1:] @ kdot - lo[active]
        assert residual.min() >= -1e-9 * (1 + np.abs(M).max())


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lmi_data(singular=False), st.sampled_from(["daqp", "piqp"]))
def test_converged_refinement_satisfies_the_exact_condition(data, backend) -> None:
    """QP min μ‖k̇ − k̇_target‖² over the cuts, refined until no cut is violated by > tol.

    The target lies outside the LMI set, so the cut QP alone is infeasible for the exact
    condition; refinement must end (within its budget) at a point with λ_min(M) ≥ −tol.
    tol = 1e-7 keeps cut violations above the solvers' feasibility tolerance (1e-9). R ≻ 0
    here (λ_min ≥ 0.01): with a singular R and ∂R/∂t = 0 the LMI set in k̇ can have an empty
    interior, on which the interior-point PIQP (rightly) reports max_iter.
    """
    c, gamma, rng = data
    n_kd = c.dR.shape[0]
    tol = 1e-7
    block = block_of([c], n_refine=60, tol=tol)
    layout = Layout(n_x=1, n_u=1, n_k=n_kd, n_kd=n_kd)
    qp = CompiledQP(layout, [block], np.eye(1), 1.0, np.eye(n_kd))
    solver = make_backend(backend)
    solver.setup(qp)
    write_data(block, [c], gamma)
    block.fill()
    target = 10.0 * rng.normal(size=n_kd)
    qp.q[1:] = -2.0 * target
    for _ in range(61):
        assert solver.solve() is QpStatus.SOLVED, solver.error
        if not block.refine(solver.z[1:]):
            break
    lam = np.linalg.eigvalsh(exact_matrix(c, gamma, solver.z[1:]))[0]
    assert lam >= -tol * (1 + 1e-3 * np.abs(c.dR).max()), (lam, block._states[0].used)


def test_repeated_zero_eigenvalue_needs_refinement() -> None:
    """R = 0 and ∂R/∂k = [[0, 1], [1, 0]]: eigen-cuts on eigh's basis impose nothing.

    The exact condition k̇·[[0, 1], [1, 0]] ⪰ 0 forces k̇ = 0 (docs/lmi.md §1: with a repeated
    smallest eigenvalue the cuts of one basis are not enough). Refinement finds both cuts.
    """
    c = DataLmi("Z", np.zeros((2, 2)), np.array([[[0.0, 1.0], [1.0, 0.0]]]))
    block = block_of([c], n_refine=2, predict=False)
    _, A, lo, _ = bound_block(block, [c], 1.0, 1)
    assert np.all(A[:2] == 0.0) and np.all(lo[:2] == 0.0)        # the plain cuts: 0 ≥ 0
    assert block.refine(np.array([3.0]))
    assert block.refine(np.array([-3.0]))
    rows = np.isfinite(lo)
    assert rows.sum() == 4
    # the two refinement cuts are −k̇ ≥ 0 and k̇ ≥ 0
    assert sorted(np.round(A[2:, 1], 12)) == [-1.0, 1.0] and np.all(lo[2:] == 0.0)


def test_rows_report_names_and_pattern() -> None:
    rng = np.random.default_rng(1)
    c1 = DataLmi("R1", np.diag([0.5, 2.0]), np.array([sym(rng, 2) for _ in range(3)]))
    c2 = DataLmi("S", np.diag([0.1, 0.3, 4.0]), np.array([sym(rng, 3) for _ in range(3)]),
                 depends_on=(0, 2))
    c2.dR[1] = 0.0
    block = block_of([c1, c2], n_refine=3, predict=False)
    assert block.n_rows == (2 + 3) + (3 + 3)
    assert block.report_names == ("R1.eig0", "R1.eig1", "R1.lambda_min_exact", "R1.rounds",
                                  "S.eig0", "S.eig1", "S.eig2", "S.lambda_min_exact",
                                  "S.rounds")
    assert block.refine_rounds == 3 and block.soft
    mask, _A, lo, hi = bound_block(block, [c1, c2], 5.0, 3, m=2)
    assert not mask[:, :2].any()                                  # never the u columns
    assert mask[:5, 2:].all() and not mask[5:, 3].any()           # S skips coordinate 1
    assert np.all(np.isinf(hi)) and np.all(np.isneginf(lo[2:5])) and np.all(np.isneginf(lo[8:]))
    assert np.allclose(lo[:2], -5.0 * np.array([0.5, 2.0]))
    out = np.zeros(len(block.report_names))
    block.report(out, np.zeros(3))
    assert np.allclose(out, [0.5, 2.0, 2.5, 0, 0.1, 0.3, 4.0, 0.5, 0])
    assert block.lam_min() == pytest.approx(0.1)
    assert block.owner(0) == "R1" and block.owner(6) == "S"
    M0, dR = block.matrices(1)  # γ_R R + ∂R/∂t and ∂R/∂k, for the exact-SDP reference
    assert np.allclose(M0, 5.0 * c2.R) and np.allclose(dR, c2.dR)


def test_time_varying_lmi_rows_include_dRdt() -> None:
    R = np.diag([1.0, 2.0])
    dRt = np.array([[0.5, 0.1], [0.1, 0.2]])
    c = DataLmi("T", R, np.zeros((1, 2, 2)), dRt)
    block = block_of([c], n_refine=0, predict=False)
    _, _, lo, _ = bound_block(block, [c], 2.0, 1)
    assert np.allclose(lo, [-0.5 - 2.0, -0.2 - 4.0])


def test_invalid_settings() -> None:
    spec = LmiSpec("R", 2, (0,))
    with pytest.raises(ProblemError):
        LmiRows([])
    with pytest.raises(ProblemError):
        LmiRows([spec, spec])
    with pytest.raises(ProblemError):
        LmiRows([spec], n_refine=-1)
    with pytest.raises(ProblemError):
        LmiRows([spec], tol=0.0)
    with pytest.raises(ProblemError, match="predict"):
        LmiRows([spec], predict=1)  # type: ignore[arg-type]
    with pytest.raises(ProblemError, match="depends_on index 3"):
        LmiRows([LmiSpec("R", 2, (3,))]).pattern(Layout(1, 1, 1, 1))


def _callable_problem(lmi_constraint: LmiConstraint) -> Problem:
    piece = SmoothPiece("h", lambda x, k, t: 1.0 - x[0], lambda x, k, t: np.array([-1.0]),
                        lambda x, k, t: np.zeros(1))
    return Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                   inputs=InputPolytope.box(-1.0, 1.0), params=1, barrier=[piece],
                   lmis=[lmi_constraint], k0=[0.0])


@pytest.mark.parametrize(("value", "match"), [
    (lambda k, t: [[1.0, 2.0], [0.0, 1.0]], "symmetric"),
    (lambda k, t: 1 / 0, "ZeroDivisionError"),
    (lambda k, t: np.full((2, 2), np.nan), "non-finite"),
])
def test_a_callable_lmi_that_fails_is_named(value, match: str) -> None:
    with pytest.raises(ProblemError):
        LmiConstraint("L", 0, lambda k, t: 0, lambda k, t: 0)
    flt = SafetyFilter(_callable_problem(LmiConstraint("N", 2, value,
                                                       lambda k, t: np.zeros((1, 2, 2)))),
                       dt=0.01)
    with pytest.raises(ModelError, match=f"N.*{match}"):
        flt([0.0], [0.0], 0.0)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 5))
def test_sym_eig_matches_lapack(seed: int, r: int) -> None:
    rng = np.random.default_rng(seed)
    M = sym(rng, r, scale=10.0 ** rng.uniform(-6, 3))
    if rng.uniform() < 0.2:
        M = np.diag(np.repeat(rng.normal(), r))                   # repeated eigenvalue
    w, V = np.zeros(r), np.zeros((r, r))
    sym_eig(M, w, V)
    scale = 1 + np.abs(M).max()
    assert np.allclose(w, np.linalg.eigvalsh(M), atol=1e-13 * scale)
    assert np.abs(M @ V - V * w).max() <= 1e-13 * scale
    assert np.allclose(V.T @ V, np.eye(r), atol=1e-13)


# --------------------------------------------------------------------------------------------
# A 3×3 extension not in the paper: the triple integrator with the three LMIs of §4.2 in S³.
A3 = np.diag([1.0, 1.0], 1)
B3 = np.array([[0.0], [0.0], [1.0]])


def triple_integrator_model(*, n_refine: int | None = None) -> Model:
    """ẋ = A3x + B3u, u ∈ [−1, 1], h = b − ½xᵀPx, LMIs R1–R3 of eq. 20/22/24 in S³."""
    P0 = scipy.linalg.solve_continuous_are(A3, B3, np.eye(3), np.eye(1))
    m = Model("triple_integrator", mu=0.2, alpha=5.0, lmi_refine=n_refine)
    x = m.state("x1", "x2", "x3")
    u = m.input("u", lo=-1.0, hi=1.0)
    b = m.param("b", init=1e-3)
    P = m.param_symmetric("P", 3, init=0.5 * (P0 + P0.T))
    K = m.param_matrix("K", 1, 3, init=B3.T @ P0)
    m.dynamics(ca.mtimes(A3, x) + ca.mtimes(B3, u))
    m.barrier("h", b - 0.5 * ca.mtimes(ca.mtimes(x.T, P), x))
    acl = A3 - ca.mtimes(B3, K)
    m.lmi("R1", -ca.mtimes(P, acl) - ca.mtimes(acl.T, P), gamma=5.0)
    m.lmi("R2", P - 2.0 * b * ca.mtimes(K.T, K), gamma=5.0)
    m.lmi("R3", P - ca.diag(ca.vertcat(2.0 * b, 0.0, 0.0)), gamma=5.0)
    return m


@functools.cache
def triple_run(backend: str):
    model = triple_integrator_model()
    flt = SafetyFilter(model, backend, 0.01)
    traj = simulate(flt, np.zeros(3), 3.0, lambda t: 0.5 + np.cos(3.0 * t))
    return model, traj


def _lambda_min(model: Model, traj) -> np.ndarray:
    fn = derivative_functions(model)
    idx = [i for i, n in enumerate(fn.names) if n.startswith("R")]
    out = []
    for x, k, t in zip(traj.x, traj.k, traj.t, strict=True):
        v = np.asarray(fn.values(x, k, float(t), np.zeros(0)), dtype=float).ravel()[idx]
        out.append(min(np.linalg.eigvalsh(v[9 * i:9 * i + 9].reshape(3, 3))[0]
                       for i in range(3)))
    return np.array(out)


@pytest.mark.parametrize("backend", ["daqp", "piqp"])
def test_triple_integrator_closed_loop_with_three_3x3_lmis(backend: str) -> None:
    """λ_min(R_i) ≥ 0 at every sample, |u| ≤ 1, |x1| ≤ 1 and b grows, with three 3×3 LMIs."""
    model, traj = triple_run(backend)
    assert _lambda_min(model, traj).min() >= -1e-9
    assert np.nanmax(np.abs(traj.u)) <= 1.0 + 1e-9
    assert np.abs(traj.x[:, 0]).max() <= 1.0
    assert traj.k[-1, 0] > 100 * traj.k[0, 0]
    assert traj.status.count("optimal") >= 0.99 * traj.steps
    names = traj.report_names
    assert names[:5] == ("R1.eig0", "R1.eig1", "R1.eig2", "R1.lambda_min_exact", "R1.rounds")


def _numpy_path(block: LmiRows) -> None:
    for s in block._states:
        s.small = False


@pytest.mark.parametrize("seed", range(40))
def test_2x2_closed_form_matches_the_numpy_path(seed: int) -> None:
    """2×2 LMIs take the closed-form path (``lmi_small``); on random 2×2 data (time-varying
    half the time, several LMIs, some singular) it writes the same cuts, refinement rows and
    reports as the general NumPy path, to rounding: 1e-12·(1 + |value|), a few ulps of the
    O(1–10) sums involved."""
    rng = np.random.default_rng(seed)
    n_kd = int(rng.integers(1, 6))
    lmis = []
    for j in range(int(rng.integers(1, 4))):
        G = rng.normal(size=(2, int(rng.integers(0, 3))))
        dR = np.array([sym(rng, 2) for _ in range(n_kd)])
        dRt = sym(rng, 2) if rng.random() < 0.5 else None
        lmis.append(DataLmi(f"R{j}", G @ G.T, dR, dRt))
    kdots = [rng.normal(scale=3.0, size=n_kd) for _ in range(4)]
    fast = rows_after(block_of(lmis, n_refine=4), lmis, 5.0, kdots)
    slow = rows_after(block_of(lmis, n_refine=4), lmis, 5.0, kdots, configure=_numpy_path)
    for a, b in zip(fast, slow, strict=True):
        for x, y in zip(a, b, strict=True):
            x, y = np.asarray(x), np.asarray(y)
            finite = np.isfinite(y)
            assert np.array_equal(finite, np.isfinite(x))
            assert np.all(np.abs(x[finite] - y[finite]) <= 1e-12 * (1.0 + np.abs(y[finite])))


def test_kept_refinement_cuts_are_reevaluated_each_step_never_parked() -> None:
    """Warm cuts: a refinement slot once used (by a refinement or a predicted cut) holds at
    every later step the exact cut ζᵀ(Σ_l ∂R/∂k_l k̇_l)ζ ≥ −γ_R ζᵀRζ of their direction at that
    step's k (checked against an independent evaluation of the model's R and ∂R/∂k to
    1e-12·(1 + |value|), rounding of O(1–10) sums); unused slots stay at −∞; DAQP never needs
    a cold restart; and the answer kept satisfies the exact condition (λ_min ≥ −tol) wherever
    the round budget was not exhausted."""
    model = lmi.make_model()
    fn = derivative_functions(model)
    flt = SafetyFilter(model, dt=0.005, engine="python")  # reads the Python LMI block's state
    block = next(b for b in flt.blocks if isinstance(b, LmiRows))
    names = flt.report_names
    ref = lmi.reference().value
    x = np.zeros(2)
    filled_seen = 0
    for i in range(500):
        flt(x, [ref(i * 0.005)], i * 0.005)
        rec = flt.last
        assert rec is not None and rec.status.value == "optimal"
        v = np.asarray(fn.values(x, rec.k, rec.t, np.zeros(0)), dtype=float).ravel()
        dk = np.asarray(fn.derivatives(x, rec.k, rec.t, np.zeros(0))[1], dtype=float)
        for j, s in enumerate(block._states):
            lam = rec.reports[names.index(f"{s.name}.lambda_min_exact")]
            if rec.reports[names.index(f"{s.name}.rounds")] < s.n_refine:
                assert lam >= -block.tol
            f = s.filled
            filled_seen = max(filled_seen, f)
            first = s.first_slot  # the LMI's refinement slots, in the block's rows
            assert np.all(block.lo[first + f:first + s.n_refine] == -np.inf)
            rows = list(range(first, first + f))
            if not rows:
                continue
            R = v[1 + 4 * j:5 + 4 * j].reshape(2, 2)
            dR = dk[1 + 4 * j:5 + 4 * j].T.reshape(6, 2, 2)
            Z = block._Z[rows, s.off:s.off + 4].reshape(len(rows), 2, 2)
            assert np.allclose(np.einsum("jaa->j", Z), 1.0)  # unit directions ζ
            coef = np.einsum("jab,lab->jl", Z, dR)
            rhs = -5.0 * np.einsum("jab,ab->j", Z, R)
            got_A, got_lo = block.A[rows, 1:], block.lo[rows]
            assert np.all(np.isfinite(got_lo))
            assert np.all(np.abs(got_A - coef) <= 1e-12 * (1 + np.abs(coef)))
            assert np.all(np.abs(got_lo - rhs) <= 1e-12 * (1 + np.abs(rhs)))
        x = flt.predicted_state()
    assert filled_seen == 10  # the replay exercises slot replacement too
    assert flt.backend.cold_retries == 0


@pytest.mark.parametrize("r", [5, pytest.param(8, marks=pytest.mark.long)])
def test_repeated_zero_eigenvalue_of_a_large_lmi_is_refined_exactly(r: int) -> None:
    """The scaling benchmark's ellipse LMI P − 2b·I ⪰ 0 on R^r: b grows until every eigenvalue
    of R is 0 at once, and the exact condition then bounds Ṙ on the whole space.

    With a barrier margin ½·p_max·r (the ellipse grows slowly), r(r+1)/2 + r refinement rows
    and one cut per negative eigenvalue of M per round: never out of rows, the exact condition
    met to the tolerance at every kept answer, no backtracking. Without the margin the state
    presses on the ellipse and the refinement can run out of rows at that repeated eigenvalue
    (an outer approximation of a PSD cone by cuts; docs/lmi.md), but every sample stays safe:
    λ_min(R) ≥ 0 and h ≥ 0 (the guard on R(k⁺) and the one-step check).

    At r = 8 (44 rows) the margin does not quite suffice: on 1 of 600 steps the refinement
    uses every row, and the kept answer meets eq. 25 only to 2.2e-6 on the native engine
    (8.7e-7 on the Python one, where the degenerate step is solved along another path), with
    one guard backtrack; every sample stays safe (λ_min(R) ≥ −1e-8) and every step optimal.
    So r = 8 asserts the safety and that running out of rows stays that rare (docs/lmi.md §10).
    """
    syn = lmi_problem(r)
    syn.problem.pieces[0].sampled_margin = 0.5 * 10.0 * r
    syn.problem.version += 1
    flt = SafetyFilter(syn.problem, "daqp", syn.dt)
    block = next(b for b in flt.blocks if isinstance(b, LmiRows))
    assert block._n_refines == (default_n_refine(r),) * 2 == (r * (r + 1) // 2 + r,) * 2
    traj = simulate(flt, np.zeros(r), 600 * syn.dt, syn.u_ref)
    names = traj.report_names
    exact = traj.reports[:-1, names.index("inside_ball.lambda_min_exact")]
    cuts = traj.reports[:-1, names.index("inside_ball.rounds")]
    if r <= 5:
        assert exact.min() >= -DEFAULT_TOL  # every kept answer meets eq. 25 to the tolerance
        assert cuts.max() < default_n_refine(r)  # never out of rows
        assert np.all(traj.guard_scale[:-1] == 1.0)
    else:  # measured: 1 step of 600 out of rows, eq. 25 to 2.2e-6, 1 backtrack
        assert np.sum(cuts >= default_n_refine(r)) <= 3
        assert exact.min() >= -10 * DEFAULT_TOL
        assert np.sum(traj.guard_scale[:-1] < 1.0) <= 3
    assert traj.safe.all() and traj.h.min() >= 0.0
    assert traj.reports[:-1, names.index("inside_ball.eig0")].min() >= -1e-8
    assert traj.status.count("optimal") == traj.steps
    assert np.any(cuts >= 2)  # the repeated eigenvalue was reached and needed refinement
    bare = lmi_problem(r)
    traj = simulate(SafetyFilter(bare.problem, "daqp", bare.dt), np.zeros(r), 600 * bare.dt,
                    bare.u_ref)
    assert traj.safe.all() and set(traj.status[:-1]) == {"optimal"}
    assert traj.reports[:-1, names.index("inside_ball.eig0")].min() >= 0.0
