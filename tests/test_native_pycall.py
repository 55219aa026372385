"""The native call as one CPython builtin (pcbf_rt/native/pycall.py) and its ctypes fallback.

Where CPython's headers are installed (this machine's interpreter has them), a native filter
calls its step through the builtin; without them, or when the builtin does not load, it calls
through ctypes, says so in ``flt.engine``, and steps bit for bit as the builtin does.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator

import numpy as np
import pytest

from pcbf_rt import SafetyFilter
from pcbf_rt.bench import problems
from pcbf_rt.native import codegen, pycall

STEPS = 300


@pytest.fixture
def fresh_builtin() -> Iterator[None]:
    """Forget the process's builtin before and after the test (it is cached per process)."""
    pycall._module.cache_clear()
    yield
    pycall._module.cache_clear()


def _replay(flt: SafetyFilter) -> list[tuple]:
    """A closed-loop unicycle replay; per step u, k and the record's words and snapshot."""
    x = np.array([-3.0, 0.0, 0.0])
    out = []
    for i in range(STEPS):
        t = i * 0.01
        u = flt(x, problems.unicycle_reference(t, x), t)
        r = flt.last
        assert r is not None
        out.append((u.tolist(), flt.k.tolist(), r.status, r.h, r.error, r.safe,
                    r.data[:r.spec.results.start].tobytes()))
        x = flt.predicted_state()
    return out


def test_the_call_is_one_builtin_where_cpython_headers_exist() -> None:
    flt = SafetyFilter(problems.unicycle_model(), dt=0.01, engine="native")
    if codegen.pycall_source() is None:  # an interpreter without its headers: ctypes, named
        assert flt._fast is None and flt.engine.endswith("(Python.h) are not installed")
        return
    assert flt._fast is not None and type(flt._fast).__name__ == "builtin_function_or_method"
    assert "ctypes" not in flt.engine, flt.engine


def test_without_cpython_headers_the_call_goes_through_ctypes_step_for_step(
        monkeypatch: pytest.MonkeyPatch, fresh_builtin: None) -> None:
    fast = SafetyFilter(problems.unicycle_model(), dt=0.01, engine="native")
    pycall._module.cache_clear()
    monkeypatch.setattr(pycall, "pycall_source", lambda: None)
    slow = SafetyFilter(problems.unicycle_model(), dt=0.01, engine="native")
    assert fast._fast is not None and slow._fast is None
    assert slow.engine.endswith("; called through ctypes: CPython's headers (Python.h) are "
                                "not installed"), slow.engine
    assert _replay(slow) == _replay(fast)


def test_a_builtin_that_does_not_load_falls_back_to_ctypes_naming_why(
        monkeypatch: pytest.MonkeyPatch, fresh_builtin: None) -> None:
    """Fault injection: a cache entry that builds and passes the digest check but defines no
    module (its own source, so the real builtin's entry is untouched)."""
    body = ("/* a shared object without a module */\n__attribute__((visibility(\"default\"))) "
            f"const char *{codegen.PLACEHOLDER}digest(void) {{ return PCBF_DIGEST; }}\n")
    broken = codegen._finish(body, hashlib.sha256(body.encode()), "py")
    monkeypatch.setattr(pycall, "pycall_source", lambda: broken)
    flt = SafetyFilter(problems.unicycle_model(), dt=0.01, engine="native")
    assert flt._fast is None
    assert "; called through ctypes: " in flt.engine and "does not load as a module" in \
        flt.engine, flt.engine
    pycall._module.cache_clear()
    monkeypatch.undo()
    ref = SafetyFilter(problems.unicycle_model(), dt=0.01, engine="native")
    assert ref._fast is not None
    assert _replay(flt)[:50] == _replay(ref)[:50]
