"""The benchmark harness runs on a tiny case and writes well-formed output (no timing asserts).

Also: every hand-written floor solves the same QPs as the library (same u along whole
replays), the benchmark's models are the shipped examples', and cbfpy's filter agrees with the
library on the point-robot demo.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt.bench import measure, methods, scenarios, stats
from pcbf_rt.filter import SafetyFilter
from pcbf_rt.native import codegen

ROOT = Path(__file__).resolve().parents[1]
FIELDS = {"scenario": str, "method": str, "n": int, "p50_us": float, "p90_us": float,
          "p99_us": float, "p999_us": float, "max_us": float, "mean_us": float}


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    out = subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out


def _check_document(doc: dict, expected: set[tuple[str, str]]) -> None:
    assert doc["schema"] == "pcbf_rt.bench/1"
    m = doc["machine"]
    assert isinstance(m["cpu_model"], str) and m["cores"] >= 1
    assert m["python"].count(".") == 2 and "numpy" in m["blas"]
    for pkg in ("numpy", "daqp", "osqp", "proxsuite", "piqp", "qpsolvers"):
        assert m["versions"][pkg], pkg
    assert {(r["scenario"], r["method"]) for r in doc["results"]} == expected
    for r in doc["results"]:
        for key, kind in FIELDS.items():
            assert isinstance(r[key], kind), (key, r[key])
        assert r["n"] > 0
        assert r["p50_us"] <= r["p90_us"] <= r["p99_us"] <= r["p999_us"] <= r["max_us"]
        assert 0.0 <= r["miss_1khz"] <= r["miss_10khz"] <= 1.0
        assert r["failures"] == 0
    assert doc["targets"] and all(t["limit"] >= 0 for t in doc["targets"])
    assert isinstance(doc["code"]["consistent"], bool) and doc["code"]["source_digests"]


def _check_markdown(text: str, expected: set[tuple[str, str]]) -> None:
    head = "| method | n | p50 µs | p90 µs | p99 µs | p99.9 µs | max µs | mean µs |"
    for sc, method in expected:
        section = text.split(f"\n## {sc}\n", 1)[1].split("\n## ", 1)[0]
        lines = section.splitlines()
        header = next(ln for ln in lines if ln.startswith(head))
        row = next(ln for ln in lines if ln.startswith(f"| `{method}` |"))
        assert row.count("|") == header.count("|")


def test_cli_tiny_run_writes_json_and_markdown(tmp_path: Path) -> None:
    js, md = tmp_path / "r.json", tmp_path / "r.md"
    run = _run([sys.executable, "-m", "pcbf_rt", "bench", "--quick", "--scenario",
                "acc_sudden_stop", "lmi_double_integrator", "leash", "--method", "pcbf_rt:daqp",
                "pcbf_rt:native", "floor:daqp", "qpsolvers:daqp", "--alloc", "--alloc-calls",
                "1500", "--compile", "--json", str(js), "--markdown", str(md)], tmp_path)
    expected = {(sc, m) for sc in ("acc_sudden_stop", "lmi_double_integrator")
                for m in ("pcbf_rt:daqp", "pcbf_rt:native", "floor:daqp", "qpsolvers:daqp")}
    expected |= {("leash", m) for m in ("pcbf_rt:daqp", "pcbf_rt:native", "floor:daqp")}
    doc = json.loads(js.read_text())
    _check_document(doc, expected)
    assert doc["config"]["quick"] is True
    assert {(a["scenario"], a["method"]) for a in doc["alloc"]} == {
        (sc, m) for sc in ("acc_sinusoid_ramp_leader", "lmi_double_integrator")
        for m in ("pcbf_rt:native", "pcbf_rt:daqp")}
    for a in doc["alloc"]:
        assert a["calls"] == 1500 and isinstance(a["growth_bytes"], int)
    # the native method's C-timed step, DAQP alone and the gap table per scenario
    native = [r for r in doc["results"] if r["method"] == "pcbf_rt:native"]
    assert all(0 < r["c_step_p50_us"] <= r["c_step_p99_us"] for r in native)
    assert all(r["max_abs_du_ref"] == 0.0 for r in native)
    assert {d["scenario"] for d in doc["daqp_alone"]} == {r["scenario"] for r in native}
    assert all(d["max_abs_dz"] == 0.0 and d["p50_us"] > 0 for d in doc["daqp_alone"])
    assert {g["scenario"] for g in doc["gap"]} == {r["scenario"] for r in native}
    kinds = {t["target"] for t in doc["targets"]}
    assert {"native_vs_floor", "tail", "compile_first", "compile_cached", "alloc_growth"} <= kinds
    comp = doc["compile"]
    assert comp["runtime_compiled"] is True and comp["cache_entries_at_start"] == 0
    assert comp["call_builtin_s"] > 0.0  # built in the cold phase, not in a model's filter
    assert (comp["call_builtin_error"] is None) == (codegen.pycall_source() is not None)
    assert [(m["first_compiled"], m["cached_compiled"]) for m in comp["models"]] == \
        [(True, False)]
    text = md.read_text()
    _check_markdown(text, expected)
    assert "truncated to 300 steps" in text and "at least 0 calls" not in text
    assert "## Compile time of the native engine" in text and "DAQP alone" in text
    # stdout: a short table (a line per scenario and per method, the files written)
    lines = run.stdout.strip().splitlines()
    assert len(lines) <= 3 + len(expected) + 3, run.stdout
    assert "p50/floor" in run.stdout and "| method |" not in run.stdout


def test_script_tiny_run_writes_results_folder_with_scaling(tmp_path: Path) -> None:
    """The plain script; a repeated --method adds to the list (as --method a b does)."""
    out = tmp_path / "results"
    run = _run([sys.executable, str(ROOT / "benchmarks" / "bench.py"), "--quick", "--scenario",
                "acc_stopped_leader", "--method", "pcbf_rt:daqp", "--method", "floor:daqp",
                "--scaling",
                "--out", str(out)], tmp_path)
    files = sorted(p.name for p in out.iterdir())
    assert len(files) == 4, files
    stem = next(f for f in files if f.endswith(".json")).removesuffix(".json")
    assert stem.endswith("-quick")
    assert {f"{stem}.json", f"{stem}.md", f"{stem}-latency.png", f"{stem}-scaling.png"} \
        == set(files)
    doc = json.loads((out / f"{stem}.json").read_text())
    _check_document(doc, {("acc_stopped_leader", "pcbf_rt:daqp"),
                          ("acc_stopped_leader", "floor:daqp")})
    axes = {r["axis"] for r in doc["scaling"]}
    assert axes == {"pieces", "params", "lmi"}
    assert {r["backend"] for r in doc["scaling"]} == {"native", "daqp", "proxsuite", "piqp",
                                                       "osqp"}
    assert set(doc["marginal"]["per_backend"]) >= {"native", "daqp"}
    assert set(doc["crossover"]["p50_us"]) == axes
    assert "## Scaling" in (out / f"{stem}.md").read_text()
    assert "scaling:" in run.stdout and "## Scaling" not in run.stdout


def test_without_output_options_the_results_go_to_the_default_folder(tmp_path: Path) -> None:
    run = _run([sys.executable, "-m", "pcbf_rt", "bench", "--quick", "--scenario", "leash",
                "--method", "floor:daqp"], tmp_path)
    written = sorted((tmp_path / "bench-results").iterdir())
    assert [p.suffix for p in written] == [".json", ".md"], written
    assert all(f"wrote {p.relative_to(tmp_path)}" in run.stdout for p in written)


def test_bad_names_are_usage_errors(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "pcbf_rt", "bench", "--method", "nope"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "allowed:" in out.stderr


def _replay(name: str, sc: scenarios.BenchScenario, inner: np.ndarray | None = None
            ) -> np.ndarray:
    m = methods.make(name, sc)
    lat, u = np.zeros(sc.steps, dtype=np.int64), np.zeros((sc.steps, sc.n_u))
    assert measure.replay(m, sc, sc.references(), sc.steps, lat, u, sc.inputs(), inner) \
        == (0, 0)
    return u


AGREE_STEPS = {"lmi_two_tone": 375}
"""Replays whose closed loop amplifies rounding: the floor's u agree to 1e-9 over these first
steps (measured ≤ 1.5e-14), then the loop grows the rounding difference about 2.5-fold per
step for some 20 steps (u_ref far outside |u| ≤ 1 drives the LMI's refinement along a
boundary); both stay within 1e-3 of each other (measured 2.6e-4) to the end."""


@pytest.mark.parametrize(("name", "variant"), [*((n, "") for n in scenarios.SCENARIO_NAMES),
                                               ("lmi_double_integrator", ":nopredict"),
                                               ("lmi_double_integrator", ":norefine")])
def test_floor_solves_the_same_qp_as_the_library(name: str, variant: str) -> None:
    """floor:daqp and pcbf_rt:daqp (each also without the LMI's predicted cut, and without its
    refinement) give the same u at every step of a whole replay, 1e-9 (measured: 0 on the
    adaptive cruise, ≤ 1.1e-13 on the LMI example, ≤ 5e-14 on the others: the same QPs,
    rounding of rows computed in a different order); the LMI variants are different algorithms
    (their u differ from the default's by more than 1e-9 somewhere). pcbf_rt:native gives the
    Python engine's u bit for bit, so it agrees with the floor to the same 1e-9, and it reports
    its step's own time from C. Where the closed loop amplifies rounding, the 1e-9 holds over
    the first :data:`AGREE_STEPS` steps."""
    sc = scenarios.all_scenarios()[name]
    lib, floor = _replay(f"pcbf_rt:daqp{variant}", sc), _replay(f"floor:daqp{variant}", sc)
    agree = AGREE_STEPS.get(name, sc.steps)
    assert np.max(np.abs(lib[:agree] - floor[:agree])) <= 1e-9
    assert np.max(np.abs(lib - floor)) <= (1e-9 if agree == sc.steps else 1e-3)
    if variant:
        assert np.max(np.abs(_replay("pcbf_rt:daqp", sc) - lib)) > 1e-9
    inner = np.zeros((sc.steps, 2))
    native = _replay(f"pcbf_rt:native{variant}", sc, inner)
    assert np.array_equal(native, lib)  # so native agrees with the floor as lib does
    assert np.all(inner[:, 0] > 0) and np.all(inner[:, 1] > 0)  # C step, its solve loop [ns]


@pytest.mark.parametrize("name", ["leash", "unicycle"])
def test_floor_cuts_overshoot_exactly_where_the_library_does(name: str) -> None:
    """A floor's checked rows are affine in z exactly where the library's RowSpec says so."""
    from pcbf_rt.bench.hand_base import SampleExactFloor

    sc = scenarios.all_scenarios()[name]
    floor = methods.make("floor:daqp", sc).step
    assert isinstance(floor, SampleExactFloor)
    flt = methods.library_filter(sc, "daqp", "python")
    assert floor.affine == [r.affine for r in flt.layout.rows if r.checked]


def test_a_cut_of_an_affine_row_aims_at_eps_and_others_past_it() -> None:
    """lo of the cut = a·z − D + ε, plus OVERSHOOT·max(−D, 0) only where D is not affine."""
    from pcbf_rt.bench.hand_base import EPS_D, SampleExactFloor, pool_size
    from pcbf_rt.sampled import OVERSHOOT

    for affine, extra in ((True, 0.0), (False, OVERSHOOT * 2.0)):
        n = 1 + pool_size(1)
        A, lo, hi = np.zeros((n, 2)), np.full(n, -np.inf), np.full(n, np.inf)
        A[0, 0], lo[0] = 1.0, -1.0
        floor = SampleExactFloor([], [0], np.eye(2), np.zeros(2), A, lo, hi, affine=[affine])
        floor._write(0, -2.0, [1.0, 3.0], [0.5, 0.5])
        assert lo[1] == pytest.approx(2.0 + 2.0 + EPS_D + extra, abs=1e-15)
        assert list(A[1]) == [1.0, 3.0] and lo[0] == -np.inf
    with pytest.raises(ValueError, match="one flag per checked row"):
        SampleExactFloor([], [0], np.eye(2), np.zeros(2), A, lo, hi, affine=[True, False])


def test_daqp_alone_replays_the_native_engines_qps() -> None:
    """The recorded QPs are the native engine's (same u), and the timed re-solves reproduce
    every recorded solution exactly (a warm sequence repeated in the same order)."""
    from pcbf_rt.bench import daqp_alone

    sc = scenarios.all_scenarios()["unicycle"]
    steps = 400
    m = methods.make("pcbf_rt:native", sc)
    lat, u = np.zeros(steps, dtype=np.int64), np.zeros((steps, sc.n_u))
    measure.replay(m, sc, None, steps, lat, u)
    rec = daqp_alone.measure_scenario(sc, None, None, steps, u, 0, 0.0)
    assert rec["max_abs_du_native"] == 0.0 and rec["max_abs_dz"] == 0.0
    assert rec["solves"] >= steps and rec["passes"] == 1
    assert len(rec["per_step_ns"]) == steps and min(rec["per_step_ns"]) > 0
    assert len(rec["per_solve_ns"]) == rec["solves"]


def test_targets_are_ratios_with_met_and_missed_by() -> None:
    from pcbf_rt.bench import targets

    def rec(method: str, p50: float, p99: float, per: list[float]) -> dict:
        return {"scenario": "s", "method": method, "p50_us": p50, "p99_us": p99,
                "p50_us_per_repeat": per, "p99_us_per_repeat": [p99] * len(per)}

    doc = {"results": [rec("pcbf_rt:native", 2.0, 8.0, [2.0, 2.5]),
                       rec("floor:daqp", 10.0, 20.0, [10.0, 10.0]),
                       rec("cvxpy:OSQP", 600.0, 900.0, [600.0, 600.0])],
           "marginal": {"per_backend": {"native": {"average": 0.5, "sizes": [1, 256],
                                                   "largest": 256}}},
           "compile": {"models": [{"model": "m", "first_constructor_s": 1.5,
                                   "first_native_s": 1.0, "cached_constructor_s": None,
                                   "cached_native_s": None, "error": "cc timed out"}]}}
    by = {(t["target"], t["scenario"]): t for t in targets.evaluate(doc)}
    floor = by[("native_vs_floor", "s")]
    assert floor["met"] and floor["value"] == pytest.approx(0.2)
    assert floor["per_repeat"] == pytest.approx([0.2, 0.25]) and floor["margin_factor"] == 2.0
    cvx = by[("cvxpy_vs_native", "s")]
    assert not cvx["met"] and cvx["missed_by_factor"] == pytest.approx(400 / 300)
    assert not by[("tail", "s")]["met"] and by[("tail", "s")]["value"] == 4.0
    assert by[("marginal_per_piece", "synthetic pieces")]["missed_by_factor"] == 2.5
    assert by[("compile_first", "m")]["met"] and by[("compile_cached", "m")]["met"] is None


def test_marginal_cost_per_piece_is_the_p50_growth_per_piece() -> None:
    from pcbf_rt.bench import scaling

    recs = [{"axis": "pieces", "size": n, "backend": "native", "p50_us": 10.0 + 0.1 * n,
             "c_step_p50_us": 2.0 + 0.05 * n} for n in (1, 16, 256)]
    m = scaling.marginal(recs)["per_backend"]["native"]
    assert m["average"] == pytest.approx(0.1) and m["fit"] == pytest.approx(0.1)
    assert m["last"] == pytest.approx(0.1) and m["c_step_average"] == pytest.approx(0.05)
    assert m["largest"] == 256


def test_scaling_sizes_option_names_axes_and_sizes() -> None:
    from pcbf_rt.bench import cli

    assert cli._sizes(["pieces=256,1,16", "lmi=2"]) == {"pieces": [1, 16, 256], "lmi": [2]}
    with pytest.raises(ValueError, match="unknown axis"):
        cli._sizes(["rows=1"])
    with pytest.raises(ValueError, match="positive"):
        cli._sizes(["params=0,2"])


def test_fixed_rate_loop_writes_its_results(tmp_path: Path) -> None:
    """A short run of benchmarks/fixed_rate.py (no load process): both engines, the files."""
    _run([sys.executable, str(ROOT / "benchmarks" / "fixed_rate.py"), "--seconds", "0.2",
          "--chunk", "0.1", "--loops", "acc", "--no-load", "--cpu", "0", "--out",
          str(tmp_path)], tmp_path)
    (js,) = tmp_path.glob("*-fixed-rate.json")  # <date>-<machine>-fixed-rate
    doc = json.loads(js.read_text())
    assert {r["engine"] for r in doc["records"]} == {"native", "python"}
    for r in doc["records"]:
        assert r["slots"] >= 200 and r["calls"] + r["overruns"] == r["slots"]
        assert 0 <= r["deadline_misses"] <= r["calls"] and r["call_p50_us"] > 0
    assert doc["machine"]["cores"] >= 1 and doc["machine"]["versions"]["daqp"]
    assert "| acc_sinusoid_ramp_leader | native |" in js.with_suffix(".md").read_text()


def test_host_jitter_control_writes_its_results(tmp_path: Path) -> None:
    """A short run of benchmarks/host_jitter.py: one record per size with every call counted,
    ordered percentiles, a workload that grows with its target, and the machine recorded."""
    _run([sys.executable, str(ROOT / "benchmarks" / "host_jitter.py"), "--p50-us", "2", "8",
          "--calls", "600", "--rounds", "3", "--out", str(tmp_path)], tmp_path)
    (js,) = tmp_path.glob("*-host-jitter.json")  # <date>-<machine>-host-jitter
    doc = json.loads(js.read_text())
    small, large = doc["records"]
    assert [r["target_p50_us"] for r in doc["records"]] == [2.0, 8.0] and small["n"] < large["n"]
    for r in doc["records"]:
        assert r["calls"] == 600
        assert 0 < r["p50_us"] <= r["p90_us"] <= r["p99_us"] <= r["p999_us"] <= r["max_us"]
        assert r["p99_over_p50"] == pytest.approx(r["p99_us"] / r["p50_us"], rel=1e-12)
    assert doc["gc"] == "on" and doc["machine"]["cores"] >= 1 and doc["machine"]["git"]
    assert "| 8 | " in js.with_suffix(".md").read_text()
    bad = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "host_jitter.py"),
                          "--p50-us", "0", "--out", str(tmp_path)], capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and "--p50-us must be > 0" in bad.stderr


def test_sample_exact_rounds_are_exercised_and_mirrored() -> None:
    """The unicycle replay cuts rows (re-solves) on some steps, so the floor's agreement above
    covers the cuts, the next step's predicted cuts, the margins' carry and the extra solves,
    not only the first solve."""
    sc = scenarios.all_scenarios()["unicycle"]
    m = methods.make("pcbf_rt:daqp", sc)
    assert m.filter is not None
    rounds = 0
    x = np.array(sc.x0)
    for i in range(sc.steps):
        t = i * sc.dt
        m.filter(x, sc.u_ref(t, x), t)
        assert m.filter.last is not None
        rounds += m.filter.last.rounds
        x = m.filter.predicted_state()
    assert rounds > 0


def _example(name: str) -> dict:
    import runpy

    return runpy.run_path(str(ROOT / "examples" / f"{name}.py"), run_name=f"example_{name}")


def test_the_leash_scenario_is_the_readme_example(capsys: pytest.CaptureFixture[str]) -> None:
    """examples/leash.py's loop (its globals after running) against the scenario's replay."""
    ns = _example("leash")
    capsys.readouterr()
    sc = scenarios.all_scenarios()["leash"]
    m = methods.make("pcbf_rt:daqp", sc)
    lat, u = np.zeros(sc.steps, dtype=np.int64), np.zeros((sc.steps, 2))
    measure.replay(m, sc, None, sc.steps, lat, u)
    assert m.filter is not None
    assert np.array_equal(m.filter.k, ns["flt"].k)
    assert np.array_equal(u[-1], ns["u_safe"])


def test_the_unicycle_scenario_is_the_example() -> None:
    ns = _example("unicycle")
    sc = scenarios.all_scenarios()["unicycle"]
    x = np.array([0.3, -1.4, 0.7])
    for t in (0.0, 3.3, 12.5):
        assert np.array_equal(sc.u_ref(t, x), ns["goal_reference"](t, x))
    ours = methods.make("pcbf_rt:daqp", sc).filter
    assert ours is not None
    theirs = methods._library("pcbf_rt:daqp", SafetyFilter(ns["model"](), dt=sc.dt)).filter
    assert theirs is not None
    for i in range(300):
        t = i * sc.dt
        u1, u2 = ours(x, sc.u_ref(t, x), t), theirs(x, sc.u_ref(t, x), t)
        assert np.array_equal(u1, u2)
        x = ours.predicted_state()


def test_cbfpy_agrees_with_the_library_on_the_point_robot_demo(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """cbfpy's own filter and pcbf_rt's on a few thousand states: the replay's and random ones
    in and around the box (robot at rest or moving, the obstacle anywhere outside the robot;
    states where the CBF-QP is infeasible are drawn again)."""
    from pcbf_rt.bench.hand_point_robot import CBFPY_ENV

    for key, value in CBFPY_ENV.items():  # the environment cbfpy's demos set (64-bit JAX)
        monkeypatch.setenv(key, value)
    pytest.importorskip("cbfpy", reason="cbfpy is not installed (pip install 'pcbf_rt[peers]')")
    import jax

    jax.config.update("jax_enable_x64", True)  # in case JAX was imported before
    from pcbf_rt.bench import problems
    from pcbf_rt.bench.hand_point_robot import CbfpyFilter
    from pcbf_rt.filter import SafetyFilter

    sc = scenarios.all_scenarios()["cbfpy_point_robot"]
    cbf = CbfpyFilter()
    rng = np.random.default_rng(0)
    worst, n, x = 0.0, 0, np.array(sc.x0)
    flt = SafetyFilter(problems.point_robot_model(), dt=sc.dt)
    w0 = np.array(problems.OBSTACLE)
    for i in range(1000):
        t = i * sc.dt
        ur = sc.u_ref(t, x)
        u = flt(x, ur, t, w0).copy()
        worst = max(worst, float(np.max(np.abs(u - cbf.step(x, ur, t, w0)))))
        x, n = sc.plant(x, u), n + 1
    while n < 3000:
        x = np.concatenate([rng.uniform(-1.1, 1.1, 3), rng.uniform(-1.5, 1.5, 3)])
        w = np.concatenate([rng.uniform(-2.0, 2.0, 3), rng.uniform(-1.0, 1.0, 3)])
        if np.linalg.norm(x[:3] - w[:3]) < 0.3:
            continue
        ur = rng.uniform(-3.0, 3.0, 3)
        flt.reset()
        u = flt(x, ur, 0.0, w).copy()
        assert flt.last is not None
        if flt.last.qp_status.value != "solved":  # an infeasible CBF-QP: nothing to compare
            continue
        worst = max(worst, float(np.max(np.abs(u - cbf.step(x, ur, 0.0, w)))))
        n += 1
    assert worst <= 1e-6, worst


def test_a_method_that_cannot_run_is_reported_not_timed(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    from pcbf_rt.bench import hand_point_robot, runner

    monkeypatch.setattr(hand_point_robot, "cbfpy_missing", lambda: "cbfpy is not installed")
    groups, skipped = runner.validate(runner.Settings(scenarios=["cbfpy_point_robot"]))
    assert skipped == [{"scenario": "cbfpy_point_robot", "method": "cbfpy",
                        "reason": "cbfpy is not installed"}]
    assert all("cbfpy" not in ms for per in groups.values() for ms in per.values())
    with pytest.raises(runner.BenchError, match="cannot run here"):
        runner.validate(runner.Settings(scenarios=["cbfpy_point_robot"], methods=["cbfpy"]))
    monkeypatch.setattr(methods, "native_missing", lambda: "no C compiler")
    _, skipped = runner.validate(runner.Settings(scenarios=["leash"]))
    assert {"scenario": "leash", "method": "pcbf_rt:native", "reason": "no C compiler"} \
        in skipped


def test_every_method_of_the_point_robot_runs_in_cbfpys_process() -> None:
    """So that cbfpy / native is a ratio measured in one process."""
    from pcbf_rt.bench import runner
    from pcbf_rt.bench.hand_point_robot import CBFPY_ENV

    groups, _ = runner.validate(runner.Settings(scenarios=["cbfpy_point_robot", "leash"]))
    per_env = {key: set(per) for key, per in groups.items()}
    assert per_env == {json.dumps(CBFPY_ENV, sort_keys=True): {"cbfpy_point_robot"},
                       json.dumps({}): {"leash"}}


def test_summarize_percentiles_and_misses() -> None:
    s = stats.summarize(np.arange(1, 1001) * 1000)  # 1 … 1000 µs
    assert s["n"] == 1000 and s["max_us"] == 1000.0
    assert s["p50_us"] == pytest.approx(500.5)
    assert s["miss_10khz"] == pytest.approx(0.9) and s["miss_1khz"] == 0.0


def test_the_period2_statistic_counts_alternation_and_not_smooth_input_or_one_jump() -> None:
    """benchmarks/lmi_period2.py's statistic on made-up inputs: a smooth u has no run, an
    alternating ±a on top of it is one run over the whole stretch with amplitude a (to the
    smooth part's curvature), and a single jump of u is no run."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("lmi_period2",
                                                  ROOT / "benchmarks" / "lmi_period2.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    t = np.arange(2000) * 1e-3
    smooth = 0.5 + np.cos(6.0 * t)
    assert mod.period2(smooth)["runs"] == 0
    wobble = smooth.copy()
    wobble[500:900] += 1e-4 * (-1.0) ** np.arange(400)
    got = mod.period2(wobble)
    # 400 wobbled samples touch Δ²u at 402 places: up to 401 consecutive sign changes
    assert got["runs"] == 1 and 396 <= got["longest_run"] <= 401
    # the smooth part adds at most its curvature: |Δ²u|/4 ≤ 36·dt²/4 ≈ 1e-5 of the amplitude
    assert got["amplitude_median"] == pytest.approx(1e-4, abs=1e-5)
    jump = smooth.copy()
    jump[1000:] += 0.3
    assert mod.period2(jump)["runs"] == 0
