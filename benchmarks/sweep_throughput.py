"""Throughput of a sweep: cases per second against the engine and the worker count.

The unit of work is one case of the shipped adaptive-cruise campaign
(``configs/sweeps/acc_campaign.toml``: every case its own leader, gains and step, so every
case is drawn, validated and compiled, then run): ``pcbf_rt.sweep.execute.case_task``. It runs

* in a serial loop in this process;
* on a plain ``multiprocessing`` pool of 2 processes (``imap_unordered``, chunksize 1);
* on a Dask LocalCluster of 1 and of 2 single-threaded worker processes (``client.map``);

and the whole ``pcbf-rt sweep`` pipeline (validate every case, then run it on the worker that
validated it, journal, Parquet) on 2 Dask workers. Dask's per-task overhead is measured with
no-op tasks on one worker. Results go to benchmarks/results/sweep-throughput.{json,md}.

    python benchmarks/sweep_throughput.py [--cases 2000]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import os
import shutil
import statistics
import sys
import tempfile
import time
from functools import partial
from importlib.metadata import version
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def _noop(i: int) -> int:
    return i


def _plan(cases: int) -> Any:
    from pcbf_rt.sweep.spec import load_sweep

    plan = load_sweep(ROOT / "configs" / "sweeps" / "acc_campaign.toml")
    return dataclasses.replace(plan, samples=cases)


def _task(plan: Any, i: int) -> tuple[float, float, str]:
    from pcbf_rt.sweep.execute import case_task

    row = case_task(plan, i).row
    return row["setup_s"], row["wall_s"], row["status"]


def serial(plan: Any) -> dict[str, Any]:
    _task(plan, 0)  # imports and first-call costs outside the timing, as for the pools
    t0 = time.perf_counter()
    out = [_task(plan, i) for i in range(plan.cases)]
    return _rate("serial loop", 1, plan.cases, time.perf_counter() - t0, out)


def pool(plan: Any, n: int) -> dict[str, Any]:
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(n) as p:
        list(p.imap_unordered(_noop, range(4 * n)))  # start-up and imports outside the timing
        p.map(partial(_task, plan), range(n))
        t0 = time.perf_counter()
        out = list(p.imap_unordered(partial(_task, plan), range(plan.cases), chunksize=1))
        wall = time.perf_counter() - t0
    return _rate(f"multiprocessing pool ({n})", n, plan.cases, wall, out)


def dask(plan: Any, n: int) -> dict[str, Any]:
    from distributed import Client, LocalCluster, as_completed

    with LocalCluster(n_workers=n, threads_per_worker=1, dashboard_address=None,
                      silence_logs=50) as cluster, Client(cluster) as client:
        client.gather(client.map(_task, [plan] * n, range(n), pure=False))  # warm
        plan_f = client.scatter(plan, broadcast=True)
        t0 = time.perf_counter()
        futures = client.map(_task, [plan_f] * plan.cases, range(plan.cases), pure=False)
        out = [f.result() for f in as_completed(futures)]
        wall = time.perf_counter() - t0
        overhead = _overhead(client)
    res = _rate(f"dask LocalCluster ({n})", n, plan.cases, wall, out)
    res["noop_task_us"] = overhead
    if n == 1:
        import dask

        with dask.config.set({"distributed.scheduler.worker-saturation": "inf"}), \
                LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None,
                             silence_logs=50) as cluster, Client(cluster) as client:
            client.gather(client.map(_noop, range(50), pure=False))
            res["noop_task_us_without_queuing"] = _overhead(client)
    return res


def _overhead(client: Any, tasks: int = 2000) -> float:
    """Wall time per no-op task on the cluster [µs] (submission to result, pipelined)."""
    t0 = time.perf_counter()
    client.gather(client.map(_noop, range(tasks), pure=False))
    return (time.perf_counter() - t0) / tasks * 1e6


def pipeline(plan: Any, n: int) -> dict[str, Any]:
    from pcbf_rt.sweep import engine

    folder = Path(tempfile.mkdtemp())
    try:
        t0 = time.perf_counter()
        result = engine.run_dask(plan, folder / "out", workers=n)
        wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    rows = result.rows
    out = {"method": f"pcbf-rt sweep pipeline, dask ({n})", "workers": n,
           "cases": plan.cases, "wall_s": round(wall, 2),
           "cases_per_s": round(plan.cases / wall, 2),
           "validate_s": round(result.validate_s, 2), "run_s": round(result.wall_s, 2),
           "run_cases_per_s": round(plan.cases / result.wall_s, 2),
           "passed": sum(r["status"] == "pass" for r in rows),
           "setup_s_mean": statistics.fmean(r["setup_s"] for r in rows),
           "note": "wall includes cluster start-up, both phases, journal, Parquet and CSV"}
    return out


def _rate(name: str, n: int, cases: int, wall: float,
          out: list[tuple[float, float, str]]) -> dict[str, Any]:
    return {"method": name, "workers": n, "cases": cases, "wall_s": round(wall, 2),
            "cases_per_s": round(cases / wall, 2),
            "case_s_mean": statistics.fmean(s + w for s, w, _ in out),
            "validate_compile_s_mean": statistics.fmean(s for s, _, _ in out),
            "run_s_mean": statistics.fmean(w for _, w, _ in out),
            "passed": sum(st == "pass" for _, _, st in out)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", type=int, default=2000)
    ap.add_argument("--out", default=str(RESULTS / "sweep-throughput"))
    args = ap.parse_args(argv)
    from pcbf_rt.bench.machine import describe, load_average

    machine = describe()
    machine["env"]["CC"] = os.environ.get("CC")
    machine["versions"].update({p: version(p) for p in ("dask", "distributed", "pyarrow")})
    plan = _plan(args.cases)
    runs = []
    for fn in (serial, partial(pool, n=2), partial(dask, n=1), partial(dask, n=2),
               partial(pipeline, n=2)):
        runs.append(fn(plan))
        runs[-1]["load_average_after"] = load_average()
        print(json.dumps(runs[-1]), flush=True)
    machine["load_average_end"] = load_average()
    by = {r["method"]: r for r in runs}
    ser = by["serial loop"]
    d1 = by["dask LocalCluster (1)"]
    derived = {
        "dask_per_task_overhead_us_noop": d1["noop_task_us"],
        "dask_per_task_overhead_us_noop_without_queuing": d1["noop_task_us_without_queuing"],
        "dask_per_case_overhead_us_vs_serial": round(
            (d1["wall_s"] - ser["wall_s"]) / args.cases * 1e6, 1),
        "per_case_cost_s": round(ser["case_s_mean"], 4),
        "speedup_dask_2_over_1": round(by["dask LocalCluster (2)"]["cases_per_s"]
                                       / d1["cases_per_s"], 3),
    }
    record = {"benchmark": "sweep throughput", "sweep": "configs/sweeps/acc_campaign.toml",
              "cases": args.cases, "machine": machine, "runs": runs, "derived": derived}
    Path(args.out + ".json").write_text(json.dumps(record, indent=1) + "\n")
    lines = [f"# Sweep throughput ({args.cases} adaptive-cruise campaign cases)", "",
             f"Machine: {machine['cpu_model']}, {machine['cores']} cores; Python "
             f"{machine['python']}; dask {machine['versions']['dask']}, pyarrow "
             f"{machine['versions']['pyarrow']}, daqp {machine['versions']['daqp']}; load "
             f"average {machine['load_average_start']} at the start, "
             f"{machine['load_average_end']} at the end.", "",
             "| method | workers | cases/s | wall [s] | validate + compile [ms/case] | "
             "run [ms/case] |", "|---|--:|--:|--:|--:|--:|"]
    for r in runs:
        lines.append(f"| {r['method']} | {r['workers']} | {r['cases_per_s']:.2f} | "
                     f"{r['wall_s']:.1f} | "
                     f"{1e3 * r.get('validate_compile_s_mean', float('nan')):.1f} | "
                     f"{1e3 * r.get('run_s_mean', float('nan')):.1f} |")
    lines += ["", f"Dask per-task overhead (no-op tasks, one worker): "
              f"{derived['dask_per_task_overhead_us_noop']:.0f} µs with the scheduler's "
              f"default task queuing (worker-saturation 1.1), "
              f"{derived['dask_per_task_overhead_us_noop_without_queuing']:.0f} µs without "
              f"it; Dask (1 worker) against "
              f"the serial loop: {derived['dask_per_case_overhead_us_vs_serial']:.0f} µs per "
              f"case; per-case cost {1e3 * derived['per_case_cost_s']:.1f} ms.", ""]
    Path(args.out + ".md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
