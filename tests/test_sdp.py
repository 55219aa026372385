"""Cut QP against the exact SDP (pcbf_rt.sdp; paper eq. 25, docs/lmi.md §5, §8).

The SDP solves the same step (same rows, same cost) with each LMI as a true PSD constraint.
Comparisons run on *sampled* states: parameters taken from closed loops of three settings,
perturbed, kept only if every R_i ≻ 0, with x drawn inside D_h(k) and random u_ref and t.
"""

from __future__ import annotations

import functools
import itertools

import clarabel
import numpy as np
import pytest
from conftest import BACKENDS
from test_lmi import triple_integrator_model
from test_models_lmi import SETTINGS, lambda_min_every_sample, lmi_run, tracking_rms

from pcbf_rt import SafetyFilter, SolverOptions, simulate
from pcbf_rt.errors import BackendError, ProblemError
from pcbf_rt.models import acc, lmi
from pcbf_rt.sdp import SdpBackend, exact_filter, svec_indices

EXACT = SolverOptions(eps=1e-9)


@functools.cache
def sampled_states(n: int = 40, seed: int = 5) -> list[tuple]:
    """(x, k, t, u_ref) with every R_i(k) ≻ 0 and x ∈ D_h(k), near the trajectories' k."""
    rng = np.random.default_rng(seed)
    ks = np.vstack([lmi_run(s, "daqp", 0.01)[1].k for s in SETTINGS])
    flt = SafetyFilter(lmi.make_model(), dt=0.01)
    out: list[tuple] = []
    while len(out) < n:
        k = ks[rng.integers(len(ks))] * (1 + 0.05 * rng.normal(size=6))
        if flt.values(np.zeros(2), k, 0.0)[2] <= 0.0:  # min(h, λ_min R_i) at x = 0
            continue
        b, P = lmi.ellipse(k)
        d = rng.normal(size=2)
        d *= rng.uniform(0.5, 1.0) / np.linalg.norm(d)
        x = np.sqrt(2 * b) * np.linalg.cholesky(np.linalg.inv(P)) @ d
        out.append((x, k, rng.uniform(0.0, 2.5), rng.uniform(-1.5, 2.0)))
    return out


def solve_step(flt: SafetyFilter, x, k, t, u_ref) -> tuple[np.ndarray, float]:
    """Solve one step from scratch at (x, k, t); return z and ½zᵀPz + qᵀz."""
    flt.reset(k)
    flt(x, u_ref, t)
    assert flt.last is not None and flt.last.status.value == "optimal", flt.last
    z = flt.backend.z.copy()
    return z, float(0.5 * z @ flt.qp.P @ z + flt.qp.q @ z)


def test_svec_order_is_clarabels_upper_triangle_by_columns() -> None:
    rows, cols, scale = svec_indices(3)
    assert list(zip(rows.tolist(), cols.tolist(), strict=True)) == [
        (0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)]
    assert np.allclose(scale, [1, np.sqrt(2), 1, np.sqrt(2), np.sqrt(2), 1])


@pytest.mark.parametrize("make", [lambda: lmi.make_model(), triple_integrator_model],
                         ids=["2x2", "3x3"])
def test_three_sdp_solvers_agree(make) -> None:
    """Native Clarabel, cvxpy + Clarabel and cvxpy + SCS on the same sampled steps.

    What the solvers certify is the objective: Clarabel stops at gaps ≤ 1e-9 (absolute and
    relative) with residuals ≤ 1e-9, so two Clarabel answers agree in ½zᵀPz + qᵀz to
    1e-8·(1 + |f|) (≤ 3e-10 on these steps). The minimiser follows from strong convexity: a point
    ε-suboptimal in f lies within √(2ε/λ_min(P)) of z*, so two answers lie within
    2√(2ε/λ_min(P)) with ε = 2e-9·(1 + |f|) (here |Δu| ≤ 1.1e-6, ‖Δz‖ ≤ 1.8e-5 against a
    bound ≈ 2e-4; u alone is not certified tighter, a 1e-6 bound on it failed at 1.02e-6).
    SCS (first order, eps 1e-9) agrees to 1e-4 in u. The 3×3 case pins the PSD-triangle
    order of the native interface for r > 2.
    """
    filters = {s: exact_filter(make(), 0.01, solver=s, solver_options=EXACT)
               for s in ("clarabel", "cvxpy-clarabel", "cvxpy-scs")}
    rng = np.random.default_rng(2)
    problem = make()
    flt = SafetyFilter(problem, "daqp", 0.01)
    n = flt.layout.n_x
    lam = float(np.linalg.eigvalsh(filters["clarabel"].qp.P)[0])
    traj = simulate(flt, np.zeros(n), 1.5, lambda t: 0.5 + np.cos(6 * t))
    for i in rng.choice(traj.steps, 12, replace=False):
        x, k, t, ur = traj.x[i], traj.k[i], float(traj.t[i]), traj.u_ref[i]
        sol = {s: solve_step(f, x, k, t, ur) for s, f in filters.items()}
        (za, fa), (zb, fb) = sol["clarabel"], sol["cvxpy-clarabel"]
        assert abs(fa - fb) <= 1e-8 * (1 + abs(fa)), (fa, fb)
        bound = 2 * np.sqrt(2 * 2e-9 * (1 + abs(fa)) / lam)
        assert np.linalg.norm(za - zb) <= bound, (za, zb, bound)
        assert abs(za[0] - sol["cvxpy-scs"][0][0]) < 1e-4, sol


@pytest.mark.parametrize("backend", BACKENDS)
def test_refinement_shrinks_the_gap_to_the_sdp_on_sampled_states(backend: str) -> None:
    """max |u_cut − u_SDP| over sampled states, with 0, 1, 3 and 10 refinement rows
    (default tol) and converged refinement (60 rows, tol 1e-8).

    The values (docs/lmi.md §8): 2.6e-2, 7.2e-3, 3.6e-4, 2.0e-5 and 5.7e-7. Asserted: the gap is
    bounded (< 0.1) without refinement, shrinks round by round, and with converged refinement
    is ≤ 2e-6 — the cut solution is then the optimum of the SDP with M_i ⪰ −1e-8·I, whose
    distance to the exact optimum is ≤ √(2·gap) in the P-norm (checked below), and the gap is
    O(ν·1e-8) for multipliers ν = O(1). OSQP and ProxSuite reach 2e-6 on the converged
    step (their own feasibility tolerance), the exact solvers 1e-6.
    """
    sdp = exact_filter(lmi.make_model(), 0.01, solver_options=EXACT)
    states = sampled_states()
    # the bound holds to the solvers' accuracy: exact active-set / interior point 1e-8,
    # OSQP and ProxSuite (6.4e-7 and 1.8e-7 here) 2e-6
    slack = 1e-8 if backend in ("daqp", "piqp") else 2e-6
    reference = [solve_step(sdp, *s) for s in states]
    worst = []
    for n_refine, tol in ((0, 1e-6), (1, 1e-6), (3, 1e-6), (10, 1e-6), (60, 1e-8)):
        flt = SafetyFilter(lmi.make_model(n_refine=n_refine), backend, 0.01)
        flt.block("lmi").tol = tol  # the filter's compiled copy of the LMI block
        gaps = []
        for s, (z_sdp, f_sdp) in zip(states, reference, strict=True):
            flt.reset(s[1])
            flt(s[0], s[3], s[2])
            if flt.last is None or flt.last.status.value != "optimal":
                continue  # OSQP/ProxSuite may hand a degenerate step to the fallback
            z = flt.backend.z
            f_cut = float(0.5 * z @ flt.qp.P @ z + flt.qp.q @ z)
            # the cuts relax the LMI: the cut optimum is never worse than the SDP's
            assert f_cut <= f_sdp + 1e-8 * (1 + abs(f_sdp))
            if n_refine == 60:
                dz = z - z_sdp
                bound = np.sqrt(max(2 * (f_sdp - f_cut), 0.0))
                assert np.sqrt(dz @ flt.qp.P @ dz) <= bound + slack
            gaps.append(abs(z[0] - z_sdp[0]))
        assert len(gaps) >= 0.9 * len(states)
        worst.append(max(gaps))
    assert worst[0] < 0.1
    assert all(b <= a * 1.01 + 1e-9 for a, b in itertools.pairwise(worst)), worst
    assert worst[-1] <= (1e-6 if backend in ("daqp", "piqp") else 2e-6), worst


@pytest.mark.parametrize("setting", list(SETTINGS))
def test_exact_filter_trajectory_and_rms_side_by_side(setting: str) -> None:
    """The exact-SDP filter keeps every limit; its tracking RMS equals the cut filter's.

    Per-step |u_cut − u_SDP| along the two closed loops stays ≤ 1e-3 (default refinement
    leaves ≤ 2e-5 per step; the trajectories then drift apart by that much).
    """
    problem = lmi.make_model(**SETTINGS[setting])
    traj = simulate(exact_filter(problem, 0.01), lmi.X0, lmi.HORIZON, lmi.reference().value)
    assert lambda_min_every_sample(problem, traj).min() >= 0.0
    assert np.abs(traj.x[:, 0]).max() <= 1.0 and traj.h.min() >= -1e-3
    assert traj.status.count("optimal") == traj.steps
    _, cut = lmi_run(setting, "daqp", 0.01)
    assert abs(tracking_rms(cut) - tracking_rms(traj)) < 1e-3
    assert np.nanmax(np.abs(cut.u - traj.u)) < 1e-3


def test_clarabel_is_set_up_once_and_updated_in_place() -> None:
    backend = SdpBackend("clarabel", EXACT)
    flt = SafetyFilter(lmi.make_model(), backend, 0.01, max_refine_rounds=0)
    x, k, t, ur = sampled_states()[0]
    solve_step(flt, x, k, t, ur)
    solver = backend._clarabel
    assert isinstance(solver, clarabel.DefaultSolver) and solver.is_data_update_allowed()
    for x, k, t, ur in sampled_states()[1:6]:
        z, _ = solve_step(flt, x, k, t, ur)
        assert backend._clarabel is solver                 # updated, not rebuilt
        fresh = exact_filter(lmi.make_model(), 0.01, solver_options=EXACT)
        assert abs(solve_step(fresh, x, k, t, ur)[0][0] - z[0]) < 1e-12


def test_sdp_backend_errors() -> None:
    with pytest.raises(BackendError, match="cvxpy-scs"):
        SdpBackend("mosek")
    with pytest.raises(ProblemError):
        exact_filter(acc.make_model(acc.SCENARIOS["stopped_leader"].leader), 0.01)


def test_cvxpy_route_accepts_an_inaccurate_answer_that_keeps_every_lmi() -> None:
    """On the default §4.2 replay at dt = 1e-2 cvxpy + Clarabel reports "optimal_inaccurate"
    on one step (its answer keeps every LMI to ALMOST_TOL). Like Clarabel's own
    "AlmostSolved" on the native route, the step is accepted, not relaxed: every step is
    optimal and the closed loop equals the native route's to the solvers' accuracy (max |Δu|
    1.2e-6; relaxing that step instead would put it at 2.6e-2)."""
    trajs = {s: simulate(exact_filter(lmi.make_model(), 0.01, solver=s), lmi.X0,
                         lmi.HORIZON, lmi.reference().value)
             for s in ("clarabel", "cvxpy-clarabel")}
    for traj in trajs.values():
        assert traj.status.count("optimal") == traj.steps
    assert np.nanmax(np.abs(trajs["clarabel"].u - trajs["cvxpy-clarabel"].u)) < 1e-5
