"""``pcbf-rt sweep`` end to end: real subprocesses of the CLI on real LocalClusters.

* A grid × random sweep (with starts redrawn out of the safe set) gives, case by case, the
  summary and trajectory that ``pcbf-rt replay`` of the case's config gives, bit for bit —
  every field but the solver and wall timings, which no two runs share.
* A worker process killed mid-sweep (SIGKILL) and then the client interrupted (SIGINT): the
  table is whole, every case in it once; ``--resume`` runs exactly the missing ones.
* A bad axis key or value: exit 2 and one line before any worker starts (``--scheduler``
  points at a port nothing listens on, so reaching the cluster would be a different error);
  a case invalid only in combination: exit 2 and one line naming it, before any case runs,
  here on a cluster the test owns, reached through ``--scheduler``.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from pcbf_rt.sweep.execute import flatten

TIMING = {"wall_s", "solve_us.p50", "solve_us.p99", "solve_us.max", "solve_us.mean"}
"""Summary fields that are timings (differ between any two runs)."""


def cli(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "pcbf_rt", *args], cwd=cwd, text=True,
                          capture_output=True, timeout=timeout)


def error_lines(stderr: str) -> list[str]:
    """stderr without Python warnings (``file:line: XWarning: …`` and its source line): a
    warning the library emits (e.g. which engine a filter runs on) is not an error line."""
    out, skip = [], False
    for line in stderr.splitlines():
        if re.match(r"^\S+:\d+: \w*Warning: ", line):
            skip = True
            continue
        if skip and line.startswith("  "):
            skip = False
            continue
        skip = False
        out.append(line)
    return out


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


GRID_RANDOM = """
base = "acc_sudden_stop"

[sweep]
trajectories = "all"

[grid]
"model.mu" = [0.05, 0.2]
"scenario.dt" = [0.01, 0.02]

[random]
samples = 3
seed = 3
"scenario.horizon" = {dist = "uniform", low = 3.0, high = 6.0}
"initial.x" = [{dist = "uniform", low = -2, high = 1}, {dist = "uniform", low = 0, high = 2}]

[random."signals.reference"]
dist = "choice"

[[random."signals.reference".values]]
kind = "constant"
value = {dist = "uniform", low = -3.0, high = 3.0}

[[random."signals.reference".values]]
kind = "sinusoid"
offset = 0.5
amplitudes = [{dist = "uniform", low = 0.0, high = 3.0}]
omegas = [2.0]
"""


def _csv_without_timing(path: Path) -> list[list[str]]:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    drop = rows[0].index("solve_us")
    return [r[:drop] + r[drop + 1:] for r in rows]


def test_a_grid_by_random_sweep_equals_replaying_every_case(tmp_path) -> None:
    sweep = write(tmp_path / "grid_random.toml", GRID_RANDOM)
    res = cli("sweep", str(sweep), "--out", "out", "--workers", "2", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = tmp_path / "out"
    rows = pq.read_table(out / "cases.parquet").to_pylist()
    assert len(rows) == 12 and len({r["key"] for r in rows}) == 12
    assert sorted(r["case"] for r in rows) == list(range(12))
    assert all(r["status"] == "pass" for r in rows)
    assert sum(r["redraws_safe"] for r in rows) > 0  # starts drawn outside were redrawn
    assert len({r["pid"] for r in rows}) == 2  # both workers ran cases
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cases"] == summary["passed"] == 12 and summary["workers"] == 2
    assert summary["machine"]["versions"]["daqp"] and summary["machine"]["load_average_end"]
    assert {p.name for p in out.glob("*.png")} == {"map.png", "latency_ecdf.png"}

    configs = sorted((out / "cases").glob("*.toml"))
    assert len(configs) == 12
    rep = cli("replay", *map(str, configs), "--out", "replay", "--no-plot", "--quiet",
              cwd=tmp_path)
    assert rep.returncode == 0, rep.stderr
    by_key = {r["key"]: r for r in rows}
    compared, summaries = 0, sorted((tmp_path / "replay").glob("*/summary.json"))
    assert len(summaries) == 12
    for path in summaries:
        replay = flatten(json.loads(path.read_text()))
        key = path.parent.name.rsplit("-", 1)[1]
        row = by_key[key]
        for field, value in replay.items():
            if field not in TIMING:
                assert row.get(field) == value, (key, field, row.get(field), value)
                compared += 1
        assert _csv_without_timing(path.parent / "trajectory.csv") == _csv_without_timing(
            out / "trajectories" / f"{key}.csv")
    assert compared == 12 * 30  # every deterministic summary field of every case


N_SLOW = 48
"""Cases of the interrupted sweep: enough that a busy machine cannot finish them between the
kill and the interrupt (the test waits for six rows, then interrupts)."""
SLOW = """
base = "acc_sudden_stop"

[grid]
"scenario.dt" = [0.004]

[random]
samples = N_SLOW_CASES
seed = 5
"scenario.horizon" = {dist = "uniform", low = 6.0, high = 9.0}
"signals.reference.value" = {dist = "uniform", low = -1.0, high = 2.0}
""".replace("N_SLOW_CASES", str(N_SLOW))


def _journal(out: Path) -> list[dict]:
    path = out / "cases.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines()
            if line.endswith("}")]


def _wait(proc: subprocess.Popen, out: Path, rows: int, limit: float = 120) -> list[dict]:
    end = time.monotonic() + limit
    while time.monotonic() < end:
        found = _journal(out)
        if len(found) >= rows:
            return found
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError(f"fewer than {rows} cases after {limit} s")


# a two-worker cluster run three times (≈ 25 s); test_sweep_engine covers resume in-process
@pytest.mark.long
def test_resume_after_a_killed_worker_and_an_interrupt_has_every_case_once(tmp_path) -> None:
    sweep = write(tmp_path / "slow.toml", SLOW)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "pcbf_rt", "sweep", str(sweep), "--out",
                             "out", "--workers", "2", "--quiet"], cwd=tmp_path, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        first = _wait(proc, out, 2)
        victim = first[0]["pid"]
        os.kill(victim, signal.SIGKILL)  # a worker process, not the client
        later = _wait(proc, out, len(first) + 4)
        assert victim not in {r["pid"] for r in later[len(first) + 2:]}
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "--resume" in err
    with pytest.raises(ProcessLookupError):
        os.kill(victim, 0)
    before = pq.read_table(out / "cases.parquet").to_pylist()
    keys = [r["key"] for r in before]
    assert 6 <= len(before) < N_SLOW and len(set(keys)) == len(keys)
    assert not (out / "cases.jsonl").exists()  # compacted into the table on the interrupt

    res = cli("sweep", str(sweep), "--out", "out", "--workers", "2", "--resume", "--quiet",
              cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    after = pq.read_table(out / "cases.parquet").to_pylist()
    assert sorted(r["case"] for r in after) == list(range(N_SLOW))
    assert len({r["key"] for r in after}) == N_SLOW
    summary = json.loads((out / "summary.json").read_text())
    assert summary["skipped"] == len(before) and summary["ran"] == N_SLOW - len(before)
    kept = {r["key"]: r for r in after}
    for r in before:  # rows of the first run are kept as they were
        assert kept[r["key"]]["pid"] == r["pid"] and kept[r["key"]]["min_h"] == r["min_h"]
    from pcbf_rt.cli import main

    err = io.StringIO()
    assert main(["sweep", str(sweep), "--out", str(out)], io.StringIO(), err) == 2
    assert "already holds a sweep table; pass --resume" in err.getvalue()


@pytest.mark.parametrize(("axes", "message"), [
    ('[grid]\n"model.muu" = [0.1, 0.2]\n',
     r"case 0 \(model.muu=0.1\): model.muu: unknown key in model; did you mean 'mu'\?"),
    ('[grid]\n"filter.backend" = ["daqp", "osqpp"]\n',
     r"case 1 \(filter.backend=osqpp\): filter.backend = \"osqpp\": unknown backend"),
    ('[random]\nsamples = 4\n"model.mu" = {dist = "uniform", low = -1.0, high = 1.0}\n',
     r"\[random\] 'model.mu' at its low end -1 .*: model.mu = -1.0: must be > 0"),
])
def test_a_bad_axis_fails_with_one_line_before_any_worker_starts(tmp_path, axes,
                                                                 message) -> None:
    sweep = write(tmp_path / "bad.toml", f'base = "acc_sudden_stop"\n{axes}')
    res = cli("sweep", str(sweep), "--out", "out", "--scheduler", "tcp://127.0.0.1:9",
              cwd=tmp_path)
    assert res.returncode == 2
    lines = error_lines(res.stderr)
    assert len(lines) == 1 and lines[0].startswith("pcbf-rt: error: "), res.stderr
    assert re.search(message, lines[0]), lines[0]
    assert not (tmp_path / "out").exists()


def test_a_case_invalid_in_combination_stops_the_sweep_before_any_case_runs(tmp_path) -> None:
    """γ_h = 8 is valid, dt = 0.15 is valid, together γ·dt > 1: found by the workers."""
    from distributed import LocalCluster

    sweep = write(tmp_path / "combo.toml", 'base = "acc_sudden_stop"\n[grid]\n'
                  '"model.gamma_h" = [5.0, 8.0]\n"scenario.dt" = [0.01, 0.15]\n')
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        res = cli("sweep", sweep.name, "--out", "out", "--scheduler",
                  cluster.scheduler_address, cwd=tmp_path)
    assert res.returncode == 2
    lines = error_lines(res.stderr)
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("pcbf-rt: error: combo.toml: case 3 (model.gamma_h=8, "
                               "scenario.dt=0.15): scenario.dt = 0.15: must be ≤ 0.125 s"), lines
    assert not (tmp_path / "out").exists()
