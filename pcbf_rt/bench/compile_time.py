"""Compile time of the native engine: the first filter of a new model and a cached one.

Two worker processes share a cache directory (``$PCBF_RT_CACHE``) that is empty when the
first starts:

* ``cold``: builds the runtime first (:func:`pcbf_rt.native.build.build` on the runtime's
  source: compiled once per pcbf_rt build and compiler, shared by every model) and the call's
  builtin (:mod:`pcbf_rt.native.pycall`: once per interpreter), then for each
  model constructs ``SafetyFilter(model, engine="native")``: its model build (CasADi's code
  generation, the C compiler, loading) is a first filter of a new model;
* ``cached``: a fresh process constructs the same filters again; every shared object now
  comes from the cache (the first filter also loads the runtime's).

Per model and phase: the whole constructor [s], the native engine's part of it (generating,
building or loading and binding: ``NativeStep.seconds``), the model build alone
(``Built.seconds``) and, for comparison, the Python engine's constructor of the same model in
the same process (the symbolic derivation and the layout, which both engines do). A build
that fails (the compiler's error or its timeout) is recorded with its message and elapsed
time.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

from pcbf_rt.bench.scenarios import all_scenarios

MODELS = ("acc_sudden_stop", "lmi_double_integrator", "leash", "unicycle",
          "cbfpy_point_robot", "pieces256")
"""The models whose compile time is measured: the shipped scenarios' and the synthetic
256-piece leash (:func:`pcbf_rt.bench.synthetic.pieces_problem`)."""
QUICK_MODELS = ("acc_sudden_stop",)
"""The models of a ``--quick`` run."""


def _factory(name: str) -> tuple[Callable[[], Any], float]:
    """A builder of model ``name`` (a fresh symbolic model per call) and its step size."""
    if name.startswith("pieces"):
        from pcbf_rt.bench.synthetic import pieces_problem

        n = int(name.removeprefix("pieces"))
        return (lambda: pieces_problem(n).problem), pieces_problem(n).dt
    sc = all_scenarios()[name]
    return sc.problem, sc.dt


def _one(name: str) -> dict[str, Any]:
    from pcbf_rt.filter import SafetyFilter

    make, dt = _factory(name)
    rec: dict[str, Any] = {"model": name}
    t0 = time.perf_counter()
    try:
        flt = SafetyFilter(make(), "daqp", dt, engine="native")
    except Exception as exc:  # the build's failure is the figure: report it
        text = f"{type(exc).__name__}: {exc}"  # its end says why (a compiler command is long)
        rec.update(error=text if len(text) <= 200 else f"{text[:90]} … {text[-90:]}",
                   constructor_s=time.perf_counter() - t0)
        return rec
    rec["constructor_s"] = time.perf_counter() - t0
    nat = flt._native
    assert nat is not None
    rec.update(native_s=nat.seconds, model_build_s=nat.model.seconds,
               model_compiled=nat.model.compiled, runtime_load_s=nat.runtime.seconds,
               runtime_compiled=nat.runtime.compiled,
               model_object_bytes=nat.model.path.stat().st_size,
               rows=flt.qp.n_rows, n_z=flt.qp.n_z)
    t1 = time.perf_counter()
    SafetyFilter(make(), "daqp", dt, engine="python")
    rec["python_constructor_s"] = time.perf_counter() - t1
    return rec


def run_compile(plan: dict[str, Any]) -> dict[str, Any]:
    """Worker entry: one phase (``cold`` or ``cached``) over the plan's models."""
    from pcbf_rt.native.build import build, cache_dir
    from pcbf_rt.native.codegen import runtime_source

    root = cache_dir()
    out: dict[str, Any] = {"phase": plan["phase"], "cache_dir": str(root),
                           "cache_entries_at_start": len(list(root.glob("*.so")))
                           if root.exists() else 0, "pid": os.getpid()}
    if plan["phase"] == "cold":
        from pcbf_rt.native.pycall import call_builtin

        t0 = time.perf_counter()
        rt = build(runtime_source())
        out["runtime"] = {"seconds": time.perf_counter() - t0, "compiled": rt.compiled}
        t0 = time.perf_counter()
        why = call_builtin()
        out["call_builtin"] = {"seconds": time.perf_counter() - t0, "error": why}
    out["models"] = [_one(name) for name in plan["models"]]
    return {"compile": out}


def summarize(cold: dict[str, Any], cached: dict[str, Any]) -> dict[str, Any]:
    """The results document's ``compile`` object from the two phases."""
    by = {m["model"]: m for m in cached["models"]}
    models = []
    for m in cold["models"]:
        c = by.get(m["model"], {})
        models.append({"model": m["model"], "rows": m.get("rows"), "n_z": m.get("n_z"),
                       "first_constructor_s": m["constructor_s"],
                       "first_native_s": m.get("native_s"),
                       "first_model_build_s": m.get("model_build_s"),
                       "first_compiled": m.get("model_compiled"),
                       "cached_constructor_s": c.get("constructor_s"),
                       "cached_native_s": c.get("native_s"),
                       "cached_compiled": c.get("model_compiled"),
                       "python_constructor_s": m.get("python_constructor_s"),
                       "model_object_bytes": m.get("model_object_bytes"),
                       "error": m.get("error") or c.get("error")})
    builtin = cold.get("call_builtin", {})
    return {"runtime_build_s": cold["runtime"]["seconds"],
            "runtime_compiled": cold["runtime"]["compiled"],
            "call_builtin_s": builtin.get("seconds"), "call_builtin_error": builtin.get("error"),
            "cache_entries_at_start": cold["cache_entries_at_start"], "models": models}
