"""What a replay writes: ``trajectory.csv`` and ``summary.json`` (documented in docs/cli.md).

CSV columns, in order: ``t``; the state names; the parameter names; the measured inputs; the
scenario's recorded signals (e.g. the leader position ``d``); ``u_ref`` and the input names
(``u_ref.<input>`` when there are several inputs); each barrier piece; ``h`` (the composite
min, when there are several pieces); each ρ; each per-step report of the filter's row blocks
(LMI eigenvalues ``R1.eig0`` …); ``safe``; ``status``; ``solve_us``. One row per sample; the
last sample has no step, so its input, report, status and timing cells are ``nan`` / empty.

A long replay is written chunk by chunk (:class:`CsvStream`) and summarised as it goes
(:class:`SummaryBuilder`), so neither grows in memory with the horizon.
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path
from typing import IO, Any

import numpy as np

from pcbf_rt.config import Scenario
from pcbf_rt.stepper import Trajectory

VERSIONED_PACKAGES = ("pcbf_rt", "numpy", "scipy", "casadi", "daqp", "osqp", "proxsuite", "piqp",
                      "qpsolvers")
"""Packages whose installed versions a summary records."""

PathLike = str | os.PathLike[str]


def _composite(traj: Trajectory) -> bool:
    return len(traj.piece_names) > 1 and "h" not in traj.piece_names


def _input_columns(traj: Trajectory) -> tuple[list[str], list[str]]:
    names = list(traj.input_names)
    if len(names) == 1:
        return ["u_ref"], names
    return [f"u_ref.{n}" for n in names], names


def columns(traj: Trajectory) -> list[str]:
    """The CSV header of ``traj``."""
    ref, inp = _input_columns(traj)
    return ["t", *traj.state_names, *traj.param_names, *traj.measured_names, *traj.signals,
            *ref, *inp, *traj.piece_names, *(["h"] if _composite(traj) else []),
            *traj.rho_names, *traj.report_names, "safe", "status", "solve_us"]


def _rows(traj: Trajectory) -> Iterator[list[Any]]:
    parts = [traj.t[:, None], traj.x, traj.k, traj.w, *[v[:, None] for v in traj.signals.values()],
             traj.u_ref, traj.u, traj.pieces]
    if _composite(traj):
        parts.append(traj.h[:, None])
    parts += [traj.rho, traj.reports]
    numbers = np.hstack(parts).tolist()
    for row, safe, status, us in zip(numbers, traj.safe.tolist(), traj.status,
                                     traj.solve_us.tolist(), strict=True):
        yield [*map(repr, row), int(safe), status, repr(us)]


class CsvStream:
    """``trajectory.csv`` written chunk by chunk (header with the first chunk)."""

    def __init__(self, path: PathLike) -> None:
        self.path = Path(path)
        self._fh: IO[str] | None = None
        self._writer: Any = None

    def write(self, traj: Trajectory) -> None:
        """Append a chunk (or a whole trajectory)."""
        if self._fh is None:
            self._fh = self.path.open("w", newline="", encoding="utf-8")
            self._writer = csv.writer(self._fh, lineterminator="\n")
            self._writer.writerow(columns(traj))
        self._writer.writerows(_rows(traj))

    def close(self) -> None:
        """Flush and close the file."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def write_csv(traj: Trajectory, path: PathLike) -> None:
    """Write ``traj`` as CSV (shortest round-trip float text, ``nan`` for missing)."""
    stream = CsvStream(path)
    try:
        stream.write(traj)
    finally:
        stream.close()


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _min(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(finite.min()) if finite.size else math.inf


def versions() -> dict[str, str | None]:
    """Installed versions of Python, pcbf_rt and the numeric and solver packages."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in VERSIONED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


class SummaryBuilder:
    """The summary of a run, accumulated chunk by chunk (:meth:`add`), then :meth:`result`."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.steps = 0
        self.min_h = math.inf
        self.min_pieces: dict[str, float] = {}
        self.min_rho: dict[str, float] = {}
        self.violations: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.unsafe_samples = self.unsafe_steps = 0
        self.max_slack = 0.0
        self.backtracks = self.misses = self.rounds = 0
        self.engine = ""
        self._solve: list[np.ndarray] = []
        self.final: dict[str, Any] = {}

    def add(self, traj: Trajectory) -> None:
        """Fold one chunk (or a whole trajectory) in."""
        self.engine = self.engine or traj.engine
        n = traj.steps
        self.steps += n
        self.min_h = min(self.min_h, _min(traj.h))
        for j, name in enumerate(traj.piece_names):
            self.min_pieces[name] = min(self.min_pieces.get(name, math.inf),
                                        _min(traj.pieces[:, j]))
        for i, name in enumerate(traj.rho_names):
            self.min_rho[name] = min(self.min_rho.get(name, math.inf), _min(traj.rho[:, i]))
        for j, name in enumerate(traj.report_names):
            if name.endswith(".eig0"):
                key = name[:-len(".eig0")]
                self.min_rho[key] = min(self.min_rho.get(key, math.inf), _min(traj.reports[:, j]))
        for key, v in self.scenario.violations(traj).items():
            self.violations[key] = self.violations.get(key, 0) + v
        for s in traj.status[:n]:
            self.counts[s] = self.counts.get(s, 0) + 1
        self.unsafe_samples += int(np.sum(~traj.safe))
        status = np.array(traj.status[:n], dtype=object)
        self.unsafe_steps += int(np.sum((status == "unsafe") | ~traj.safe[:n]))
        if n:
            self.max_slack = max(self.max_slack, float(np.max(traj.slack[:n])))
        self.backtracks += int(np.sum(traj.guard_scale[:n] < 1.0))
        self.misses += int(np.sum(traj.deadline_missed[:n]))
        self.rounds += int(np.sum(traj.rounds[:n]))
        self._solve.append(traj.solve_us[:n].astype(np.float32))
        if traj.last_chunk and len(traj.t):
            last = len(traj.t) - 1
            self.final = {
                "t": float(traj.t[last]),
                "state": dict(zip(traj.state_names, traj.x[last].tolist(), strict=True)),
                "parameter": dict(zip(traj.param_names, traj.k[last].tolist(), strict=True)),
                "safe": bool(traj.safe[last]),
            }

    def result(self, wall_s: float | None = None) -> dict[str, Any]:
        """The JSON-ready summary (fields documented in docs/cli.md)."""
        sc = self.scenario
        solve = np.concatenate(self._solve) if self._solve else np.zeros(0)

        def stat(fn: Any) -> float | None:
            return _finite(float(fn(solve))) if solve.size else None

        out: dict[str, Any] = {
            "scenario": sc.name, "description": sc.description, "config": sc.source,
            "model": sc.model.name, "backend": sc.backend, "engine": self.engine, "dt": sc.dt,
            "horizon": self.final.get("t", sc.horizon), "steps": self.steps,
            "min_h": _finite(self.min_h),
            "min_pieces": {k: _finite(v) for k, v in self.min_pieces.items()},
            "min_rho": {k: _finite(v) for k, v in self.min_rho.items()},
            "violations": self.violations,
            "unsafe_steps": self.unsafe_steps,
            "unsafe_samples": self.unsafe_samples,
            "status_counts": self.counts,
            "max_slack": self.max_slack,
            "guard_backtracks": self.backtracks,
            "sample_exact_rounds": self.rounds,
            "deadline_misses": self.misses,
            "solve_us": {"p50": stat(lambda a: np.percentile(a, 50)),
                         "p99": stat(lambda a: np.percentile(a, 99)),
                         "max": stat(np.max), "mean": stat(np.mean)},
            "final": self.final,
            "versions": versions(),
        }
        if wall_s is not None:
            out["wall_s"] = wall_s
        return out


def summarize(scenario: Scenario, traj: Trajectory, wall_s: float | None = None
              ) -> dict[str, Any]:
    """The summary of one whole in-memory run (written as ``summary.json``)."""
    builder = SummaryBuilder(scenario)
    builder.add(traj)
    return builder.result(wall_s)


def write_summary(summary: dict[str, Any], path: PathLike) -> None:
    """Write a summary as indented JSON."""
    Path(path).write_text(json.dumps(summary, indent=2, ensure_ascii=False) + "\n",
                          encoding="utf-8")
