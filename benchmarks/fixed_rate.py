"""The filter inside a fixed-rate control loop: deadline misses and jitter, both engines.

    python benchmarks/fixed_rate.py [--rate 1000] [--seconds 10] [--cpu 1] [--load-cpu 0]
        [--no-load] [--spin-us 200] [--chunk 2] [--loops acc lmi] [--out benchmarks/results]
        [--stem NAME]

The loop runs pinned to one CPU (``os.sched_setaffinity``) while a load process spins a busy
Python loop pinned to the other. Each slot k has the release time t0 + k·T (T = 1/rate, an
absolute schedule): the loop sleeps (``time.sleep``, which is ``clock_nanosleep`` on Linux)
until ``--spin-us`` before the release, then busy-waits on ``time.perf_counter_ns`` to it, calls
the filter once and steps the plant. Recorded per slot: the wake-up error (wake − release),
the call's duration and the period error (this wake − the last wake − T).

* a *deadline miss* is a slot whose call ends after the slot's end (release + T);
* an *overrun* is a release the loop reaches only after that release's own slot has ended
  (it is skipped; the schedule stays absolute);
* *jitter* is the standard deviation and the largest absolute value of the period error, and
  the wake-up error's p99 and max.

The closed loops are the allocation check's endless ones (``pcbf_rt.bench.alloc``): the
adaptive cruise behind a sinusoid-on-ramp leader and the LMI example under its periodic
u_ref. Per loop, both engines run in alternating chunks of ``--chunk`` seconds until each has
``--seconds``, so a change of the machine's load hits both. Results (with the machine and
versions) go to ``<YYYY-MM-DD>-<machine>-fixed-rate.json`` and ``.md`` in ``--out`` (or
``--stem``.json/.md there).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from pcbf_rt.bench import machine
from pcbf_rt.bench.alloc import engine_filters
from pcbf_rt.bench.report import machine_lines

ENGINES = {"native": "pcbf_rt:native", "python": "pcbf_rt:daqp"}
LOOPS = {"acc": "acc_sinusoid_ramp_leader", "lmi": "lmi_double_integrator"}


def _spin(cpu: int) -> None:
    """The load: a busy loop pinned to ``cpu`` until terminated."""
    os.sched_setaffinity(0, {cpu})
    n = 0
    while True:
        n += 1


class Loop:
    """One filter's closed loop, advanced one call per slot."""

    def __init__(self, loop: str, engine: str) -> None:
        """Build the filter and warm it up (1000 calls, untimed)."""
        flt, dt, u_ref = engine_filters(ENGINES[engine])[LOOPS[loop]]
        self.flt, self.dt, self.u_ref, self.engine_text = flt, dt, u_ref, flt.engine
        self.x = np.zeros(2)
        self.i = 0
        for _ in range(1000):
            self.call()

    def call(self) -> None:
        """One filter call and one exact plant step under the held u."""
        t, dt = self.i * self.dt, self.dt
        u = float(self.flt(self.x, np.array([self.u_ref(t)]), t)[0])
        x0, x1 = self.x.tolist()
        self.x = np.array([x0 + x1 * dt + 0.5 * u * dt * dt, x1 + u * dt])
        self.i += 1


def run_chunk(loop: Loop, slots: int, period_ns: int, spin_ns: int) -> dict[str, Any]:
    """``slots`` releases of the absolute schedule; per slot wake error, call time [ns]."""
    pc, sleep = time.perf_counter_ns, time.sleep
    wake_err = np.zeros(slots, dtype=np.int64)
    call_ns = np.zeros(slots, dtype=np.int64)
    wakes = np.zeros(slots, dtype=np.int64)
    ran = np.zeros(slots, dtype=bool)
    start = pc() + period_ns
    k = 0
    while k < slots:
        release = start + k * period_ns
        now = pc()
        if now >= release + period_ns:  # this slot is already over: an overrun, skip it
            k += 1
            continue
        if release - now > spin_ns:
            sleep((release - now - spin_ns) / 1e9)
        while pc() < release:
            pass
        wake = pc()
        loop.call()
        end = pc()
        wake_err[k], call_ns[k], wakes[k], ran[k] = wake - release, end - wake, wake, True
        k += 1
    return {"wake_err": wake_err[ran], "call": call_ns[ran], "wakes": wakes[ran],
            "slots": np.arange(slots)[ran], "skipped": int(slots - ran.sum())}


def summarize(parts: list[dict[str, Any]], period_ns: int) -> dict[str, Any]:
    """Misses, overruns and jitter of one (loop, engine) over all its chunks [µs]."""
    wake = np.concatenate([p["wake_err"] for p in parts]) / 1e3
    call = np.concatenate([p["call"] for p in parts]) / 1e3
    period_err = []
    for p in parts:  # consecutive slots of one chunk only
        consecutive = np.diff(p["slots"]) == 1
        period_err.append((np.diff(p["wakes"])[consecutive] - period_ns) / 1e3)
    perr = np.concatenate(period_err)
    period_us = period_ns / 1e3
    misses = int(np.sum(wake + call > period_us))
    overruns = sum(int(p["skipped"]) for p in parts)
    slots = int(call.size) + overruns
    return {"slots": slots, "calls": int(call.size), "deadline_misses": misses,
            "miss_rate": misses / slots if slots else math.nan, "overruns": overruns,
            "call_p50_us": float(np.median(call)), "call_p99_us": float(np.percentile(call, 99)),
            "call_max_us": float(call.max()),
            "wake_err_mean_us": float(wake.mean()), "wake_err_p99_us":
                float(np.percentile(wake, 99)), "wake_err_max_us": float(wake.max()),
            "period_err_std_us": float(perr.std()),
            "period_err_max_abs_us": float(np.abs(perr).max()),
            "seconds": slots * period_ns / 1e9}


def measure(args: argparse.Namespace) -> dict[str, Any]:
    """Every (loop, engine) of ``args``, engines alternating in chunks (module doc)."""
    period_ns = round(1e9 / args.rate)
    chunk = max(1, round(args.chunk * args.rate))
    wanted = math.ceil(args.seconds * args.rate)
    out = []
    for name in args.loops:
        loops = {e: Loop(name, e) for e in args.engines}
        parts: dict[str, list[dict[str, np.ndarray]]] = {e: [] for e in loops}
        done = 0
        while done < wanted:
            n = min(chunk, wanted - done)
            for e, lp in loops.items():
                parts[e].append(run_chunk(lp, n, period_ns, args.spin_us * 1000))
            done += n
        for e, lp in loops.items():
            out.append({"loop": LOOPS[name], "engine": e, "engine_text": lp.engine_text,
                        **summarize(parts[e], period_ns)})
        print(f"fixed-rate: {name} done", file=sys.stderr)
    return {"records": out}


def markdown(doc: dict[str, Any]) -> str:
    """The report: settings, machine, one row per (loop, engine)."""
    s = doc["settings"]
    lines = [f"# The filter in a {s['rate']:g} Hz loop — {doc['created'][:10]}", "",
             f"Command: `{' '.join(doc['command'])}`. The loop pinned to CPU {s['cpu']}, "
             + (f"a busy-loop load process pinned to CPU {s['load_cpu']}" if s["load"]
                else "no load process")
             + f"; sleep to {s['spin_us']} µs before each release, then busy-wait; "
             f"engines alternating in chunks of {s['chunk']} s, ≥ {s['seconds']} s each; "
             f"scheduling policy {doc['policy']}.", "", "## Machine", "",
             *machine_lines(doc["machine"]), "",
             "## Results", "",
             "| loop | engine | slots | deadline misses | overruns | call p50 / p99 / max µs "
             "| wake-up error mean / p99 / max µs | period error std / max abs µs |",
             "|---|---|--:|--:|--:|--:|--:|--:|"]
    for r in doc["records"]:
        lines.append(
            f"| {r['loop']} | {r['engine']} | {r['slots']:,} | {r['deadline_misses']} "
            f"({100 * r['miss_rate']:.3g} %) | {r['overruns']} | {r['call_p50_us']:.3g} / "
            f"{r['call_p99_us']:.3g} / {r['call_max_us']:.3g} | {r['wake_err_mean_us']:.3g} / "
            f"{r['wake_err_p99_us']:.3g} / {r['wake_err_max_us']:.3g} | "
            f"{r['period_err_std_us']:.3g} / {r['period_err_max_abs_us']:.3g} |")
    lines += ["", "A deadline miss: the call ends after its slot (release + period). An "
              "overrun: a release reached only after its slot ended (skipped). Period error: "
              "the time between consecutive wake-ups minus the period.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line (module doc)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rate", type=float, default=1000.0, help="loop rate [Hz] (1000)")
    p.add_argument("--seconds", type=float, default=10.0, help="per (loop, engine) [s] (10)")
    p.add_argument("--chunk", type=float, default=2.0, help="engines alternate every [s] (2)")
    p.add_argument("--cpu", type=int, default=1, help="CPU of the loop (1)")
    p.add_argument("--load-cpu", type=int, default=0, help="CPU of the load process (0)")
    p.add_argument("--no-load", action="store_true", help="no load process")
    p.add_argument("--spin-us", type=int, default=200, help="busy-wait before a release [µs]")
    p.add_argument("--fifo", action="store_true",
                   help="ask for SCHED_FIFO (needs the privilege; recorded either way)")
    p.add_argument("--loops", nargs="+", choices=list(LOOPS), default=list(LOOPS))
    p.add_argument("--engines", nargs="+", choices=list(ENGINES), default=list(ENGINES))
    p.add_argument("--out", default="benchmarks/results", help="folder of the results")
    p.add_argument("--stem", default=None,
                   help="file name of the results without suffix (default "
                        "<YYYY-MM-DD>-<machine>-fixed-rate)")
    args = p.parse_args(argv)
    os.sched_setaffinity(0, {args.cpu})
    policy = "SCHED_OTHER"
    if args.fifo:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
            policy = "SCHED_FIFO 50"
        except OSError as exc:
            policy = f"SCHED_OTHER (SCHED_FIFO refused: {exc.strerror})"
    load = None
    if not args.no_load:
        load = mp.get_context("spawn").Process(target=_spin, args=(args.load_cpu,), daemon=True)
        load.start()
    doc: dict[str, Any] = {"created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                           "command": ["python", "benchmarks/fixed_rate.py",
                                       *(sys.argv[1:] if argv is None else argv)],
                           "machine": machine.describe(), "policy": policy,
                           "settings": {"rate": args.rate, "seconds": args.seconds,
                                        "chunk": args.chunk, "cpu": args.cpu,
                                        "load_cpu": args.load_cpu, "load": load is not None,
                                        "spin_us": args.spin_us}}
    try:
        doc.update(measure(args))
    finally:
        if load is not None:
            load.terminate()
            load.join()
    doc["machine"]["load_average_end"] = machine.load_average()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = args.stem or f"{doc['created'][:10]}-{machine.slug(doc['machine'])}-fixed-rate"
    (out / f"{stem}.json").write_text(json.dumps(doc, indent=1) + "\n")
    (out / f"{stem}.md").write_text(markdown(doc))
    print(markdown(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
