"""Running a sweep: check, validate every case, run the ones not yet in the table.

1. On the client, before any worker starts (:func:`precheck`): case 0 (every varied key is
   in it), the first case of every grid value, and both ends of every uniform draw outside
   ``initial`` — a bad key or value fails here with its one-line error.
2. Phase 1 on the workers: every case is drawn and validated (:func:`pcbf_rt.sweep.execute.
   validate`); the first invalid case stops the sweep with its message before anything runs.
3. Phase 2 on the workers: every case whose key is not in the table yet runs on the worker
   that validated it (:func:`pcbf_rt.sweep.execute.run`); each result is appended to the
   journal as it arrives and the table is compacted at the end (and on Ctrl-C).

The engine is a Dask cluster (:class:`distributed.LocalCluster` with one single-threaded
worker process per core, or the scheduler at ``--scheduler``); :func:`run_serial` does the
same in this process.
"""

from __future__ import annotations

import copy
import logging
import os
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from pcbf_rt import config
from pcbf_rt.errors import ConfigError
from pcbf_rt.sweep import keypath
from pcbf_rt.sweep.cases import resolve
from pcbf_rt.sweep.execute import Invalid, Outcome, Validated, forget, run, validate
from pcbf_rt.sweep.spec import SweepPlan
from pcbf_rt.sweep.table import CaseTable
from pcbf_rt.sweep.values import Uniform

COMPACT_EVERY = 300.0
"""Seconds between compactions of the journal into the table during a long sweep."""


class SweepError(Exception):
    """A sweep cannot start (one line; exit 2): bad output folder or engine."""


@dataclass
class SweepRun:
    """What a sweep did.

    Attributes:
        cases: Cases in the sweep.
        ran: Cases run now.
        skipped: Cases already in the table (``--resume``).
        duplicates: Cases whose config equals an earlier case's (run once).
        lost: Cases whose task failed on the cluster (not in the table; a resume reruns).
        interrupted: Whether Ctrl-C stopped the sweep.
        wall_s: Wall time of phase 2 [s].
        validate_s: Wall time of phase 1 [s].
        engine: ``dask <address>`` or ``serial``.
        workers: Worker processes.
        rows: The table's rows at the end.
        redraws: Total (safe-set, require) start redraws.
        outcomes: Phase-2 results in arrival order (only when asked to keep them).
    """

    cases: int
    ran: int = 0
    skipped: int = 0
    duplicates: int = 0
    lost: int = 0
    interrupted: bool = False
    wall_s: float = 0.0
    validate_s: float = 0.0
    engine: str = "serial"
    workers: int = 1
    rows: list[dict[str, Any]] = field(default_factory=list)
    redraws: tuple[int, int] = (0, 0)
    outcomes: list[Outcome] = field(default_factory=list)


def precheck(plan: SweepPlan) -> None:
    """Validate case 0, the first case of each grid value and the ends of each uniform draw.

    Raises:
        ConfigError: The first error, one line naming the case (or the random entry).
    """
    first, _ = resolve(plan, 0)
    stride = plan.samples
    for _, values in reversed(plan.grid):
        for j in range(1, len(values)):
            resolve(plan, j * stride)
        stride *= len(values)
    for path, node in plan.random:
        if path.root in ("initial", "vars") or not isinstance(node, Uniform):
            continue
        for end, value in (("low", node.low), ("high", node.high)):
            cfg = copy.deepcopy(first.config)
            keypath.assign(cfg, path, value)
            config.parse(cfg, f"{plan.source}: [random] {path.text!r} at its {end} end "
                              f"{value:g} (with case 0's other values)")


def _order(plan: SweepPlan) -> list[str]:
    return list(plan.varied)


def _write_files(folder: Path, outcome: Outcome) -> None:
    key = outcome.row["key"]
    if outcome.trajectory is not None:
        _atomic(folder / "trajectories" / f"{key}.csv", outcome.trajectory)
    if outcome.config is not None:
        _atomic(folder / "cases" / f"{key}.toml", outcome.config)


def _atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _split(plan: SweepPlan, found: Sequence[Validated], done: set[str], result: SweepRun
           ) -> list[Validated]:
    """The validated cases still to run (first of each key; keys in the table skipped)."""
    todo, seen = [], set()
    safe = req = 0
    for v in sorted(found, key=lambda v: v.index):
        safe, req = safe + v.redraws_safe, req + v.redraws_require
        if v.key in seen:
            result.duplicates += 1
            continue
        seen.add(v.key)
        if v.key in done:
            result.skipped += 1
            continue
        todo.append(v)
    result.redraws = (safe, req)
    return todo


class Recorder:
    """Appends results to the table as they arrive; compacts now and then."""

    def __init__(self, plan: SweepPlan, folder: Path, table: CaseTable, result: SweepRun,
                 keep: bool, tick: Callable[[], None] | None = None) -> None:
        self.plan, self.folder, self.table, self.result = plan, folder, table, result
        self.keep, self.tick = keep, tick
        self._last = time.perf_counter()

    def __call__(self, outcome: Outcome) -> None:
        """Record one finished case."""
        self.table.append(outcome.row)
        _write_files(self.folder, outcome)
        self.result.ran += 1
        if self.keep:
            self.result.outcomes.append(outcome)
        if self.tick is not None:
            self.tick()
        if time.perf_counter() - self._last > COMPACT_EVERY:
            self.table.compact(_order(self.plan))
            self._last = time.perf_counter()


def run_serial(plan: SweepPlan, folder: Path, *, resume: bool = False, keep: bool = False
               ) -> SweepRun:
    """Run a sweep in this process (the same phases and table, no Dask)."""
    table, result = _open(folder, resume, plan)
    done = {r["key"] for r in table.rows()} if resume else set()
    t0 = time.perf_counter()
    found = []
    for i in range(plan.cases):
        res = validate(plan, i, frozenset(done))
        if isinstance(res, Invalid):
            forget()
            raise ConfigError(res.message)
        found.append(res)
    result.validate_s = time.perf_counter() - t0
    record = Recorder(plan, folder, table, result, keep)
    t0 = time.perf_counter()
    try:
        for v in _split(plan, found, done, result):
            record(run(plan, v.index, v.key))
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        forget()
        result.wall_s = time.perf_counter() - t0
        result.rows = table.compact(_order(plan))
    return result


def _open(folder: Path, resume: bool, plan: SweepPlan) -> tuple[CaseTable, SweepRun]:
    if folder.exists() and not folder.is_dir():
        raise SweepError(f"--out {folder}: exists and is not a directory")
    table = CaseTable(folder)
    if table.exists() and not resume:
        raise SweepError(f"--out {folder}: already holds a sweep table; pass --resume to "
                         f"continue it, or choose another folder")
    return table, SweepRun(cases=plan.cases)


@contextmanager
def dask_client(scheduler: str | None, workers: int | None) -> Iterator[Any]:
    """A Dask client: on a new LocalCluster, or connected to ``scheduler``."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise SweepError("sweeps need dask's distributed scheduler: pip install "
                         "'pcbf_rt[sweep]'") from None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=10)
        except OSError as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


class _Bar:
    """Dask's text progress bar over some futures, drawn from a background thread."""

    def __init__(self, futures: list[Any], client: Any, enabled: bool) -> None:
        self.thread: threading.Thread | None = None
        if not enabled or not futures:
            return
        from distributed.diagnostics.progressbar import TextProgressBar

        address = client.scheduler.address

        def draw() -> None:
            TextProgressBar(futures, scheduler=address, complete=True)

        self.thread = threading.Thread(target=draw, daemon=True)
        self.thread.start()

    def close(self) -> None:
        """Wait briefly for the bar to finish drawing."""
        if self.thread is not None:
            self.thread.join(timeout=2.0)
            sys.stdout.write("\n")
            sys.stdout.flush()


def run_dask(plan: SweepPlan, folder: Path, *, scheduler: str | None = None,
             workers: int | None = None, resume: bool = False, bar: bool = False,
             keep: bool = False, err: IO[str] | None = None) -> SweepRun:
    """Run a sweep on a Dask cluster (module doc). Raises ConfigError for an invalid case."""
    from distributed import as_completed

    table, result = _open(folder, resume, plan)
    done = {r["key"] for r in table.rows()} if resume else set()
    with dask_client(scheduler, workers) as client:
        info = client.scheduler_info()
        result.engine = f"dask {client.scheduler.address}"
        result.workers = len(info.get("workers", {}))
        plan_f, done_f = client.scatter([plan, frozenset(done)], broadcast=True, hash=False)
        token = uuid.uuid4().hex[:8]
        t0 = time.perf_counter()
        n = plan.cases
        futures = client.map(validate, [plan_f] * n, range(n), [done_f] * n,
                             key=[f"validate-{token}-{i}" for i in range(n)])
        progress = _Bar(futures, client, bar)
        found: list[Validated] = []
        try:
            for fut in as_completed(futures):
                try:
                    res = fut.result()
                except Exception as exc:  # the cluster could not run the task at all
                    client.cancel(futures)
                    raise SweepError(f"{plan.source}: a validation task failed on the "
                                     f"cluster: {type(exc).__name__}: {exc}") from None
                if isinstance(res, Invalid):
                    client.cancel(futures)
                    client.run(forget)
                    raise ConfigError(res.message)
                found.append(res)
        finally:
            progress.close()
            del futures
        result.validate_s = time.perf_counter() - t0
        todo = _split(plan, found, done, result)
        record = Recorder(plan, folder, table, result, keep)
        t0 = time.perf_counter()
        running = _submit_runs(client, plan_f, todo, token)
        progress = _Bar(running, client, bar)
        ac = as_completed(running)
        del running
        try:
            for fut in ac:
                try:
                    outcome = fut.result()
                except Exception as exc:  # a task the cluster gave up on (e.g. KilledWorker)
                    result.lost += 1
                    if err is not None:
                        print(f"pcbf-rt: warning: {plan.source}: a case was lost on the "
                              f"cluster ({type(exc).__name__}: {exc}); --resume reruns it",
                              file=err)
                    continue
                record(outcome)
                fut.release()
        except KeyboardInterrupt:
            result.interrupted = True
            ac.clear()
        finally:
            progress.close()
            result.wall_s = time.perf_counter() - t0
            result.rows = table.compact(_order(plan))
            try:
                client.run(forget)
            except Exception:  # the cluster may be gone already; nothing to free then
                pass
    return result


def _submit_runs(client: Any, plan_f: Any, todo: Sequence[Validated], token: str
                 ) -> list[Any]:
    """Phase-2 futures, each preferring the worker that validated its case."""
    by_worker: dict[str, list[Validated]] = {}
    for v in todo:
        by_worker.setdefault(v.worker, []).append(v)
    futures: list[Any] = []
    for worker, cases in by_worker.items():
        futures += client.map(run, [plan_f] * len(cases), [v.index for v in cases],
                              [v.key for v in cases], workers=[worker],
                              allow_other_workers=True,
                              key=[f"run-{token}-{v.index}" for v in cases])
    return futures
