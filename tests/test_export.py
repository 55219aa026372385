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

The default run exports and builds the configs of DEFAULT (each kind of model, and those the
C-level tests use); the long run builds every other shipped config (about 2 s of compiling
each).
"""

from __future__ import annotations

import ctypes
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from export_sources import CHECK_C, HARNESS_C, JUMPING, USER_MODELS
from export_support import (
    ROOT,
    Exports,
    build,
    cache_dir,
    cli,
    compare,
    csv_rows,
    daqp_library,
    daqp_sources,
    run,
    wheel_link,
)

from pcbf_rt.config import load
from pcbf_rt.native.codegen import runtime_dir
from pcbf_rt.native.export import export

SHIPPED = sorted(p.stem for p in (ROOT / "configs").glob("*.toml"))
CHAOTIC = {"lmi_two_tone"}
"""Scenarios whose closed loop amplifies DAQP's last-bit rounding (module doc)."""
DEFAULT = {"acc_sudden_stop", "acc_stop_and_go", "hocbf_sudden_stop", "lmi_double_integrator",
           "lmi_two_tone"}
EXPORTED = [pytest.param(n, id=n, marks=() if n in DEFAULT else pytest.mark.long)
            for n in SHIPPED]
TOL = 1e-9

pytestmark = pytest.mark.skipif(shutil.which("make") is None or shutil.which("cc") is None,
                                reason="the export test builds with make and cc")


@pytest.fixture(scope="module")
def daqp_dir(request: pytest.FixtureRequest) -> Path:
    """DAQP's source distribution of the installed version (module doc), kept in the cache."""
    return daqp_sources(cache_dir(request.config))


@pytest.fixture(scope="module")
def daqp_lib(request: pytest.FixtureRequest, daqp_dir: Path) -> Path:
    """One libdaqp.a for every export, kept in the cache."""
    return daqp_library(cache_dir(request.config), daqp_dir)


@pytest.fixture(scope="module")
def exports(daqp_dir: Path, daqp_lib: Path, tmp_path_factory: pytest.TempPathFactory) -> Exports:
    """Shipped configs, exported and built when a test first names them."""
    return Exports(tmp_path_factory.mktemp("exports"), daqp_dir, daqp_lib)


@pytest.mark.parametrize("name", EXPORTED)
def test_the_exported_replay_prints_pcbf_rt_replays_csv(name: str, exports: Exports) -> None:
    """Built with the libdaqp.a of DAQP's sources; lmi_two_tone: the same safety outcome."""
    out = run([str(exports.folder(name) / "replay")])
    worst = compare(out.stdout, exports.reference(name), exact=name not in CHAOTIC)
    print(f"{name}: max difference {max(worst.values()):.3g} "
          f"({max(worst, key=lambda c: worst[c])}); {out.stderr.strip()}")
    if name not in CHAOTIC:
        assert max(worst.values()) <= TOL, worst


@pytest.mark.parametrize("name", EXPORTED)
def test_on_replays_daqp_the_export_prints_replays_csv_bit_for_bit(name: str,
                                                                    exports: Exports) -> None:
    """Linked with the DAQP build ``pcbf-rt replay`` runs, every scenario (module doc)."""
    folder = exports.folder(name)
    why = wheel_link(folder)
    if why:
        pytest.skip(why)
    out = run([str(folder / "replay_wheel")])
    worst = compare(out.stdout, exports.reference(name))
    print(f"{name} (wheel's DAQP): max difference {max(worst.values()):.3g}")
    assert max(worst.values()) <= TOL, worst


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
    run = cli(["export", str(cfg), "--out", str(tmp_path / "out")], pythonpath=tmp_path)
    assert run.returncode == 2, run.stderr
    assert run.stdout == ""
    assert run.stderr.count("\n") == 1 and "Traceback" not in run.stderr
    assert run.stderr.startswith(f"pcbf-rt: error: {cfg}: cannot export: {says}"), run.stderr
    assert not (tmp_path / "out").exists()


def test_the_cli_writes_an_export_and_says_what_differs_from_the_config(tmp_path: Path) -> None:
    run = cli(["export", "lmi_step_reference", "--out", str(tmp_path / "e")])
    assert run.returncode == 0, run.stderr
    assert run.stderr == ""
    assert run.stdout.startswith(f"lmi_step_reference: wrote 23 files to {tmp_path / 'e'} "
                                 "(filter.backend = 'piqp': the exported filter solves with "
                                 "DAQP); build with: make -C ")
    files = {p.name for p in (tmp_path / "e").iterdir()}
    assert {"pcbf_filter.h", "pcbf_filter.c", "model.c", "scenario.c", "scenario.h",
            "replay.c", "Makefile", "runtime.c", "step.c", "workspace.c"} <= files
    bad = cli(["export", "lmi_step_reference"])
    assert bad.returncode == 2 and "the following arguments are required: --out" in bad.stderr


@pytest.mark.parametrize("name", ["acc_sudden_stop", "lmi_double_integrator"])
def test_the_step_refuses_bad_input_and_leaves_the_filter_unchanged(
        name: str, exports: Exports, daqp_lib: Path, tmp_path: Path) -> None:
    folder = exports.folder(name)
    (tmp_path / "check.c").write_text(CHECK_C)
    run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(folder), "check.c",
          str(folder / "libpcbf_filter.a"), str(daqp_lib), "-lm", "-o", "check"], cwd=tmp_path)
    assert run([str(tmp_path / "check")]).stdout.strip().endswith("0 failures")


@pytest.mark.parametrize("name", ["acc_stop_and_go", "lmi_two_tone"])
def test_nothing_is_allocated_after_init(name: str, exports: Exports, daqp_dir: Path,
                                         daqp_lib: Path) -> None:
    """malloc, calloc and realloc counted by a --wrap build of the replay (malloc_count.c)."""
    folder = exports.folder(name)
    build(folder, daqp_dir, daqp_lib, "replay_counted")
    out = run([str(folder / "replay_counted")])
    assert "allocations after init: 0" in out.stderr, out.stderr
    assert len(csv_rows(out.stdout)[1]) == load(ROOT / "configs" / f"{name}.toml").steps + 1


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed "
                    "(the malloc-counter test covers allocations)")
def test_valgrind_sees_no_error_no_leak_and_no_allocation_per_step(
        exports: Exports) -> None:
    """The same number of heap allocations for 1 step as for the whole run."""
    replay = str(exports.folder("lmi_double_integrator") / "replay")

    def heap(*args: str) -> tuple[int, str]:
        proc = subprocess.run(["valgrind", "--leak-check=full", "--error-exitcode=3", replay,
                              *args], capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
        m = re.search(r"total heap usage: ([\d,]+) allocs", proc.stderr)
        assert m is not None, proc.stderr[-2000:]
        return int(m.group(1).replace(",", "")), proc.stderr

    one, _ = heap("1")
    every, log = heap()
    assert one == every, (one, every)
    assert "ERROR SUMMARY: 0 errors" in log
    assert "All heap blocks were freed" in log or "definitely lost: 0 bytes" in log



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
    run(["cc", "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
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
    build(tmp_path / "c", daqp_dir, daqp_lib)
    out = run([str(tmp_path / "c" / "replay")])
    reference = (tmp_path / "py" / "jumping" / "trajectory.csv").read_text()
    statuses = {r[-2] for r in csv_rows(reference)[1]}
    assert {"optimal", "relaxed", "unsafe"} <= statuses
    worst = compare(out.stdout, reference)
    print(f"jumping: max difference {max(worst.values()):.3g}")
    assert max(worst.values()) <= TOL, worst
    # infeasible = "raise": the first relaxed step of the run above is refused in C (exit 1,
    # no row for it) at the time Python's replay fails; the rows before it are the same
    cfg.write_text(cfg.read_text() + '\n[filter]\ninfeasible = "raise"\n')
    first = next(r[0] for r in csv_rows(reference)[1] if r[-2] == "relaxed")
    py = subprocess.run([sys.executable, "-m", "pcbf_rt", "replay", str(cfg), "--out",
                         str(tmp_path / "py_raise"), "--no-plot", "--quiet"], env=env,
                        capture_output=True, text=True, timeout=600)
    assert py.returncode == 1 and f"PCBF-QP not solved at t={first} " in py.stderr, py.stderr
    export(load(cfg), tmp_path / "c_raise")
    build(tmp_path / "c_raise", daqp_dir, daqp_lib)
    raised = subprocess.run([str(tmp_path / "c_raise" / "replay")], capture_output=True,
                            text=True, timeout=600)
    assert raised.returncode == 1
    assert raised.stderr.startswith(f"replay: the step at t = {first} was refused: "
                                    "infeasible\n"), raised.stderr
    head, rows = csv_rows(raised.stdout)
    ref_head, ref_rows = csv_rows(reference)
    assert head == ref_head and rows[-1][0] != first
    assert [r[:-1] for r in rows] == [r[:-1] for r in ref_rows[:len(rows)]]  # but solve_us
    assert ref_rows[len(rows)][0] == first
