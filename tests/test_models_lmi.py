"""The §4.2 linear-system example (pcbf_rt.models.lmi; paper eqs. 15–25, Fig. 4–5).

Closed loops are cached per (setting, backend, dt); every backend runs at dt = 1e-2 and 1e-3.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from conftest import BACKENDS, STEP_SIZES
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from pcbf_rt import SafetyFilter, SolverOptions, simulate
from pcbf_rt.errors import ProblemError
from pcbf_rt.jacobian import check_jacobians
from pcbf_rt.models import lmi
from pcbf_rt.symbolic.diffcheck import derivative_functions

SETTINGS = {
    "default": {},
    "stress_mu0.001_g5": {"mu": 0.001, "gamma_h": 5.0, "gamma_R": 5.0},
    "stress_mu0.01_g10": {"mu": 0.01, "gamma_h": 10.0, "gamma_R": 10.0},
}
"""The library defaults and the two stress settings (same default LMI settings)."""


@functools.cache
def lmi_run(setting: str, backend: str, dt: float):
    model = lmi.make_model(**SETTINGS[setting])
    flt = SafetyFilter(model, backend, dt)
    traj = simulate(flt, lmi.X0, lmi.HORIZON, lmi.reference().value)
    return model, traj


def lambda_min_every_sample(model, traj) -> np.ndarray:
    """min_i λ_min(R_i(k, t)) at every sample, the final one included (from the model)."""
    fn = derivative_functions(model)
    entries = [i for i, n in enumerate(fn.names) if n.startswith("R")]
    out = []
    for x, k, t in zip(traj.x, traj.k, traj.t, strict=True):
        v = np.asarray(fn.values(x, k, float(t), np.zeros(0)), dtype=float).ravel()[entries]
        out.append(min(np.linalg.eigvalsh(v[4 * i:4 * i + 4].reshape(2, 2))[0]
                       for i in range(3)))
    return np.array(out)


def tracking_rms(traj) -> float:
    """RMS(u − clip(u_ref, −1, 1)) over the applied inputs."""
    u, ref = traj.u[:-1, 0], traj.u_ref[:-1, 0]
    return float(np.sqrt(np.mean((u - np.clip(ref, -1.0, 1.0)) ** 2)))


def _long_if_costly(setting: str, backend: str, dt: float):
    """OSQP and ProxSuite at dt = 1e-3 in the stress settings take 8–50 s, and OSQP at 1e-2
    there 6 s (their refinement re-solves of nearly parallel cuts; see docs/lmi.md): run with
    the long tests."""
    costly = setting != "default" and (backend == "osqp"
                                       or (dt < 0.005 and backend == "proxsuite"))
    return pytest.param(setting, backend, dt, marks=pytest.mark.long if costly else ())


CASES = [_long_if_costly(s, b, dt) for s in SETTINGS for b in BACKENDS for dt in STEP_SIZES]


def _k(b: float, P: np.ndarray, K: np.ndarray) -> np.ndarray:
    """k = (b, P11, P12, P22, K1, K2)."""
    return np.array([b, P[0, 0], P[0, 1], P[1, 1], K[0], K[1]])


# ------------------------------------------------------------------------------ the API
def test_public_constants_reference_and_packing() -> None:
    assert lmi.X0 == (0.0, 0.0) and lmi.HORIZON == 2.5
    assert lmi.PARAM_NAMES == ("b", "P11", "P12", "P22", "K1", "K2")
    assert lmi.make_model().param_names == lmi.PARAM_NAMES
    ref = lmi.reference()
    for t in (0.0, 0.3, 1.7):
        assert ref.value(t) == pytest.approx(0.5 + math.cos(6 * t))


def test_make_model_defaults_and_lqr_initialisation() -> None:
    model = lmi.make_model()
    assert model.mu == lmi.DEFAULT_MU == 0.2
    assert model.alpha == 5.0 and [L.gamma for L in model.lmis] == [5.0] * 3
    assert model.rhos == [] and [L.name for L in model.lmis] == ["R1", "R2", "R3"]
    b, P = lmi.ellipse(model.k0)
    K = model.k0[4:6]
    assert b == 1e-6
    # Q = I, R = 1: P = [[√3, 1], [1, √3]], K = [1, √3], and P solves the Riccati equation
    assert np.allclose(P, [[math.sqrt(3), 1.0], [1.0, math.sqrt(3)]], atol=1e-9)
    assert np.allclose(K, [1.0, math.sqrt(3)], atol=1e-9)
    riccati = lmi.A.T @ P + P @ lmi.A - P @ lmi.B @ lmi.B.T @ P + np.eye(2)
    assert np.abs(riccati).max() < 1e-9
    custom = lmi.make_model(lqr_Q=np.diag([4.0, 1.0]), lqr_R=2.0, b0=1e-3, n_refine=3)
    assert custom.k0[0] == 1e-3 and custom.lmi_refine == 3
    Pc = lmi.ellipse(custom.k0)[1]
    assert np.allclose(custom.k0[4:6], (lmi.B.T @ Pc).ravel() / 2.0)
    for bad in ({"rate_limit": 0.0}, {"b0": -1.0}, {"gamma_R": 0.0}, {"mu": 0.0}):
        with pytest.raises(ProblemError):
            lmi.make_model(**bad)
    names = SafetyFilter(model, "daqp", 0.01).report_names
    assert names == tuple(f"R{i}.{n}" for i in (1, 2, 3)
                          for n in ("eig0", "eig1", "lambda_min_exact", "rounds"))


@settings(max_examples=60, deadline=None)
@given(st.floats(0.01, 100.0), st.floats(-0.99, 0.99), st.floats(0.0, 100.0),
       st.floats(0.01, 100.0))
def test_lqr_solves_the_riccati_equation_and_stabilises(q11, corr, q22, r) -> None:
    """On random weights (Q PSD with q11 > 0, R > 0): the Riccati residual is at rounding
    level relative to the data (1e-12 of the largest of |Q|, |P|²/r: the solver's backward
    error is a few hundred ulps of those), P is symmetric positive definite, and A − BK is
    Hurwitz."""
    q12 = corr * math.sqrt(q11 * q22)
    Q, R = np.array([[q11, q12], [q12, q22]]), np.array([[r]])
    P, K = lmi.lqr(Q, R)
    residual = lmi.A.T @ P + P @ lmi.A - P @ lmi.B @ lmi.B.T @ P / r + Q
    scale = max(np.abs(Q).max(), np.abs(P).max() ** 2 / r, 1.0)
    assert np.abs(residual).max() <= 1e-12 * scale
    assert P[0, 1] == P[1, 0] and np.linalg.eigvalsh(P).min() > 0.0
    np.testing.assert_allclose(K, lmi.B.T @ P / r, rtol=1e-14)
    assert np.linalg.eigvals(lmi.A - lmi.B @ K).real.max() < 0.0


@pytest.mark.parametrize(("Q", "R", "want"), [
    ([[0.0, 0.0], [0.0, 1.0]], 1.0, r"lqr_Q = .*positive semidefinite with q11 > 0"),
    ([[1.0, 2.0], [2.0, 1.0]], 1.0, r"lqr_Q = .*positive semidefinite"),
    ([[1.0, 0.5], [0.0, 1.0]], 1.0, r"lqr_Q = .*symmetric"),
    ([[1.0, math.nan], [math.nan, 1.0]], 1.0, r"lqr_Q = .*finite"),
    (None, 0.0, r"lqr_R = 0.0: must be a finite number > 0"),
    (None, -math.inf, r"lqr_R = -inf"),
])
def test_bad_lqr_weights_are_named(Q, R, want) -> None:
    with pytest.raises(ProblemError, match=want):
        lmi.make_model(lqr_Q=None if Q is None else np.array(Q), lqr_R=R)


def test_violations_and_ellipse_helpers() -> None:
    t = np.arange(4) * 0.1
    x = np.array([[0.0, 0.0], [1.0, 0.0], [1.0 + 1e-6, 0.0], [-1.2, 3.0]])
    u = np.array([[0.5], [-1.0 - 1e-6], [1.0], [np.nan]])
    assert lmi.violations(t, x, u) == {"|x1|<=1": 2, "|u|<=1": 1}
    assert lmi.violations(t, x, u, tol=1e-5) == {"|x1|<=1": 1, "|u|<=1": 0}
    rng = np.random.default_rng(0)
    for _ in range(50):
        G = rng.normal(size=(2, 2))
        P = G @ G.T + 0.1 * np.eye(2)
        b = rng.uniform(0.01, 2.0)
        k = _k(b, P, np.zeros(2))
        R3 = P - np.diag([2 * b, 0.0])
        # R3 ⪰ 0 ⇔ the ellipse {½xᵀPx ≤ b} lies inside |x1| ≤ 1 (eq. 23–24)
        assert (lmi.x1_extent(k) <= 1.0 + 1e-12) == (np.linalg.eigvalsh(R3)[0] >= -1e-12)


# ------------------------------------------------------------------ derivative checks
def _random_k(rng: np.random.Generator) -> np.ndarray:
    G = rng.normal(size=(2, 2))
    return _k(rng.uniform(0.0, 2.0), G @ G.T + np.eye(2), rng.normal(size=2))


def test_derived_derivatives_of_the_example_match_finite_differences() -> None:
    """∂h/∂x, ∂h/∂k and every ∂R_i/∂k_l the library derives, against central differences
    (h = 1e-6): R is a polynomial of degree ≤ 3 in k (2b·KᵀK), so the truncation error is
    ≤ h²·|∂³R| ≈ 1e-11 and rounding ≈ 1e-10; tolerance 1e-6 relative to 1 + |derivative|."""
    model = lmi.make_model()
    rng = np.random.default_rng(11)
    for _ in range(10):
        checks = check_jacobians(model, rng.normal(size=2), _random_k(rng), 0.0)
        assert {c.constraint for c in checks} >= {"h", "R1[0,1]", "R2[1,1]", "R3[0,0]"}
        for check in checks:
            assert check.ok, check


def test_the_lmis_are_the_paper_s_matrices() -> None:
    """R1 = −P(A − BK) − (A − BK)ᵀP, R2 = P − 2b KᵀK, R3 = P − diag(2b, 0) (eq. 20, 22, 24)."""
    fn = derivative_functions(lmi.make_model())
    rng = np.random.default_rng(13)
    for _ in range(20):
        k = _random_k(rng)
        b, P = lmi.ellipse(k)
        K = k[4:6].reshape(1, 2)
        acl = lmi.A - lmi.B @ K
        paper = [-(P @ acl) - acl.T @ P, P - 2.0 * b * (K.T @ K), P - np.diag([2.0 * b, 0.0])]
        v = np.asarray(fn.values(np.zeros(2), k, 0.0, np.zeros(0)), dtype=float).ravel()[1:]
        for i, R in enumerate(paper):
            assert np.allclose(v[4 * i:4 * i + 4].reshape(2, 2).T, R, atol=1e-13)


# ---------------------------------------------------------- the sampled-data barrier row
@settings(max_examples=300, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([1e-3, 1e-2, 5e-2]),
       st.sampled_from([1.0, 5.0, 10.0]))
def test_sampled_row_is_sufficient_for_the_exact_one_step_inequality(seed, dt, gamma) -> None:
    """Any (u, k̇) satisfying the row, |u| ≤ 1 and |Ṗ_l| ≤ κ gives h⁺ ≥ h − dt·γ·h exactly.

    h⁺ = h(x⁺, k + dt·k̇) with the exact zero-order-hold step of eq. 15. The bound needs
    fᵀP⁺f ≥ 0 (guaranteed in the filter by the guard on R3(k⁺) ⪰ 0), assumed here.
    Tolerance 1e-12·(1 + |terms|) for rounding.
    """
    rng = np.random.default_rng(seed)
    kappa = 5.0
    flt = _row_filters(dt, gamma)
    k = _random_k(rng)
    x = rng.normal(scale=rng.uniform(0.01, 2.0), size=2)
    A, lo, _ = flt.rows_at(x, k, 0.0)
    h = float(k[0] - 0.5 * x @ lmi.ellipse(k)[1] @ x)
    u = rng.uniform(-1.0, 1.0)
    kdot = np.concatenate([[0.0], rng.uniform(-kappa, kappa, 3), rng.normal(size=2)])
    z = np.concatenate([[u], kdot])
    # choose ḃ so that the row holds with a random non-negative slack
    z[1] += (lo[0] - A[0] @ z) + rng.exponential(0.1) * rng.integers(0, 2)
    assert A[0] @ z >= lo[0] - 1e-9 * (1 + abs(lo[0]))
    k_next = k + dt * z[1:]
    x_next = np.array([x[0] + dt * x[1] + 0.5 * dt * dt * u, x[1] + dt * u])
    P_next = lmi.ellipse(k_next)[1]
    f = np.array([0.5 * dt * dt, dt])
    assume(f @ P_next @ f >= 0.0)
    h_next = float(k_next[0] - 0.5 * x_next @ P_next @ x_next)
    scale = 1.0 + abs(h) + abs(lo[0]) * dt + abs(k_next).max()
    assert h_next >= h - dt * gamma * h - 1e-12 * scale


@functools.cache
def _row_filters(dt: float, gamma: float) -> SafetyFilter:
    return SafetyFilter(lmi.make_model(gamma_h=gamma, gamma_R=min(gamma, 5.0)), dt=dt)


# --------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize(("setting", "backend", "dt"), CASES)
def test_closed_loop_is_safe_at_every_sample(setting: str, backend: str, dt: float) -> None:
    """λ_min(R_i) ≥ 0, h ≥ −1e-3, |x1| ≤ 1 and |u| ≤ 1 at every sample (default LMI settings).

    |u| ≤ 1 is checked to the backends' acceptance tolerance verify_tol·(1 + |bound|) = 2e-6
    (OSQP's polished or tight-ADMM answers reach 1 + 6e-8); the exact DAQP to 1e-12. The other
    limits are checked exactly (|x1| to 1e-9).
    """
    model, traj = lmi_run(setting, backend, dt)
    lam = lambda_min_every_sample(model, traj)
    assert lam.min() >= 0.0, lam.min()
    eig0 = traj.reports[:-1, [i for i, n in enumerate(traj.report_names) if n.endswith("eig0")]]
    assert eig0.min() >= 0.0
    assert np.nanmin(traj.h) >= -1e-3
    assert lmi.violations(traj.t, traj.x, traj.u)["|x1|<=1"] == 0
    u_tol = 1e-12 if backend == "daqp" else 2.0 * SolverOptions().verify_tol
    assert lmi.violations(traj.t, traj.x, traj.u, tol=u_tol)["|u|<=1"] == 0
    assert traj.status.count("optimal") + traj.status.count("relaxed") == traj.steps


@pytest.mark.parametrize("dt", STEP_SIZES)
def test_trajectory_reproduces_fig_4_and_5_qualitatively(dt: float) -> None:
    """The ellipse D_h(k) grows from a point and deforms while staying inside |x1| ≤ 1."""
    _model, traj = lmi_run("default", "daqp", dt)
    b = traj.k[:, 0]
    assert b[0] == 1e-6 and b[-1] > 1e5 * b[0]                    # grows by > 5 decades
    extents = np.array([lmi.x1_extent(k) for k in traj.k])
    assert np.all(extents <= 1.0 + 1e-9)                          # every ellipse inside
    assert extents.max() > 0.8                                    # and it uses the room
    assert np.all(traj.h >= 0.0)                                  # the state in its ellipse
    # the shape changes, not only the size: orientation and aspect ratio of P move
    angle, ratio = [], []
    for k in traj.k:
        w, V = np.linalg.eigh(lmi.ellipse(k)[1])
        ratio.append(w[1] / w[0])
        angle.append(math.degrees(math.atan2(abs(V[1, 0]), abs(V[0, 0]))))
    assert max(ratio) / min(ratio) > 1.5
    assert max(angle) - min(angle) > 5.0
    # the reported eigenvalues of the LMIs are non-negative (Fig. 4) at every step
    eigs = traj.reports[:-1, [i for i, n in enumerate(traj.report_names) if ".eig" in n]]
    assert eigs.min() >= 0.0


def test_plain_cuts_are_not_enough_and_refinement_fixes_it() -> None:
    """Without refinement (n_refine = 0) and μ = 0.001, the guard has to backtrack, h goes
    far below zero and x1 leaves [−1, 1]; the default
    refinement keeps every limit."""
    traj = simulate(SafetyFilter(lmi.make_model(mu=0.001, n_refine=0), "daqp", 0.01), lmi.X0,
                    lmi.HORIZON, lmi.reference().value)
    assert (traj.guard_scale < 1).sum() > 10
    assert traj.h.min() < -0.1 and np.abs(traj.x[:, 0]).max() > 1.05
    _, refined = lmi_run("stress_mu0.001_g5", "daqp", 0.01)
    assert (refined.guard_scale < 1).sum() == 0 and np.abs(refined.x[:, 0]).max() <= 1.0


def test_published_row_goes_negative_unless_made_sample_exact() -> None:
    """At x = 0 the published row (eq. 9) does not see u: h < 0 after one held step. The
    hand-derived sampled-data row keeps h ≥ 0, and so does the published row with the
    library's one-step check (no derivation needed)."""
    model = lmi.make_model(sampled=False)
    traj = simulate(SafetyFilter(model, "daqp", 0.01, sample_exact=False), lmi.X0, 0.5,
                    lmi.reference().value)
    assert traj.h[1] < 0.0 and traj.h.min() < -1e-4
    checked = simulate(SafetyFilter(model, "daqp", 0.01), lmi.X0, lmi.HORIZON,
                       lmi.reference().value)
    assert checked.h.min() >= -5e-8 and checked.safe.all()
    assert set(checked.status[:-1]) == {"optimal"} and checked.rounds.sum() > 0
    assert lambda_min_every_sample(model, checked).min() >= 0.0
    _, sampled = lmi_run("default", "daqp", 0.01)
    assert sampled.h.min() >= 0.0


def test_tracking_sensitivity_to_mu_and_gamma() -> None:
    """RMS(u − clip(u_ref)) over a (μ, γ_h = γ_R) grid at dt = 1e-2 (numbers in docs/lmi.md).

    Every setting is safe; the default is within 5 % of the best RMS of the grid (2.6 %,
    docs/lmi.md §6: γ = 10 tracks slightly better but runs λ_min 5× closer to the cone); tracking is
    sensitive to μ (a small μ grows the ellipse fast, the state reaches |x1| ≈ 1 and must then
    brake against u_ref), much less to γ at the default μ.
    """
    grid = {}
    for mu in (0.001, 0.01, 0.2, 1.0):
        for gamma in (2.0, 5.0, 10.0):
            model = lmi.make_model(mu=mu, gamma_h=gamma, gamma_R=gamma)
            traj = simulate(SafetyFilter(model, "daqp", 0.01), lmi.X0, lmi.HORIZON,
                            lmi.reference().value)
            assert np.abs(traj.x[:, 0]).max() <= 1.0
            assert lambda_min_every_sample(model, traj).min() >= 0.0
            grid[mu, gamma] = tracking_rms(traj)
    best = min(grid.values())
    assert grid[0.2, 5.0] <= 1.05 * best
    assert grid[0.001, 5.0] > 1.5 * grid[0.2, 5.0]
    assert max(grid[0.2, g] for g in (2.0, 5.0, 10.0)) < 1.15 * min(grid[0.2, g]
                                                                   for g in (2.0, 5.0, 10.0))
