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
from pcbf_rt.classk import Linear
from pcbf_rt.constraints.barrier import MinBarrier
from pcbf_rt.constraints.base import Layout, StepContext
from pcbf_rt.constraints.lmi import LmiRows
from pcbf_rt.errors import ProblemError
from pcbf_rt.models import lmi

SETTINGS = {
    "default": {},
    "stress_mu0.001_g5": {"mu": 0.001, "gamma_h": 5.0, "gamma_R": 5.0},
    "stress_mu0.01_g10": {"mu": 0.01, "gamma_h": 10.0, "gamma_R": 10.0},
}
"""The library defaults and the issue's two stress settings (same default LMI settings)."""


@functools.cache
def lmi_run(setting: str, backend: str, dt: float):
    problem = lmi.make_problem(**SETTINGS[setting])
    flt = SafetyFilter(problem, backend, dt)
    traj = simulate(flt, lmi.X0, lmi.HORIZON, lmi.reference().value)
    return problem, traj


def lmi_block(problem) -> LmiRows:
    return next(b for b in problem.blocks if isinstance(b, LmiRows))


def lambda_min_every_sample(problem, traj) -> np.ndarray:
    """min_i λ_min(R_i(k, t)) at every sample, the final one included."""
    blk = lmi_block(problem)
    return np.array([blk.guard_margin(traj.k[i], float(traj.t[i])) for i in range(len(traj.t))])


def tracking_rms(traj) -> float:
    """RMS(u − clip(u_ref, −1, 1)) over the applied inputs."""
    u, ref = traj.u[:-1, 0], traj.u_ref[:-1, 0]
    return float(np.sqrt(np.mean((u - np.clip(ref, -1.0, 1.0)) ** 2)))


def _slow_if_costly(setting: str, backend: str, dt: float):
    """OSQP and ProxSuite at dt = 1e-3 in the stress settings take 8–35 s (their failed
    refinement re-solves fall back to the slack QP; see docs/lmi.md): marked slow."""
    costly = dt < 0.005 and setting != "default" and backend in ("osqp", "proxsuite")
    return pytest.param(setting, backend, dt, marks=pytest.mark.slow if costly else ())


CASES = [_slow_if_costly(s, b, dt) for s in SETTINGS for b in BACKENDS for dt in STEP_SIZES]


# ------------------------------------------------------------------------------ the API
def test_public_constants_reference_and_packing() -> None:
    assert lmi.X0 == (0.0, 0.0) and lmi.HORIZON == 2.5
    assert lmi.PARAM_NAMES == ("b", "P11", "P12", "P22", "K1", "K2") == lmi.PACKING.names
    ref = lmi.reference()
    for t in (0.0, 0.3, 1.7):
        assert ref.value(t) == pytest.approx(0.5 + math.cos(6 * t))


def test_make_problem_defaults_and_lqr_initialisation() -> None:
    problem = lmi.make_problem()
    assert problem.mu == lmi.DEFAULT_MU == 0.2
    assert problem.alpha_fn.gamma == 5.0 and lmi_block(problem).gamma == 5.0
    assert problem.param_names == lmi.PARAM_NAMES and problem.rho == ()
    b, P = lmi.ellipse(problem.k0)
    K = problem.k0[4:6]
    assert b == 1e-6
    # Q = I, R = 1: P = [[√3, 1], [1, √3]], K = [1, √3], and P solves the Riccati equation
    assert np.allclose(P, [[math.sqrt(3), 1.0], [1.0, math.sqrt(3)]], atol=1e-9)
    assert np.allclose(K, [1.0, math.sqrt(3)], atol=1e-9)
    riccati = lmi.A.T @ P + P @ lmi.A - P @ lmi.B @ lmi.B.T @ P + np.eye(2)
    assert np.abs(riccati).max() < 1e-9
    custom = lmi.make_problem(lqr_Q=np.diag([4.0, 1.0]), lqr_R=2.0, b0=1e-3, n_refine=3)
    assert custom.k0[0] == 1e-3 and lmi_block(custom).n_refine == 3
    Pc = lmi.ellipse(custom.k0)[1]
    assert np.allclose(custom.k0[4:6], (lmi.B.T @ Pc) / 2.0)
    for bad in ({"rate_limit": 0.0}, {"b0": -1.0}, {"gamma_R": 0.0}, {"mu": 0.0}):
        with pytest.raises(ProblemError):
            lmi.make_problem(**bad)
    names = SafetyFilter(problem, "daqp", 0.01).report_names
    assert names == tuple(f"R{i}.{n}" for i in (1, 2, 3)
                          for n in ("eig0", "eig1", "lambda_min_exact", "rounds"))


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
        k = lmi.PACKING.pack(b=b, P=P, K=np.zeros((1, 2)))
        R3 = P - np.diag([2 * b, 0.0])
        # R3 ⪰ 0 ⇔ the ellipse {½xᵀPx ≤ b} lies inside |x1| ≤ 1 (eq. 23–24)
        assert (lmi.x1_extent(k) <= 1.0 + 1e-12) == (np.linalg.eigvalsh(R3)[0] >= -1e-12)


# ------------------------------------------------------------------ derivative checks
def _random_k(rng: np.random.Generator) -> np.ndarray:
    G = rng.normal(size=(2, 2))
    return lmi.PACKING.pack(b=rng.uniform(0.0, 2.0), P=G @ G.T + np.eye(2),
                            K=rng.normal(size=(1, 2)))


@pytest.mark.parametrize("lmi_class", [lmi.LyapunovLmi, lmi.InputLmi, lmi.StateLmi])
def test_every_dR_dk_of_the_example_matches_finite_differences(lmi_class) -> None:
    """Central differences, h = 1e-6: R is a polynomial of degree ≤ 3 in k (2b·KᵀK), so the
    truncation error is ≤ h²·|∂³R| ≈ 1e-11 and rounding ≈ 1e-10; tolerance 1e-7."""
    c = lmi_class()
    c.set_dims(6)
    rng = np.random.default_rng(11)
    for _ in range(5):
        k = _random_k(rng)
        R, dR, dRt = np.zeros((2, 2)), np.zeros((6, 2, 2)), np.zeros((2, 2))
        c.evaluate(k, 0.0, R, dR, dRt)
        R_only = np.zeros((2, 2))
        c.value(k, 0.0, R_only)
        assert np.array_equal(R, R_only) and np.array_equal(R, R.T)
        for l in range(6):
            e = np.zeros(6)
            e[l] = 1e-6
            Rp, Rm = np.zeros((2, 2)), np.zeros((2, 2))
            c.value(k + e, 0.0, Rp)
            c.value(k - e, 0.0, Rm)
            assert np.abs(dR[l] - (Rp - Rm) / 2e-6).max() < 1e-7, (c.name, lmi.PARAM_NAMES[l])
        assert not dR[[l for l in range(6) if c.depends_on and l not in c.depends_on]].any()


def test_closed_form_derivatives_match_the_dual_matrix_helpers() -> None:
    """The model's hand-written ∂R_i/∂k_l equal the generic forward-mode helpers'."""
    rng = np.random.default_rng(13)
    for _ in range(5):
        k = _random_k(rng)
        d = lmi.PACKING.dual(k)
        b, P, K = d["b"], d["P"], d["K"]
        acl = lmi.A - lmi.B @ K
        duals = [-(P @ acl) - acl.T @ P, P - 2.0 * b * (K.T @ K),
                 P - b * np.diag([2.0, 0.0])]
        for c, dual in zip((lmi.LyapunovLmi(), lmi.InputLmi(), lmi.StateLmi()), duals,
                           strict=True):
            R, dR = np.zeros((2, 2)), np.zeros((6, 2, 2))
            c.evaluate(k, 0.0, R, dR, np.zeros((2, 2)))
            assert np.allclose(R, dual.value, atol=1e-13)
            assert np.allclose(dR, dual.d, atol=1e-13)


def test_barrier_gradients_match_finite_differences() -> None:
    piece = lmi.EllipseBarrier(-1.0, 1.0, 5.0)
    rng = np.random.default_rng(12)
    for _ in range(5):
        k, x = _random_k(rng), rng.normal(size=2)
        gx = [(piece.value(x + e, k, 0) - piece.value(x - e, k, 0)) / 2e-6
              for e in 1e-6 * np.eye(2)]
        gk = [(piece.value(x, k + e, 0) - piece.value(x, k - e, 0)) / 2e-6
              for e in 1e-6 * np.eye(6)]
        assert np.allclose(piece.grad_x(x, k, 0), gx, atol=1e-7)
        assert np.allclose(piece.grad_k(x, k, 0), gk, atol=1e-7)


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
    piece = lmi.EllipseBarrier(-1.0, 1.0, kappa)
    k = _random_k(rng)
    x = rng.normal(scale=rng.uniform(0.01, 2.0), size=2)
    layout = Layout(n_x=2, n_u=1, n_k=6, n_kd=6)
    ctx = StepContext(layout, dt)
    ctx.load(x, k, 0.0)
    h = piece.value(x, k, 0.0)
    group = MinBarrier([piece], Linear(gamma))
    A, lo, hi = np.zeros((1, 7)), np.zeros(1), np.zeros(1)
    piece.fill_rows(ctx, h, True, group, A, lo, hi)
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
    h_next = piece.value(x_next, k_next, 0.0)
    scale = 1.0 + abs(h) + abs(lo[0]) * dt + abs(k_next).max()
    assert h_next >= h - dt * gamma * h - 1e-12 * scale


# --------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize(("setting", "backend", "dt"), CASES)
def test_closed_loop_is_safe_at_every_sample(setting: str, backend: str, dt: float) -> None:
    """λ_min(R_i) ≥ 0, h ≥ −1e-3, |x1| ≤ 1 and |u| ≤ 1 at every sample (default LMI settings).

    |u| ≤ 1 is checked to the backends' acceptance tolerance verify_tol·(1 + |bound|) = 2e-6
    (OSQP's polished or tight-ADMM answers reach 1 + 6e-8); the exact DAQP to 1e-12. The other
    limits are checked exactly (|x1| to 1e-9).
    """
    problem, traj = lmi_run(setting, backend, dt)
    lam = lambda_min_every_sample(problem, traj)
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
    _problem, traj = lmi_run("default", "daqp", dt)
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
    far below zero and x1 leaves [−1, 1] — the failure the issue measured; the default
    refinement keeps every limit."""
    problem = lmi.make_problem(mu=0.001, n_refine=0)
    traj = simulate(SafetyFilter(problem, "daqp", 0.01), lmi.X0, lmi.HORIZON,
                    lmi.reference().value)
    assert (traj.guard_scale < 1).sum() > 10
    assert traj.h.min() < -0.1 and np.abs(traj.x[:, 0]).max() > 1.05
    _, refined = lmi_run("stress_mu0.001_g5", "daqp", 0.01)
    assert (refined.guard_scale < 1).sum() == 0 and np.abs(refined.x[:, 0]).max() <= 1.0


def test_published_row_goes_negative_and_the_sampled_row_does_not() -> None:
    """At x = 0 the published row (eq. 9) does not see u: h < 0 after one held step."""
    problem = lmi.make_problem(sampled=False)
    traj = simulate(SafetyFilter(problem, "daqp", 0.01), lmi.X0, 0.5, lmi.reference().value)
    assert traj.h[1] < 0.0 and traj.h.min() < -1e-4
    _, sampled = lmi_run("default", "daqp", 0.01)
    assert sampled.h.min() >= 0.0


def test_tracking_sensitivity_to_mu_and_gamma() -> None:
    """RMS(u − clip(u_ref)) over a (μ, γ_h = γ_R) grid at dt = 1e-2 (numbers in docs/lmi.md).

    Every setting is safe; the default is within 5 % of the best RMS of the grid (measured
    2.6 %: γ = 10 tracks slightly better but runs λ_min 5× closer to the cone); tracking is
    sensitive to μ (a small μ grows the ellipse fast, the state reaches |x1| ≈ 1 and must then
    brake against u_ref), much less to γ at the default μ.
    """
    grid = {}
    for mu in (0.001, 0.01, 0.2, 1.0):
        for gamma in (2.0, 5.0, 10.0):
            problem = lmi.make_problem(mu=mu, gamma_h=gamma, gamma_R=gamma)
            traj = simulate(SafetyFilter(problem, "daqp", 0.01), lmi.X0, lmi.HORIZON,
                            lmi.reference().value)
            assert np.abs(traj.x[:, 0]).max() <= 1.0
            assert lambda_min_every_sample(problem, traj).min() >= 0.0
            grid[mu, gamma] = tracking_rms(traj)
    best = min(grid.values())
    assert grid[0.2, 5.0] <= 1.05 * best
    assert grid[0.001, 5.0] > 1.5 * grid[0.2, 5.0]
    assert max(grid[0.2, g] for g in (2.0, 5.0, 10.0)) < 1.15 * min(grid[0.2, g]
                                                                   for g in (2.0, 5.0, 10.0))
