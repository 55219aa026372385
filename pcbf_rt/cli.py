"""The ``pcbf-rt`` command line (also ``python -m pcbf_rt``); reference in docs/cli.md.

    pcbf-rt replay CONFIG... [--backend NAME] [--dt SECONDS] [--out DIR] [--no-plot] [--quiet]
    pcbf-rt list
    pcbf-rt check CONFIG... [--quiet]
    pcbf-rt bench [--scenario NAME...] [--method NAME...] [--repeat N] [--quick] [--pin CPU] ...
    pcbf-rt export CONFIG --out DIR

Exit codes: 0 every scenario ran and no safety limit was violated (``check``: all valid);
1 a run completed with violations, or failed at run time; 2 usage or config error. Errors are
one line on stderr, never a traceback; every config is validated before anything runs or
is written.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
import sysconfig
import tomllib
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, NoReturn

import pcbf_rt
from pcbf_rt.errors import NativeEngineWarning
from pcbf_rt.replay_run import Progress, run_one, summary_line

if TYPE_CHECKING:
    from pcbf_rt.config import Scenario

PROG = "pcbf-rt"
EXIT_OK, EXIT_VIOLATION, EXIT_USAGE = 0, 1, 2


class UsageError(Exception):
    """A bad command line (reported as one line, exit 2)."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see {self.prog} --help)")


def shipped_dirs() -> tuple[Path, Path]:
    """Where the shipped configs can be, in order of preference.

    ``configs/`` of a source checkout (next to the package; also an editable install), then
    the installed data files of a wheel install (``<prefix>/share/pcbf_rt/configs``,
    pyproject's ``data-files``).
    """
    return (Path(pcbf_rt.__file__).resolve().parent.parent / "configs",
            Path(sysconfig.get_path("data")) / "share" / "pcbf_rt" / "configs")


def shipped_dir() -> Path:
    """The folder of the shipped configs: the first of :func:`shipped_dirs` that exists."""
    dirs = shipped_dirs()
    return next((d for d in dirs if d.is_dir()), dirs[0])


def _shown(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def resolve(config: str) -> Path:
    """A config argument as a path: an existing file, or the name of a shipped config."""
    path = Path(config)
    if path.exists() or "/" in config:
        return path
    shipped = shipped_dir() / f"{config.removesuffix('.toml')}.toml"
    return shipped if shipped.is_file() else path


def _load_all(configs: Sequence[str], err: IO[str], backend: str | None = None,
              dt: float | None = None, max_steps: int | None = None) -> list[Scenario] | None:
    """Validate every config; print one line per bad one and return None if any failed."""
    from pcbf_rt.config import load
    from pcbf_rt.errors import ConfigError

    scenarios, failed = [], False
    for arg in configs:
        try:
            scenario = load(resolve(arg), backend=backend, dt=dt)
            if max_steps is not None and max_steps != scenario.data["scenario"]["max_steps"]:
                from pcbf_rt.config import parse

                scenario = parse(scenario.raw, scenario.source, backend=backend, dt=dt,
                                 default_name=scenario.name, max_steps=max_steps)
            scenarios.append(scenario)
        except ConfigError as exc:
            print(f"{PROG}: error: {exc}", file=err)
            failed = True
    return None if failed else scenarios


def _check_dt(args: argparse.Namespace) -> None:
    if args.dt is not None and not (math.isfinite(args.dt) and args.dt > 0):
        raise UsageError(f"--dt = {args.dt!r}: must be a finite number of seconds > 0")


def cmd_replay(args: argparse.Namespace, out: IO[str], err: IO[str]) -> int:
    """``pcbf-rt replay``: run scenarios, write CSV, summary and figures."""
    _check_dt(args)
    plot = not args.no_plot
    if plot and importlib.util.find_spec("matplotlib") is None:
        raise UsageError("figures need matplotlib (pip install 'pcbf_rt[plot]'); or pass "
                         "--no-plot")
    scenarios = _load_all(args.configs, err, backend=args.backend, dt=args.dt,
                          max_steps=args.max_steps)
    if scenarios is None:
        return EXIT_USAGE
    seen: dict[str, str] = {}
    for s in scenarios:
        if s.name in seen:
            raise UsageError(f"{s.source} and {seen[s.name]} both name scenario {s.name!r}; "
                             f"their outputs would overwrite each other")
        seen[s.name] = s.source
    root = Path(args.out)
    if root.exists() and not root.is_dir():
        raise UsageError(f"--out {root}: exists and is not a directory")

    from pcbf_rt.errors import PcbfError

    code = EXIT_OK
    for scenario in scenarios:
        folder = root / scenario.name
        created = not folder.exists()
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UsageError(f"--out {root}: cannot create {folder}: {exc.strerror}") from None
        bar = Progress(scenario.name, err, enabled=not args.quiet)
        try:
            summary, written = run_one(scenario, folder, plot, bar)
        except OSError as exc:
            bar.close()
            raise UsageError(f"--out {root}: cannot write {exc.filename or folder}: "
                             f"{exc.strerror}") from None
        except Exception as exc:  # one line, no traceback; the other scenarios still run
            bar.close()
            what = str(exc) if isinstance(exc, PcbfError) else f"{type(exc).__name__}: {exc}"
            print(f"{PROG}: error: {scenario.source}: run failed: {what}", file=err)
            if created:
                for f in folder.iterdir():
                    f.unlink()
                folder.rmdir()
            code = EXIT_VIOLATION
            continue
        bar.close()
        bad = {k: v for k, v in summary["violations"].items() if v}
        unsafe = summary["unsafe_steps"]
        if bad or unsafe:
            code = EXIT_VIOLATION
            text = ", ".join([*(f"{k} ({v} samples)" for k, v in bad.items()),
                              *([f"unsafe ({unsafe} steps)"] if unsafe else [])])
            print(f"{PROG}: {scenario.source}: {scenario.name}: safety lost: {text}", file=err)
        if not args.quiet:
            print(summary_line(scenario, summary), file=out)
            for path in written:
                print(f"  wrote {_shown(path)}", file=out)
    return code


def cmd_check(args: argparse.Namespace, out: IO[str], err: IO[str]) -> int:
    """``pcbf-rt check``: validate configs without running them."""
    scenarios = _load_all(args.configs, err, max_steps=args.max_steps)
    if scenarios is None:
        return EXIT_USAGE
    if not args.quiet:
        for s in scenarios:
            print(f"ok {_shown(Path(s.source))}: {s.name} ({s.model.name}, {s.steps} steps of "
                  f"{s.dt:g} s, {s.backend})", file=out)
    return EXIT_OK


def cmd_list(args: argparse.Namespace, out: IO[str], err: IO[str]) -> int:
    """``pcbf-rt list``: the shipped configs and the registry's models, one line each."""
    from pcbf_rt.errors import ConfigError
    from pcbf_rt.models import registry

    folder = shipped_dir()
    files = sorted(folder.glob("*.toml")) if folder.is_dir() else []
    print(f"shipped configs ({_shown(folder)}; replay by path or by name):", file=out)
    if not files:
        print("  (none found)", file=out)
    rows = []
    for path in files:
        try:
            with path.open("rb") as fh:
                scenario = tomllib.load(fh).get("scenario", {})
            name = str(scenario.get("name", path.stem))
            text = f"[{scenario.get('model', '?')}] {scenario.get('description', '')}"
        except (OSError, tomllib.TOMLDecodeError) as exc:
            name, text = path.stem, f"(unreadable: {exc})"
        rows.append((name, text))
    width = max((len(n) for n, _ in rows), default=0)
    for name, text in rows:
        print(f"  {name:<{width}}  {text}", file=out)
    print("models (scenario.model; or 'package.module:function'):", file=out)
    for name in registry.names():
        try:
            spec = registry.get(name)
            text = spec.summary + ("" if spec.origin == "built-in" else f" [{spec.origin}]")
        except ConfigError as exc:
            text = f"(cannot load: {exc})"
        print(f"  {name:<{width}}  {text}", file=out)
    return EXIT_OK


def cmd_bench(args: argparse.Namespace, out: IO[str], err: IO[str]) -> int:
    """``pcbf-rt bench``: the latency benchmark harness (imported only when run)."""
    from pcbf_rt.bench.cli import run_from_args

    return run_from_args(args, out, err, [PROG, *sys.argv[1:]])


def cmd_sweep(args: argparse.Namespace, out: IO[str], err: IO[str]) -> int:
    """``pcbf-rt sweep``: a validation sweep on a Dask cluster (imported only when run)."""
    from pcbf_rt.sweep.command import run_from_args as run_sweep

    return run_sweep(args, out, err)


def cmd_export(args: argparse.Namespace, out: IO[str], err: IO[str]) -> int:
    """``pcbf-rt export``: write a config's filter as a standalone C library (docs/export.md)."""
    scenarios = _load_all([args.config], err)
    if scenarios is None:
        return EXIT_USAGE
    from pcbf_rt.native.export import ExportError, export

    try:
        done = export(scenarios[0], Path(args.out))
    except ExportError as exc:
        raise UsageError(f"{scenarios[0].source}: cannot export: {exc}") from None
    note = f" ({done.note})" if done.note else ""
    print(f"{done.scenario}: wrote {len(done.files)} files to {_shown(done.directory)}{note}; "
          f"build with: make -C {_shown(done.directory)} DAQP_DIR=<daqp sources>", file=out)
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (subcommands replay, list, check)."""
    parser = _Parser(prog=PROG, description="Replay PCBF-QP safety-filter scenarios from TOML "
                     "configs (see docs/cli.md).")
    parser.add_argument("--version", action="version", version=f"{PROG} {pcbf_rt.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    replay = sub.add_parser("replay", help="run scenarios; write trajectory.csv, summary.json "
                            "and figures to OUT/<scenario>/")
    replay.add_argument("configs", nargs="+", metavar="CONFIG",
                        help="config file, or the name of a shipped config (pcbf-rt list)")
    replay.add_argument("--backend", metavar="NAME", help="override filter.backend: daqp, "
                        "osqp, proxsuite, piqp or qpsolvers:<solver>")
    replay.add_argument("--dt", type=float, metavar="SECONDS",
                        help="override scenario.dt (control period and integration step)")
    replay.add_argument("--out", default="out", metavar="DIR",
                        help="output folder (default: out)")
    replay.add_argument("--no-plot", action="store_true", help="skip the PNG figures")
    replay.add_argument("--max-steps", type=int, metavar="N",
                        help="override scenario.max_steps (refuse longer runs)")
    replay.add_argument("--quiet", action="store_true",
                        help="print nothing but errors (no progress bar, no paths)")
    replay.set_defaults(run=cmd_replay)

    lst = sub.add_parser("list", help="the shipped configs and models, one line each")
    lst.set_defaults(run=cmd_list)

    check = sub.add_parser("check", help="validate configs without running them")
    check.add_argument("configs", nargs="+", metavar="CONFIG",
                       help="config file, or the name of a shipped config")
    check.add_argument("--quiet", action="store_true", help="print nothing but errors")
    check.add_argument("--max-steps", type=int, metavar="N",
                       help="override scenario.max_steps (refuse longer runs)")
    check.set_defaults(run=cmd_check)

    from pcbf_rt.bench.cli import add_arguments as bench_arguments  # options only; light

    bench = sub.add_parser("bench", help="latency benchmark harness: percentiles per method, "
                           "side by side (see docs/benchmarks.md)")
    bench_arguments(bench)
    bench.set_defaults(run=cmd_bench)

    from pcbf_rt.sweep.command import add_arguments as sweep_arguments  # options only; light

    sweep = sub.add_parser("sweep", help="validation sweep of a base config over a grid and "
                           "random draws, on a Dask cluster (see docs/sweeps.md)")
    sweep_arguments(sweep)
    sweep.set_defaults(run=cmd_sweep)

    export = sub.add_parser("export", help="write a config's filter as a standalone C library "
                            "with a replay program (see docs/export.md)")
    export.add_argument("config", metavar="CONFIG",
                        help="config file, or the name of a shipped config")
    export.add_argument("--out", required=True, metavar="DIR", help="output folder")
    export.set_defaults(run=cmd_export)
    return parser


def main(argv: Sequence[str] | None = None, out: IO[str] | None = None,
         err: IO[str] | None = None) -> int:
    """Run the command line.

    Args:
        argv: Arguments without the program name (``sys.argv[1:]`` by default).
        out: Stream for normal output (stdout by default).
        err: Stream for errors and the progress bar (stderr by default).

    Returns:
        The exit code: 0 ok, 1 safety limits violated or a run failed, 2 usage/config error.
    """
    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        run: Callable[[argparse.Namespace, IO[str], IO[str]], int] | None = getattr(
            args, "run", None)
        if run is None:
            raise UsageError(f"choose a command: replay, check, list, bench, sweep or export "
                             f"(see {PROG} --help)")
        with warnings.catch_warnings():
            # the engine and why land in summary.json; stderr keeps one line per error
            warnings.simplefilter("ignore", NativeEngineWarning)
            return run(args, out, err)
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=err)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"\n{PROG}: interrupted", file=err)
        return 130
