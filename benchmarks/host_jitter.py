"""The machine's own latency tail: constant work timed the way the latency benchmark times a call.

    python benchmarks/host_jitter.py [--p50-us 5 10 20 40] [--calls 20000] [--rounds 5]
        [--gc on|off] [--pin CPU] [--out benchmarks/results] [--stem NAME]

The tail target of the latency benchmark (p99 ≤ 3× p50) is only meaningful where the machine
itself keeps constant work inside it. This control times a fixed pure-Python workload (a loop
of n small-integer additions, n calibrated so that its median is each ``--p50-us``) with
``time.perf_counter_ns`` around every call, and between calls does what the benchmark's replay
does between filter calls: a small NumPy step of a state vector. Nothing in the work varies
from call to call, so its p99/p50 is the machine's (scheduler, interrupts, caches, the
collector) and not the code's. The sizes run interleaved in ``--rounds`` rounds, so a change of
the machine's load hits all of them; the collector is on (as in the benchmark) unless
``--gc off``.

Results (with the machine and versions) go to ``<YYYY-MM-DD>-<machine>-host-jitter.json`` and
``.md`` in ``--out`` (or ``--stem``.json/.md there).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import gc
import json
import os
import sys
import time
from itertools import repeat
from pathlib import Path
from typing import Any

import numpy as np

from pcbf_rt.bench import machine
from pcbf_rt.bench.report import machine_lines

ROOT = Path(__file__).resolve().parents[1]


def work(n: int) -> int:
    """The constant workload: n small-integer additions in the interpreter (every value
    stays a cached small int, so the loop allocates nothing and its cost is linear in n)."""
    s = 0
    for _ in repeat(None, n):
        s = (s + 1) & 255
    return s


def _median_ns(n: int, calls: int) -> float:
    pc = time.perf_counter_ns
    ts = np.empty(calls)
    for i in range(calls):
        a = pc()
        work(n)
        ts[i] = pc() - a
    return float(np.median(ts))


def calibrate(p50_us: float) -> int:
    """The n whose median time is about ``p50_us`` [µs] (proportional refinements)."""
    n = 100
    for _ in range(4):
        n = max(1, round(n * p50_us * 1e3 / _median_ns(n, 1000)))
    return n


def timed(n: int, calls: int, out: np.ndarray) -> None:
    """Time ``calls`` calls of ``work(n)`` into ``out`` [ns], a NumPy step between calls."""
    pc = time.perf_counter_ns
    x = np.zeros(6)
    for i in range(calls):
        x = x + 0.01  # the replay's plant step between two timed calls
        a = pc()
        work(n)
        out[i] = pc() - a


def summary(p50_target: float, n: int, ns: np.ndarray) -> dict[str, Any]:
    """Percentiles [µs] of one size's timings and the tail ratio."""
    p50, p90, p99, p999 = (float(v) for v in np.percentile(ns, [50, 90, 99, 99.9]) / 1e3)
    return {"target_p50_us": p50_target, "n": n, "calls": int(ns.size), "p50_us": p50,
            "p90_us": p90, "p99_us": p99, "p999_us": p999, "max_us": float(ns.max()) / 1e3,
            "p99_over_p50": p99 / p50}


def markdown(doc: dict[str, Any]) -> str:
    """The results file's Markdown table."""
    lines = ["# Host jitter: constant work timed as the latency benchmark times a call", "",
             *machine_lines(doc["machine"]), f"- collector: {doc['gc']}, "
             f"{doc['rounds']} interleaved rounds", "",
             "| target p50 µs | n | calls | p50 µs | p90 µs | p99 µs | p99.9 µs | max µs | "
             "p99/p50 |", "|---|---|---|---|---|---|---|---|---|"]
    for r in doc["records"]:
        lines.append(f"| {r['target_p50_us']:g} | {r['n']} | {r['calls']} | {r['p50_us']:.2f} | "
                     f"{r['p90_us']:.2f} | {r['p99_us']:.2f} | {r['p999_us']:.2f} | "
                     f"{r['max_us']:.1f} | {r['p99_over_p50']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--p50-us", type=float, nargs="+", default=[5.0, 10.0, 20.0, 40.0])
    ap.add_argument("--calls", type=int, default=20_000, help="timed calls per size")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--gc", choices=("on", "off"), default="on")
    ap.add_argument("--pin", type=int, default=None)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    ap.add_argument("--stem", default=None)
    args = ap.parse_args(argv)
    if min(args.p50_us) <= 0 or args.calls < args.rounds or args.rounds < 1:
        ap.error("--p50-us must be > 0, --rounds ≥ 1 and --calls ≥ --rounds")
    if args.pin is not None:
        os.sched_setaffinity(0, {args.pin})
    info = machine.describe()
    sizes = [(p, calibrate(p)) for p in args.p50_us]
    per_round = args.calls // args.rounds
    buf = {n: np.empty(per_round * args.rounds) for _, n in sizes}
    if args.gc == "off":
        gc.disable()
    for r in range(args.rounds):
        for _, n in sizes:
            timed(n, per_round, buf[n][r * per_round:(r + 1) * per_round])
    gc.enable()
    doc = {"schema": "pcbf_rt.host_jitter/1", "created": _dt.datetime.now().isoformat(),
           "machine": {**info, "load_average_end": machine.load_average()},
           "gc": args.gc, "rounds": args.rounds,
           "records": [summary(p, n, buf[n]) for p, n in sizes]}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = args.stem or f"{_dt.date.today().isoformat()}-{machine.slug(info)}-host-jitter"
    js, md = out / f"{stem}.json", out / f"{stem}.md"
    js.write_text(json.dumps(doc, indent=1) + "\n")
    md.write_text(markdown(doc))
    for r in doc["records"]:
        print(f"p50 {r['p50_us']:7.2f} µs  p99 {r['p99_us']:7.2f} µs  "
              f"p99/p50 {r['p99_over_p50']:.2f}")
    print(f"wrote {js}\nwrote {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
