"""What a worker does with a case: validate it (phase 1), then run it (phase 2).

Each worker process keeps two caches, so that nothing compiled is ever sent over the wire:

* the scenarios it validated, by case key (phase 2 is sent to the worker that validated the
  case; a case run elsewhere — after a worker died, or moved for load balance — is drawn and
  validated again from the sweep, which gives the same case);
* compiled filters by *structure* (:func:`structure_key`: the model, its ``[model]`` table,
  the signals its build reads, ``scenario.dt`` and ``[filter]``). Cases of one structure
  share one filter, reset to the case's k(0) before each run (``SafetyFilter.reset``: a
  replay after it repeats a fresh filter's bit for bit). Per thread, least recently used
  dropped past :data:`FILTERS`.

A run is the replay's run (:meth:`pcbf_rt.config.Scenario.run` on the shared filter), its
summary the replay's ``summary.json`` (:class:`pcbf_rt.outputs.SummaryBuilder`), flattened
into one table row by :func:`row_of`.
"""

from __future__ import annotations

import json
import os
import tempfile
import threading
import time
from collections import OrderedDict
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pcbf_rt.errors import ConfigError, PcbfError
from pcbf_rt.sweep.cases import Case, resolve

if TYPE_CHECKING:
    from pcbf_rt.config import Scenario
    from pcbf_rt.filter import SafetyFilter
    from pcbf_rt.stepper import Trajectory
    from pcbf_rt.sweep.spec import SweepPlan

KEEP = 4096
"""Validated scenarios a worker process keeps for phase 2 (≈ 50 kB each)."""
FILTERS = 64
"""Compiled filters a worker thread keeps (≈ 35 kB each for the adaptive cruise)."""
DROPPED = ("scenario", "description", "config", "versions")
"""Summary fields that are the same for every case or name the file: not in the table."""

_lock = threading.Lock()
_validated: OrderedDict[tuple[str, int], tuple[Case, Scenario]] = OrderedDict()
_reads: dict[tuple[str, str, tuple[str, ...]], frozenset[str] | None] = {}
_local = threading.local()


@dataclass(frozen=True)
class Validated:
    """Phase 1 found the case valid.

    Attributes:
        index: The case.
        key: Its key (hash of its config).
        label: ``key=value, …``.
        values: Varied key path → value.
        redraws_safe: Starts redrawn as outside the safe set.
        redraws_require: Starts redrawn for a false ``require``.
        worker: Address of the worker holding the validated scenario.
    """

    index: int
    key: str
    label: str
    values: dict[str, Any]
    redraws_safe: int
    redraws_require: int
    worker: str


@dataclass(frozen=True)
class Invalid:
    """Phase 1 found the case invalid: its one-line message."""

    index: int
    message: str


@dataclass(frozen=True)
class Outcome:
    """Phase 2's result of one case.

    Attributes:
        row: The table row (:func:`row_of`).
        trajectory: ``trajectory.csv`` text, when the case is written (failing or all).
        config: The case's resolved config as TOML text, with the trajectory.
    """

    row: dict[str, Any]
    trajectory: str | None
    config: str | None


def worker_name() -> str:
    """The Dask worker's address, or ``pid <n>`` outside a Dask worker."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


def validate(plan: SweepPlan, index: int, done: frozenset[str] = frozenset()
             ) -> Validated | Invalid:
    """Phase 1: draw and validate case ``index``; keep its scenario unless already done."""
    try:
        case, scenario = resolve(plan, index)
    except ConfigError as exc:
        return Invalid(index, str(exc))
    except Exception as exc:  # a user's model code may raise anything: one line
        return Invalid(index, f"{plan.source}: case {index}: {type(exc).__name__}: {exc}")
    if case.key not in done:
        with _lock:
            _validated[case.key, index] = (case, scenario)
            while len(_validated) > KEEP:
                _validated.popitem(last=False)
    return Validated(index, case.key, case.label, case.values, case.redraws_safe,
                     case.redraws_require, worker_name())


def forget() -> int:
    """Drop every kept scenario (end of a sweep); returns how many were kept."""
    with _lock:
        n = len(_validated)
        _validated.clear()
    return n


def run(plan: SweepPlan, index: int, key: str) -> Outcome:
    """Phase 2: run case ``index`` (validated in phase 1 with key ``key``)."""
    t0 = time.perf_counter()
    with _lock:
        kept = _validated.pop((key, index), None)
    if kept is None:
        kept = resolve(plan, index)
        if kept[0].key != key:
            raise ConfigError(f"{plan.source}: case {index}: drew key {kept[0].key}, not "
                              f"{key}: the sweep or its base config changed during the sweep")
    case, scenario = kept
    return execute(plan, case, scenario, t0)


def case_task(plan: SweepPlan, index: int) -> Outcome:
    """Validate and run one case in one call (the unit the throughput benchmark times)."""
    t0 = time.perf_counter()
    case, scenario = resolve(plan, index)
    return execute(plan, case, scenario, t0)


def execute(plan: SweepPlan, case: Case, scenario: Scenario, t0: float) -> Outcome:
    """Run a validated case on its structure's filter and build its row."""
    from pcbf_rt.outputs import SummaryBuilder

    error = ""
    traj: list[Trajectory] | None = [] if plan.trajectories != "none" else None
    builder = SummaryBuilder(scenario)
    try:
        flt = filter_for(scenario)
        setup = time.perf_counter() - t0
        wall = _run(scenario, flt, builder, traj)
    except PcbfError as exc:
        error, setup, wall = str(exc), time.perf_counter() - t0, 0.0
    except Exception as exc:  # the user's code may raise anything: one line
        error, setup, wall = f"{type(exc).__name__}: {exc}", time.perf_counter() - t0, 0.0
    summary = builder.result(wall)
    row = row_of(case, summary, error, setup)
    write = traj is not None and (plan.trajectories == "all" or row["status"] != "pass")
    if not write:
        return Outcome(row, None, None)
    import tomli_w

    text = _csv(traj) if traj else None
    return Outcome(row, text, tomli_w.dumps(case.config))


def _run(scenario: Scenario, flt: SafetyFilter, builder: Any,
         keep: list[Trajectory] | None) -> float:
    """The replay's fixed-step run on ``flt`` (reset to k0); returns its wall time [s]."""
    from pcbf_rt.replay_run import IN_MEMORY_STEPS
    from pcbf_rt.stepper import simulate

    def on_chunk(chunk: Trajectory) -> None:
        builder.add(chunk)
        if keep is not None:
            keep.append(chunk)

    flt.reset(np.array(scenario.k0))
    t0 = time.perf_counter()
    simulate(flt, np.array(scenario.x0), scenario.horizon, scenario.reference(),
             measured=scenario.measured(), signals=scenario.recorded(),
             chunk=IN_MEMORY_STEPS, on_chunk=on_chunk)
    return time.perf_counter() - t0


def _csv(chunks: list[Trajectory]) -> str:
    from pcbf_rt.outputs import CsvStream

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "trajectory.csv"
        stream = CsvStream(path)
        try:
            for chunk in chunks:
                stream.write(chunk)
        finally:
            stream.close()
        return path.read_text(encoding="utf-8")


class _Reads(Mapping[str, Any]):
    """A read-only view of the signals that records which ones a model's build reads."""

    def __init__(self, data: Mapping[str, Any]) -> None:
        self._data = data
        self.read: set[str] = set()
        self.everything = False

    def __getitem__(self, name: str) -> Any:
        self.read.add(name)
        return self._data[name]

    def __iter__(self) -> Iterator[str]:
        self.everything = True
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)


def build_reads(scenario: Scenario) -> frozenset[str] | None:
    """The signals the model's build reads (None: it looked at all of them).

    Found once per model and set of signal names by building the model with a recording
    view of the signals; a build must read the same signals whatever its ``[model]`` values.
    """
    spec = scenario.model
    memo = (spec.name, spec.origin, tuple(sorted(scenario.signals)))
    if memo not in _reads:
        view = _Reads(scenario.signals)
        spec.build(scenario.params, view)
        _reads[memo] = None if view.everything else frozenset(view.read)
    return _reads[memo]


def structure_key(scenario: Scenario) -> str:
    """What decides the compiled filter: model, ``[model]``, build signals, dt, ``[filter]``.

    Everything else of a case — x(0), k(0), the horizon, the reference and measured inputs,
    ``[limits]`` — is given to the filter at run time or used after it.
    """
    reads = build_reads(scenario)
    signals = scenario.data.get("signals", {})
    picked = {"model": scenario.model.name, "origin": scenario.model.origin,
              "params": scenario.data["model"], "dt": scenario.dt,
              "filter": scenario.data["filter"],
              "signals": {n: v for n, v in signals.items() if reads is None or n in reads}}
    return json.dumps(picked, sort_keys=True, default=str, allow_nan=True)


def filter_for(scenario: Scenario) -> SafetyFilter:
    """This thread's compiled filter for the scenario's structure (compiled on first use)."""
    cache: OrderedDict[str, SafetyFilter] | None = getattr(_local, "filters", None)
    if cache is None:
        cache = _local.filters = OrderedDict()
    key = structure_key(scenario)
    flt = cache.get(key)
    if flt is None:
        flt = scenario.make_filter()
        cache[key] = flt
        while len(cache) > FILTERS:
            cache.popitem(last=False)
    else:
        cache.move_to_end(key)
    return flt


def _cell(value: Any) -> Any:
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return json.dumps(value, ensure_ascii=False)


def flatten(summary: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A summary's fields as ``a.b.c`` columns (:data:`DROPPED` left out at the top)."""
    out: dict[str, Any] = {}
    for k, v in summary.items():
        if not prefix and k in DROPPED:
            continue
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, f"{name}."))
        else:
            out[name] = v
    return out


def row_of(case: Case, summary: Mapping[str, Any], error: str, setup_s: float
           ) -> dict[str, Any]:
    """The table row of a run case.

    ``status`` is ``pass`` (no violation of a declared limit, no unsafe step or sample, every
    step ``optimal``), ``fail``, or ``error`` (the run raised: ``error`` says what).
    """
    counts = summary["status_counts"]
    non_optimal = summary["steps"] - counts.get("optimal", 0)
    violations = sum(summary["violations"].values())
    bad = violations or summary["unsafe_steps"] or summary["unsafe_samples"] or non_optimal
    status = "error" if error else "fail" if bad else "pass"
    return {"case": case.index, "key": case.key,
            **{k: _cell(v) for k, v in case.values.items()},
            "status": status, "error": error, "redraws_safe": case.redraws_safe,
            "redraws_require": case.redraws_require, "violations": violations,
            "non_optimal": non_optimal, **flatten(summary), "setup_s": setup_s,
            "worker": worker_name(), "pid": os.getpid()}
