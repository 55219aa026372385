"""The harness's parent process: plan, spawn one worker per repetition, pool, evaluate.

Measurements never run in this process: every repetition is a fresh
``python -m pcbf_rt.bench.measure`` process (methods that need another environment, e.g.
``OSQP_ALGEBRA_BACKEND=builtin``, get their own process in the same repetition). Workers'
stdout goes to /dev/null (solvers print from C); their stderr is shown if one fails.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from pcbf_rt.bench import alloc, compile_time, machine, scaling, stats, targets
from pcbf_rt.bench.methods import REFERENCE, all_names, env_of, methods_for, unavailable, variant_of
from pcbf_rt.bench.scenarios import SCENARIO_NAMES, all_scenarios

SCHEMA = "pcbf_rt.bench/1"


class BenchError(Exception):
    """A bad benchmark request or a failed worker (reported as one line)."""


@dataclass
class Settings:
    """Everything a run needs (filled from the command line)."""

    scenarios: list[str] = field(default_factory=lambda: list(SCENARIO_NAMES))
    methods: list[str] | None = None
    repeat: int = 1
    quick: bool = False
    pin: int | None = None
    gc: bool = True
    alloc: bool = False
    alloc_calls: int = 1_000_000
    scaling: bool = False
    compile: bool = False
    extended: bool = False
    scaling_sizes: dict[str, list[int]] | None = None
    min_calls: int = 10_000
    budget: float = 4.0
    warmup: int = 200
    library: str = "worktree"
    argv: list[str] = field(default_factory=list)

    def apply_quick(self) -> None:
        """Shrink everything so a whole run takes about 30 s (replays truncated)."""
        self.min_calls, self.budget, self.warmup = 0, 0.0, 30
        self.alloc_calls = min(self.alloc_calls, 10_000)

    def apply_all(self) -> None:
        """Switch on everything the targets need besides the latency replays and DAQP alone.

        That is the allocation check, the scaling sweep and the compile times.
        """
        self.alloc = self.scaling = self.compile = True


def validate(s: Settings) -> tuple[dict[str, dict[str, list[str]]], list[dict[str, str]]]:
    """Check names and group the work: env key → scenario → methods.

    Returns:
        The groups, and the methods left out because they cannot run on this machine
        (``scenario``, ``method``, ``reason``).

    Raises:
        BenchError: Unknown scenario or method (listing the valid ones), a method that none
            of the chosen scenarios offers, or one asked for by name that cannot run here.
    """
    for name in s.scenarios:
        if name not in SCENARIO_NAMES:
            raise BenchError(f"unknown scenario {name!r}; allowed: {', '.join(SCENARIO_NAMES)}")
    known = all_names()
    for name in s.methods or []:
        if name not in known:
            raise BenchError(f"unknown method {name!r}; allowed: {', '.join(known)}")
        why = unavailable(name)
        if why is not None:
            raise BenchError(f"method {name!r} cannot run here: {why}")
    if s.repeat < 1:
        raise BenchError(f"--repeat must be ≥ 1, got {s.repeat}")
    if s.pin is not None and s.pin not in os.sched_getaffinity(0):
        raise BenchError(f"--pin {s.pin}: not an allowed CPU; allowed: "
                         f"{sorted(os.sched_getaffinity(0))}")
    scs = all_scenarios()
    groups: dict[str, dict[str, list[str]]] = {}
    used: set[str] = set()
    skipped: list[dict[str, str]] = []
    for name in s.scenarios:
        for m in methods_for(scs[name].example):
            if s.methods is None or m in s.methods:
                why = unavailable(m)
                if why is not None:
                    skipped.append({"scenario": name, "method": m, "reason": why})
                    continue
                key = json.dumps(env_of(m, name), sort_keys=True)
                groups.setdefault(key, {}).setdefault(name, []).append(m)
                used.add(m)
    for m in s.methods or []:
        if m not in used:
            raise BenchError(f"method {m!r} is not defined for the chosen scenarios")
    return groups, skipped


def snapshot(library: str, dest: Path) -> dict[str, Any]:
    """Freeze the library the workers import into ``dest/pcbf_rt``.

    Workers run with ``dest`` first on ``PYTHONPATH`` (and as working directory), so edits to
    the work tree during a long run cannot reach them.

    Args:
        library: ``"worktree"`` (a copy of the package as it is now) or a git revision, whose
            ``pcbf_rt/`` is taken from git with the harness (``pcbf_rt/bench``) of the work tree.
        dest: An empty directory.

    Returns:
        What was frozen (``library``, resolved ``commit``).

    Raises:
        BenchError: If the revision cannot be read from git.
    """
    import pcbf_rt

    pkg = Path(pcbf_rt.__file__).resolve().parent
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    commit = None
    if library == "worktree":
        shutil.copytree(pkg, dest / "pcbf_rt", ignore=ignore)
    else:
        try:
            commit = subprocess.run(["git", "rev-parse", "--verify", f"{library}^{{commit}}"],
                                    cwd=pkg.parent, capture_output=True, text=True,
                                    check=True).stdout.strip()
            blob = subprocess.run(["git", "archive", commit, "pcbf_rt"], cwd=pkg.parent,
                                  capture_output=True, check=True).stdout
        except (OSError, subprocess.CalledProcessError) as exc:
            raise BenchError(f"--library {library}: not a git revision of {pkg.parent} "
                             f"({exc})") from None
        with tarfile.open(fileobj=io.BytesIO(blob)) as tar:
            tar.extractall(dest, filter="data")
        shutil.copytree(pkg / "bench", dest / "pcbf_rt" / "bench", ignore=ignore,
                        dirs_exist_ok=True)
    return {"library": library, "commit": commit}


def _spawn(plan: dict[str, Any], env_extra: dict[str, str], err: IO[str]) -> dict[str, Any]:
    frozen = plan.get("frozen")
    with tempfile.TemporaryDirectory(prefix="pcbf-bench-") as tmp:
        plan_path, out_path = Path(tmp, "plan.json"), Path(tmp, "out.json")
        plan_path.write_text(json.dumps(plan))
        env = {**os.environ, **env_extra}
        if frozen:
            env["PYTHONPATH"] = os.pathsep.join(p for p in (frozen, env.get("PYTHONPATH"))
                                                if p)
        proc = subprocess.run([sys.executable, "-m", "pcbf_rt.bench.measure", str(plan_path),
                               str(out_path)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True, check=False,
                              cwd=frozen or None)
        if proc.returncode != 0 or not out_path.exists():
            tail = "\n".join(proc.stderr.strip().splitlines()[-15:])
            raise BenchError(f"worker ({plan.get('kind', 'latency')}) failed with exit code "
                             f"{proc.returncode}:\n{tail}")
        if proc.stderr.strip():
            print(proc.stderr.strip(), file=err)
        result: dict[str, Any] = json.loads(out_path.read_text())
        return result


def _pool(workers: list[dict[str, Any]], order: dict[str, list[str]]) -> list[dict[str, Any]]:
    """One record per (scenario, method) from every worker's raw runs."""
    raw: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for w in workers:
        for run in w["runs"]:
            raw.setdefault((run["scenario"], run["method"]), []).append({**run, "_w": w})
    ref_u = {sc: np.asarray(runs[0]["u"]) for (sc, m), runs in raw.items() if m == REFERENCE}
    acc = {(a["scenario"], a["method"]): a for w in workers for a in w["accuracy"]}
    out = []
    for sc, names in order.items():
        for name in names:
            runs = raw.get((sc, name))
            if not runs:
                continue
            lat = np.concatenate([np.asarray(r["latencies_ns"]) for r in runs])
            rec: dict[str, Any] = {"scenario": sc, "method": name, **stats.summarize(lat)}
            per = [stats.summarize(r["latencies_ns"]) for r in runs]
            rec.update({
                "p50_us_per_repeat": [p["p50_us"] for p in per],
                "p99_us_per_repeat": [p["p99_us"] for p in per],
                "replays_per_repeat": [r["replays"] for r in runs], "steps": runs[0]["steps"],
                "warmup": runs[0]["warmup"], "failures": sum(r["failures"] for r in runs),
                "non_optimal": sum(r["non_optimal"] for r in runs),
                "process": runs[0]["_w"].get("process", "main"),
                "ref_method": REFERENCE, "max_abs_du_ref": None})
            if sc in ref_u:
                u = np.asarray(runs[0]["u"])
                rec["max_abs_du_ref"] = float(np.max(np.abs(u - ref_u[sc][:len(u)])))
            a = acc.get((sc, name))
            rec["max_abs_du_sdp"] = None if a is None else a["max_abs_du_sdp"]
            rec["mean_abs_du_sdp"] = None if a is None else a["mean_abs_du_sdp"]
            rec["engine"] = runs[0].get("info", {}).get("engine")
            rec.update(_inner(runs))
            out.append(rec)
    floor = {(r["scenario"], variant_of(r["method"])): r["p50_us"] for r in out
             if r["method"].startswith("floor:daqp")}
    for r in out:
        f = floor.get((r["scenario"], variant_of(r["method"])))
        r["floor_method"] = None if f is None else f"floor:daqp{variant_of(r['method'])}"
        r["p50_over_floor"] = None if f is None else r["p50_us"] / f
    return out


def _inner(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The C-timed step and solve loop of a native method: p50/p99 pooled and per repeat."""
    if "c_step_ns" not in runs[0]:
        return {}
    out: dict[str, Any] = {}
    for key, label in (("c_step_ns", "c_step"), ("c_solve_ns", "c_solve")):
        pooled = stats.summarize(np.concatenate([np.asarray(r[key]) for r in runs]))
        out[f"{label}_p50_us"], out[f"{label}_p99_us"] = pooled["p50_us"], pooled["p99_us"]
        out[f"{label}_p50_us_per_repeat"] = [stats.summarize(r[key])["p50_us"] for r in runs]
    return out


def _pool_daqp(workers: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One DAQP-alone record per scenario from every worker's passes."""
    parts: dict[str, list[dict[str, Any]]] = {}
    for w in workers:
        for d in w.get("daqp_alone", []):
            parts.setdefault(d["scenario"], []).append(d)
    out = []
    for sc, ds in parts.items():
        step = stats.summarize(np.concatenate([np.asarray(d["per_step_ns"]) for d in ds]))
        solve = stats.summarize(np.concatenate([np.asarray(d["per_solve_ns"]) for d in ds]))
        out.append({"scenario": sc, "method": "daqp-alone", "n": step["n"],
                    "p50_us": step["p50_us"], "p99_us": step["p99_us"],
                    "mean_us": step["mean_us"],
                    "p50_us_per_repeat": [stats.summarize(d["per_step_ns"])["p50_us"]
                                          for d in ds],
                    "per_solve_p50_us": solve["p50_us"],
                    "solves_per_step": ds[0]["solves"] / ds[0]["steps"],
                    "cold_setups": ds[0]["cold_setups"],
                    "max_abs_dz": max(d["max_abs_dz"] for d in ds),
                    "max_abs_du_native": max(d["max_abs_du_native"] for d in ds),
                    "clock_overhead_ns": ds[0]["clock_overhead_ns"]})
    return out


def run(s: Settings, err: IO[str]) -> tuple[dict[str, Any], dict[tuple[str, str], Any]]:
    """Run the benchmark described by ``s``.

    Returns:
        The results document and the pooled raw latencies [ns] per (scenario, method).
    """
    groups, skipped = validate(s)
    if s.quick:
        s.apply_quick()
    doc: dict[str, Any] = {"schema": SCHEMA,
                           "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                           "command": s.argv, "machine": machine.describe(),
                           "unavailable": skipped}
    doc["config"] = {"scenarios": s.scenarios, "methods": s.methods, "repeat": s.repeat,
                     "quick": s.quick, "alloc": s.alloc, "alloc_calls": s.alloc_calls,
                     "scaling": s.scaling, "scaling_sizes": s.scaling_sizes,
                     "compile": s.compile, "pin": s.pin, "gc": s.gc,
                     "min_calls": s.min_calls, "budget_s": s.budget, "warmup": s.warmup,
                     "max_steps": 300 if s.quick else None}
    with tempfile.TemporaryDirectory(prefix="pcbf-bench-lib-") as frozen:
        doc["code"] = snapshot(s.library, Path(frozen))
        return _measure(s, groups, doc, frozen, err)


def _measure(s: Settings, groups: dict[str, dict[str, list[str]]], doc: dict[str, Any],
             frozen: str, err: IO[str]) -> tuple[dict[str, Any], dict[tuple[str, str], Any]]:
    workers = []
    t0 = time.perf_counter()
    for rep in range(s.repeat):
        for key, per_sc in groups.items():
            env_extra = json.loads(key)
            label = " ".join(f"{k}={v}" for k, v in env_extra.items()) or "main"
            plan = {"kind": "latency", "frozen": frozen, "repeat": rep, "methods": per_sc,
                    "process": label,
                    "pin": s.pin, "gc": s.gc, "warmup": s.warmup, "min_calls": s.min_calls,
                    "budget": s.budget, "max_steps": doc["config"]["max_steps"],
                    "accuracy": rep == 0 and not env_extra, "daqp_alone": True}
            print(f"bench: repeat {rep + 1}/{s.repeat}, {label} process ...", file=err)
            workers.append(_spawn(plan, env_extra, err))
    order: dict[str, list[str]] = {}
    for per_sc in groups.values():
        for sc, names in per_sc.items():
            order.setdefault(sc, []).extend(names)
    scs = all_scenarios()
    for sc in order:
        rank = {m: i for i, m in enumerate(methods_for(scs[sc].example))}
        order[sc].sort(key=rank.__getitem__)
    order = {sc: order[sc] for sc in s.scenarios if sc in order}
    doc["results"] = _pool(workers, order)
    doc["daqp_alone"] = _pool_daqp(workers)
    doc["workers"] = [{k: w[k] for k in ("repeat", "pid", "process", "affinity", "gc", "env",
                                         "load_before", "load_after", "wall_s",
                                         "timer_overhead_ns", "source_digest")}
                      for w in workers]
    digests = [w["source_digest"] for w in workers]
    digests += _optional_parts(s, doc, frozen, err)
    doc["code"].update({"source_digests": sorted(set(digests)), "workers": len(digests),
                        "consistent": len(set(digests)) == 1})
    doc["machine"]["load_average_end"] = machine.load_average()
    doc["wall_s"] = time.perf_counter() - t0
    doc["targets"] = targets.evaluate(doc)
    doc["gap"] = targets.gaps(doc)
    raw: dict[tuple[str, str], Any] = {}
    for w in workers:
        for r in w["runs"]:
            raw.setdefault((r["scenario"], r["method"]), []).extend(r["latencies_ns"])
    return doc, raw


def _optional_parts(s: Settings, doc: dict[str, Any], frozen: str, err: IO[str]) -> list[str]:
    """The allocation check, the scaling sweep and the compile times, as asked for.

    Returns:
        The source digest of every worker they ran.
    """
    digests = []
    if s.alloc:
        print(f"bench: allocation check ({s.alloc_calls:,} calls per filter) ...", file=err)
        plan = {"kind": "alloc", "frozen": frozen, "calls": s.alloc_calls, "pin": s.pin,
                "methods": list(alloc.METHODS)}
        part = _spawn(plan, {}, err)
        doc["alloc"] = part["alloc"]
        digests.append(part["source_digest"])
    if s.scaling:
        scaling_raw = []
        for rep in range(s.repeat):
            print(f"bench: scaling, repeat {rep + 1}/{s.repeat} ...", file=err)
            plan = {"kind": "scaling", "frozen": frozen, "pin": s.pin,
                    "steps": 100 if s.quick else 500, "warmup": 20 if s.quick else 50,
                    "extended": s.extended and not s.quick}
            sizes: dict[str, list[int]] = {}
            if s.quick:  # small sizes: a large OSQP replay or native build takes seconds alone
                sizes = {"pieces": [1, 16], "params": [2, 8], "lmi": [2]}
            sizes.update(s.scaling_sizes or {})  # the axes named; the others keep their sizes
            if sizes:
                plan["sizes"] = sizes
            part = _spawn(plan, {}, err)
            scaling_raw.append(part["scaling"])
            digests.append(part["source_digest"])
        doc["scaling"] = scaling.pool(scaling_raw)
        doc["crossover"] = {"p50_us": scaling.crossovers(doc["scaling"], "p50_us"),
                            "solver_p50_us": scaling.crossovers(doc["scaling"],
                                                                "solver_p50_us")}
        doc["marginal"] = scaling.marginal(doc["scaling"])
    if s.compile:
        models = list(compile_time.QUICK_MODELS if s.quick else compile_time.MODELS)
        phases = {}
        with tempfile.TemporaryDirectory(prefix="pcbf-bench-cache-") as cache:
            for phase in ("cold", "cached"):
                print(f"bench: compile time, {phase} cache ...", file=err)
                plan = {"kind": "compile", "frozen": frozen, "phase": phase, "models": models}
                part = _spawn(plan, {"PCBF_RT_CACHE": cache}, err)
                phases[phase] = part["compile"]
                digests.append(part["source_digest"])
                # a model whose first build failed has nothing cached: not tried again
                models = [m["model"] for m in part["compile"]["models"] if "error" not in m]
        doc["compile"] = compile_time.summarize(phases["cold"], phases["cached"])
    return digests
