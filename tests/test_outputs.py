"""What a replay writes (pcbf_rt.outputs): paths of every kind, chunked CSV, the summary."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt.config import load
from pcbf_rt.outputs import CsvStream, SummaryBuilder, summarize, write_csv, write_summary
from pcbf_rt.stepper import concat

ROOT = Path(__file__).resolve().parent.parent


class _Fspath:
    """A minimal os.PathLike that is neither str nor Path."""

    def __init__(self, path: Path) -> None:
        self._path = path

    def __fspath__(self) -> str:
        return str(self._path)


@pytest.fixture(scope="module")
def run():
    scenario = load(ROOT / "configs" / "acc_sudden_stop.toml")
    return scenario, scenario.run()


@pytest.mark.parametrize("kind", ["str", "path", "pathlike"])
def test_write_csv_and_summary_accept_str_path_and_pathlike(run, tmp_path: Path,
                                                            kind: str) -> None:
    scenario, traj = run
    wrap = {"str": str, "path": Path, "pathlike": _Fspath}[kind]
    write_csv(traj, wrap(tmp_path / "t.csv"))
    write_summary(summarize(scenario, traj), wrap(tmp_path / "s.json"))
    with (tmp_path / "t.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) == 1 + len(traj.t)
    assert json.loads((tmp_path / "s.json").read_text())["steps"] == len(traj.t) - 1
    assert isinstance(wrap(tmp_path), (str, os.PathLike))


def test_a_chunked_csv_and_summary_equal_the_whole_ones(run, tmp_path: Path) -> None:
    """Streaming chunk by chunk writes the same bytes and the same summary numbers."""
    scenario, _ = run
    chunks = []
    stream = CsvStream(tmp_path / "chunked.csv")
    builder = SummaryBuilder(scenario)

    def on_chunk(part) -> None:
        chunks.append(part)
        stream.write(part)
        builder.add(part)

    scenario.run(chunk=97, on_chunk=on_chunk)
    stream.close()
    assert len(chunks) > 10
    whole = concat(chunks)
    write_csv(whole, tmp_path / "whole.csv")
    assert (tmp_path / "chunked.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()
    a, b = builder.result(None), summarize(scenario, whole)
    for key in ("steps", "min_h", "min_rho", "violations", "unsafe_steps"):
        assert a[key] == b[key], key
    assert a["min_h"] == pytest.approx(float(np.min(whole.h)), abs=0.0)
