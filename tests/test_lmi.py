"""The LMI row block: eigen-cuts, refinement, guard margin and reports (paper eq. 25; design §4).

Generic in r and in the number of LMIs: random data of size 2–4 for the property tests, and a
closed loop with three 3×3 LMIs of our own design (a triple-integrator version of §4.2) whose
derivatives come from :class:`pcbf_rt.matrix.DualMatrix`.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import scipy.linalg
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lmi_rows import rows_after

from pcbf_rt import InputPolytope, Problem, SafetyFilter, SmoothPiece, simulate
from pcbf_rt.backends.base import QpStatus, make_backend
from pcbf_rt.bench.synthetic import lmi_problem
from pcbf_rt.compiler import CompiledQP
from pcbf_rt.constraints.base import Layout, StepContext
from pcbf_rt.constraints.lmi import (
    DEFAULT_TOL,
    LmiConstraint,
    LmiRows,
    MatrixConstraint,
    default_n_refine,
    sym_eig,
)
from pcbf_rt.errors import ModelError, ProblemError
from pcbf_rt.matrix import MatrixPacking


class DataLmi(MatrixConstraint):
    """An LMI with fixed data (R, ∂R/∂k, ∂R/∂t) — what one step of any LMI looks like."""

    def __init__(self, name: str, R, dR, dRt=None) -> None:
        self.name = name
        self.size = R.shape[0]
        self.R, self.dR = R, dR
        self.dRt = np.zeros_like(R) if dRt is None else dRt
        self.time_varying = dRt is not None

    def evaluate(self, k, t, R, dR, dRt) -> None:
        R[:] = self.R
        dR[:] = self.dR
        dRt[:] = self.dRt


def bound_block(block: LmiRows, n_kd: int, m: int = 1):
    """Compile one block alone: its pattern, bound buffers and a step context."""
    layout = Layout(n_x=1, n_u=m, n_k=n_kd, n_kd=n_kd)
    mask = block.pattern(layout)
    A, lo, hi = np.zeros(mask.shape), np.zeros(block.n_rows), np.zeros(block.n_rows)
    block.bind(A, lo, hi)
    ctx = StepContext(layout, 0.01)
    block.fill(ctx)
    return layout, mask, A, lo, hi, ctx


def exact_matrix(c: DataLmi, gamma: float, kdot: np.ndarray) -> np.ndarray:
    """M = Ṙ(k̇) + γ_R R (eq. 25)."""
    return np.tensordot(kdot, c.dR, axes=1) + c.dRt + gamma * c.R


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
    block = LmiRows([c], gamma, n_refine=4, tol=1e-12)
    _layout, _, A, lo, _, ctx = bound_block(block, n_kd)
    # refinement cuts at random (mostly infeasible) points
    for _ in range(4):
        ctx.z[1:] = rng.normal(scale=5.0, size=n_kd)
        block.refine(ctx)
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
    block = LmiRows([c], gamma, n_refine=60, tol=tol)
    layout = Layout(n_x=1, n_u=1, n_k=n_kd, n_kd=n_kd)
    qp = CompiledQP(layout, [block], np.eye(1), 1.0, np.eye(n_kd))
    solver = make_backend(backend)
    solver.setup(qp)
    ctx = StepContext(layout, 0.01)
    qp.fill(ctx)
    target = 10.0 * rng.normal(size=n_kd)
    qp.q[1:] = -2.0 * target
    for _ in range(61):
        assert solver.solve() is QpStatus.SOLVED, solver.error
        ctx.z[:] = solver.z
        if not block.refine(ctx):
            break
    lam = np.linalg.eigvalsh(exact_matrix(c, gamma, solver.z[1:]))[0]
    assert lam >= -tol * (1 + 1e-3 * np.abs(c.dR).max()), (lam, block._states[0].used)


def test_repeated_zero_eigenvalue_needs_refinement() -> None:
    """R = 0 and ∂R/∂k = [[0, 1], [1, 0]]: eigen-cuts on eigh's basis impose nothing.

    The exact condition k̇·[[0, 1], [1, 0]] ⪰ 0 forces k̇ = 0 (design §4: with a repeated
    smallest eigenvalue the cuts of one basis are not enough). Refinement finds both cuts.
    """
    c = DataLmi("Z", np.zeros((2, 2)), np.array([[[0.0, 1.0], [1.0, 0.0]]]))
    block = LmiRows([c], 1.0, n_refine=2, predict=False)
    _, _, A, lo, _, ctx = bound_block(block, 1)
    assert np.all(A[:2] == 0.0) and np.all(lo[:2] == 0.0)        # the plain cuts: 0 ≥ 0
    ctx.z[1] = 3.0
    assert block.refine(ctx)
    ctx.z[1] = -3.0
    assert block.refine(ctx)
    rows = np.isfinite(lo)
    assert rows.sum() == 4
    # the two refinement cuts are −k̇ ≥ 0 and k̇ ≥ 0
    assert sorted(np.round(A[2:, 1], 12)) == [-1.0, 1.0] and np.all(lo[2:] == 0.0)


def test_rows_report_names_pattern_and_guard() -> None:
    rng = np.random.default_rng(1)
    R1 = np.diag([0.5, 2.0])
    R2 = np.diag([0.1, 0.3, 4.0])
    c1 = DataLmi("R1", R1, np.array([sym(rng, 2) for _ in range(3)]))
    c2 = DataLmi("S", R2, np.array([sym(rng, 3) for _ in range(3)]))
    c2.depends_on = (0, 2)
    c2.dR[1] = 0.0
    block = LmiRows([c1, c2], 5.0, n_refine=3, predict=False)
    assert block.n_rows == (2 + 3) + (3 + 3)
    assert block.report_names == ("R1.eig0", "R1.eig1", "R1.lambda_min_exact", "R1.rounds",
                                  "S.eig0", "S.eig1", "S.eig2", "S.lambda_min_exact",
                                  "S.rounds")
    assert block.refine_rounds == 3 and block.soft
    _, mask, _A, lo, hi, ctx = bound_block(block, 3, m=2)
    assert not mask[:, :2].any()                                  # never the u columns
    assert mask[:5, 2:].all() and not mask[5:, 3].any()           # S skips coordinate 1
    assert np.all(np.isinf(hi)) and np.all(np.isneginf(lo[2:5])) and np.all(np.isneginf(lo[8:]))
    assert np.allclose(lo[:2], -5.0 * np.array([0.5, 2.0]))
    out = np.zeros(len(block.report_names))
    ctx.z[:] = 0.0
    block.report(out)
    assert np.allclose(out, [0.5, 2.0, 2.5, 0, 0.1, 0.3, 4.0, 0.5, 0])
    assert block.guard_margin(np.zeros(3), 0.0) == pytest.approx(0.1)


def test_time_varying_lmi_rows_include_dRdt() -> None:
    R = np.diag([1.0, 2.0])
    dRt = np.array([[0.5, 0.1], [0.1, 0.2]])
    c = DataLmi("T", R, np.zeros((1, 2, 2)), dRt)
    block = LmiRows([c], 2.0, n_refine=0, predict=False)
    _, _, _, lo, _, _ = bound_block(block, 1)
    assert np.allclose(lo, [-0.5 - 2.0, -0.2 - 4.0])


def test_invalid_settings_and_user_errors() -> None:
    c = DataLmi("R", np.eye(2), np.zeros((1, 2, 2)))
    with pytest.raises(ProblemError):
        LmiRows([], 1.0)
    with pytest.raises(ProblemError):
        LmiRows([c, DataLmi("R", np.eye(2), np.zeros((1, 2, 2)))], 1.0)
    for bad in ({"gamma": 0.0}, {"gamma": float("nan")}):
        with pytest.raises(ProblemError):
            LmiRows([c], **bad)
    with pytest.raises(ProblemError):
        LmiRows([c], 1.0, n_refine=-1)
    with pytest.raises(ProblemError):
        LmiRows([c], 1.0, tol=0.0)
    with pytest.raises(ProblemError, match="predict"):
        LmiRows([c], 1.0, predict=1)
    c.depends_on = (3,)
    with pytest.raises(ProblemError):
        bound_block(LmiRows([c], 1.0), 1)
    with pytest.raises(ProblemError):
        LmiConstraint("L", 0, lambda k, t: 0, lambda k, t: 0)
    nonsym = LmiConstraint("N", 2, lambda k, t: [[1.0, 2.0], [0.0, 1.0]],
                           lambda k, t: np.zeros((1, 2, 2)))
    with pytest.raises(ModelError, match="N"):
        bound_block(LmiRows([nonsym], 1.0), 1)
    broken = LmiConstraint("B", 2, lambda k, t: 1 / 0, lambda k, t: np.zeros((1, 2, 2)))
    with pytest.raises(ModelError, match="B"):
        bound_block(LmiRows([broken], 1.0), 1)
    nan = DataLmi("X", np.full((2, 2), np.nan), np.zeros((1, 2, 2)))
    with pytest.raises(ModelError, match="X"):
        bound_block(LmiRows([nan], 1.0), 1)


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
# A 3×3 design of our own: the triple integrator with the three LMIs of §4.2 in S³.
A3 = np.diag([1.0, 1.0], 1)
B3 = np.array([[0.0], [0.0], [1.0]])
PACK3 = MatrixPacking().scalar("b").symmetric("P", 3).general("K", 1, 3)


def _lmis3(k: np.ndarray):
    d = PACK3.dual(k)
    b, P, K = d["b"], d["P"], d["K"]
    acl = A3 - B3 @ K
    return [-(P @ acl) - acl.T @ P, P - 2.0 * b * (K.T @ K), P - b * np.diag([2.0, 0.0, 0.0])]


def _lmi3(i: int) -> LmiConstraint:
    return LmiConstraint(f"R{i + 1}", 3, lambda k, t: _lmis3(k)[i].value,
                         lambda k, t: _lmis3(k)[i].d)


def triple_integrator_problem(*, n_refine: int = 10) -> Problem:
    """ẋ = A3x + B3u, u ∈ [−1, 1], h = b − ½xᵀPx, LMIs R1–R3 of eq. 20/22/24 in S³."""
    P0 = scipy.linalg.solve_continuous_are(A3, B3, np.eye(3), np.eye(1))
    k0 = PACK3.pack(b=1e-3, P=0.5 * (P0 + P0.T), K=B3.T @ P0)

    def h(x, k, t):
        return PACK3.field("b").get(k)[0, 0] - 0.5 * x @ PACK3.field("P").get(k) @ x

    def h_x(x, k, t):
        return -PACK3.field("P").get(k) @ x

    def h_k(x, k, t):
        g = np.zeros(PACK3.dim)
        g[0] = 1.0
        g[PACK3.field("P").slice] = -0.5 * np.einsum("i,lij,j->l", x, PACK3.field("P").basis, x)
        return g

    lmis = LmiRows([_lmi3(i) for i in range(3)], 5.0, n_refine=n_refine)
    return Problem(f=lambda x: A3 @ x, g=lambda x: B3, n_x=3,
                   inputs=InputPolytope.box(-1.0, 1.0), params=PACK3.dim,
                   barrier=[SmoothPiece("h", h, h_x, h_k)], blocks=[lmis], mu=0.2, alpha=5.0,
                   k0=k0, name="triple_integrator")


@functools.cache
def triple_run(backend: str):
    problem = triple_integrator_problem()
    flt = SafetyFilter(problem, backend, 0.01)
    traj = simulate(flt, np.zeros(3), 3.0, lambda t: 0.5 + np.cos(3.0 * t))
    return problem, traj


def test_triple_integrator_derivatives_match_finite_differences() -> None:
    rng = np.random.default_rng(7)
    k = triple_integrator_problem().k0 + 0.1 * rng.normal(size=PACK3.dim)
    for i in range(3):
        fd = np.array([(_lmis3(k + e)[i].value - _lmis3(k - e)[i].value) / 2e-6
                       for e in 1e-6 * np.eye(PACK3.dim)])
        assert np.abs(_lmis3(k)[i].d - fd).max() < 1e-7


@pytest.mark.parametrize("backend", ["daqp", "piqp"])
def test_triple_integrator_closed_loop_with_three_3x3_lmis(backend: str) -> None:
    """λ_min(R_i) ≥ 0 at every sample, |u| ≤ 1, |x1| ≤ 1 and b grows, with three 3×3 LMIs."""
    problem, traj = triple_run(backend)
    blk = problem.blocks[0]
    lam = [blk.guard_margin(traj.k[i], traj.t[i]) for i in range(len(traj.t))]
    assert min(lam) >= 0.0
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
def test_2x2_float_path_matches_the_numpy_path(seed: int) -> None:
    """Every LMI of §4.2 is 2×2 and takes the float path (``lmi_small``); on random 2×2 data
    (time-varying half the time, several LMIs, some singular) it writes the same cuts,
    refinement rows, reports and guard margin as the general NumPy path, to rounding:
    1e-12·(1 + |value|), a few ulps of the O(1–10) sums involved."""
    rng = np.random.default_rng(seed)
    n_kd = int(rng.integers(1, 6))
    lmis = []
    for j in range(int(rng.integers(1, 4))):
        G = rng.normal(size=(2, int(rng.integers(0, 3))))
        dR = np.array([sym(rng, 2) for _ in range(n_kd)])
        dRt = sym(rng, 2) if rng.random() < 0.5 else None
        lmis.append(DataLmi(f"R{j}", G @ G.T, dR, dRt))
    kdots = [rng.normal(scale=3.0, size=n_kd) for _ in range(4)]
    fast = rows_after(LmiRows(lmis, 5.0, n_refine=4), n_kd, kdots)
    slow = rows_after(LmiRows(lmis, 5.0, n_refine=4), n_kd, kdots, configure=_numpy_path)
    for a, b in zip(fast, slow, strict=True):
        for x, y in zip(a, b, strict=True):
            x, y = np.asarray(x), np.asarray(y)
            finite = np.isfinite(y)
            assert np.array_equal(finite, np.isfinite(x))
            assert np.all(np.abs(x[finite] - y[finite]) <= 1e-12 * (1.0 + np.abs(y[finite])))


def test_kept_refinement_cuts_are_reevaluated_each_step_never_parked() -> None:
    """Warm cuts: a refinement slot once used (by a refinement or a predicted cut) holds at
    every later step the exact cut ζᵀ(Σ_l ∂R/∂k_l k̇_l)ζ ≥ −γ_R ζᵀRζ of their direction at that
    step's k (checked against an independent NumPy evaluation to 1e-12·(1 + |value|),
    rounding of O(1–10) sums); unused slots stay at −∞; DAQP never needs a cold restart; and
    the answer kept satisfies the exact condition (λ_min ≥ −tol) wherever the round budget
    was not exhausted."""
    from pcbf_rt.bench.scenarios import all_scenarios

    sc = all_scenarios()["lmi_double_integrator"]
    flt = SafetyFilter(sc.problem(), dt=sc.dt)
    block = flt.block("lmi")
    assert isinstance(block, LmiRows)
    names = flt.report_names
    x = np.zeros(2)
    filled_seen = 0
    for i, r in enumerate(sc.references()):
        u = flt(x, r, i * sc.dt)
        rec = flt.last
        assert rec is not None and rec.status.value == "optimal"
        for s in block._states:
            lam = rec.reports[names.index(f"{s.c.name}.lambda_min_exact")]
            if rec.reports[names.index(f"{s.c.name}.rounds")] < block.n_refine:
                assert lam >= -block.tol
            f = s.filled
            filled_seen = max(filled_seen, f)
            first = s.first_slot  # the LMI's refinement slots, in the block's rows
            assert np.all(block.lo[first + f:first + s.n_refine] == -np.inf)
            rows = list(range(first, first + f))
            if not rows:
                continue
            R, dR, dRt = np.zeros((2, 2)), np.zeros((6, 2, 2)), np.zeros((2, 2))
            s.c.evaluate(rec.k, rec.t, R, dR, dRt)  # the k the step's rows were built at
            Z = block._Z[rows, s.off:s.off + 4].reshape(len(rows), 2, 2)
            assert np.allclose(np.einsum("jaa->j", Z), 1.0)  # unit directions ζ
            coef = np.einsum("jab,lab->jl", Z, dR)
            rhs = -block.gamma * np.einsum("jab,ab->j", Z, R)
            got_A, got_lo = block.A[rows, 1:], block.lo[rows]
            assert np.all(np.isfinite(got_lo))
            # a slot refined this step holds the new cut, written from the same formulas
            assert np.all(np.abs(got_A - coef) <= 1e-12 * (1 + np.abs(coef)))
            assert np.all(np.abs(got_lo - rhs) <= 1e-12 * (1 + np.abs(rhs)))
        x = sc.plant(x, float(u[0]))
    assert filled_seen == block.n_refine  # the replay exercises slot replacement too
    assert flt.backend.cold_retries == 0


def test_float_values_of_the_4_2_lmis_match_their_array_values() -> None:
    """``value2`` (the guard's float path) returns exactly what ``value`` writes (the same
    formulas), on 200 random k."""
    from pcbf_rt.models.lmi import InputLmi, LyapunovLmi, StateLmi

    rng = np.random.default_rng(3)
    for c in (LyapunovLmi(), InputLmi(), StateLmi()):
        for _ in range(200):
            k = rng.normal(size=6)
            R = np.zeros((2, 2))
            c.value(k, 0.0, R)
            assert c.value2(k.tolist(), 0.0) == (R[0, 0], R[0, 1], R[1, 1])
            assert R[0, 1] == R[1, 0]


@pytest.mark.parametrize("float_path", [True, False])
def test_guard_margin_is_minus_inf_for_a_non_finite_r(float_path: bool) -> None:
    """A NaN in R at the candidate k must fail the guard (a NaN margin would compare false
    against the threshold and pass); on both the float and the array path."""
    from pcbf_rt.models.lmi import StateLmi

    c = StateLmi()
    block = LmiRows([c], 1.0)
    layout = Layout(n_x=1, n_u=1, n_k=6, n_kd=6)
    block.pattern(layout)
    block._states[0].value2 = float_path
    k = np.array([0.1, 1.0, 0.0, 1.0, 0.0, 0.0])
    assert block.guard_margin(k, 0.0) == pytest.approx(0.8)  # λ_min(P − diag(2b, 0))
    k[1] = np.nan
    assert block.guard_margin(k, 0.0) == -np.inf


@pytest.mark.parametrize("r", [5, 8])
def test_repeated_zero_eigenvalue_of_a_large_lmi_is_refined_exactly(r: int) -> None:
    """The scaling benchmark's ellipse LMI P − 2b·I ⪰ 0 on R^r: b grows until every eigenvalue
    of R is 0 at once, and the exact condition then bounds Ṙ on the whole space.

    With 10 refinement rows (the 2×2 default) and one cut per re-solve, the refinement ran out
    of rows on 181 (r = 5) and 333 (r = 8) of 600 steps, the kept answers missed the exact
    condition by up to 0.85 / 1.2 in λ_min, and the guard backtracked every such step. With
    r(r+1)/2 + r rows and one cut per negative eigenvalue of M per round: none.
    """
    syn = lmi_problem(r)
    block = syn.problem.blocks[0]
    assert block._n_refines == (default_n_refine(r),) * 2 == (r * (r + 1) // 2 + r,) * 2
    flt = SafetyFilter(syn.problem, "daqp", syn.dt)
    traj = simulate(flt, np.zeros(r), 600 * syn.dt, syn.u_ref)
    names = traj.report_names
    exact = traj.reports[:-1, names.index("inside_ball.lambda_min_exact")]
    cuts = traj.reports[:-1, names.index("inside_ball.rounds")]
    assert exact.min() >= -DEFAULT_TOL  # every kept answer meets eq. 25 to the tolerance
    assert cuts.max() < default_n_refine(r)  # never out of rows
    assert np.all(traj.guard_scale[:-1] == 1.0)
    assert traj.status.count("optimal") == traj.steps
    assert np.any(cuts >= 2)  # the repeated eigenvalue was reached and needed refinement
