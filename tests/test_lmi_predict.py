"""The predicted cut of 2×2 LMIs (``LmiRows(predict=True)``, the default; docs/lmi.md §2).

Each step a 2×2 LMI's null direction extrapolated from the last two steps' answers replaces
its nearest kept cut. Any direction gives a cut the exact LMI implies, so the prediction must
leave the exact condition and its tolerance as they were and only save re-solves.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from lmi_rows import DataLmi, block_of, rows_after, write_data

from pcbf_rt import SafetyFilter
from pcbf_rt.constraints.lmi import LmiRows
from pcbf_rt.constraints.lmi_small import proj2
from pcbf_rt.models import lmi


def _block(R: np.ndarray, dR: np.ndarray, gamma: float = 1.0, kdots=(), **kwargs) -> LmiRows:
    """A block of one fixed 2×2 LMI, bound and filled (then one refine per k̇)."""
    data = [DataLmi("F", R, dR)]
    block = block_of(data, **kwargs)
    rows_after(block, data, gamma, list(kdots))
    block._data_of_test = (data, gamma)  # type: ignore[attr-defined]
    return block


def _fill(block: LmiRows) -> None:
    data, gamma = block._data_of_test  # type: ignore[attr-defined]
    write_data(block, data, gamma)
    block.fill()


def _lmi_replay(predict: bool, ref, dt: float = 0.005) -> tuple[SafetyFilter, list]:
    flt = SafetyFilter(lmi.make_model(predict=predict), dt=dt)
    x, recs = np.zeros(2), []
    for i in range(round(lmi.HORIZON / dt)):
        flt(x, [ref(i * dt)], i * dt)
        recs.append(flt.last)
        x = flt.predicted_state()
    return flt, recs


def _lmi_block(flt: SafetyFilter) -> LmiRows:
    return next(b for b in flt.blocks if isinstance(b, LmiRows))


def _pq(theta: float) -> tuple[float, float]:
    """(p, q) of ζ = (−sin θ, cos θ), as proj2 reports λ_min's eigenvector."""
    c, s = math.cos(theta), math.sin(theta)
    return 0.5 - s * s, s * c


def _keep(block: LmiRows, thetas: list[float]) -> None:
    """Give the block's LMI kept cuts along (−sin θ, cos θ) in its first slots."""
    s = block._states[0]
    for j, th in enumerate(thetas):
        c, sn = math.cos(th), math.sin(th)
        block._Z[s.first_slot + j, :4] = (sn * sn, -sn * c, -sn * c, c * c)
        block._pen[s.first_slot + j] = 0.0
    s.filled = len(thetas)
    s.slot_pq = [_pq(th) for th in thetas]


@pytest.mark.parametrize(("theta0", "theta1"), [(0.1, 0.13), (1.5, 1.62), (-0.7, -0.9),
                                                (3.1, 3.2)])
def test_prediction_advances_the_null_direction_by_its_last_step(theta0: float,
                                                                 theta1: float) -> None:
    """From directions at angles θ0, θ1 the predicted cut's direction is at 2θ1 − θ0 (as a
    projector: rounding of a few operations on unit numbers, 1e-14), written over the LMI's
    one kept cut (a second slot stays free)."""
    block = _block(np.eye(2), np.zeros((1, 2, 2)), n_refine=2, predict=True)
    _keep(block, [theta1 + 1.0])
    s = block._states[0]
    s.prev_pq, s.final_pq = _pq(theta0), _pq(theta1)
    block._predict()
    got = block._Z[s.first_slot, :4]
    c, sn = math.cos(2 * theta1 - theta0), math.sin(2 * theta1 - theta0)
    assert np.allclose(got, (sn * sn, -sn * c, -sn * c, c * c), rtol=0, atol=1e-14)
    assert s.filled == 1 and s.pred_slot == 0 and block._pen[s.first_slot + 1] == -np.inf


def test_no_prediction_for_an_lmi_refinement_never_cut() -> None:
    """An LMI without a kept cut gets no predicted cut (and no row to re-evaluate): its
    slots stay free (−∞), though its direction history is kept for when it needs one."""
    block = _block(np.eye(2), np.zeros((1, 2, 2)), n_refine=2, predict=True)
    s = block._states[0]
    s.prev_pq, s.final_pq = _pq(0.1), _pq(0.13)
    before = block._Z.copy()
    block._predict()
    assert np.array_equal(block._Z, before) and s.filled == 0 and s.pred_slot == -1
    assert s.prev_pq == _pq(0.13)
    assert np.all(block._pen[s.first_slot:s.first_slot + 2] == -np.inf)


def test_prediction_replaces_the_kept_cut_nearest_to_it() -> None:
    """A predicted direction almost parallel to a kept cut would make a nearly duplicate row
    (DAQP can cycle on them, exit −2): it replaces the kept cut nearest to it,
    by (ζ_jᵀζ)², and leaves the others."""
    block = _block(np.eye(2), np.zeros((1, 2, 2)), n_refine=3, predict=True)
    s = block._states[0]
    _keep(block, [0.0, 0.8, 2.0])  # directions of three kept cuts
    before = block._Z[s.first_slot:s.first_slot + 3, :4].copy()
    s.prev_pq, s.final_pq = _pq(0.7), _pq(0.75)  # predicts 0.8 + … ≈ 0.80: nearest is slot 1
    block._predict()
    after = block._Z[s.first_slot:s.first_slot + 3, :4]
    assert np.array_equal(after[[0, 2]], before[[0, 2]])
    c, sn = math.cos(0.8), math.sin(0.8)
    assert np.allclose(after[1], (sn * sn, -sn * c, -sn * c, c * c), rtol=0, atol=1e-14)


def test_first_prediction_repeats_the_last_direction_and_reset_forgets_it() -> None:
    """After one step (no second point to extrapolate from) the predicted cut is the last
    answer's null direction; reset() forgets the directions and frees the slots (−∞)."""
    G = np.array([[1.0, 0.3], [0.3, 0.5]])
    block = _block(G, np.array([[[0.0, 1.0], [1.0, 0.0]], np.eye(2)]), 2.0,
                   [np.array([-3.0, 0.5])], n_refine=2, predict=True)
    s = block._states[0]
    assert s.final_pq is not None
    M = 2.0 * G + (-3.0) * np.array([[0.0, 1.0], [1.0, 0.0]]) + 0.5 * np.eye(2)
    _, _, p, q = proj2(M[0, 0], M[0, 1], M[1, 1])
    n_kept = s.filled
    _fill(block)
    Z = block._Z[s.first_slot:s.first_slot + max(n_kept, 1), :4]
    hit = np.isclose(Z, (0.5 - p, -q, -q, 0.5 + p), rtol=0, atol=1e-15).all(axis=1)
    assert hit.any() and np.all(np.isfinite(block.lo[s.first_slot:s.first_slot + s.filled]))
    block.reset()
    _fill(block)
    assert s.final_pq is None and s.filled == 0
    assert np.all(block.lo[s.first_slot:s.first_slot + 2] == -np.inf)


def test_prediction_halves_the_solves_of_the_4_2_replay_with_the_same_exact_condition() -> None:
    """On the §4.2 replay (500 steps) the predicted cut removes most re-solves (about 1.05
    solves per step against 2.04 without, docs/lmi.md §2; asserted: ≤ 1.2 against ≥ 1.8)
    while every answer kept still satisfies the exact LMI condition λ_min(Ṙ + γ_R R) ≥ −tol,
    every step optimal, and DAQP never restarts cold."""
    solves = {}
    for predict in (True, False):
        flt, recs = _lmi_replay(predict, lmi.reference().value)
        assert _lmi_block(flt).predict is predict
        names = flt.report_names
        lam_cols = [names.index(f"{c}.lambda_min_exact") for c in ("R1", "R2", "R3")]
        for rec in recs:
            assert rec.status.value == "optimal"
            assert min(rec.reports[lam_cols]) >= -_lmi_block(flt).tol
        assert flt.backend.cold_retries == 0
        solves[predict] = float(np.mean([r.solves for r in recs]))
    assert solves[True] <= 1.2 and solves[False] >= 1.8, solves


def _fixed_block(theta: float, n_refine: int = 3) -> LmiRows:
    """A predicting block with R = I and ∂R/∂k = D, D's eigenvalue −1 along (−sin θ, cos θ)."""
    c, s = math.cos(theta), math.sin(theta)
    zeta, xi = np.array([-s, c]), np.array([c, s])
    D = np.outer(xi, xi) - np.outer(zeta, zeta)
    return _block(np.eye(2), D[None], n_refine=n_refine, predict=True)


def test_refinement_cut_almost_parallel_to_the_predicted_cut_overwrites_it() -> None:
    """A refinement cut within 1e-3 rad (MERGE_COS) of the step's predicted cut takes the
    predicted cut's slot instead of a row next to it (DAQP can cycle, exit −2, on such pairs,
    docs/lmi.md §2); a cut far from it takes a free slot as usual."""
    from pcbf_rt.constraints.lmi import MERGE_COS

    assert math.isclose(math.acos(MERGE_COS), 1e-3, rel_tol=1e-9)
    theta = 0.4
    block = _fixed_block(theta)
    _keep(block, [theta + 1.5])  # the prediction goes over it
    s = block._states[0]
    s.prev_pq = s.final_pq = _pq(theta + 2.5e-5)  # e's angle 5e-5 from the answer's
    block._predict()
    assert s.filled == 1 and s.pred_slot == 0
    # M = I + 2D: λ_min = −1 along (−sin θ, cos θ)
    assert block.refine(np.array([2.0]))
    assert s.filled == 1 and s.pred_slot == -1 and s.used == 1
    c, sn = math.cos(theta), math.sin(theta)
    assert np.allclose(block._Z[s.first_slot, :4], (sn * sn, -sn * c, -sn * c, c * c),
                       rtol=0, atol=1e-14)
    assert block._pen[s.first_slot + 1] == -np.inf  # the free slot stayed free
    # the same answer against a prediction 0.01 rad away: a cut of its own
    far = _fixed_block(theta)
    _keep(far, [theta + 1.5])
    sf = far._states[0]
    sf.prev_pq = sf.final_pq = _pq(theta + 0.005)
    far._predict()
    assert far.refine(np.array([2.0]))
    assert sf.filled == 2 and sf.pred_slot == 0
    assert sf.slot_pq[1] == pytest.approx(_pq(theta), abs=1e-14)


def test_prediction_is_skipped_where_two_kept_cuts_already_surround_it() -> None:
    """Two kept cuts within 1e-3 rad of the predicted direction: it replaces neither (it
    would land a few 1e-5 rad from the other one, a pair DAQP can cycle on; docs/lmi.md §2);
    the kept cuts stand in for it and the step has no predicted slot."""
    block = _fixed_block(0.0, n_refine=3)
    s = block._states[0]
    _keep(block, [0.3 + 1.5e-5, 0.3 - 2e-5, 1.2])
    before = block._Z.copy()
    s.prev_pq = s.final_pq = _pq(0.3)
    block._predict()
    assert np.array_equal(block._Z, before) and s.pred_slot == -1


def test_a_reference_that_pairs_nearly_parallel_cuts_solves_every_step() -> None:
    """A randomized LMI case (one tone, offset −1.99) whose kept cuts end 5e-5 rad apart
    after the prediction near t = 2.47 s: without the two rules above DAQP cycles (exit −2)
    on two steps there and the slack relaxation answers them (docs/lmi.md §2). With them
    every step is optimal, the exact condition holds to tol at every kept answer, and DAQP
    never restarts cold."""
    from pcbf_rt.signals import SinusoidSum

    ref = SinusoidSum(-1.9907958030734147, (0.4576726188917346,), (5.534008131313392,),
                      (2.926361629987484,))
    flt, recs = _lmi_replay(True, ref.value)
    tol = _lmi_block(flt).tol
    lam_cols = [flt.report_names.index(f"{c}.lambda_min_exact") for c in ("R1", "R2", "R3")]
    for i, rec in enumerate(recs):
        assert rec.status.value == "optimal", (i, rec)
        assert min(rec.reports[lam_cols]) >= -tol
    assert flt.backend.cold_retries == 0


def test_no_prediction_for_an_lmi_not_binding_at_the_last_answer() -> None:
    """λ_min(Ṙ + γ_R R) at the last answer above PREDICT_SLACK·tol (1e-3 at the default tol):
    the LMI's condition did not bind, so its null direction bounds nothing and the kept cuts
    stay as they are; at 0 (binding) the same state gets its predicted cut."""
    from pcbf_rt.constraints.lmi import PREDICT_SLACK

    for lam, predicted in ((2.0 * PREDICT_SLACK * 1e-6, False), (0.0, True)):
        block = _block(np.eye(2), np.zeros((1, 2, 2)), n_refine=2, tol=1e-6, predict=True)
        _keep(block, [1.0])
        s = block._states[0]
        s.prev_pq, s.final_pq, s.final_lam = _pq(0.1), _pq(0.13), lam
        before = block._Z.copy()
        block._predict()
        assert (not np.array_equal(block._Z, before)) is predicted
        assert (s.pred_slot == 0) is predicted


def test_a_new_cut_over_the_predicted_slot_ends_the_prediction_of_the_step() -> None:
    """Every slot full and the predicted cut the slackest at the answer: the new refinement cut
    (far from the prediction) replaces it through the usual slackest-slot rule, the step has
    no predicted slot any more (a later near cut must not overwrite the refinement cut), and
    ``slot_pq`` holds the new direction."""
    theta = 0.4
    block = _fixed_block(theta, n_refine=2)
    xi_dir = theta - math.pi / 2  # ζ along ξ = (cos θ, sin θ): ζᵀMζ = 3, the slackest
    _keep(block, [theta + 0.3, xi_dir + 0.2])
    s = block._states[0]
    s.prev_pq = s.final_pq = _pq(xi_dir)
    block._predict()
    assert s.pred_slot == 1 and s.slot_pq[1] == pytest.approx(_pq(xi_dir), abs=1e-15)
    assert block.refine(np.array([2.0]))  # M = I + 2D: λ_min = −1 along (−sin θ, cos θ)
    assert s.pred_slot == -1 and s.filled == 2
    assert s.slot_pq[1] == pytest.approx(_pq(theta), abs=1e-14)
    c, sn = math.cos(theta), math.sin(theta)
    assert np.allclose(block._Z[s.first_slot + 1, :4], (sn * sn, -sn * c, -sn * c, c * c),
                       rtol=0, atol=1e-14)


def test_refine_uses_proj2_of_the_rate_matrix() -> None:
    """refine's λ_min and λ_min's eigen-projector of M = Ṙ(k̇) + γ_R R (the report's
    lambda_min_exact and the prediction's input) are proj2 of the same M, including M a
    multiple of I (rad = 0)."""
    rng = np.random.default_rng(3)
    cases = [rng.normal(size=(2, 2)) for _ in range(50)] + [np.zeros((2, 2))]
    for D in cases:
        D = D + D.T
        block = _block(np.eye(2), D[None], n_refine=2, predict=True)
        s = block._states[0]
        block.refine(np.array([float(rng.normal())]))
        m = block._Mv.tolist()
        lam, _, p, q = proj2(m[0], m[1], m[3])
        assert s.lam_at[1] == lam and s.final_pq == (p, q) and s.final_lam == lam
