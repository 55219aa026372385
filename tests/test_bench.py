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
    assert doc["targets"] and all(t["limit"] > 0 for t in doc["targets"])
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
                "floor:daqp", "qpsolvers:daqp", "--alloc", "--alloc-calls", "1500", "--json",
                str(js), "--markdown", str(md)], tmp_path)
    expected = {(sc, m) for sc in ("acc_sudden_stop", "lmi_double_integrator")
                for m in ("pcbf_rt:daqp", "floor:daqp", "qpsolvers:daqp")}
    expected |= {("leash", "pcbf_rt:daqp"), ("leash", "floor:daqp")}
    doc = json.loads(js.read_text())
    _check_document(doc, expected)
    assert doc["config"]["quick"] is True
    assert {a["scenario"] for a in doc["alloc"]} == {"acc_sinusoid_ramp_leader",
                                                     "lmi_double_integrator"}
    for a in doc["alloc"]:
        assert a["calls"] == 1500 and isinstance(a["growth_bytes"], int)
    text = md.read_text()
    _check_markdown(text, expected)
    assert "truncated to 300 steps" in text and "at least 0 calls" not in text
    # stdout: a short table (a line per scenario and per method, the files written)
    lines = run.stdout.strip().splitlines()
    assert len(lines) <= 3 + len(expected) + 2, run.stdout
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


def _replay(name: str, sc: scenarios.BenchScenario) -> np.ndarray:
    m = methods.make(name, sc)
    lat, u = np.zeros(sc.steps, dtype=np.int64), np.zeros((sc.steps, sc.n_u))
    assert measure.replay(m, sc, sc.references(), sc.steps, lat, u, sc.inputs()) == (0, 0)
    return u


@pytest.mark.parametrize(("name", "variant"), [*((n, "") for n in scenarios.SCENARIO_NAMES),
                                               ("lmi_double_integrator", ":nopredict"),
                                               ("lmi_double_integrator", ":norefine")])
def test_floor_solves_the_same_qp_as_the_library(name: str, variant: str) -> None:
    """floor:daqp and pcbf_rt:daqp (each also without the LMI's predicted cut, and without its
    refinement) give the same u at every step of a whole replay, 1e-9 (measured: 0 on the
    adaptive cruise, ≤ 1.1e-13 on the LMI example, ≤ 5e-14 on the others: the same QPs,
    rounding of rows computed in a different order); the LMI variants are different algorithms
    (their u differ from the default's by more than 1e-9 somewhere)."""
    sc = scenarios.all_scenarios()[name]
    lib, floor = _replay(f"pcbf_rt:daqp{variant}", sc), _replay(f"floor:daqp{variant}", sc)
    assert np.max(np.abs(lib - floor)) <= 1e-9
    if variant:
        assert np.max(np.abs(_replay("pcbf_rt:daqp", sc) - lib)) > 1e-9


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
    theirs = methods._library("pcbf_rt:daqp", type(ours)(ns["model"](), dt=sc.dt)).filter
    assert ours is not None and theirs is not None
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


def test_summarize_percentiles_and_misses() -> None:
    s = stats.summarize(np.arange(1, 1001) * 1000)  # 1 … 1000 µs
    assert s["n"] == 1000 and s["max_us"] == 1000.0
    assert s["p50_us"] == pytest.approx(500.5)
    assert s["miss_10khz"] == pytest.approx(0.9) and s["miss_1khz"] == 0.0
