"""The randomized campaigns as sweeps (configs/sweeps/acc_campaign.toml, lmi_campaign.toml).

Pass rule of every case (``pcbf_rt.sweep.execute.row_of``): no violation of the model's
declared limits (adaptive cruise: p ≤ d, 0 ≤ v ≤ v_max, |u| ≤ u_max; LMI example: |x1| ≤ 1,
|u| ≤ 1; each to ``limits.tol`` = 1e-9), no sample outside the safe set to
``filter.safe_tol`` = 1e-8 (h, every ρ and every λ_min(R_i) ≥ −1e-8, the final sample
included: the tolerance the guard leaves for DAQP's 1e-8 row accuracy), and every step
``optimal`` (no relaxed or hold step). The default suite runs the first 12 and 6 cases of
the two sweeps in this process; the long campaigns (2,000 adaptive-cruise cases, 1,500 LMI
cases) run on a two-worker LocalCluster under the ``long`` marker.
"""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from pathlib import Path

import pytest

from pcbf_rt.sweep import engine
from pcbf_rt.sweep.spec import load_sweep, parse_sweep

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ROOT / "configs" / "sweeps"


def _first(name: str, samples: int):
    return dataclasses.replace(load_sweep(SWEEPS / f"{name}.toml"), samples=samples)


def _assert_all_pass(result) -> None:
    bad = [{k: r.get(k) for k in ("case", "status", "error", "violations", "unsafe_steps",
                                  "unsafe_samples", "non_optimal", "min_h")}
           for r in result.rows if r["status"] != "pass"]
    assert not bad, bad


def test_the_first_adaptive_cruise_cases_pass_and_cover_every_leader_kind(tmp_path) -> None:
    plan = _first("acc_campaign", 12)
    result = engine.run_serial(plan, tmp_path / "out")
    assert len(result.rows) == 12
    _assert_all_pass(result)
    leaders = Counter(json.loads(r["signals.leader"])["kind"] for r in result.rows)
    assert set(leaders) == {"constant", "linear", "sinusoid", "piecewise_linear"}
    references = Counter(json.loads(r["signals.reference"])["kind"] for r in result.rows)
    assert set(references) == {"constant", "sinusoid", "piecewise_constant"}
    # one case in five starts on ρ1 = 0 (gap 0): rho1 at t = 0 is exactly 0 there
    assert any(r["vars.gap"] == 0.0 for r in result.rows)


def test_the_first_lmi_cases_pass(tmp_path) -> None:
    result = engine.run_serial(_first("lmi_campaign", 6), tmp_path / "out")
    _assert_all_pass(result)
    assert all(r["min_rho.R1"] >= -1e-8 for r in result.rows)


def test_guard_does_not_backtrack_for_a_solvers_row_accuracy(tmp_path) -> None:
    """ProxSuite on a case where ρ3 = v_max − v0 sits at 0 for seconds (v0 = 3.80 → 4).

    Each ProxSuite answer misses the ρ3 row by ≈ 1e-10 (within its 1e-9 tolerance), so ρ3
    drifts to −1e-12; a guard with an absolute tolerance of 1e-12 halved 11 k-steps (down to
    1/512), which shrank the barrier's k-terms too, and h0 fell to −0.031. The guard's
    tolerance includes the backend's row accuracy, so it does not backtrack for it: the case
    passes on ProxSuite, and its min h agrees with DAQP's (3.194e-3) to 1e-8, the solvers'
    accuracy.
    """
    data = {
        "base": "acc_sudden_stop",
        "grid": {"filter.backend": ["proxsuite", "daqp"]},
        "random": {"samples": 1, "scenario.dt": 0.01, "scenario.horizon": 8.92716089825404,
                   "model.mu": 0.34639636035655724, "model.gamma_h": 8.019521635002581,
                   "model.gamma_rho": 4.225927243985607,
                   "initial.x": [8.556735588355185, 1.1411900299667017],
                   "initial.k": [4.2714111030287185, 3.8032588398044815],
                   "signals.leader": {"kind": "sinusoid", "d0": 13.038925301687488,
                                      "speed": 0.5389105433406352,
                                      "omega": 1.9270754728075254,
                                      "amplitude": 0.06606740867991112 * 0.5389105433406352
                                      / 1.9270754728075254},
                   "signals.reference": {"kind": "piecewise_constant", "times": [0.0],
                                         "values": [2.23189375250034]}},
    }
    plan = parse_sweep(data, "regression.toml", SWEEPS)
    result = engine.run_serial(plan, tmp_path / "out")
    _assert_all_pass(result)
    h = {r["backend"]: r["min_h"] for r in result.rows}
    assert h["proxsuite"] == pytest.approx(h["daqp"], abs=1e-8)
    assert h["daqp"] == pytest.approx(3.194e-3, abs=1e-6)
    assert {r["backend"]: r["guard_backtracks"] for r in result.rows}["proxsuite"] == 0


@pytest.mark.long
def test_the_adaptive_cruise_campaign_of_2000_cases_passes_on_a_cluster(tmp_path) -> None:
    """≈ 3.5 minutes on two workers."""
    plan = _first("acc_campaign", 2000)
    result = engine.run_dask(plan, tmp_path / "out", workers=2)
    assert len(result.rows) == 2000 and result.lost == 0
    _assert_all_pass(result)
    leaders = Counter(json.loads(r["signals.leader"])["kind"] for r in result.rows)
    assert min(leaders.values()) > 400  # each of the four kinds in about a quarter


@pytest.mark.long
def test_the_lmi_campaign_of_1500_cases_passes_on_a_cluster(tmp_path) -> None:
    """≈ 3 minutes on two workers."""
    plan = _first("lmi_campaign", 1500)
    result = engine.run_dask(plan, tmp_path / "out", workers=2)
    assert len(result.rows) == 1500 and result.lost == 0
    _assert_all_pass(result)
