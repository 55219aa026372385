"""What a replay writes: ``trajectory.csv`` and ``summary.json`` (documented in docs/cli.md).

CSV columns, in order: ``t``; the state names; the parameter names; ``u_ref`` and the input
names (``u_ref.<input>`` when there are several inputs); each barrier piece; ``h`` (the
composite min, when there are several pieces); each ρ; each per-step report of the filter's
row blocks (LMI eigenvalues ``R1.eig0`` …); ``status``; ``solve_us``. One row per sample; the last
sample has no step, so its input, report, status and timing cells are ``nan`` / empty.
"""

from __future__ import annotations

import csv
import json
import math
import platform
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from pcbf_rt.config import Scenario
from pcbf_rt.stepper import Trajectory

VERSIONED_PACKAGES = ("pcbf_rt", "numpy", "scipy", "daqp", "osqp", "proxsuite", "piqp",
                      "qpsolvers")
"""Packages whose installed versions a summary records."""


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
    return ["t", *traj.state_names, *traj.param_names, *ref, *inp, *traj.piece_names,
            *(["h"] if _composite(traj) else []), *traj.rho_names, *traj.report_names,
            "status", "solve_us"]


def _rows(traj: Trajectory) -> Iterator[list[Any]]:
    parts = [traj.t[:, None], traj.x, traj.k, traj.u_ref, traj.u, traj.pieces]
    if _composite(traj):
        parts.append(traj.h[:, None])
    parts += [traj.rho, traj.reports]
    numbers = np.hstack(parts).tolist()
    solve = traj.solve_us.tolist()
    for row, status, us in zip(numbers, traj.status, solve, strict=True):
        yield [*map(repr, row), status, repr(us)]


def write_csv(traj: Trajectory, path: Path) -> None:
    """Write ``traj`` as CSV (shortest round-trip float text, ``nan`` for missing)."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(columns(traj))
        writer.writerows(_rows(traj))


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _min(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.min()) if finite.size else None


def min_rho(traj: Trajectory) -> dict[str, float | None]:
    """Smallest value over the run of each ρ, and of λ_min of each LMI (its ``.eig0``)."""
    out = {name: _min(traj.rho[:, i]) for i, name in enumerate(traj.rho_names)}
    for j, name in enumerate(traj.report_names):
        if name.endswith(".eig0"):
            out[name[:-len(".eig0")]] = _min(traj.reports[:, j])
    return out


def versions() -> dict[str, str | None]:
    """Installed versions of Python, pcbf_rt and the numeric and solver packages."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in VERSIONED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def summarize(scenario: Scenario, traj: Trajectory, wall_s: float | None = None
              ) -> dict[str, Any]:
    """The summary of one run (written as ``summary.json``).

    Args:
        scenario: The scenario that ran.
        traj: Its trajectory.
        wall_s: Wall time of the run [s] (omitted when None).

    Returns:
        A JSON-ready dict; fields are documented in docs/cli.md.
    """
    steps = traj.steps
    solve = traj.solve_us[:steps]
    statuses = traj.status[:steps]
    counts: dict[str, int] = {}
    for s in statuses:
        counts[s] = counts.get(s, 0) + 1
    last = len(traj.t) - 1
    out: dict[str, Any] = {
        "scenario": scenario.name,
        "description": scenario.description,
        "config": scenario.source,
        "model": scenario.model.name,
        "backend": scenario.backend,
        "dt": scenario.dt,
        "horizon": float(traj.t[-1]),
        "steps": steps,
        "min_h": _min(traj.h),
        "min_pieces": {n: _min(traj.pieces[:, j]) for j, n in enumerate(traj.piece_names)},
        "min_rho": min_rho(traj),
        "violations": scenario.violations(traj),
        "status_counts": counts,
        "max_slack": float(np.max(traj.slack[:steps])) if steps else 0.0,
        "guard_backtracks": int(np.sum(traj.guard_scale[:steps] < 1.0)),
        "deadline_misses": int(np.sum(traj.deadline_missed[:steps])),
        "solve_us": {
            "p50": _finite(float(np.percentile(solve, 50))),
            "p99": _finite(float(np.percentile(solve, 99))),
            "max": _finite(float(np.max(solve))),
            "mean": _finite(float(np.mean(solve))),
        },
        "final": {
            "t": float(traj.t[last]),
            "state": dict(zip(traj.state_names, traj.x[last].tolist(), strict=True)),
            "parameter": dict(zip(traj.param_names, traj.k[last].tolist(), strict=True)),
        },
        "versions": versions(),
    }
    if wall_s is not None:
        out["wall_s"] = wall_s
    return out


def write_summary(summary: dict[str, Any], path: Path) -> None:
    """Write a summary as indented JSON."""
    path.write_text(json.dumps(summary, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
