"""Command line of the harness (reference in ``docs/benchmarks.md``).

``pcbf-rt bench …``, ``python benchmarks/bench.py …`` and ``python -m pcbf_rt.bench …`` take
the same options.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

NOTES = [
    "- `pcbf_rt:native` times `flt(x, u_ref, t)` of a `SafetyFilter(..., engine=\"native\")`: "
    "the argument checks in Python, then the whole step (evaluation of the rows, DAQP's "
    "solves, sample-exact and LMI rounds, verification, guard, margin carry) as one C call, "
    "then the record. `pcbf_rt:<backend>` is the same call on the Python engine "
    "(`engine=\"python\"`). `floor:daqp` is the same QP hand-written for this one problem "
    "(`pcbf_rt/bench/hand_acc.py`, `hand_lmi.py`, `hand_examples.py`, `hand_point_robot.py`): "
    "the same rows, warm `daqp.Model`, the same sample-exact margins, guard and k-update, no "
    "checks or records: the best a user can write in Python. `qpsolvers:*` use the "
    "hand-written rows with `qpsolvers.solve_qp` set up from scratch every call (tolerances "
    "as pcbf_rt's qpsolvers backend maps eps = 1e-9). `cvxpy:*` re-solve a parametrised (DPP) "
    "problem with `warm_start=True` and cvxpy's default solver settings: for the adaptive "
    "cruise the QP (rows at −∞ get the stand-in −1e6), for the LMI example the three LMIs as "
    "exact PSD constraints. `sdp:*` is the library's exact-SDP reference filter "
    "(`pcbf_rt.sdp.exact_filter`).",
    "- *C step* is the native step's own time, measured inside C around the whole step "
    "(`OUT_STEP_NS`); *DAQP alone* re-solves the QPs of the scenario's replay, recorded solve "
    "by solve, on a private DAQP workspace in the same order and times each update + solve "
    "inside C (`pcbf_rt/bench/daqp_alone.py`); `max_abs_dz` in the JSON shows the re-solves "
    "repeat the recorded solutions.",
    "- `cbfpy` (cbfpy_point_robot) times cbfpy's jitted `CBF.safety_filter(z, u_ref, z_obs)` "
    "and the conversion of its answer to NumPy, on the demo's configuration with "
    "`relax_qp=False` (the hard CBF-QP pcbf_rt solves) and `solver_tol=1e-9`. Every method of "
    "this scenario runs in one process with the environment cbfpy's demos set (64-bit JAX on "
    "CPU, single-threaded Eigen and BLAS), so its ratios are measured side by side. The "
    "pcbf_rt model pins its one parameter (k̇ = 0) and declares the barrier rows without "
    "sample-exact margins, so both solve the same QP.",
    "- OSQP and `OSQP_ALGEBRA_BACKEND`: without it, every `osqp.OSQP()` (which "
    "`qpsolvers.solve_qp` and cvxpy create per call) first tries to import the CUDA and MKL "
    "algebra builds and fails. A user does not set it, so `qpsolvers:osqp` and "
    "`cvxpy:OSQP` are measured without it (what users would write); the `:builtin` variants "
    "run in a separate process of the same repetition with `OSQP_ALGEBRA_BACKEND=builtin` "
    "to show the cost. pcbf_rt's own OSQP backend creates its solver once, so it is not "
    "affected.",
    "- `max abs Δu vs pcbf_rt:daqp` compares the closed-loop u sequences of the first "
    "replays (each method drives its own loop from the same start). `max abs u − u_SDP` "
    "(LMI) is measured on the same states: after each call of the method's own replay, "
    "Clarabel solves the exact SDP on that step's data (same non-LMI rows, the LMIs as PSD "
    "cones).",
    "- Miss rates: fraction of calls longer than 1000 µs (1 kHz) and 100 µs (10 kHz). "
    "Non-opt. = steps the library did not solve as intended (relaxed, hold or unsafe); "
    "failed = calls that raised (u = 0 applied).",
]
DEFAULT_DIR = "bench-results"
"""Where the full results go when no output option is given."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the harness options to ``p`` (shared by the CLI subcommand and the script)."""
    from pcbf_rt.bench.methods import all_names
    from pcbf_rt.bench.scenarios import SCENARIO_NAMES

    p.add_argument("--scenario", nargs="+", action="extend", metavar="NAME",
                   help=f"scenarios to replay (default: all): {', '.join(SCENARIO_NAMES)}")
    p.add_argument("--method", nargs="+", action="extend", metavar="NAME",
                   help=f"methods to time (default: all of each scenario): "
                        f"{', '.join(all_names())}")
    p.add_argument("--repeat", type=int, default=1, metavar="N",
                   help="repetitions, each in a fresh worker process (default 1)")
    p.add_argument("--quick", action="store_true",
                   help="about a minute: one replay per method truncated to 300 steps, short "
                        "warm-up, small scaling and allocation runs (not for publication)")
    p.add_argument("--pin", type=int, metavar="CPU",
                   help="pin worker processes to this CPU (os.sched_setaffinity)")
    p.add_argument("--gc", choices=("on", "off"), default="on",
                   help="garbage collector during timed replays (default on)")
    p.add_argument("--calls", type=int, default=10_000, metavar="N",
                   help="timed calls wanted per method and process (default 10000)")
    p.add_argument("--budget", type=float, default=4.0, metavar="SECONDS",
                   help="time cap per method and process; fewer whole replays if slower "
                        "(default 4)")
    p.add_argument("--warmup", type=int, default=200, metavar="STEPS",
                   help="untimed warm-up steps per method (default 200)")
    p.add_argument("--all", action="store_true",
                   help="everything the targets need: --alloc, --scaling and --compile too")
    p.add_argument("--alloc", action="store_true",
                   help="also run the tracemalloc check over --alloc-calls calls per engine")
    p.add_argument("--alloc-calls", type=int, default=1_000_000, metavar="N",
                   help="calls of the allocation check per filter (default 1000000; 10000 "
                        "with --quick)")
    p.add_argument("--scaling", action="store_true",
                   help="also run the scaling benchmark (engines and dense backends against "
                        "OSQP)")
    p.add_argument("--compile", action="store_true",
                   help="also measure the native engine's compile time (an empty cache, then "
                        "a cached one)")
    p.add_argument("--extended", action="store_true",
                   help="scaling: add the sizes past the default ranges")
    p.add_argument("--scaling-sizes", nargs="+", default=None, metavar="AXIS=N,N,...",
                   help="scaling: the sizes of these axes (pieces, params, lmi), e.g. "
                        "pieces=1,16,256; the others keep theirs")
    p.add_argument("--json", metavar="PATH",
                   help="write the results document (JSON); without --json, --markdown and "
                        f"--out both go to {DEFAULT_DIR}/<date>-<machine>[-quick].json/.md")
    p.add_argument("--markdown", metavar="PATH", help="write the Markdown report")
    p.add_argument("--plot", metavar="PATH",
                   help="write the latency ECDF PNG (and PATH-scaling.png with --scaling)")
    p.add_argument("--out", metavar="DIR",
                   help="write <date>-<machine>.json/.md/-latency.png (and -scaling.png; "
                        "the stem ends in -quick for --quick) into DIR, e.g. "
                        "benchmarks/results")
    p.add_argument("--library", default="worktree", metavar="REV",
                   help="library code to measure, frozen at start: 'worktree' (default, a "
                        "copy of the package as it is) or a git revision such as HEAD (its "
                        "pcbf_rt/ with this harness)")
    p.add_argument("--note", action="append", default=[], metavar="TEXT",
                   help="a line recorded in the results (e.g. how the command was run)")
    p.add_argument("--render", metavar="JSON",
                   help="measure nothing: re-render the Markdown of a results file (to "
                        "--markdown PATH or stdout)")


def _clean(obj: Any) -> Any:
    """JSON-safe copy: NaN/inf → None, NumPy scalars → Python."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _sizes(items: Sequence[str]) -> dict[str, list[int]]:
    """``AXIS=N,N,...`` items as {axis: sizes} (ValueError for a bad item or axis)."""
    from pcbf_rt.bench.synthetic import AXES

    out: dict[str, list[int]] = {}
    for item in items:
        axis, _, sizes = item.partition("=")
        if axis not in AXES:
            raise ValueError(f"unknown axis {axis!r}; allowed: {', '.join(AXES)}")
        out[axis] = sorted({int(v) for v in sizes.split(",") if v.strip()})
        if not out[axis] or min(out[axis]) < 1:
            raise ValueError(f"{item!r}: sizes must be positive integers")
    return out


def run_from_args(args: argparse.Namespace, out: IO[str], err: IO[str],
                  argv: Sequence[str]) -> int:
    """Run the harness for parsed ``args``; returns the exit code (0 ok, 2 bad request).

    Prints a short table (per scenario: each method's p50, p99 and p50 over the floor's; one
    line of targets met and missed) and the paths written to ``out``; the full report goes to
    the Markdown and JSON files.
    """
    from pcbf_rt.bench import figures, machine, report
    from pcbf_rt.bench.runner import BenchError, Settings, run
    from pcbf_rt.bench.scenarios import SCENARIO_NAMES

    if args.render:
        doc = json.loads(Path(args.render).read_text())
        text = report.markdown(doc)
        if args.markdown:
            Path(args.markdown).write_text(text)
        else:
            print(text, file=out)
        return 0
    s = Settings(scenarios=list(args.scenario or SCENARIO_NAMES), methods=args.method,
                 repeat=args.repeat, quick=args.quick, pin=args.pin, gc=args.gc == "on",
                 alloc=args.alloc, alloc_calls=args.alloc_calls, scaling=args.scaling,
                 extended=args.extended, min_calls=args.calls, budget=args.budget,
                 warmup=args.warmup, library=args.library, argv=list(argv),
                 compile=args.compile)
    if args.all:
        s.apply_all()
    if args.scaling_sizes:
        try:
            s.scaling_sizes = _sizes(args.scaling_sizes)
        except ValueError as exc:
            print(f"pcbf-rt bench: error: --scaling-sizes: {exc}", file=err)
            return 2
    wants_plot = args.plot is not None or args.out is not None
    if wants_plot:
        import importlib.util

        if importlib.util.find_spec("matplotlib") is None:
            print("pcbf-rt bench: error: figures need matplotlib (pip install "
                  "'pcbf_rt[plot]')", file=err)
            return 2
    try:
        outcome = run(s, err)
    except BenchError as exc:
        print(f"pcbf-rt bench: error: {exc}", file=err)
        return 2
    doc, raw = outcome
    doc["notes"] = [*NOTES, *(f"- {n}" for n in args.note)]
    paths: dict[str, Path] = {}
    stem_name = f"{time.strftime('%Y-%m-%d')}-{machine.slug(doc['machine'])}" \
        f"{'-quick' if args.quick else ''}"
    if args.out:
        stem = Path(args.out) / stem_name
        paths = {"json": stem.with_suffix(".json"), "markdown": stem.with_suffix(".md"),
                 "plot": Path(f"{stem}-latency.png")}
    for key in ("json", "markdown", "plot"):
        if getattr(args, key):
            paths[key] = Path(getattr(args, key))
    if "json" not in paths and "markdown" not in paths:
        stem = Path(DEFAULT_DIR) / stem_name
        paths.update({"json": stem.with_suffix(".json"), "markdown": stem.with_suffix(".md")})
    for path in paths.values():
        path.parent.mkdir(parents=True, exist_ok=True)
    if "plot" in paths:
        figures.ecdf_figure(doc, paths["plot"], raw)
        if doc.get("scaling"):
            base = str(paths["plot"]).removesuffix(".png").removesuffix("-latency")
            paths["scaling_plot"] = Path(f"{base}-scaling.png")
            figures.scaling_figure(doc, paths["scaling_plot"])
    text = report.markdown(_clean(doc))
    if "json" in paths:
        paths["json"].write_text(json.dumps(_clean(doc), indent=1) + "\n")
    if "markdown" in paths:
        paths["markdown"].write_text(text)
    print(report.short_table(_clean(doc)), file=out)
    for path in paths.values():
        print(f"wrote {path}", file=out)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m pcbf_rt.bench`` and ``benchmarks/bench.py``."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="pcbf-rt bench", description="Latency benchmark "
                                     "harness (see docs/benchmarks.md).")
    add_arguments(parser)
    args = parser.parse_args(args_list)
    return run_from_args(args, sys.stdout, sys.stderr, ["pcbf-rt", "bench", *args_list])
