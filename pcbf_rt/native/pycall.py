"""The native filter call as one CPython builtin (``csrc/pycall.c``).

A native filter's call through ``ctypes`` copies x, u_ref and w into the step's input vector
from Python (one buffer-protocol copy each), sets t, calls the zero-argument step, copies the
snapshot for the record and takes the step (k ← k⁺): each a separate trip through the
interpreter. The builtin does all of it in one call on the same buffers, and returns the
snapshot's copy (or the step's outcome for Python's rare paths, or None where an argument
is not a C-contiguous 1-D float64 buffer of the right length: Python then checks it and calls
through ``ctypes`` as before, with the same errors and the same answers).

It is compiled once per interpreter (its cache entry's hash covers CPython's version and
extension ABI) with the step's runtime cache (:mod:`pcbf_rt.native.build`). Where CPython's
headers are missing, or the module does not build or load, the call goes through ``ctypes``
and :attr:`SafetyFilter.engine` says why.
"""

from __future__ import annotations

import ctypes as C
import functools
import importlib.machinery
import importlib.util
from collections.abc import Callable
from types import ModuleType
from typing import Any

from pcbf_rt.native.build import BuildError, build
from pcbf_rt.native.codegen import pycall_source

NativeCall = Callable[[Any, Any, float, Any], Any]
"""``call(x, u_ref, t, w)`` → the snapshot's copy, the step's non-zero outcome, or None."""


@functools.cache
def _module() -> ModuleType | str:
    """The builtin's module, or why it cannot run (built or loaded once per process)."""
    source = pycall_source()
    if source is None:
        return "CPython's headers (Python.h) are not installed"
    try:
        built = build(source)
    except BuildError as exc:
        return str(exc)
    name = f"{source.prefix}mod"
    loader = importlib.machinery.ExtensionFileLoader(name, str(built.path))
    spec = importlib.util.spec_from_loader(name, loader)
    try:
        module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
        loader.exec_module(module)
    except ImportError as exc:
        return f"{built.path} does not load as a module: {exc}"
    return module


def call_builtin() -> str | None:
    """Build or load the builtin now; why it cannot run (None when it can)."""
    got = _module()
    return got if isinstance(got, str) else None


def bind(flt: Any) -> NativeCall:
    """``flt``'s call, on the buffers and the step its native engine is bound to.

    Raises:
        BuildError: Why the builtin cannot run here (a failure is not retried within the
            process).
    """
    module = _module()
    if isinstance(module, str):
        raise BuildError(module)
    nat = flt._native
    rt = nat.runtime
    step = C.cast(getattr(rt.lib, f"{rt.prefix}step_py"), C.c_void_p).value
    snap, spec = flt._snap, flt._spec
    k_next = snap[spec.k_next]
    call: NativeCall = module.bind(
        step, nat.handle.value, flt._x.ctypes.data, flt._n_x, flt._uref.ctypes.data,
        flt._n_u, flt._w.ctypes.data, flt._n_w, flt._t.ctypes.data, flt._k.ctypes.data,
        k_next.ctypes.data, k_next.size, snap.copy)
    return call
