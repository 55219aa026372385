"""One scenario's replay to files, as ``pcbf-rt replay`` runs it (docs/cli.md).

The progress bar, the trajectory streamed to CSV in chunks, the summary built chunk by chunk,
the figures from a decimated copy, and the one-line summary the command prints.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pcbf_rt.config import Scenario


class Progress:
    """A one-line progress bar on a terminal, shown only once a run has lasted a second."""

    def __init__(self, label: str, stream: IO[str], enabled: bool, delay: float = 1.0) -> None:
        self.label = label
        self.stream = stream
        self.enabled = enabled and stream.isatty()
        self.delay = delay
        self.start = time.perf_counter()
        self._next = self.start + delay
        self.shown = False

    def __call__(self, step: int, steps: int) -> None:
        """Redraw at most ten times a second (stepper callback)."""
        if not self.enabled:
            return
        now = time.perf_counter()
        if now < self._next and step < steps:
            return
        if now - self.start < self.delay:
            return
        self._next = now + 0.1
        width = 30
        done = int(width * step / steps)
        bar = "#" * done + "." * (width - done)
        self.stream.write(f"\r{self.label} [{bar}] {100 * step // steps:3d}% "
                          f"{step}/{steps} steps {now - self.start:5.1f} s")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        """Erase the bar."""
        if self.shown:
            self.stream.write("\r\033[K")
            self.stream.flush()


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.4g}"


IN_MEMORY_STEPS = 200_000
"""Replays of more steps stream their trajectory to disk in chunks of this many samples."""
PLOT_SAMPLES = 20_000
"""At most this many samples of a streamed replay are kept for its figures."""


def run_one(scenario: Scenario, folder: Path, plot: bool, bar: Progress
             ) -> tuple[dict[str, Any], list[Path]]:
    """Replay one scenario, streaming long runs (CSV and summary built chunk by chunk)."""
    from pcbf_rt import outputs

    csv_path = folder / "trajectory.csv"
    stream, builder = outputs.CsvStream(csv_path), outputs.SummaryBuilder(scenario)
    every = max(1, scenario.steps // PLOT_SAMPLES)
    kept: list[Any] = []

    def on_chunk(chunk: Any) -> None:
        stream.write(chunk)
        builder.add(chunk)
        if plot:
            kept.append(decimated(chunk, every))

    t0 = time.perf_counter()
    try:
        scenario.run(progress=bar, chunk=IN_MEMORY_STEPS, on_chunk=on_chunk)
    finally:
        stream.close()
    summary = builder.result(time.perf_counter() - t0)
    written = [csv_path, folder / "summary.json"]
    outputs.write_summary(summary, written[1])
    if plot and kept:
        from pcbf_rt import plots
        from pcbf_rt.stepper import concat

        written += plots.write_figures(scenario, concat(kept), folder)
    return summary, written


def decimated(chunk: Any, every: int) -> Any:
    """Every ``every``-th sample of a chunk (and its last one), for figures."""
    if every == 1:
        return chunk
    from pcbf_rt.stepper import pick

    idx = list(range(0, len(chunk.t), every))
    if chunk.last_chunk and idx[-1] != len(chunk.t) - 1:
        idx.append(len(chunk.t) - 1)
    return pick(chunk, idx)


def summary_line(scenario: Scenario, summary: dict[str, Any]) -> str:
    """The one-line summary of a replay (printed by ``replay``)."""
    rho = {k: v for k, v in summary["min_rho"].items() if k in scenario.layout.rho_names}
    lam = {k: v for k, v in summary["min_rho"].items() if k in scenario.layout.lmi_names}
    engine = summary.get("engine", "").split(":", 1)[0]
    on = f"{scenario.backend} ({engine})" if engine else scenario.backend
    parts = [f"{scenario.name}: {summary['steps']} steps of {scenario.dt:g} s on "
             f"{on} in {summary.get('wall_s', 0.0):.2f} s; min h = "
             f"{_fmt(summary['min_h'])}"]
    for label, values in (("min ρ", rho), ("min λ_min", lam)):
        if values:
            worst = min(values, key=lambda n: math.inf if values[n] is None else values[n])
            parts.append(f"{label} = {_fmt(values[worst])} ({worst})")
    us = summary["solve_us"]
    parts.append(f"violations: {sum(summary['violations'].values())}, unsafe steps: "
                 f"{summary['unsafe_steps']}; solve p50 {_fmt(us['p50'])} µs, p99 "
                 f"{_fmt(us['p99'])} µs")
    return ", ".join(parts)
