"""The benchmark harness runs on a tiny case and writes well-formed output (no timing asserts).

Also: the hand-written floor solves the same QP as the library (same u along whole replays),
and the instrumented replica of ``SafetyFilter.__call__`` behaves like the real call.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt.bench import breakdown, measure, methods, scenarios, stats
from pcbf_rt.filter import PHASES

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
    assert doc["breakdown"] and all(b["matches_call"] for b in doc["breakdown"])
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
    _run([sys.executable, "-m", "pcbf_rt", "bench", "--quick", "--scenario", "acc_sudden_stop",
          "lmi_double_integrator", "--method", "pcbf_rt:daqp", "floor:daqp", "qpsolvers:daqp",
          "--alloc", "--alloc-calls", "1500", "--json", str(js), "--markdown", str(md)],
         tmp_path)
    expected = {(sc, m) for sc in ("acc_sudden_stop", "lmi_double_integrator")
                for m in ("pcbf_rt:daqp", "floor:daqp", "qpsolvers:daqp")}
    doc = json.loads(js.read_text())
    _check_document(doc, expected)
    assert doc["config"]["quick"] is True
    assert {a["scenario"] for a in doc["alloc"]} == {"acc_sinusoid_ramp_leader",
                                                     "lmi_double_integrator"}
    for a in doc["alloc"]:
        assert a["calls"] == 1500 and isinstance(a["growth_bytes"], int)
    _check_markdown(md.read_text(), expected)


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
    assert {f"{stem}.json", f"{stem}.md", f"{stem}-latency.png", f"{stem}-scaling.png"} \
        == set(files)
    doc = json.loads((out / f"{stem}.json").read_text())
    _check_document(doc, {("acc_stopped_leader", "pcbf_rt:daqp"),
                          ("acc_stopped_leader", "floor:daqp")})
    axes = {r["axis"] for r in doc["scaling"]}
    assert axes == {"pieces", "params", "lmi"}
    assert set(doc["crossover"]["p50_us"]) == axes
    assert "## Scaling" in run.stdout


def test_bad_names_are_usage_errors(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "pcbf_rt", "bench", "--method", "nope"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "allowed:" in out.stderr


@pytest.mark.parametrize(("name", "variant"), [*((n, "") for n in scenarios.SCENARIO_NAMES),
                                               ("lmi_double_integrator", ":nopredict")])
def test_floor_solves_the_same_qp_as_the_library(name: str, variant: str) -> None:
    """floor:daqp and pcbf_rt:daqp (each also without the LMI's predicted cut) give the same
    u at every step of a whole replay, 1e-9 (measured ≤ 2.1e-13: the same QPs, rounding of
    rows computed in a different order); the two LMI variants are different algorithms (their
    u differ by more than 1e-9 somewhere)."""
    sc = scenarios.all_scenarios()[name]
    refs = sc.references()
    us = {}
    for method in (f"pcbf_rt:daqp{variant}", f"floor:daqp{variant}"):
        m = methods.make(method, sc)
        lat, u = np.zeros(sc.steps, dtype=np.int64), np.zeros(sc.steps)
        assert measure.replay(m, sc, refs, sc.steps, lat, u) == (0, 0)
        us[method] = u
    lib, floor = us[f"pcbf_rt:daqp{variant}"], us[f"floor:daqp{variant}"]
    assert np.max(np.abs(lib - floor)) <= 1e-9
    if variant:
        m = methods.make("pcbf_rt:daqp", sc)
        lat, u = np.zeros(sc.steps, dtype=np.int64), np.zeros(sc.steps)
        assert measure.replay(m, sc, refs, sc.steps, lat, u) == (0, 0)
        assert np.max(np.abs(u - lib)) > 1e-9


def test_breakdown_stamps_every_phase_without_changing_the_call() -> None:
    sc = scenarios.all_scenarios()["lmi_double_integrator"]
    refs = sc.references(120)
    plain, replica = methods.make("pcbf_rt:daqp", sc), methods.make("pcbf_rt:daqp", sc)
    assert plain.filter is not None and replica.filter is not None
    step, samples = breakdown.segment_samples(replica.filter)
    replica.step = step
    u1, u2 = np.zeros(120), np.zeros(120)
    lat = np.zeros(120, dtype=np.int64)
    measure.replay(plain, sc, refs, 120, lat, u1)
    measure.replay(replica, sc, refs, 120, lat, u2)
    assert np.array_equal(u1, u2)
    assert all(len(col) == 120 for col in samples.values())
    assert set(samples) == {"total", *PHASES}
    parts = np.sum([samples[p] for p in PHASES], axis=0)
    assert np.array_equal(parts, samples["total"])  # the phases tile the call
    assert min(samples["solver"]) > 0 and min(samples["rows"]) > 0


def test_summarize_percentiles_and_misses() -> None:
    s = stats.summarize(np.arange(1, 1001) * 1000)  # 1 … 1000 µs
    assert s["n"] == 1000 and s["max_us"] == 1000.0
    assert s["p50_us"] == pytest.approx(500.5)
    assert s["miss_10khz"] == pytest.approx(0.9) and s["miss_1khz"] == 0.0
