"""The native engine (pcbf_rt.native): the same records as the Python engine, step for step,
and a Python engine with a one-line reason wherever it cannot run.

Parity is exact: the native step calls NumPy's BLAS with NumPy's arguments and rounds hypot
as Python does, so every record (status, counters, error text, the whole snapshot) is equal
to the Python engine's — also through cut rounds, LMI refinement, the guard's backtracking,
relaxed steps and unsafe samples. Faults are injected for real: a compiler that fails, no
compiler, a corrupt or foreign cache entry, an unknown DAQP interface (the last one by
clearing the module's handle to DAQP's functions, which the test says it does).
"""

from __future__ import annotations

import gc
import math
import os
import runpy
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt import InputError, NativeEngineWarning, ProblemError, SafetyFilter
from pcbf_rt.config import load
from pcbf_rt.stepper import _feedback

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.toml"))
UNICYCLE = runpy.run_path(str(ROOT / "examples" / "unicycle.py"))


def _same(a, b) -> None:
    """Two records equal in every field and in the whole snapshot (NaN equal to NaN) but the
    native step's own results at its tail (zeros on the Python engine)."""
    for name in ("t", "status", "qp_status", "h", "slack", "iterations", "solves",
                 "guard_scale", "error", "deadline_missed", "safe", "rounds"):
        assert getattr(a, name) == getattr(b, name), (name, getattr(a, name), getattr(b, name))
    end = a.spec.results.start
    np.testing.assert_array_equal(a.data[:end], b.data[:end])


def _lockstep(problem, x0, steps: int, dt: float, u_ref, **kw) -> tuple[list, list]:
    """Run both engines on the same state sequence (the Python engine's plant)."""
    flts = [SafetyFilter(problem, dt=dt, engine=e, **kw) for e in ("python", "native")]
    assert flts[1].engine.startswith("native"), flts[1].engine
    recs: tuple[list, list] = ([], [])
    x = np.asarray(x0, dtype=float)
    for i in range(steps):
        t = i * dt
        ur = np.atleast_1d(u_ref(t, x))
        for flt, out in zip(flts, recs, strict=True):
            flt(x, ur, t)
            out.append(flt.last)
        x = flts[0].predicted_state()
    return recs


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_every_shipped_scenario_gives_the_same_records(path: Path) -> None:
    sc = load(path)
    ref = sc.reference()
    steps = min(sc.steps, 1500)
    feedback = _feedback(ref)  # a reference of (t, x), as the stepper calls it
    py, nat = _lockstep(sc.problem, sc.x0, steps, sc.dt,
                        lambda t, x: ref(t, x) if feedback else ref(t))
    for a, b in zip(py, nat, strict=True):
        _same(a, b)


def test_the_unicycle_with_cut_rounds_gives_the_same_records() -> None:
    py, nat = _lockstep(UNICYCLE["model"](), [-3.0, 0.0, 0.0], 4000, 0.01,
                        UNICYCLE["goal_reference"])
    assert sum(r.rounds for r in py) > 0  # the cut rounds ran
    for a, b in zip(py, nat, strict=True):
        _same(a, b)


def test_relaxed_unsafe_and_guarded_steps_give_the_same_records() -> None:
    """The conflicting targets of tests/test_guard.py: relaxed steps through the Python
    fallback, samples outside the safe set, the guard backtracking and failing."""
    sys.path.insert(0, str(ROOT / "tests"))
    from test_guard import _jumping

    py, nat = _lockstep(_jumping(home=True), [0.0], 200, 0.01, lambda t, x: [0.0])
    statuses = {r.status.value for r in py}
    assert {"relaxed", "unsafe", "optimal"} <= statuses
    for a, b in zip(py, nat, strict=True):
        _same(a, b)


def test_a_bad_argument_is_rejected_before_the_native_call_with_state_unchanged() -> None:
    a = SafetyFilter(UNICYCLE["model"](), dt=0.01, engine="native")
    b = SafetyFilter(UNICYCLE["model"](), dt=0.01, engine="native")
    x = np.array([-3.0, 0.0, 0.0])
    ref = UNICYCLE["goal_reference"]
    for i in range(50):
        a(x, ref(i * 0.01, x), i * 0.01)
        b(x, ref(i * 0.01, x), i * 0.01)
        x = a.predicted_state()
    k = a.k
    for bad in (np.array([math.nan, 0.0, 0.0]), np.zeros(2)):
        with pytest.raises(InputError) as err:
            a(bad, ref(0.5, x), 0.5)
        assert err.value.argument == "x"
    assert np.array_equal(a.k, k)
    for i in range(50, 100):  # the continuations agree bit for bit
        ua, ub = a(x, ref(i * 0.01, x), i * 0.01), b(x, ref(i * 0.01, x), i * 0.01)
        assert np.array_equal(ua, ub)
        x = a.predicted_state()


def test_reset_replays_a_fresh_filter_bit_for_bit() -> None:
    flt = SafetyFilter(UNICYCLE["model"](), dt=0.01, engine="native")
    runs = []
    for _ in range(2):
        flt.reset()
        x, us = np.array([-3.0, 0.0, 0.0]), []
        for i in range(600):
            us.append(flt(x, UNICYCLE["goal_reference"](i * 0.01, x), i * 0.01).copy())
            x = flt.predicted_state()
        runs.append(np.array(us))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_the_guard_switch_and_an_injected_clock_reach_the_native_step() -> None:
    ticks = iter(range(10**9))

    def clock() -> float:  # every reading 1 ms later
        return next(ticks) * 1e-3

    flt = SafetyFilter(UNICYCLE["model"](), dt=0.01, engine="native", clock=clock,
                       deadline=5e-4)
    flt(np.array([-3.0, 0.0, 0.0]), [1.0, 0.0], 0.0)
    assert flt.last.solve_time == pytest.approx(1e-3) and flt.last.deadline_missed
    flt.guard = False
    assert not flt.guard


@pytest.mark.parametrize(("kwargs", "why"), [
    ({"backend": "osqp"}, "backend osqp (the native engine drives DAQP)"),
    ({"engine": "python"}, "engine='python'"),
])
def test_the_engine_says_why_it_runs_python(kwargs: dict, why: str, monkeypatch) -> None:
    monkeypatch.delenv("PCBF_RT_ENGINE", raising=False)  # the default, not the CI's override
    flt = SafetyFilter(UNICYCLE["model"](), dt=0.01, **kwargs)
    assert flt.engine.startswith("python: ") and why in flt.engine


def test_a_model_of_callables_runs_python_and_native_is_refused_for_it(monkeypatch) -> None:
    monkeypatch.delenv("PCBF_RT_ENGINE", raising=False)
    problem = _callable_leash()
    assert "plain Python callables" in SafetyFilter(problem, dt=0.01).engine
    with pytest.raises(ProblemError, match="engine 'native' cannot run this filter: the model "
                                           "is plain Python callables"):
        SafetyFilter(problem, dt=0.01, engine="native")


def _callable_leash():
    from pcbf_rt import InputPolytope, Problem, SmoothPiece

    piece = SmoothPiece("leash", value=lambda x, k, t: 1.0 - (x - k) @ (x - k),
                        grad_x=lambda x, k, t: -2.0 * (x - k),
                        grad_k=lambda x, k, t: 2.0 * (x - k))
    return Problem(f=lambda x: np.zeros(2), g=lambda x: np.eye(2), n_x=2,
                   inputs=InputPolytope.box(-1.0, 1.0, m=2), params=2, barrier=[piece])


def test_unknown_engines_are_refused_naming_the_allowed_ones(monkeypatch) -> None:
    with pytest.raises(ProblemError, match="engine 'fast' unknown; allowed: auto, native, "
                                           "python"):
        SafetyFilter(UNICYCLE["model"](), dt=0.01, engine="fast")
    monkeypatch.setenv("PCBF_RT_ENGINE", "turbo")
    with pytest.raises(ProblemError, match=r"\$PCBF_RT_ENGINE = 'turbo' unknown"):
        SafetyFilter(UNICYCLE["model"](), dt=0.01)
    monkeypatch.setenv("PCBF_RT_ENGINE", "python")
    assert SafetyFilter(UNICYCLE["model"](), dt=0.01).engine.startswith("python")


def test_an_unknown_daqp_interface_runs_python_with_a_warning(monkeypatch) -> None:
    """Fault injection: the module's handle on DAQP's C functions is cleared, as it is for a
    DAQP version whose structs the engine does not mirror."""
    from pcbf_rt.backends import daqp_c

    monkeypatch.setattr(daqp_c, "_LIBS", None)
    monkeypatch.delenv("PCBF_RT_ENGINE", raising=False)
    flt = SafetyFilter(UNICYCLE["model"](), dt=0.01)
    assert flt.engine.startswith("python: DAQP") and "C interface is not one the engine knows" \
        in flt.engine
    flt(np.array([-3.0, 0.0, 0.0]), [1.0, 0.0], 0.0)  # and it runs


# ------------------------------------------------------- builds, in fresh processes
_PROBE = """
import runpy, sys, warnings, numpy as np
warnings.simplefilter("always")
from pcbf_rt import SafetyFilter
U = runpy.run_path(sys.argv[1])
m = U["model"]()
m.pieces[0].sampled_margin = float(sys.argv[2]); m.version += 1
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    flt = SafetyFilter(m, dt=0.01)
print(flt.engine)
print("COMPILED", flt._native.model.compiled if flt._native is not None else None)
for x in w:
    print("WARNING", x.category.__name__, str(x.message).replace("\\n", " "))
u = flt(np.array([-3.0, 0.0, 0.0]), [1.0, 0.0], 0.0)
print("u", u.tolist())
"""


def _probe(cache: Path, margin: float = 0.0, **env: str) -> list[str]:
    e = {**os.environ, "PCBF_RT_CACHE": str(cache), **env}
    e.pop("PCBF_RT_ENGINE", None)
    run = subprocess.run([sys.executable, "-c", _PROBE, str(ROOT / "examples" / "unicycle.py"),
                          str(margin)], capture_output=True, text=True, env=e, timeout=300)
    assert run.returncode == 0, run.stderr
    return run.stdout.splitlines()


def test_no_compiler_runs_python_with_a_one_line_warning(tmp_path: Path) -> None:
    lines = _probe(tmp_path / "cache", CC=str(tmp_path / "no-such-cc"))
    assert lines[0].startswith("python: no C compiler found")
    warns = [ln for ln in lines if ln.startswith("WARNING")]
    assert warns == [f"WARNING NativeEngineWarning pcbf_rt runs this filter on the Python "
                     f"engine: {lines[0][len('python: '):]}"]


def test_a_compiler_error_runs_python_naming_the_error(tmp_path: Path) -> None:
    cc = tmp_path / "badcc"
    cc.write_text("#!/bin/sh\necho 'model.c:1:1: error: simulated failure' >&2\nexit 1\n")
    cc.chmod(0o755)
    lines = _probe(tmp_path / "cache", CC=str(cc))
    assert lines[0] == "python: badcc failed: model.c:1:1: error: simulated failure"
    assert any("NativeEngineWarning" in ln for ln in lines)


@pytest.fixture(scope="module")
def two_entries(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str], str, str]:
    """A cache holding the unicycle's entry and another model's: the cache, the first probe's
    output, and the two entries' file names."""
    cache = tmp_path_factory.mktemp("pristine") / "cache"
    first = _probe(cache)
    assert first[0].startswith("native:") and "COMPILED True" in first
    other = _probe(cache, margin=0.5)  # another model's entry in the same directory
    entry, other_entry = (Path(out[0].split("(model ")[1].split(")")[0]) for out in (first, other))
    assert entry != other_entry and entry.parent == other_entry.parent
    return cache, first, str(entry.relative_to(cache)), str(other_entry.relative_to(cache))


@pytest.mark.parametrize("damage", ["corrupt", "foreign", "truncated"])
def test_a_bad_cache_entry_is_rebuilt_never_loaded(
        tmp_path: Path, damage: str, two_entries: tuple[Path, list[str], str, str]) -> None:
    pristine, first, name, other_name = two_entries
    cache = tmp_path / "cache"
    shutil.copytree(pristine, cache)
    entry, other_entry = cache / name, cache / other_name
    if damage == "corrupt":
        entry.write_bytes(b"\x7fELF not really a shared object")
    elif damage == "foreign":
        shutil.copyfile(other_entry, entry)
    else:
        entry.write_bytes(entry.read_bytes()[:1000])
    again = _probe(cache)
    assert "COMPILED True" in again, again  # rebuilt, not loaded
    assert again[-1] == first[-1]  # the same answer


def test_concurrent_first_builds_of_one_model_share_one_entry(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    e = {**os.environ, "PCBF_RT_CACHE": str(cache)}
    e.pop("PCBF_RT_ENGINE", None)
    args = [sys.executable, "-c", _PROBE, str(ROOT / "examples" / "unicycle.py"), "0.0"]
    procs = [subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=e) for _ in range(3)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    assert all(o[0].splitlines()[0].startswith("native:") for o in outs)
    assert len({o[0].splitlines()[-1] for o in outs}) == 1
    assert not list(cache.glob(".*"))  # no partial temporary file left behind
    with warnings.catch_warnings():
        warnings.simplefilter("error", NativeEngineWarning)
        assert len(list(cache.glob("*.so"))) == 3  # the runtime, the call builtin, the model


def test_filters_beyond_the_fast_slots_run_the_same_step() -> None:
    """The first 64 native filters of a process get a zero-argument entry point; the others
    call the step with their handle: the same answers."""
    model = UNICYCLE["model"]()
    flts = [SafetyFilter(model, dt=0.01, engine="native") for _ in range(70)]
    x = np.array([-3.0, 0.0, 0.0])
    us = [f(x, np.array([1.0, 0.5]), 0.0) for f in flts]
    kinds = [type(f._native.step).__name__ for f in flts]
    assert "partial" in kinds and kinds[0] != "partial"
    assert all(np.array_equal(u, us[0]) for u in us)
    del flts, kinds  # their slots return for the next filters
    gc.collect()
    assert type(SafetyFilter(model, dt=0.01, engine="native")._native.step).__name__ != \
        "partial"
