"""One scenario's replay to files (pcbf_rt/replay_run.py): the progress bar, the decimated copy
for figures, the streamed run and its summary line."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt import replay_run
from pcbf_rt.config import load
from pcbf_rt.outputs import write_csv

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "acc_sudden_stop.toml"


def _without_wall_time(path: Path) -> list[list[str]]:
    """A trajectory CSV's rows without ``solve_us`` (a wall time, different every run)."""
    rows = list(csv.reader(path.read_text().splitlines()))
    drop = rows[0].index("solve_us")
    return [r[:drop] + r[drop + 1:] for r in rows]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_bar_draws_only_on_a_terminal_and_erases_itself() -> None:
    tty, pipe = _Terminal(), io.StringIO()
    for stream in (tty, pipe):
        bar = replay_run.Progress("run", stream, enabled=True, delay=0.0)
        bar(5, 10)
        bar(10, 10)
        bar.close()
    assert pipe.getvalue() == ""
    text = tty.getvalue()
    assert "run [" in text and "/10 steps" in text and " 100% " in text
    assert text.endswith("\r\x1b[K")


def test_the_bar_waits_for_its_delay_and_a_disabled_bar_never_draws() -> None:
    tty = _Terminal()
    late = replay_run.Progress("run", tty, enabled=True, delay=3600.0)
    late(5, 10)
    late.close()
    off = replay_run.Progress("run", tty, enabled=False, delay=0.0)
    off(5, 10)
    off.close()
    assert tty.getvalue() == "" and not late.shown and not off.shown


def test_a_decimated_chunk_keeps_every_nth_sample_and_the_last() -> None:
    traj = load(CONFIG).with_overrides(dt=0.01).run()
    n = len(traj.t)
    assert replay_run.decimated(traj, 1) is traj
    every = 7
    thin = replay_run.decimated(traj, every)
    expect = [*range(0, n, every), *([] if (n - 1) % every == 0 else [n - 1])]
    assert np.array_equal(thin.t, traj.t[expect])
    assert np.array_equal(thin.x, traj.x[expect])


def test_a_streamed_run_writes_what_one_in_memory_run_does(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """Chunks of 100 samples: the CSV equals the whole trajectory's, the summary counts every
    step once, and the summary line names its minima."""
    sc = load(CONFIG)
    whole = sc.run()
    monkeypatch.setattr(replay_run, "IN_MEMORY_STEPS", 100)
    bar = replay_run.Progress(sc.name, io.StringIO(), enabled=False)
    summary, written = replay_run.run_one(sc, tmp_path, plot=False, bar=bar)
    assert [p.name for p in written] == ["trajectory.csv", "summary.json"]
    write_csv(whole, tmp_path / "whole.csv")
    streamed, ref = (_without_wall_time(tmp_path / n) for n in ("trajectory.csv", "whole.csv"))
    assert len(streamed) == sc.steps + 2 and streamed == ref  # header + every sample
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["steps"] == summary["steps"] == sc.steps
    assert summary["min_h"] == pytest.approx(float(np.nanmin(whole.h)), rel=1e-12)
    line = replay_run.summary_line(sc, summary)
    assert line.startswith(f"{sc.name}: {sc.steps} steps of {sc.dt:g} s on daqp")
    assert "min h = " in line and "min ρ = " in line and "unsafe steps: 0" in line
