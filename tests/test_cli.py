"""End-to-end tests of the ``pcbf-rt`` command line through real subprocesses.

Every shipped config is replayed at its own dt (the console script for some, ``python -m
pcbf_rt`` for the others, in parallel); summaries are compared with the Python API; the CSV,
summary and PNG outputs are checked; the whole bad-config matrix of ``test_config.py`` is run
through the CLI (exit 2, one stderr line, no traceback, nothing written).
"""

from __future__ import annotations

import csv
import json
import math
import os
import pty
import re
import shutil
import struct
import subprocess
import sys
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from test_config import BAD_CONFIGS, CONFIGS, ROOT, SHIPPED, Bad

from pcbf_rt import SafetyFilter, config, outputs, simulate
from pcbf_rt.models import acc, lmi

SCRIPT = shutil.which("pcbf-rt", path=str(Path(sys.executable).parent)) or shutil.which(
    "pcbf-rt")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
ACC_COLUMNS = ["t", "p", "v", "p0", "v0", "d", "u_ref", "u", "h0", "h1", "h2", "h", "rho1",
               "rho2", "rho3", "safe", "status", "solve_us"]
LMI_COLUMNS = ["t", "x1", "x2", "b", "P11", "P12", "P22", "K1", "K2", "u_ref", "u", "h",
               *[f"R{i}.{c}" for i in (1, 2, 3)
                 for c in ("eig0", "eig1", "lambda_min_exact", "rounds")],
               "safe", "status", "solve_us"]
HOCBF_COLUMNS = ["t", "x1", "x2", "k", "p_f", "u_ref", "u", "stop", "behind_leader", "safe",
                 "status", "solve_us"]
_OBSTACLES = range(1, 16)
ROVER_COLUMNS = ["t", "x1", "x2", "x3", "x4", "b", "q_x", "q_y", "q_c", "q_s",
                 *[f"{c}{j}{e}" for j in _OBSTACLES for c, e in (("n", "_c"), ("n", "_s"),
                                                                  ("c", ""))],
                 "u_ref.u1", "u_ref.u2", "u1", "u2", "h", "b_min", "b_max",
                 *[f"{c}{j}" for j in _OBSTACLES for c in ("obs", "set")],
                 "safe", "status", "solve_us"]
COLUMNS = {"acc": ACC_COLUMNS, "lmi": LMI_COLUMNS, "hocbf_acc": HOCBF_COLUMNS,
           "rover": ROVER_COLUMNS}
FIGURES = {"acc": ["fig3.png"], "lmi": ["fig4.png", "fig5.png"],
           "hocbf_acc": ["timeseries.png"], "rover": ["timeseries.png"]}
SUMMARY_FIELDS = {"scenario", "description", "config", "model", "backend", "dt", "horizon",
                  "steps", "min_h", "min_pieces", "min_rho", "violations", "unsafe_steps",
                  "unsafe_samples", "status_counts", "max_slack", "guard_backtracks",
                  "sample_exact_rounds", "deadline_misses", "solve_us", "final", "versions",
                  "wall_s"}


@dataclass
class Run:
    code: int
    out: str
    err: str


def cli(*args: str, script: bool = False, cwd: Path | None = None, timeout: float = 120) -> Run:
    """Run the CLI in a fresh process (console script or ``python -m pcbf_rt``)."""
    if script:
        assert SCRIPT is not None, "console script pcbf-rt not installed (pip install -e .)"
        cmd = [SCRIPT, *args]
    else:
        cmd = [sys.executable, "-m", "pcbf_rt", *args]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=timeout)
    return Run(p.returncode, p.stdout, p.stderr)


def parallel(jobs):
    with ThreadPoolExecutor(max_workers=4) as pool:
        return list(pool.map(lambda job: job(), jobs))


# ------------------------------------------------------------------ replay of shipped configs
@pytest.fixture(scope="module")
def replayed(tmp_path_factory) -> tuple[Path, list[Run]]:
    """Every shipped config replayed at its own dt, split over the two entry points."""
    out = tmp_path_factory.mktemp("replay")
    acc_files = [str(p) for p in SHIPPED if p.stem.startswith("acc_")]
    other = [str(p) for p in SHIPPED if not p.stem.startswith("acc_")]
    runs = parallel([lambda: cli("replay", *acc_files, "--out", str(out), script=True),
                     lambda: cli("replay", *other, "--out", str(out))])
    return out, runs


def test_replay_of_every_shipped_config_exits_0(replayed) -> None:
    out, runs = replayed
    for run in runs:
        assert run.code == 0, run.err
        assert run.err == ""  # no progress bar without a terminal, no warnings
    printed = "".join(r.out for r in runs)
    for path in SHIPPED:
        folder = out / path.stem
        for name in ("trajectory.csv", "summary.json"):
            assert (folder / name).is_file()
            assert f"wrote {folder / name}" in printed
        assert f"{path.stem}: " in printed


def _api_summary(path: Path) -> dict:
    scenario = config.load(path)
    return outputs.summarize(scenario, scenario.run())


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_summary_agrees_with_the_python_api(replayed, path: Path) -> None:
    out, _ = replayed
    summary = json.loads((out / path.stem / "summary.json").read_text())
    assert SUMMARY_FIELDS <= set(summary)
    api = _api_summary(path)
    assert summary["min_h"] == pytest.approx(api["min_h"], rel=1e-9, abs=1e-12)
    assert summary["min_rho"] == pytest.approx(api["min_rho"], rel=1e-9, abs=1e-12)
    assert summary["violations"] == api["violations"]
    assert all(v == 0 for v in summary["violations"].values())
    assert summary["status_counts"] == api["status_counts"]
    scenario = config.load(path)
    assert summary["steps"] == scenario.steps
    assert summary["dt"] == scenario.dt
    assert summary["backend"] == scenario.backend
    assert summary["final"]["t"] == pytest.approx(scenario.horizon)
    assert list(summary["final"]["state"]) == list(scenario.layout.state_names)
    assert list(summary["final"]["parameter"]) == list(scenario.layout.param_names)
    assert summary["unsafe_steps"] == summary["unsafe_samples"] == 0
    for pkg in ("pcbf_rt", "daqp", "osqp", "proxsuite", "piqp", "qpsolvers"):
        assert summary["versions"][pkg]
    us = summary["solve_us"]
    assert 0 < us["p50"] <= us["p99"] <= us["max"]
    doc = (ROOT / "docs" / "cli.md").read_text()
    for field in summary:
        assert f"| `{field}` |" in doc, field


def _paper_run(name: str):
    """The paper scenario written directly against the model API (no config layer).

    The published signals, start and horizon come from the model modules; the gains are
    the ones the config states (read with tomllib, not through the schema).
    """
    data = tomllib.loads((CONFIGS / f"{name}.toml").read_text())
    gains = data["model"]
    dt = data["scenario"]["dt"]
    if name == "lmi_double_integrator":
        flt = SafetyFilter(lmi.make_model(**gains), "daqp", dt)
        traj = simulate(flt, lmi.X0, lmi.HORIZON, lmi.reference().value)
        return traj, lmi.violations(traj.t, traj.x, traj.u)
    sc = acc.SCENARIOS[name.removeprefix("acc_")]
    traj = simulate(SafetyFilter(acc.make_model(sc.leader, **gains), "daqp", dt), sc.x0,
                    sc.horizon, lambda t: 1.0)
    return traj, acc.violations(traj.t, traj.x, traj.u, sc.leader)


def _min_rho(traj) -> dict[str, float]:
    out = {n: float(traj.rho[:, i].min()) for i, n in enumerate(traj.rho_names)}
    for j, n in enumerate(traj.report_names):
        if n.endswith(".eig0"):
            out[n[:-5]] = float(np.nanmin(traj.reports[:, j]))
    return out


@pytest.mark.parametrize("name", ["acc_stopped_leader", "acc_constant_speed_leader",
                                  "acc_sudden_stop", "lmi_double_integrator"])
def test_paper_configs_reproduce_the_model_api_run(replayed, name: str) -> None:
    out, _ = replayed
    summary = json.loads((out / name / "summary.json").read_text())
    traj, violations = _paper_run(name)
    assert summary["violations"] == violations
    assert summary["min_h"] == pytest.approx(float(np.nanmin(traj.h)), abs=1e-9)
    assert summary["min_rho"] == pytest.approx(_min_rho(traj), abs=1e-9)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_csv_has_the_documented_columns(replayed, path: Path) -> None:
    out, _ = replayed
    with (out / path.stem / "trajectory.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    model = tomllib.loads(path.read_text())["scenario"]["model"]
    assert header == COLUMNS[model]
    scenario = config.load(path)
    assert len(body) == scenario.steps + 1
    status = header.index("status")
    values = np.array([[float(c) for i, c in enumerate(r) if i != status] for r in body])
    assert np.isfinite(values[:-1]).all()
    assert values[-1, 0] == pytest.approx(scenario.horizon)
    assert {r[status] for r in body[:-1]} <= {"optimal", "relaxed"}
    assert body[-1][status] == ""
    inputs = [i for i, c in enumerate(header) if c == "u" or (c.startswith("u")
                                                              and c[1:].isdigit())]
    assert inputs and all(math.isnan(float(body[-1][i])) for i in inputs)
    doc = (ROOT / "docs" / "cli.md").read_text()
    for column in header:  # per-obstacle columns are documented as `n<j>_c`, `obs<j>`, …
        forms = {column, column.split(".")[-1], re.sub(r"\d+", "<j>", column)}
        assert any(f"`{form}`" in doc for form in forms), column


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_figures_are_valid_pngs(replayed, path: Path) -> None:
    out, runs = replayed
    model = tomllib.loads(path.read_text())["scenario"]["model"]
    names = FIGURES[model]
    for name in names:
        png = out / path.stem / name
        assert png.stat().st_size > 10_000
        width, height = _png_size(png)
        assert width >= 600 and height >= 500
        assert any(f"wrote {png}" in r.out for r in runs)


# ------------------------------------------------------------------------------- exit codes
def test_violations_exit_1_and_are_reported(tmp_path: Path) -> None:
    # The scenario declares a stricter speed limit (1 m/s) than the filter enforces (4 m/s):
    # the run completes and the samples above 1 m/s are counted as violations.
    cfg = Bad("strict_limit", "acc_sudden_stop",
              ((r"^name = .*\n", ""), (r"\Z", "\n[limits]\nv_max = 1.0\n")), ()).write(tmp_path)
    run = cli("replay", str(cfg), "--out", str(tmp_path / "out"), "--no-plot", "--quiet")
    assert run.code == 1
    assert run.out == ""
    lines = run.err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"pcbf-rt: {cfg}: strict_limit: safety lost: v<=vmax (")
    summary = json.loads((tmp_path / "out" / "strict_limit" / "summary.json").read_text())
    traj = config.load(cfg).run()
    expected = int(np.sum(traj.x[:, 1] > 1.0 + 1e-9))
    assert summary["violations"] == {"p<=d": 0, "v>=0": 0, "v<=vmax": expected, "|u|<=umax": 0}
    assert expected > 100
    assert f"v<=vmax ({expected} samples)" in lines[0]
    assert not (tmp_path / "out" / "strict_limit" / "fig3.png").exists()


def test_run_failure_exits_1_with_one_line(tmp_path: Path) -> None:
    # One OSQP iteration per solve cannot converge; with infeasible = "raise" the run stops.
    cfg = Bad("starved_solver", "acc_sudden_stop",
              ((r"^backend = .*", 'backend = "osqp"'),
               (r"^infeasible = .*", 'infeasible = "raise"'), (r"^max_iter = .*", "max_iter = 1")),
              ()).write(tmp_path)
    run = cli("replay", str(cfg), "acc_stopped_leader", "--out", str(tmp_path / "out"),
              "--no-plot", "--dt", "0.05")
    assert run.code == 1
    lines = run.err.splitlines()
    assert len(lines) == 1 and "Traceback" not in run.err
    assert lines[0].startswith(f"pcbf-rt: error: {cfg}: run failed: PCBF-QP not solved at t=0.0")
    assert not (tmp_path / "out" / "starved_solver").exists()
    assert (tmp_path / "out" / "acc_stopped_leader" / "summary.json").is_file()  # others run


# One case per kind of rejection runs in its own CLI process; every case of the matrix also
# runs in one grouped `replay` of all bad files (one stderr line each), which keeps the suite
# fast on two cores.
SOLO = ("toml_syntax", "missing_dt", "typo_model_key", "type_dt_string", "unknown_model",
        "unknown_backend", "unknown_leader_kind", "dt_zero", "horizon_zero",
        "dt_above_model_step", "x_wrong_dimension", "knots_length_mismatch", "start_h_negative",
        "start_rho_negative", "lmi_start_lmi_negative", "leader_backwards_knots",
        "model_reference_no_module", "steps_too_many", "steps_tiny_dt")


@pytest.fixture(scope="module")
def bad_runs(tmp_path_factory) -> tuple[dict[str, Path], dict[str, tuple[Path, Run]], Path, Run]:
    """The bad configs: solo runs of the SOLO cases, and one grouped run of all cases."""
    root = tmp_path_factory.mktemp("bad")
    paths = {case.id: case.write(root) for case in BAD_CONFIGS}

    def solo(case_id: str):
        out = root / f"out_{case_id}"
        return case_id, (out, cli("replay", str(paths[case_id]), "--out", str(out)))

    grouped_out = root / "out_all"
    jobs = [lambda: ("*", (grouped_out, cli("replay", *map(str, paths.values()), "--out",
                                            str(grouped_out), script=True)))]
    jobs += [lambda c=c: solo(c) for c in SOLO]
    results = dict(parallel(jobs))
    grouped = results.pop("*")
    return paths, results, grouped[0], grouped[1]


def test_solo_cases_cover_every_kind_of_rejection() -> None:
    ids = {c.id for c in BAD_CONFIGS}
    assert set(SOLO) <= ids
    for kind in ("toml", "missing", "typo", "type", "unknown_model", "unknown_backend",
                 "unknown_leader_kind", "dt_zero", "horizon_zero", "dimension", "start_",
                 "backwards", "lmi_"):
        assert any(kind in c for c in SOLO), kind


def test_grouped_bad_configs_exit_2_and_write_nothing(bad_runs) -> None:
    paths, _, out, run = bad_runs
    assert run.code == 2
    assert run.out == "" and "Traceback" not in run.err
    assert len(run.err.splitlines()) == len(paths)
    assert not out.exists()


@pytest.mark.parametrize("case", BAD_CONFIGS, ids=lambda c: c.id)
def test_bad_config_is_one_line_naming_file_key_value_and_allowed(bad_runs, case: Bad) -> None:
    paths, solo, _, grouped = bad_runs
    path = paths[case.id]
    runs = [grouped] + ([solo[case.id][1]] if case.id in solo else [])
    for run in runs:
        mine = [line for line in run.err.splitlines()
                if line.startswith(f"pcbf-rt: error: {path}: ")]
        assert len(mine) == 1, run.err
        for part in case.expect:
            assert part in mine[0]
    if case.id in solo:
        out, run = solo[case.id]
        assert run.code == 2
        assert len(run.err.splitlines()) == 1 and "Traceback" not in run.err
        assert run.out == ""
        assert not out.exists()


@pytest.mark.parametrize("args,expect", [
    (["replay", "acc_sudden_stop", "--dt", "0"], "--dt = 0.0: must be a finite number"),
    (["replay", "acc_sudden_stop", "--dt", "-1"], "--dt = -1.0: must be a finite number"),
    (["replay", "acc_sudden_stop", "--dt", "nan"], "--dt = nan: must be a finite number"),
    (["replay", "acc_sudden_stop", "--dt", "abc"], "argument --dt: invalid float value: 'abc'"),
    (["replay", "acc_sudden_stop", "--dt", "0.5"],
     "scenario.dt = 0.5: must be ≤ 0.2 s for the acc model's sample-exact rows"),
    (["replay", "acc_sudden_stop", "--backend", "nope"],
     'filter.backend = "nope": unknown backend'),
    (["replay", "no_such_config.toml"], "no_such_config.toml: no such config file"),
    (["replay", "acc_sudden_stop", "--frobnicate"], "unrecognized arguments: --frobnicate"),
    (["replay"], "the following arguments are required: CONFIG"),
    ([], "choose a command: replay, check, list, bench, sweep or export"),
    (["bogus"], "invalid choice: 'bogus'"),
    (["check", "acc_sudden_stop", "no_such.toml"], "no_such.toml: no such config file"),
])
def test_usage_errors_exit_2_with_one_line(tmp_path: Path, args: list[str], expect: str) -> None:
    run = cli(*args, cwd=tmp_path)
    assert run.code == 2
    lines = run.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("pcbf-rt: error: "), run.err
    assert expect in lines[0]
    assert "Traceback" not in run.err
    assert not (tmp_path / "out").exists()


def test_override_errors_name_the_override(tmp_path: Path) -> None:
    run = cli("replay", "acc_sudden_stop", "--dt", "0.5", cwd=tmp_path)
    assert run.err.rstrip().endswith("(from the dt override)")


def test_two_configs_with_one_name_are_refused(tmp_path: Path) -> None:
    copy = tmp_path / "copy.toml"
    copy.write_text((CONFIGS / "acc_sudden_stop.toml").read_text())
    run = cli("replay", "acc_sudden_stop", str(copy), "--out", str(tmp_path / "o"))
    assert run.code == 2 and "both name scenario 'acc_sudden_stop'" in run.err
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------- quiet, progress, others
def test_quiet_prints_nothing_and_overrides_apply(tmp_path: Path) -> None:
    run = cli("replay", "acc_stopped_leader", "--quiet", "--no-plot", "--dt", "0.05",
              "--backend", "osqp", "--out", str(tmp_path), script=True)
    assert (run.code, run.out, run.err) == (0, "", "")
    summary = json.loads((tmp_path / "acc_stopped_leader" / "summary.json").read_text())
    assert (summary["dt"], summary["backend"], summary["steps"]) == (0.05, "osqp", 300)
    assert sorted(p.name for p in (tmp_path / "acc_stopped_leader").iterdir()) == [
        "summary.json", "trajectory.csv"]


def _on_terminal(args: list[str]) -> tuple[int, str]:
    """Run the CLI with stderr on a pseudo-terminal; return (exit code, terminal text)."""
    master, slave = pty.openpty()
    try:
        proc = subprocess.Popen([sys.executable, "-m", "pcbf_rt", *args], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=slave)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
        code = proc.wait(timeout=120)
    finally:
        os.close(master)
    return code, b"".join(chunks).decode("utf-8", "replace")


# two 150,000-step replays on a terminal (≈ 16 s); test_replay_run covers the bar itself
@pytest.mark.long
def test_progress_bar_on_a_terminal_for_long_runs(tmp_path: Path) -> None:
    """The bar appears once a run has lasted a second: 150,000 steps last ≳ 2 s on either
    engine (the plant's RK4 step alone is ≈ 10 µs a step); 30,000 native steps did not."""
    args = ["replay", "acc_sudden_stop", "--dt", "0.0001", "--no-plot", "--out"]
    (code, text), (quiet_code, quiet_text) = parallel([
        lambda: _on_terminal([*args, str(tmp_path / "a")]),
        lambda: _on_terminal([*args, str(tmp_path / "b"), "--quiet"])])
    assert code == 0
    assert "acc_sudden_stop [" in text and "% " in text and "/150000 steps" in text
    assert text.endswith("\r\x1b[K")  # the bar erases itself
    assert (quiet_code, quiet_text) == (0, "")


def test_check_validates_without_running(tmp_path: Path) -> None:
    run = cli("check", *map(str, SHIPPED), cwd=tmp_path, script=True)
    assert run.code == 0 and run.err == ""
    lines = run.out.splitlines()
    assert len(lines) == len(SHIPPED) and all(line.startswith("ok ") for line in lines)
    assert list(tmp_path.iterdir()) == []
    bad = BAD_CONFIGS[0].write(tmp_path)
    run = cli("check", str(SHIPPED[0]), str(bad), "--quiet")
    assert run.code == 2 and run.out == "" and len(run.err.splitlines()) == 1


def test_list_shows_every_shipped_config_and_model() -> None:
    run = cli("list", script=True)
    assert run.code == 0 and run.err == ""
    for path in SHIPPED:
        desc = tomllib.loads(path.read_text())["scenario"]["description"]
        assert any(line.split()[0] == path.stem and desc in line for line in
                   run.out.splitlines() if line.startswith("  "))
    assert "  acc " in run.out and "  lmi " in run.out


def test_help_and_version() -> None:
    run = cli("--help")
    assert run.code == 0 and "replay" in run.out and "check" in run.out
    run = cli("replay", "--help")
    for option in ("--backend", "--dt", "--out", "--no-plot", "--max-steps", "--quiet"):
        assert option in run.out
    run = cli("--version", script=True)
    assert run.code == 0 and run.out.startswith("pcbf-rt 0.")


def test_a_dense_replay_never_imports_scipy_sparse(tmp_path: Path) -> None:
    """scipy.sparse costs about half a second of a replay's start; only the sparse backends
    (OSQP) and the SDP baselines need it, so a DAQP replay must not import it."""
    code = ("import sys; from pcbf_rt import cli; "
            f"code = cli.main(['replay', 'acc_sudden_stop', '--out', {str(tmp_path)!r}, "
            "'--no-plot', '--quiet']); "
            "print(code, 'scipy.sparse' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.stdout.split() == ["0", "False"], (p.stdout, p.stderr)
    assert (tmp_path / "acc_sudden_stop" / "summary.json").is_file()


# ------------------------------------------------------------------ long runs and step limits
def test_check_refuses_a_run_over_the_step_limit_until_it_is_raised(tmp_path: Path) -> None:
    run = cli("check", "acc_sudden_stop", "--max-steps", "1000")
    assert run.code == 2 and len(run.err.splitlines()) == 1
    assert "with dt = 0.01 s this is 1,500 steps, more than scenario.max_steps = 1,000" in run.err
    assert cli("check", "acc_sudden_stop", "--max-steps", "1500").code == 0
    run = cli("replay", "acc_sudden_stop", "--max-steps", "0", "--out", str(tmp_path))
    assert run.code == 2 and "scenario.max_steps = 0: must be ≥ 1" in run.err


def test_a_long_replay_streams_in_chunks_and_writes_what_a_whole_one_does(
        tmp_path: Path, monkeypatch) -> None:
    """With chunks of 100 samples the CSV and summary equal those of one in-memory run, and
    no chunk the writer ever held was larger (the trajectory never lived in memory whole)."""
    from pcbf_rt import cli as cli_module
    from pcbf_rt import replay_run

    sizes: list[int] = []
    real_write = outputs.CsvStream.write

    def spy(self, traj):
        sizes.append(len(traj.t))
        real_write(self, traj)

    monkeypatch.setattr(outputs.CsvStream, "write", spy)
    assert cli_module.main(["replay", "acc_sudden_stop", "--no-plot", "--quiet", "--out",
                            str(tmp_path / "whole")]) == 0
    assert sizes == [1501]
    sizes.clear()
    monkeypatch.setattr(replay_run, "IN_MEMORY_STEPS", 100)
    assert cli_module.main(["replay", "acc_sudden_stop", "--no-plot", "--quiet", "--out",
                            str(tmp_path / "chunked")]) == 0
    assert max(sizes) == 100 and sum(sizes) == 1501
    whole, chunked = (tmp_path / d / "acc_sudden_stop" for d in ("whole", "chunked"))

    def rows(folder: Path) -> list[list[str]]:  # every column but the timing
        with (folder / "trajectory.csv").open(newline="") as fh:
            return [r[:-1] for r in csv.reader(fh)]

    assert rows(whole) == rows(chunked)
    a, b = (json.loads((d / "summary.json").read_text()) for d in (whole, chunked))
    for s in (a, b):
        s.pop("wall_s"), s.pop("solve_us")
    assert a == b
