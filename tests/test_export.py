"""The C export (pcbf_rt/native/export.py): every shipped config exported, built with make and
replayed with no Python, against ``pcbf-rt replay``; refusals in one line (exit 2); bad input
refused by the C step with k unchanged; no allocation after init (a malloc counter, and
valgrind where installed); the exported products round as NumPy's BLAS; a scenario with
relaxed and unsafe steps.

DAQP's C sources are obtained as a user would (``pip download daqp==<installed> --no-binary
daqp --no-deps``) and one ``libdaqp.a`` is built from them; both are kept in
``$PCBF_RT_CACHE/export`` (else pytest's cache) across runs.

Tolerance: every numeric column to 1e-9 absolute. Each export is linked twice: with the
``libdaqp.a`` built here (the user's build) and with the DAQP that ``pcbf-rt replay`` runs (the
installed wheel's extension module, which exports DAQP's C functions). With the wheel's DAQP
every scenario must print replay's CSV to 1e-9 (measured: 0, bit for bit): that is the
export's exactness. With the DAQP built here the same holds except where DAQP itself rounds
differently: the wheel was compiled by another compiler, which vectorises a few of DAQP's sums
differently, and lmi_two_tone's closed loop amplifies that last-bit difference (1.7e-9 at step
381, O(1) later); for it, the safety outcome (``safe`` and ``status`` of every sample) must be
the same. ``solve_us`` is a wall time and is not compared.
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import hashlib
import math
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import tempfile
import textwrap
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt.config import load
from pcbf_rt.native.codegen import runtime_dir
from pcbf_rt.native.export import ExportError, export

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted((ROOT / "configs").glob("*.toml"))
CHAOTIC = {"lmi_two_tone"}
"""Scenarios whose closed loop amplifies DAQP's last-bit rounding (module doc)."""
_TRACE = "the reference input u_ref cannot be written as a CasADi expression"
REFUSED = {
    "rover_clutter": f"{_TRACE} (AttributeError: 'SX' object has no attribute 'copy')",
}
"""Shipped configs the export refuses, and the start of why (docs/export.md): the rover's
go-to-goal law is NumPy code. A config that
starts to export fails test_the_shipped_configs_that_are_refused_say_why until it leaves
this table; a new config that is refused fails the replay tests with its refusal."""
EXPORTED = [p for p in SHIPPED if p.stem not in REFUSED]
TOL = 1e-9
JOBS = "-j2"

pytestmark = pytest.mark.skipif(shutil.which("make") is None or shutil.which("cc") is None,
                                reason="the export test builds with make and cc")


def _run(cmd: list[str], cwd: Path | None = None, env: dict[str, str] | None = None,
         timeout: float = 600) -> subprocess.CompletedProcess[str]:
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    if out.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stderr[-3000:]}")
    return out


def _cache(config: pytest.Config) -> Path:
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


@pytest.fixture(scope="module")
def daqp_dir(request: pytest.FixtureRequest) -> Path:
    """DAQP's source distribution of the installed version, unpacked (module doc); downloaded
    once and kept in the cache."""
    ver = version("daqp")
    root = _cache(request.config)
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
        with contextlib.suppress(OSError):  # a concurrent run may have put it there first
            os.replace(Path(tmp) / f"daqp-{ver}", done)
    return done


@pytest.fixture(scope="module")
def daqp_lib(request: pytest.FixtureRequest, daqp_dir: Path) -> Path:
    """One libdaqp.a, built by an export's Makefile, for every export; kept in the cache under
    a name that hashes the Makefile, the compiler and DAQP's version."""
    makefile = (runtime_dir() / "export" / "Makefile").read_bytes()
    cc = subprocess.run(["cc", "--version"], capture_output=True, text=True).stdout
    key = hashlib.sha256(makefile + cc.encode() + version("daqp").encode()).hexdigest()[:16]
    root = _cache(request.config)
    lib = root / f"libdaqp-{key}.a"
    if lib.is_file():
        return lib
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        (Path(tmp) / "Makefile").write_bytes(makefile)
        _run(["make", JOBS, "libdaqp.a", f"DAQP_DIR={daqp_dir}"], cwd=Path(tmp))
        os.replace(Path(tmp) / "libdaqp.a", lib)
    return lib


def _make(folder: Path, daqp_dir: Path, daqp_lib: Path, *targets: str,
          jobs: str = JOBS) -> list[str]:
    return ["make", "-C", str(folder), jobs, *targets, f"DAQP_DIR={daqp_dir}",
            f"DAQP_LIB={daqp_lib}"]


def _build(folder: Path, daqp_dir: Path, daqp_lib: Path, *targets: str) -> str:
    out = _run(_make(folder, daqp_dir, daqp_lib, *targets))
    return out.stdout + out.stderr


def _parallel(commands: list[list[str]], at_once: int = 2) -> list[str]:
    """Run commands, ``at_once`` at a time (the machine's cores); their output, in order."""
    logs: list[str] = [""] * len(commands)
    running: list[tuple[int, subprocess.Popen[str]]] = []
    pending = list(enumerate(commands))
    while pending or running:
        while pending and len(running) < at_once:
            i, cmd = pending.pop(0)
            running.append((i, subprocess.Popen(cmd, stdout=subprocess.PIPE,
                                                stderr=subprocess.STDOUT, text=True)))
        i, proc = running.pop(0)
        out, _ = proc.communicate(timeout=600)
        if proc.returncode != 0:
            raise AssertionError(f"{' '.join(commands[i])} failed:\n{out[-3000:]}")
        logs[i] = out
    return logs


@pytest.fixture(scope="module")
def references(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Where ``pcbf-rt replay --backend daqp`` of every shipped config is written (by the
    ``exports`` fixture, alongside the builds)."""
    return tmp_path_factory.mktemp("replays")


def _wheel_link(folder: Path) -> str:
    """Link the built export's replay with the installed daqp wheel's DAQP as ``replay_wheel``
    (module doc); '' on success, else why it cannot be linked here. The extension module
    needs libpython's symbols, so this test-only program links libpython."""
    import daqp

    libdir, ldlib = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY")
    if not (libdir and ldlib and ldlib.endswith(".so") and (Path(libdir) / ldlib).is_file()):
        return "this Python has no shared libpython to link the daqp wheel's module with"
    name = ldlib.removeprefix("lib").removesuffix(".so")
    _run(["cc", "-o", "replay_wheel", "replay.o", "scenario.o", "libpcbf_filter.a",
          str(daqp.__file__), f"-L{libdir}", f"-l{name}", f"-Wl,-rpath,{libdir}", "-lm"],
         cwd=folder)
    return ""


@pytest.fixture(scope="module")
def exports(request: pytest.FixtureRequest, daqp_dir: Path, references: Path,
            tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path | str]:
    """Every shipped config exported and built (``make``), by scenario name, or why its export
    was refused; the reference replays run meanwhile on the other core (the export solves
    with DAQP: ``--backend daqp``)."""
    replay = subprocess.Popen([sys.executable, "-m", "pcbf_rt", "replay", *map(str, EXPORTED),
                               "--backend", "daqp", "--out", str(references), "--no-plot",
                               "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True)
    daqp_lib: Path = request.getfixturevalue("daqp_lib")
    root = tmp_path_factory.mktemp("exports")
    out: dict[str, Path | str] = {}
    for path in SHIPPED:
        try:
            out[path.stem] = export(load(path), root / path.stem).directory
        except ExportError as exc:
            out[path.stem] = f"{path.name}: cannot export: {exc}"
    built = [f for f in out.values() if isinstance(f, Path)]
    logs = _parallel([_make(f, daqp_dir, daqp_lib, jobs="-j1") for f in built])
    warnings = [ln for log in logs for ln in log.splitlines() if "warning" in ln]
    assert not warnings, warnings  # -Wall -Wextra clean
    text, _ = replay.communicate(timeout=600)
    assert replay.returncode == 0, text[-3000:]
    return out


def _built(exports: dict[str, Path | str], name: str) -> Path:
    folder = exports[name]
    assert isinstance(folder, Path), folder  # the export's refusal
    return folder


def _csv(text: str) -> tuple[list[str], list[list[str]]]:
    rows = list(csv.reader(text.splitlines()))
    return rows[0], rows[1:]


def compare(replay: str, reference: str, exact: bool = True) -> dict[str, float]:
    """Largest difference per numeric column (module doc), after checking the layout and that
    every sample's ``safe`` and ``status`` agree (NaN where the other has NaN if ``exact``)."""
    head, rows = _csv(replay)
    ref_head, ref_rows = _csv(reference)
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


@pytest.mark.parametrize("path", EXPORTED, ids=lambda p: p.stem)
def test_the_exported_replay_prints_pcbf_rt_replays_csv(path: Path, exports: dict[str, Path | str],
                                                        references: Path) -> None:
    """Built with the libdaqp.a of DAQP's sources; lmi_two_tone: the same safety outcome."""
    folder = _built(exports, path.stem)
    run = _run([str(folder / "replay")])
    reference = (references / path.stem / "trajectory.csv").read_text()
    worst = compare(run.stdout, reference, exact=path.stem not in CHAOTIC)
    print(f"{path.stem}: max difference {max(worst.values()):.3g} "
          f"({max(worst, key=lambda c: worst[c])}); {run.stderr.strip()}")
    if path.stem not in CHAOTIC:
        assert max(worst.values()) <= TOL, worst


@pytest.mark.parametrize("path", EXPORTED, ids=lambda p: p.stem)
def test_on_replays_daqp_the_export_prints_replays_csv_bit_for_bit(
        path: Path, exports: dict[str, Path | str], references: Path) -> None:
    """Linked with the DAQP build ``pcbf-rt replay`` runs, every scenario (module doc)."""
    folder = _built(exports, path.stem)
    why = _wheel_link(folder)
    if why:
        pytest.skip(why)
    run = _run([str(folder / "replay_wheel")])
    worst = compare(run.stdout, (references / path.stem / "trajectory.csv").read_text())
    print(f"{path.stem} (wheel's DAQP): max difference {max(worst.values()):.3g}")
    assert max(worst.values()) <= TOL, worst


def test_the_shipped_configs_that_are_refused_say_why(exports: dict[str, Path | str],
                                                      tmp_path: Path) -> None:
    """Exactly the configs of REFUSED are refused, each saying why; through the CLI in one
    line with exit 2 (one of them)."""
    refused = {name: why for name, why in exports.items() if isinstance(why, str)}
    assert set(refused) == set(REFUSED), refused
    for name, why in refused.items():
        assert why.startswith(f"{name}.toml: cannot export: {REFUSED[name]}"), why
    name = sorted(REFUSED)[0]
    run = _cli(["export", name, "--out", str(tmp_path / "out")])
    assert run.returncode == 2 and run.stdout == "" and run.stderr.count("\n") == 1, run
    assert f"cannot export: {REFUSED[name]}" in run.stderr, run.stderr
    assert not (tmp_path / "out").exists()


USER_MODELS = textwrap.dedent("""\
    \"\"\"Models the export refuses: Python callables, and references CasADi cannot trace.\"\"\"
    import dataclasses

    import numpy as np

    from pcbf_rt import InputPolytope, Problem, SmoothPiece
    from pcbf_rt.models.registry import builtin


    def callables() -> Problem:
        \"\"\"A robot on a leash of length 1 around k, as Python callables.\"\"\"
        piece = SmoothPiece("leash", value=lambda x, k, t: 1.0 - (x - k) @ (x - k),
                            grad_x=lambda x, k, t: -2.0 * (x - k),
                            grad_k=lambda x, k, t: 2.0 * (x - k))
        return Problem(f=lambda x: np.zeros(2), g=lambda x: np.eye(2), n_x=2,
                       inputs=InputPolytope.box(-1.0, 1.0, m=2), params=2, barrier=[piece])


    def _float_of_x(p, s):
        return lambda t, x: 2.0 * (3.0 - float(x[1]))  # float() of a CasADi symbol is nan


    def _branch_on_t(p, s):
        return lambda t: 1.0 if t < 5.0 else -1.0  # Python control flow on t


    float_of_x = dataclasses.replace(builtin()["acc"], reference=_float_of_x)
    branch_on_t = dataclasses.replace(builtin()["acc"], reference=_branch_on_t)
    """)


def _cli(args: list[str], pythonpath: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(pythonpath), env.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "pcbf_rt", *args], capture_output=True,
                          text=True, timeout=300, env=env)


@pytest.mark.parametrize(("case", "says"), [
    ("hold", 'filter.infeasible = "hold" solves an LP with HiGHS in Python; the export '
             'implements "slack" and "raise"'),
    ("callables", "model 'export_user:callables' is plain Python callables; the export needs "
                  "a symbolic pcbf_rt.Model"),
    ("float_of_x", "the reference input u_ref cannot be written as a CasADi expression: traced "
                   "with symbols it gives nan at t = 0, x = [0.0, 0.0] where it gives 6"),
    ("branch_on_t", "the reference input u_ref cannot be written as a CasADi expression "
                    "(RuntimeError: "),
])
def test_export_refuses_what_it_cannot_write_in_one_line(case: str, says: str,
                                                         tmp_path: Path) -> None:
    (tmp_path / "export_user.py").write_text(USER_MODELS)
    text = (ROOT / "configs" / "acc_sudden_stop.toml").read_text()
    configs = {
        "hold": text.replace('infeasible = "slack"', 'infeasible = "hold"'),
        "callables": '[scenario]\nname = "callables"\nmodel = "export_user:callables"\n'
                     'horizon = 1.0\ndt = 0.01\n\n[initial]\nx = [0.0, 0.0]\n',
        "float_of_x": text.replace('model = "acc"', 'model = "export_user:float_of_x"'),
        "branch_on_t": text.replace('model = "acc"', 'model = "export_user:branch_on_t"'),
    }
    cfg = tmp_path / f"{case}.toml"
    cfg.write_text(configs[case])
    run = _cli(["export", str(cfg), "--out", str(tmp_path / "out")], pythonpath=tmp_path)
    assert run.returncode == 2, run.stderr
    assert run.stdout == ""
    assert run.stderr.count("\n") == 1 and "Traceback" not in run.stderr
    assert run.stderr.startswith(f"pcbf-rt: error: {cfg}: cannot export: {says}"), run.stderr
    assert not (tmp_path / "out").exists()


def test_the_cli_writes_an_export_and_says_what_differs_from_the_config(tmp_path: Path) -> None:
    run = _cli(["export", "lmi_step_reference", "--out", str(tmp_path / "e")])
    assert run.returncode == 0, run.stderr
    assert run.stderr == ""
    assert run.stdout.startswith(f"lmi_step_reference: wrote 21 files to {tmp_path / 'e'} "
                                 "(filter.backend = 'piqp': the exported filter solves with "
                                 "DAQP); build with: make -C ")
    files = {p.name for p in (tmp_path / "e").iterdir()}
    assert {"pcbf_filter.h", "pcbf_filter.c", "model.c", "scenario.c", "scenario.h",
            "replay.c", "Makefile", "runtime.c", "step.c", "workspace.c"} <= files
    bad = _cli(["export", "lmi_step_reference"])
    assert bad.returncode == 2 and "the following arguments are required: --out" in bad.stderr


CHECK_C = textwrap.dedent("""\
    /* Bad input to the exported step: refused with its status, k, t and the warm start
     * unchanged (the next step equals a filter's that never saw the bad calls). */
    #include <math.h>
    #include <stdio.h>
    #include <string.h>
    #include "pcbf_filter.h"

    int main(void) {
        pcbf_filter *a = pcbf_filter_init(NULL), *b = pcbf_filter_init(NULL);
        pcbf_filter_output oa, ob;
        double x[PCBF_FILTER_NX] = {0}, u[PCBF_FILTER_NU] = {0}, k0[PCBF_FILTER_NK],
               k1[PCBF_FILTER_NK], bad[PCBF_FILTER_NX];
        int i, fails = 0;
        for (i = 0; i < PCBF_FILTER_NU; i++) u[i] = 0.5;
        for (i = 0; i < 100; i++) {
            pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, i * 0.01, NULL, 0, &oa);
            pcbf_filter_step(b, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, i * 0.01, NULL, 0, &ob);
            pcbf_filter_predicted_state(a, x);
        }
        pcbf_filter_k(a, k0);
        memcpy(bad, x, sizeof bad);
        bad[0] = NAN;
    #define REFUSED(call) do { int c_ = (call); if (c_ != PCBF_FILTER_E_ARGUMENT) { \\
            printf("accepted: %s -> %d\\n", #call, c_); fails++; } } while (0)
        REFUSED(pcbf_filter_step(a, bad, PCBF_FILTER_NX, u, PCBF_FILTER_NU, 1.0, NULL, 0, &oa));
        bad[0] = INFINITY;
        REFUSED(pcbf_filter_step(a, bad, PCBF_FILTER_NX, u, PCBF_FILTER_NU, 1.0, NULL, 0, &oa));
        u[0] = NAN;
        REFUSED(pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, 1.0, NULL, 0, &oa));
        u[0] = 0.5;
        REFUSED(pcbf_filter_step(a, x, PCBF_FILTER_NX - 1, u, PCBF_FILTER_NU, 1.0, NULL, 0, &oa));
        REFUSED(pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU + 1, 1.0, NULL, 0, &oa));
        REFUSED(pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, 1.0, x, 1, &oa));
        REFUSED(pcbf_filter_step(a, NULL, PCBF_FILTER_NX, u, PCBF_FILTER_NU, 1.0, NULL, 0, &oa));
        REFUSED(pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, NAN, NULL, 0, &oa));
        REFUSED(pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, 0.5, NULL, 0, &oa));
        pcbf_filter_k(a, k1);
        if (memcmp(k0, k1, sizeof k0) != 0) { printf("k changed\\n"); fails++; }
        for (i = 100; i < 200; i++) { /* the continuations agree bit for bit */
            pcbf_filter_step(a, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, i * 0.01, NULL, 0, &oa);
            pcbf_filter_step(b, x, PCBF_FILTER_NX, u, PCBF_FILTER_NU, i * 0.01, NULL, 0, &ob);
            if (memcmp(oa.u, ob.u, sizeof oa.u) != 0 || memcmp(oa.k, ob.k, sizeof oa.k) != 0) {
                printf("step %d differs\\n", i);
                fails++;
                break;
            }
            pcbf_filter_predicted_state(a, x);
        }
        pcbf_filter_free(a);
        pcbf_filter_free(b);
        printf("%d failures\\n", fails);
        return fails != 0;
    }
    """)


@pytest.mark.parametrize("name", ["acc_sudden_stop", "lmi_double_integrator"])
def test_the_step_refuses_bad_input_and_leaves_the_filter_unchanged(
        name: str, exports: dict[str, Path | str], daqp_lib: Path, tmp_path: Path) -> None:
    folder = _built(exports, name)
    (tmp_path / "check.c").write_text(CHECK_C)
    _run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(folder), "check.c",
          str(folder / "libpcbf_filter.a"), str(daqp_lib), "-lm", "-o", "check"], cwd=tmp_path)
    assert _run([str(tmp_path / "check")]).stdout.strip().endswith("0 failures")


@pytest.mark.parametrize("name", ["acc_stop_and_go", "lmi_two_tone"])
def test_nothing_is_allocated_after_init(name: str, exports: dict[str, Path | str], daqp_dir: Path,
                                         daqp_lib: Path) -> None:
    """malloc, calloc and realloc counted by a --wrap build of the replay (malloc_count.c)."""
    folder = _built(exports, name)
    _build(folder, daqp_dir, daqp_lib, "replay_counted")
    run = _run([str(folder / "replay_counted")])
    assert "allocations after init: 0" in run.stderr, run.stderr
    assert len(_csv(run.stdout)[1]) == load(ROOT / "configs" / f"{name}.toml").steps + 1


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed "
                    "(the malloc-counter test covers allocations)")
def test_valgrind_sees_no_error_no_leak_and_no_allocation_per_step(
        exports: dict[str, Path | str]) -> None:
    """The same number of heap allocations for 1 step as for the whole run."""
    replay = str(_built(exports, "lmi_double_integrator") / "replay")

    def heap(*args: str) -> tuple[int, str]:
        run = subprocess.run(["valgrind", "--leak-check=full", "--error-exitcode=3", replay,
                              *args], capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stderr[-2000:]
        m = re.search(r"total heap usage: ([\d,]+) allocs", run.stderr)
        assert m is not None, run.stderr[-2000:]
        return int(m.group(1).replace(",", "")), run.stderr

    one, _ = heap("1")
    every, log = heap()
    assert one == every, (one, every)
    assert "ERROR SUMMARY: 0 errors" in log
    assert "All heap blocks were freed" in log or "definitely lost: 0 bytes" in log


HARNESS_C = textwrap.dedent("""\
    #include "pcbf.h"
    #include "linalg.c"
    #include "export/blas.c"
    void t_use(void) {
        pcbf_dgemm = (pcbf_dgemm_t)pcbf_ob_dgemm;
        pcbf_dgemv = (pcbf_dgemv_t)pcbf_ob_dgemv;
        pcbf_ddot = (pcbf_ddot_t)pcbf_ob_ddot;
    }
    void t_matmul(int m, int n, int p, const double *A, int ars, int acs, const double *B,
                  int brs, int bcs, double *O, int ors, int ocs) {
        (void)pcbf_hypot;
        np_matmul(m, n, p, A, ars, acs, B, brs, bcs, O, ors, ocs);
    }
    """)


def _openblas_core() -> str | None:
    from pcbf_rt.native import numpy_blas

    for path in numpy_blas._loaded_blas():
        lib = ctypes.CDLL(str(path))
        for name in ("scipy_openblas_get_corename64_", "openblas_get_corename64_"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                return str(fn().decode())
    return None


def test_the_exported_products_round_as_numpys_blas(tmp_path: Path) -> None:
    """blas.c through linalg.c's NumPy dispatch: bit for bit NumPy's A @ B, A @ x, x @ A, x·y
    on shapes around the kernels' block edges (OpenBLAS's Haswell kernels, docs/export.md)."""
    core = _openblas_core()
    if core not in ("Haswell", "Zen"):
        pytest.skip(f"NumPy's OpenBLAS runs the {core} kernels; blas.c rounds as Haswell's")
    (tmp_path / "h.c").write_text(HARNESS_C)
    _run(["cc", "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
          "-I", str(runtime_dir()), "h.c", "-o", "h.so", "-lm"], cwd=tmp_path)
    lib = ctypes.CDLL(str(tmp_path / "h.so"))
    lib.t_use()
    rng = np.random.default_rng(7)
    ptr = ctypes.c_void_p
    bad = []
    for m in (1, 2, 3, 4, 5, 7, 8, 13, 36, 41):
        for n in (1, 2, 3, 4, 5, 6, 7, 9, 12, 16, 17, 33):
            for p in (1, 2, 3, 5, 6, 8, 12):
                A = rng.standard_normal((m, n)) * rng.uniform(0.1, 10.0, (m, n))
                B = rng.standard_normal((n, p))
                O = np.zeros((m, p))
                if p == 1:
                    b = B[:, 0].copy()
                    ref = (A[0] @ b).reshape(1, 1) if m == 1 else (A @ b)[:, None]
                    lib.t_matmul(m, n, 1, ptr(A.ctypes.data), n, 1, ptr(b.ctypes.data), 1, 1,
                                 ptr(O.ctypes.data), 1, 1)
                else:
                    ref = A @ B
                    lib.t_matmul(m, n, p, ptr(A.ctypes.data), 0 if m == 1 else n, 1,
                                 ptr(B.ctypes.data), p, 1, ptr(O.ctypes.data), p, 1)
                if not np.array_equal(O, ref):
                    bad.append((m, n, p))
    assert not bad, bad


JUMPING = textwrap.dedent("""\
    \"\"\"k must stay within 0.3 of a target that jumps to 1 and back, and within 0.3 of 0.\"\"\"
    from pcbf_rt import Model
    from pcbf_rt.signals import PiecewiseConstant


    def jumping(home: bool = True) -> Model:
        \"\"\"tests/test_guard.py's jumping target as a config's model.\"\"\"
        c = PiecewiseConstant((0.0, 0.5, 1.0), (0.0, 1.0, 0.0))
        m = Model("jump", mu=0.1, alpha=1.0, alpha_rho=2.0)
        x = m.state("x")
        u = m.input("u", lo=-1.0, hi=1.0)
        k = m.param("k", init=0.0)
        m.dynamics(u)
        m.barrier("free", 10.0 - x[0] ** 2)
        m.rho("near_target", 0.09 - (k[0] - c.expr(m.t)) ** 2)
        if home:
            m.rho("near_home", 0.09 - k[0] ** 2)
        return m
    """)


def test_relaxed_and_unsafe_steps_run_in_c_as_in_python(
        tmp_path: Path, daqp_dir: Path, daqp_lib: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """While the target is at 1 no k keeps both ρ ≥ 0: the main QP fails, the C fallback's
    relaxation answers (status relaxed), samples leave the safe set (unsafe), sample-exact cuts
    run; the C replay prints Python's CSV."""
    (tmp_path / "export_jump.py").write_text(JUMPING)
    cfg = tmp_path / "jumping.toml"
    cfg.write_text('[scenario]\nname = "jumping"\nmodel = "export_jump:jumping"\n'
                   'horizon = 2.0\ndt = 0.01\n\n[initial]\nx = [0.0]\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path),
                                                       os.environ.get("PYTHONPATH", "")])}
    py = subprocess.run([sys.executable, "-m", "pcbf_rt", "replay", str(cfg), "--out",
                         str(tmp_path / "py"), "--no-plot", "--quiet"], env=env,
                        capture_output=True, text=True, timeout=600)
    assert py.returncode in (0, 1), py.stderr  # 1: the run has unsafe steps (by design)
    export(load(cfg), tmp_path / "c")
    _build(tmp_path / "c", daqp_dir, daqp_lib)
    run = _run([str(tmp_path / "c" / "replay")])
    reference = (tmp_path / "py" / "jumping" / "trajectory.csv").read_text()
    statuses = {r[-2] for r in _csv(reference)[1]}
    assert {"optimal", "relaxed", "unsafe"} <= statuses
    worst = compare(run.stdout, reference)
    print(f"jumping: max difference {max(worst.values()):.3g}")
    assert max(worst.values()) <= TOL, worst
    # infeasible = "raise": the first relaxed step of the run above is refused in C (exit 1,
    # no row for it) at the time Python's replay fails; the rows before it are the same
    cfg.write_text(cfg.read_text() + '\n[filter]\ninfeasible = "raise"\n')
    first = next(r[0] for r in _csv(reference)[1] if r[-2] == "relaxed")
    py = subprocess.run([sys.executable, "-m", "pcbf_rt", "replay", str(cfg), "--out",
                         str(tmp_path / "py_raise"), "--no-plot", "--quiet"], env=env,
                        capture_output=True, text=True, timeout=600)
    assert py.returncode == 1 and f"PCBF-QP not solved at t={first} " in py.stderr, py.stderr
    export(load(cfg), tmp_path / "c_raise")
    _build(tmp_path / "c_raise", daqp_dir, daqp_lib)
    raised = subprocess.run([str(tmp_path / "c_raise" / "replay")], capture_output=True,
                            text=True, timeout=600)
    assert raised.returncode == 1
    assert raised.stderr.startswith(f"replay: the step at t = {first} was refused: "
                                    "infeasible\n"), raised.stderr
    head, rows = _csv(raised.stdout)
    ref_head, ref_rows = _csv(reference)
    assert head == ref_head and rows[-1][0] != first
    assert [r[:-1] for r in rows] == [r[:-1] for r in ref_rows[:len(rows)]]  # but solve_us
    assert ref_rows[len(rows)][0] == first
