"""The native build (pcbf_rt/native/build.py): flags by source size, cache entries named by
everything that changes the binary, and a step that rounds alike at either optimisation
level."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest

from pcbf_rt import SafetyFilter
from pcbf_rt.native import build
from pcbf_rt.native.codegen import Source, runtime_source

ROOT = Path(__file__).resolve().parents[1]
UNICYCLE = runpy.run_path(str(ROOT / "examples" / "unicycle.py"))


def _source(lines: int) -> Source:
    base = runtime_source()
    return Source(text="\n" * lines, prefix=base.prefix, digest=f"lines{lines}")


def test_a_long_source_is_compiled_at_og_and_the_rest_at_o2() -> None:
    short, long = _source(build.LARGE_SOURCE_LINES), _source(build.LARGE_SOURCE_LINES + 1)
    assert build.flags(short) == ("-O2", *build.CFLAGS)
    assert build.flags(long) == ("-Og", *build.CFLAGS)
    assert "-ffast-math" not in build.CFLAGS and "-std=c99" in build.CFLAGS


def test_the_entry_name_changes_with_the_source_the_compiler_and_the_flags(
        monkeypatch: pytest.MonkeyPatch) -> None:
    src = _source(10)
    name = build.entry_name(src, "/usr/bin/cc")
    assert name == build.entry_name(src, "/usr/bin/cc")  # deterministic
    assert name != build.entry_name(src, "/usr/bin/clang")
    assert name != build.entry_name(_source(11), "/usr/bin/cc")
    monkeypatch.setattr(build, "LARGE_SOURCE_LINES", 5)  # the same source at -Og
    assert build.entry_name(src, "/usr/bin/cc") != name


@pytest.mark.skipif(build.compiler() is None, reason="no C compiler: the native engine is off")
def test_an_og_build_steps_as_the_o2_build_bit_for_bit(monkeypatch: pytest.MonkeyPatch,
                                                       tmp_path: Path) -> None:
    """The level changes what GCC schedules, never how a sum rounds (no fast-math, ISO C's
    contraction off): 500 unicycle steps give the same u and k bits."""
    monkeypatch.setenv("PCBF_RT_CACHE", str(tmp_path / "cache"))

    def run() -> tuple[np.ndarray, str]:
        flt = SafetyFilter(UNICYCLE["model"](), dt=0.01, engine="native")
        assert flt.engine.startswith("native:"), flt.engine
        x, out = np.array([-3.0, 0.0, 0.0]), []
        for i in range(500):
            u = flt(x, UNICYCLE["goal_reference"](i * 0.01, x), i * 0.01)
            out.append(np.concatenate([u, flt.k]))
            x = flt.predicted_state()
        nat = flt._native
        assert nat is not None
        return np.array(out), str(nat.model.path)

    o2, o2_path = run()
    monkeypatch.setattr(build, "LARGE_SOURCE_LINES", 0)
    og, og_path = run()
    assert og_path != o2_path  # two entries: the -Og step was built, not loaded
    assert np.array_equal(o2, og)
