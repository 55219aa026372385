"""The high-order adaptive cruise (``hocbf_acc``, docs/hocbf.md): its chain rows, its three
shipped scenarios, both engines step for step, and a real ``pcbf-rt replay`` subprocess.

Safety tolerances: the filter guarantees each checked row's function stays ≥ −ε/γ (ε = 1e-7
with DAQP, docs/sampled.md), and the margins it carries between steps (≥ ε) keep the
computed values ≥ 0 in practice. The limits are asserted at −1e-9, fifty times tighter than
that guarantee and far above the rounding of positions of order 10 m (≈ 1e-15 per operation),
so a regression in the one-step check shows instead of hiding in the tolerance.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from pcbf_rt import ProblemError, SafetyFilter
from pcbf_rt.config import Scenario, load, parse
from pcbf_rt.errors import ConfigError
from pcbf_rt.models import hocbf
from pcbf_rt.models.builtin import MODELS
from pcbf_rt.stepper import Trajectory
from pcbf_rt.symbolic.degree import check_start
from pcbf_rt.symbolic.derive import derive

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {name: ROOT / "configs" / f"hocbf_{name}.toml"
           for name in ("constant_leader", "wavy_leader", "sudden_stop")}
SAFE_TOL = 1e-9
"""Tolerance on every safety limit (module doc)."""
DELTA = 0.5


@functools.cache
def _run(name: str) -> tuple[Scenario, Trajectory]:
    sc = load(CONFIGS[name])
    return sc, sc.run()


def _leader(sc: Scenario, traj: Trajectory) -> np.ndarray:
    return np.array([sc.signals["leader"].value(float(t)) for t in traj.t])


def test_the_model_is_registered_and_the_configs_name_it() -> None:
    assert MODELS["hocbf_acc"] is hocbf.SPEC
    for path in CONFIGS.values():
        sc = load(path)
        assert sc.model.name == "hocbf_acc"
        assert (sc.horizon, sc.dt, sc.x0, sc.k0) == (15.0, 0.01, (0.0, 0.0), (0.1,))
        assert sc.layout.piece_degrees == (2,)
        assert check_start(sc.problem, sc.x0, sc.k0) == {"stop": 2}


@pytest.mark.parametrize(("x", "k", "t"), [((0.3, 0.8), 1.2, 0.7), ((2.0, 1.4), 2.05, 3.1),
                                           ((-1.0, 0.0), 5.0, 9.0)])
def test_the_rows_are_the_hand_derived_chain(x: tuple[float, float], k: float, t: float) -> None:
    """The derived rows equal the chain of docs/hocbf.md written out by hand for this model:
    level 1  k̇ ≥ x2 − α1(h);  level 2  −u + α1'(h)·k̇ ≥ α1'(h)·x2 − γ·φ1;  ρ  −k̇ ≥ −ṗ_f − 2ρ,
    with h = k − x1, φ1 = −x2 + α1(h), α1(z) = √(2z + 0.01) − 0.1 and ρ = p_f − k − δ on the
    wavy leader. Agreement to 1e-12: the same arithmetic in another order (values ≤ 10)."""
    leader = hocbf.LEADERS["wavy"]
    m = hocbf.make_model(leader)
    rows = derive(m, ca.DM.eye(1)).rows_fn
    inp = np.r_[x, k, t, 0.01, 0.5, np.zeros(3), np.zeros(2)]  # x, k, t, dt, u_ref, s, z
    out = rows(inp)
    A, lo = np.asarray(out[0]), np.asarray(out[1]).ravel()
    h = k - x[0]
    root = math.sqrt(2.0 * h + 0.01)
    a1, da1 = root - 0.1, 1.0 / root
    phi1 = -x[1] + a1
    rho = leader.value(t) - k - DELTA
    np.testing.assert_allclose(A, [[0.0, -1.0, 0.0], [1.0, da1, -1.0]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(lo, [x[1] - a1, da1 * x[1] - 2.0 * phi1,
                                    -leader.rate(t) - 2.0 * rho], rtol=0, atol=1e-12)


def test_alpha1_is_continued_below_zero_with_its_slope_at_zero() -> None:
    """α1 is C¹ and increasing through 0 (slope a/(2ε) = 10 on both sides), so rows at a
    trial answer just outside the set stay finite (exact to rounding: 1e-12)."""
    z = ca.SX.sym("z")
    a1 = hocbf.alpha1(2.0, 0.1)(z)
    fn = ca.Function("a1", [z], [a1, ca.jacobian(a1, z)])
    for value, expect, slope in ((-1e-3, -1e-2, 10.0), (0.0, 0.0, 10.0),
                                 (0.6, 1.0, 1.0 / 1.1)):
        v, d = (float(o) for o in fn(value))
        assert v == pytest.approx(expect, abs=1e-12) and d == pytest.approx(slope, abs=1e-12)


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_every_step_is_optimal_and_every_limit_holds_at_every_sample(name: str) -> None:
    """Zero infeasible (relaxed, hold) or unsafe steps; p_f − x1 ≥ δ, h = k − x1 ≥ 0, ρ ≥ 0 and
    |u| ≤ 1 at every sample (SAFE_TOL, module doc)."""
    sc, traj = _run(name)
    assert set(traj.status[:-1]) == {"optimal"}
    assert bool(np.all(traj.safe[:-1]))
    gap = _leader(sc, traj) - traj.x[:, 0] - DELTA
    assert gap.min() >= -SAFE_TOL
    assert (traj.k[:, 0] - traj.x[:, 0]).min() >= -SAFE_TOL
    assert traj.rho.min() >= -SAFE_TOL
    assert np.nanmax(np.abs(traj.u)) <= 1.0 + 1e-12
    assert sc.violations(traj) == {"gap>=delta": 0, "h>=0": 0, "|u|<=umax": 0}


def test_behind_a_constant_leader_the_follower_settles_at_its_speed() -> None:
    """The follower rides φ1 = 0 behind a stop point that moves with the leader (ρ = 0): speed
    1 m/s and gap δ + h* with α1(h*) = 1, h* = ((1 + ε)² − ε²)/a = 0.6 m. The transient decays
    exponentially; 1e-4 m/s and 1e-3 m resolve 'settled' at t = 15 s."""
    _, traj = _run("constant_leader")
    assert traj.x[-1, 1] == pytest.approx(1.0, abs=1e-4)
    assert 16.0 - traj.x[-1, 0] == pytest.approx(DELTA + 0.6, abs=1e-3)
    assert traj.rho[-1, 0] == pytest.approx(0.0, abs=1e-6)


def test_behind_a_wavy_leader_the_follower_keeps_its_mean_speed() -> None:
    """Over the last period π s of p_f = 1 + t + 0.5 sin 2t the follower advances as far as
    the leader: mean speeds within 2e-3 m/s (the change of the gap over one settled period
    divided by π; measured 2.2e-4), both ≈ 1 m/s."""
    sc, traj = _run("wavy_leader")
    pf = _leader(sc, traj)
    last = int(np.searchsorted(traj.t, traj.t[-1] - math.pi))
    span = traj.t[-1] - traj.t[last]
    follower = (traj.x[-1, 0] - traj.x[last, 0]) / span
    assert follower == pytest.approx((pf[-1] - pf[last]) / span, abs=2e-3)
    assert follower == pytest.approx(1.0, abs=1e-2)


def test_in_the_sudden_stop_the_follower_stops_delta_behind_the_leader() -> None:
    """The leader stops at 6 m at t = 5 s; the follower stops at p_f − δ = 5.5 m without ever
    passing it: final position within 1e-6 m of 5.5 and speed within 1e-6 m/s of 0 (the
    approach is exponential; measured ≈ 2e-10 m left at t = 15 s)."""
    _, traj = _run("sudden_stop")
    assert traj.x[:, 0].max() <= 5.5 + SAFE_TOL
    assert traj.x[-1, 0] == pytest.approx(5.5, abs=1e-6)
    assert traj.x[-1, 1] == pytest.approx(0.0, abs=1e-6)


def _phi1(traj: Trajectory) -> np.ndarray:
    """φ1 = −x2 + α1(k − x1) at every sample (the example's a = 2, ε = 0.1)."""
    h = traj.k[:, 0] - traj.x[:, 0]
    return -traj.x[:, 1] + np.where(h >= 0, np.sqrt(2.0 * np.maximum(h, 0.0) + 0.01) - 0.1,
                                    10.0 * h)


def test_the_one_step_check_keeps_the_intermediate_level_at_samples() -> None:
    """Without the one-step check the continuous-time chain rows let φ1 dip below 0 by O(dt)
    on the wavy leader (measured −1.7e-3 at dt = 0.01; asserted below −1e-4); with it (the
    default) φ1 ≥ −1e-9 at every sample of all three scenarios (SAFE_TOL)."""
    raw = tomllib.loads(CONFIGS["wavy_leader"].read_text())
    raw["filter"]["sample_exact"] = False
    unchecked = parse(raw).run()
    assert set(unchecked.status[:-1]) == {"optimal"}
    assert _phi1(unchecked).min() < -1e-4
    for name in CONFIGS:
        assert _phi1(_run(name)[1]).min() >= -SAFE_TOL, name


def test_the_documented_example_code_runs_the_sudden_stop() -> None:
    """The Python block of docs/hocbf.md is the sudden-stop model written by hand: every step
    optimal and the same trajectory as the shipped model to 1e-9 (α1 written without its
    continuation below 0, which no sample reaches; measured 1e-13)."""
    text = (ROOT / "docs" / "hocbf.md").read_text(encoding="utf-8")
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    ns: dict[str, object] = {}
    exec(compile(code, "docs/hocbf.md", "exec"), ns)  # the documented code, as a user runs it
    traj = ns["traj"]
    assert isinstance(traj, Trajectory)
    assert set(traj.status[:-1]) == {"optimal"}
    _, ref = _run("sudden_stop")
    np.testing.assert_allclose(traj.x, ref.x, rtol=0, atol=1e-9)


def _same_records(a: object, b: object) -> None:
    for name in ("status", "qp_status", "h", "iterations", "solves", "guard_scale", "error",
                 "safe", "rounds"):
        assert getattr(a, name) == getattr(b, name), name
    for name in ("u", "kdot", "k", "k_next", "pieces", "rho"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_both_engines_give_the_same_records_under_the_feedback_reference(name: str) -> None:
    """Python and native engines step for step on the same states with u_ref = L·(v_ref − x2):
    equal records (the native step is bit-identical by construction, docs/design.md)."""
    sc = load(CONFIGS[name])
    ref = sc.reference()
    flts = [SafetyFilter(sc.problem, dt=sc.dt, engine=e) for e in ("python", "native")]
    assert flts[1].engine.startswith("native"), flts[1].engine
    x = np.array(sc.x0)
    for i in range(sc.steps):
        t = i * sc.dt
        ur = np.atleast_1d(ref(t, x))
        for flt in flts:
            flt(x, ur, t)
        _same_records(flts[0].last, flts[1].last)
        x = flts[0].predicted_state()


def _replay(path: Path, out: Path, engine: str, *extra: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PCBF_RT_ENGINE": engine}
    return subprocess.run([sys.executable, "-m", "pcbf_rt", "replay", str(path), "--out",
                           str(out), *extra], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=600)


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_the_cli_replays_the_sudden_stop_on_both_engines(tmp_path: Path) -> None:
    """``pcbf-rt replay`` as a subprocess, once per engine: exit 0, every step optimal, no
    violation, and the same trajectory CSV from both engines; the gap p_f − x1 ≥ δ in the
    CSV itself (SAFE_TOL)."""
    folder = {}
    for engine, extra in (("native", ()), ("python", ("--no-plot",))):
        out = tmp_path / engine
        run = _replay(CONFIGS["sudden_stop"], out, engine, *extra)
        assert run.returncode == 0, run.stderr
        folder[engine] = out / "hocbf_sudden_stop"
        summary = json.loads((folder[engine] / "summary.json").read_text())
        assert summary["engine"].startswith(engine), summary["engine"]
        assert summary["status_counts"] == {"optimal": 1500}
        assert summary["violations"] == {"gap>=delta": 0, "h>=0": 0, "|u|<=umax": 0}
        assert summary["unsafe_steps"] == 0 and summary["min_h"] >= -SAFE_TOL
        assert summary["final"]["state"]["x1"] == pytest.approx(5.5, abs=1e-6)
    assert (folder["native"] / "timeseries.png").stat().st_size > 10_000
    rows = {e: _csv(f / "trajectory.csv") for e, f in folder.items()}
    drop = ("solve_us",)  # timing, different by nature
    assert [{c: v for c, v in r.items() if c not in drop} for r in rows["native"]] == \
        [{c: v for c, v in r.items() if c not in drop} for r in rows["python"]]
    gaps = [float(r["p_f"]) - float(r["x1"]) - DELTA for r in rows["python"]]
    assert len(gaps) == 1501 and min(gaps) >= -SAFE_TOL


def _config(name: str, **changes: object) -> dict:
    raw = tomllib.loads(CONFIGS[name].read_text())
    for path, value in changes.items():
        table, key = path.split("__")
        raw[table][key] = value
    return raw


def test_configs_outside_the_theory_are_refused_naming_the_key() -> None:
    with pytest.raises(ConfigError, match=r"signals\.leader.*moves backwards"):
        parse(_config("constant_leader", signals__leader={"kind": "linear", "start": 1.0,
                                                          "speed": -0.1}))
    with pytest.raises(ConfigError, match=r"initial\.k = \[0\.6\]: start outside the safe "
                                          r"set: behind_leader"):
        parse(_config("constant_leader", initial__k=[0.6]))
    with pytest.raises(ConfigError, match=r"start outside the safe set: h = -0\.1 < 0 "
                                          r"\(piece stop\)"):
        parse(_config("constant_leader", initial__x=[0.2, 0.0]))
    with pytest.raises(ConfigError, match=r"model\.eps = 0\.0: must be > 0"):
        parse(_config("constant_leader", model__eps=0.0))


def test_make_model_names_a_bad_argument() -> None:
    with pytest.raises(ProblemError, match=r"hocbf_acc: eps must be finite and > 0, got 0"):
        hocbf.make_model(hocbf.LEADERS["constant"], eps=0.0)
    with pytest.raises(ProblemError, match=r"hocbf_acc: delta must be finite and ≥ 0"):
        hocbf.make_model(hocbf.LEADERS["constant"], delta=-1.0)
