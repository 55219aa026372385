"""The ``pcbf-rt sweep`` command (pcbf_rt/sweep/command.py): arguments, errors, exit codes.

Usage and config errors are one ``pcbf-rt: error:`` line and exit 2, before any cluster starts.
For the runs the command's Dask engine is swapped for the serial engine, which runs the same
phases and writes the same table in this process (test_sweep_engine.py compares the two), so
the command's own work — the summary, the figures, what it prints and its exit code — is
checked without starting a cluster; the arguments it hands the engine are checked too.
Sweeps vary the shipped adaptive-cruise config over a 0.3 s horizon.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import re
from pathlib import Path
from typing import Any

import pytest

from pcbf_rt.cli import shipped_dir
from pcbf_rt.models.builtin import MODELS
from pcbf_rt.sweep import command, engine
from pcbf_rt.sweep.command import (
    EXIT_FAIL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    add_arguments,
    run_from_args,
    sweep_path,
)

PENDING = {"interrupts": 0}
"""Ctrl-Cs still to come in runs of :data:`INTERRUPTING` with μ = 0.2."""


def _stop_mu_02(params: Any, signals: Any) -> Any:
    """u_ref = 1; a run with μ = 0.2 is interrupted (Ctrl-C) while one is pending."""
    def ref(t: float) -> float:
        if params["mu"] == 0.2 and t > 0.1 and PENDING["interrupts"] > 0:
            PENDING["interrupts"] -= 1
            raise KeyboardInterrupt
        return 1.0
    return ref


INTERRUPTING = dataclasses.replace(MODELS["acc"], name="interrupting", reference=_stop_mu_02)
"""The adaptive cruise with :func:`_stop_mu_02`'s reference (named as test_sweep_command:…)."""


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="pcbf-rt sweep")
    add_arguments(parser)
    return parser.parse_args(list(argv))


def _sweep(folder: Path, grid: str, base: str = "acc_sudden_stop") -> Path:
    path = folder / "s.toml"
    path.write_text(f'base = "{base}"\n\n[grid]\n{grid}\n\n[random]\nsamples = 1\n'
                    f'"scenario.horizon" = 0.3\n', encoding="utf-8")
    return path


def _run(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = run_from_args(_args(*argv), out, err)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture
def serial(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """Run the command's sweeps on the serial engine; returns the engine arguments it got."""
    calls: list[dict[str, Any]] = []

    def run(plan: Any, folder: Path, **kw: Any) -> engine.SweepRun:
        calls.append(kw)
        return engine.run_serial(plan, folder, resume=kw["resume"])

    monkeypatch.setattr(engine, "run_dask", run)
    return calls


def test_the_arguments_and_their_defaults() -> None:
    args = _args("s.toml")
    assert (args.sweep, args.scheduler, args.workers, args.out, args.resume, args.quiet) == (
        "s.toml", None, None, None, False, False)
    args = _args("s.toml", "--scheduler", "tcp://h:8786", "--workers", "3", "--out", "o",
                 "--resume", "--quiet")
    assert (args.scheduler, args.workers, args.out, args.resume, args.quiet) == (
        "tcp://h:8786", 3, "o", True, True)
    assert (EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_INTERRUPTED) == (0, 1, 2, 130)
    assert command.PROG == "pcbf-rt"


def test_a_sweep_argument_is_a_file_or_a_shipped_sweeps_name(tmp_path: Path) -> None:
    local = tmp_path / "mine.toml"
    local.write_text("")
    assert sweep_path(str(local)) == local
    shipped = shipped_dir() / "sweeps" / "acc_campaign.toml"
    assert shipped.is_file()
    assert sweep_path("acc_campaign") == shipped == sweep_path("acc_campaign.toml")
    assert sweep_path("no_such_sweep") == Path("no_such_sweep")
    assert sweep_path("sub/acc_campaign") == Path("sub/acc_campaign")  # a path stays a path


@pytest.mark.parametrize(("argv", "message"), [
    (("--workers", "0"), "--workers 0: must be ≥ 1"),
    (("--workers", "2", "--scheduler", "tcp://127.0.0.1:1"),
     "--workers sets up a LocalCluster; with --scheduler the cluster has its own workers"),
])
def test_conflicting_options_are_usage_errors(tmp_path: Path, argv: tuple[str, ...],
                                              message: str) -> None:
    code, out, err = _run(str(_sweep(tmp_path, '"model.mu" = [0.1]')), *argv)
    assert (code, out, err) == (EXIT_USAGE, "", f"pcbf-rt: error: {message}\n")


def test_a_missing_or_bad_sweep_is_one_line_before_any_worker_starts(tmp_path: Path,
                                                                    serial: list) -> None:
    missing = tmp_path / "nope.toml"
    code, out, err = _run(str(missing), "--out", str(tmp_path / "o"))
    assert (code, out, err) == (EXIT_USAGE, "", f"pcbf-rt: error: {missing}: no such sweep "
                                                f"file\n")
    bad = _sweep(tmp_path, '"model.mu" = [0.1, -1.0]')
    code, out, err = _run(str(bad), "--out", str(tmp_path / "o"))
    assert code == EXIT_USAGE and out == ""
    assert err == (f"pcbf-rt: error: {bad}: case 1 (model.mu=-1, scenario.horizon=0.3): "
                   f"model.mu = -1.0: must be > 0\n")
    assert serial == [] and not (tmp_path / "o").exists()  # the precheck stopped it


def test_an_output_folder_that_cannot_take_the_sweep_is_a_usage_error(tmp_path: Path) -> None:
    """The real engine refuses the folder before it starts a cluster."""
    sweep = _sweep(tmp_path, '"model.mu" = [0.1]')
    taken = tmp_path / "taken"
    taken.write_text("x")
    code, _, err = _run(str(sweep), "--out", str(taken))
    assert (code, err) == (EXIT_USAGE, f"pcbf-rt: error: --out {taken}: exists and is not a "
                                       f"directory\n")
    held = tmp_path / "held"
    held.mkdir()
    (held / "cases.jsonl").write_text("")
    code, _, err = _run(str(sweep), "--out", str(held))
    assert code == EXIT_USAGE and err.startswith(
        f"pcbf-rt: error: --out {held}: already holds a sweep table; pass --resume")


def test_a_passing_sweep_exits_0_and_reports_what_it_wrote(tmp_path: Path,
                                                          serial: list) -> None:
    sweep, folder = _sweep(tmp_path, '"model.mu" = [0.1, 0.2]'), tmp_path / "o"
    code, out, err = _run(str(sweep), "--out", str(folder), "--workers", "3")
    assert (code, err) == (EXIT_OK, "")
    assert serial == [{"scheduler": None, "workers": 3, "resume": False, "bar": False,
                       "err": serial[0]["err"]}]  # no bar: the output is not a terminal
    lines = out.splitlines()
    assert re.fullmatch(r"s: 2 cases \(2 run, 0 already in the table, 0 duplicates\); 2 pass, "
                        r"0 fail, 0 errors; validated in \d+\.\d s, ran in \d+\.\d s "
                        r"\([\d.]+ cases/s\) on 1 workers", lines[0])
    names = ["cases.parquet", "cases.csv", "summary.json", "map.png", "latency_ecdf.png"]
    assert lines[1:] == [f"  wrote {folder / n}" for n in names]
    assert all((folder / n).is_file() for n in names)
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    assert (summary["sweep"], summary["cases"], summary["passed"], summary["failed"]) == (
        "s", 2, 2, 0)


def test_a_failing_case_exits_1_naming_the_counts(tmp_path: Path, serial: list) -> None:
    """limits.v_max = 0.001: the speed passes the counted limit within a few steps."""
    sweep, folder = _sweep(tmp_path, '"limits.v_max" = [4.0, 0.001]'), tmp_path / "o"
    code, out, err = _run(str(sweep), "--out", str(folder), "--quiet")
    assert code == EXIT_FAIL and out == ""  # quiet: nothing but errors
    assert err == (f"pcbf-rt: {sweep}: 1 cases failed, 0 raised, 0 lost (see "
                   f"{folder / 'summary.json'})\n")
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    assert [f["values"]["limits.v_max"] for f in summary["failing"]] == [0.001]


def test_an_interrupted_sweep_exits_130_and_says_how_to_continue(tmp_path: Path,
                                                                serial: list) -> None:
    """One Ctrl-C during the second case; the resumed sweep runs that case only."""
    PENDING["interrupts"] = 1
    base = (shipped_dir() / "acc_sudden_stop.toml").read_text(encoding="utf-8")
    base = base.replace('model = "acc"', 'model = "test_sweep_command:INTERRUPTING"')
    (tmp_path / "base.toml").write_text(base, encoding="utf-8")
    sweep = _sweep(tmp_path, '"model.mu" = [0.1, 0.2]', base="base.toml")
    folder = tmp_path / "o"
    code, _, err = _run(str(sweep), "--out", str(folder), "--quiet")
    assert code == EXIT_INTERRUPTED
    assert err == (f"\npcbf-rt: interrupted: 1 of 2 cases are in {folder / 'cases.parquet'}; "
                   f"continue with --resume\n")
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    assert summary["interrupted"] is True and summary["rows"] == 1
    code, out, err = _run(str(sweep), "--out", str(folder), "--resume", "--quiet")
    assert (code, out, err) == (EXIT_OK, "", "")
    assert [c["resume"] for c in serial] == [False, True]
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    assert (summary["ran"], summary["skipped"], summary["rows"], summary["passed"]) == (
        1, 1, 2, 2)
    assert summary["interrupted"] is False and PENDING["interrupts"] == 0
