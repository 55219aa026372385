"""The ``pcbf-rt sweep`` command (reference: docs/sweeps.md).

    pcbf-rt sweep SWEEP.toml [--scheduler ADDRESS] [--workers N] [--out DIR] [--resume] [--quiet]

Exit codes as ``replay``: 0 every case passed; 1 some case failed its pass rule, raised at
run time, or was lost on the cluster; 2 usage or config error (one line, before any worker
starts for a bad key or value of an axis, before any case runs for any invalid case);
130 interrupted (the table keeps every finished case; ``--resume`` continues).
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
from typing import IO

PROG = "pcbf-rt"
EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``sweep`` subcommand's arguments."""
    parser.add_argument("sweep", metavar="SWEEP.toml",
                        help="sweep file, or the name of a shipped sweep (configs/sweeps)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run on the Dask cluster at this scheduler address (default: a "
                             "LocalCluster on this machine)")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="LocalCluster worker processes (default: one per core)")
    parser.add_argument("--out", metavar="DIR",
                        help="output folder (default: out/<sweep name>)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the sweep in DIR: skip cases already in its table")
    parser.add_argument("--quiet", action="store_true",
                        help="print nothing but errors (no progress bar, no summary)")


def sweep_path(arg: str) -> Path:
    """A sweep argument as a path: an existing file, or a shipped sweep's name."""
    from pcbf_rt.cli import shipped_dir

    path = Path(arg)
    if path.exists() or "/" in arg:
        return path
    shipped = shipped_dir() / "sweeps" / f"{arg.removesuffix('.toml')}.toml"
    return shipped if shipped.is_file() else path


def run_from_args(args: argparse.Namespace, out: IO[str], err: IO[str]) -> int:
    """Run ``pcbf-rt sweep`` (module doc)."""
    from pcbf_rt.errors import ConfigError

    def error(text: str) -> int:
        print(f"{PROG}: error: {text}", file=err)
        return EXIT_USAGE

    if args.workers is not None and args.workers < 1:
        return error(f"--workers {args.workers}: must be ≥ 1")
    if args.workers is not None and args.scheduler is not None:
        return error("--workers sets up a LocalCluster; with --scheduler the cluster has "
                     "its own workers")
    missing = [m for m in ("distributed", "pyarrow", "tomli_w")
               if importlib.util.find_spec(m) is None]
    if missing:
        return error(f"sweeps need {', '.join(missing)}: pip install 'pcbf_rt[sweep]'")
    from pcbf_rt.sweep import engine, report
    from pcbf_rt.sweep.spec import load_sweep

    try:
        plan = load_sweep(sweep_path(args.sweep))
        folder = Path(args.out) if args.out else Path("out") / plan.name
        engine.precheck(plan)
        result = engine.run_dask(plan, folder, scheduler=args.scheduler, workers=args.workers,
                                 resume=args.resume, bar=not args.quiet and out.isatty(),
                                 err=err)
    except (ConfigError, engine.SweepError) as exc:
        return error(str(exc))
    data = report.summary(plan, result)
    report.write_summary(data, folder / "summary.json")
    written = [folder / "cases.parquet", folder / "cases.csv", folder / "summary.json"]
    if importlib.util.find_spec("matplotlib") is not None:
        written += report.write_figures(plan, result.rows, folder)
    if not args.quiet:
        rate = f"{data['cases_per_s']:.2f} cases/s" if data["cases_per_s"] else "no cases run"
        print(f"{plan.name}: {plan.cases} cases ({result.ran} run, {result.skipped} already "
              f"in the table, {result.duplicates} duplicates); {data['passed']} pass, "
              f"{data['failed']} fail, {data['errors']} errors; validated in "
              f"{result.validate_s:.1f} s, ran in {result.wall_s:.1f} s ({rate}) on "
              f"{result.workers} workers", file=out)
        for path in written:
            print(f"  wrote {path}", file=out)
    if result.interrupted:
        print(f"\n{PROG}: interrupted: {len(result.rows)} of {plan.cases} cases are in "
              f"{folder / 'cases.parquet'}; continue with --resume", file=err)
        return EXIT_INTERRUPTED
    if data["failed"] or data["errors"] or result.lost:
        print(f"{PROG}: {plan.source}: {data['failed']} cases failed, {data['errors']} "
              f"raised, {result.lost} lost (see {folder / 'summary.json'})", file=err)
        return EXIT_FAIL
    return EXIT_OK
