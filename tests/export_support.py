"""What the C-export tests share: DAQP's sources and one libdaqp.a kept in a cache, shipped
configs exported and built on first use next to their ``pcbf-rt replay`` CSV, and the CSV
comparison (tests/test_export.py's module doc states the tolerance)."""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
import subprocess
import sys
import sysconfig
import tarfile
import tempfile
from contextlib import redirect_stderr, suppress
from importlib.metadata import version
from pathlib import Path

import pytest

from pcbf_rt.cli import main as cli_main
from pcbf_rt.config import load
from pcbf_rt.native.codegen import runtime_dir
from pcbf_rt.native.export import ExportError, export

ROOT = Path(__file__).resolve().parent.parent
JOBS = "-j2"


def run(cmd: list[str], cwd: Path | None = None, env: dict[str, str] | None = None,
        timeout: float = 600) -> subprocess.CompletedProcess[str]:
    """Run ``cmd``; its output, or an AssertionError with the end of its stderr."""
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    if out.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stderr[-3000:]}")
    return out


def cache_dir(config: pytest.Config) -> Path:
    """Where DAQP's sources and one libdaqp.a are kept between runs: ``$PCBF_RT_CACHE/export``
    if set, else pytest's cache folder."""
    env = os.environ.get("PCBF_RT_CACHE")
    if env:
        folder = Path(env) / "export"
    elif config.cache is not None:
        folder = config.cache.mkdir("pcbf_rt_export")
    else:  # pytest's cache provider is off
        folder = Path(tempfile.gettempdir()) / "pcbf_rt_export"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def daqp_sources(root: Path) -> Path:
    """DAQP's source distribution of the installed version, unpacked under ``root``: obtained
    as a user would (``pip download --no-binary``) and kept there."""
    ver = version("daqp")
    done = root / f"daqp-{ver}"
    if (done / "csrc" / "src" / "api.c").is_file():
        return done
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        got = subprocess.run([sys.executable, "-m", "pip", "download", f"daqp=={ver}",
                              "--no-binary", "daqp", "--no-deps", "--quiet", "-d", tmp],
                             capture_output=True, text=True, timeout=900)
        archives = list(Path(tmp).glob("daqp-*.tar.gz"))
        assert got.returncode == 0 and archives, (
            f"DAQP {ver}'s sources could not be downloaded: {got.stderr[-2000:]}")
        with tarfile.open(archives[0]) as tar:
            tar.extractall(tmp, filter="data")
        assert (Path(tmp) / f"daqp-{ver}" / "csrc" / "src" / "api.c").is_file()
        with suppress(OSError):  # a concurrent run may have put it there first
            os.replace(Path(tmp) / f"daqp-{ver}", done)
    return done


def daqp_library(root: Path, daqp_dir: Path) -> Path:
    """One libdaqp.a, built by an export's Makefile, kept under ``root`` in a name that hashes
    the Makefile, the compiler and DAQP's version."""
    makefile = (runtime_dir() / "export" / "Makefile").read_bytes()
    cc = subprocess.run(["cc", "--version"], capture_output=True, text=True).stdout
    key = hashlib.sha256(makefile + cc.encode() + version("daqp").encode()).hexdigest()[:16]
    lib = root / f"libdaqp-{key}.a"
    if lib.is_file():
        return lib
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        (Path(tmp) / "Makefile").write_bytes(makefile)
        run(["make", JOBS, "libdaqp.a", f"DAQP_DIR={daqp_dir}"], cwd=Path(tmp))
        os.replace(Path(tmp) / "libdaqp.a", lib)
    return lib


def build(folder: Path, daqp_dir: Path, daqp_lib: Path, *targets: str) -> str:
    """``make`` in an export's folder against these DAQP sources and library; its log."""
    out = run(["make", "-C", str(folder), JOBS, *targets, f"DAQP_DIR={daqp_dir}",
               f"DAQP_LIB={daqp_lib}"])
    return out.stdout + out.stderr


def wheel_link(folder: Path) -> str:
    """Link the built export's replay with the installed daqp wheel's DAQP as ``replay_wheel``;
    '' on success, else why it cannot be linked here. The extension module needs libpython's
    symbols, so this test-only program links libpython."""
    import daqp

    libdir, ldlib = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY")
    if not (libdir and ldlib and ldlib.endswith(".so") and (Path(libdir) / ldlib).is_file()):
        return "this Python has no shared libpython to link the daqp wheel's module with"
    name = ldlib.removeprefix("lib").removesuffix(".so")
    run(["cc", "-o", "replay_wheel", "replay.o", "scenario.o", "libpcbf_filter.a",
         str(daqp.__file__), f"-L{libdir}", f"-l{name}", f"-Wl,-rpath,{libdir}", "-lm"],
        cwd=folder)
    return ""


class Exports:
    """Shipped configs exported and built (``make``, -Wall -Wextra clean) on first use, by
    scenario name, with the CSV of ``pcbf-rt replay --backend daqp`` of each (the export solves
    with DAQP). Only the configs a run's selected tests name are built."""

    def __init__(self, root: Path, daqp_dir: Path, daqp_lib: Path) -> None:
        self.root, self.daqp_dir, self.daqp_lib = root, daqp_dir, daqp_lib
        self._done: dict[str, Path | str] = {}

    def outcome(self, name: str) -> Path | str:
        """The built export's folder, or the refusal ``<name>.toml: cannot export: …``."""
        if name not in self._done:
            path = ROOT / "configs" / f"{name}.toml"
            try:
                folder = export(load(path), self.root / name).directory
            except ExportError as exc:
                self._done[name] = f"{path.name}: cannot export: {exc}"
            else:
                log = build(folder, self.daqp_dir, self.daqp_lib)
                warnings = [ln for ln in log.splitlines() if "warning" in ln]
                assert not warnings, warnings
                self._done[name] = folder
        return self._done[name]

    def folder(self, name: str) -> Path:
        """The built export of ``name`` (fails with the export's refusal)."""
        folder = self.outcome(name)
        assert isinstance(folder, Path), folder
        return folder

    def reference(self, name: str) -> str:
        """``pcbf-rt replay CONFIG --backend daqp``'s trajectory.csv (the CLI, in process)."""
        out = self.root / "replays"
        csv_path = out / name / "trajectory.csv"
        if not csv_path.is_file():
            err = io.StringIO()
            with redirect_stderr(err):
                code = cli_main(["replay", str(ROOT / "configs" / f"{name}.toml"), "--backend",
                                 "daqp", "--out", str(out), "--no-plot", "--quiet"],
                                out=io.StringIO(), err=err)
            assert code == 0, err.getvalue()[-3000:]
        return csv_path.read_text()


def csv_rows(text: str) -> tuple[list[str], list[list[str]]]:
    """A CSV's header and rows."""
    rows = list(csv.reader(text.splitlines()))
    return rows[0], rows[1:]


def compare(replay: str, reference: str, exact: bool = True) -> dict[str, float]:
    """Largest difference per numeric column, after checking the layout and that every
    sample's ``safe`` and ``status`` agree (NaN where the other has NaN if ``exact``);
    ``solve_us`` is a wall time and is not compared."""
    head, rows = csv_rows(replay)
    ref_head, ref_rows = csv_rows(reference)
    assert head == ref_head
    assert len(rows) == len(ref_rows)
    worst = {c: 0.0 for c in head if c not in ("status", "solve_us")}
    status, safe = head.index("status"), head.index("safe")
    for i, (row, ref) in enumerate(zip(rows, ref_rows, strict=True)):
        assert row[status] == ref[status], (i, row[status], ref[status])
        assert row[safe] == ref[safe], (i, row[safe], ref[safe])
        for c, a, b in zip(head, row, ref, strict=True):
            if c in worst:
                x, y = float(a), float(b)
                if math.isnan(x) or math.isnan(y):
                    assert math.isnan(x) == math.isnan(y) or not exact, (i, c, a, b)
                    continue
                worst[c] = max(worst[c], abs(x - y))
    return worst


def cli(args: list[str], pythonpath: Path | None = None) -> subprocess.CompletedProcess[str]:
    """``python -m pcbf_rt ARGS`` in a subprocess, ``pythonpath`` put first on its path."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(pythonpath), env.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "pcbf_rt", *args], capture_output=True,
                          text=True, timeout=300, env=env)
