"""The native engine: one compiled call per filter step, on the filter's own buffers.

:func:`attach` generates and builds (or loads from the cache) a filter's step
(:mod:`pcbf_rt.native.codegen`, :mod:`pcbf_rt.native.build`) and binds it to the buffers the
Python engine uses — the snapshot whose head is the evaluator's input vector, the QP, the
evaluator's outputs — so both engines read and write the same memory: the record, the
fallback solve and every inspection work unchanged. DAQP runs in C through the functions the
installed ``daqp`` extension exports (the layout of DAQP 0.11.0's structs, validated at init
as :mod:`pcbf_rt.backends.daqp_c` does).

:func:`unsupported` says why a filter cannot run natively (the Python engine then runs it).
"""

from __future__ import annotations

import ctypes as C
import functools
import time
from collections.abc import Callable
from importlib.metadata import version
from typing import TYPE_CHECKING, Any

import numpy as np

from pcbf_rt.backends import daqp_c
from pcbf_rt.backends.base import QpStatus
from pcbf_rt.backends.daqp_ import PRIMAL_TOL, DaqpBackend
from pcbf_rt.native import numpy_blas
from pcbf_rt.native import results as R
from pcbf_rt.native.build import BuildError, Built, build
from pcbf_rt.native.codegen import MODEL_FUNCTIONS, config, model_source, runtime_source

if TYPE_CHECKING:
    from pcbf_rt.filter_parts import FilterParts

ERR_NONE, ERR_STATUS, ERR_NONFINITE, ERR_ROW, ERR_SETUP = range(5)
QP_STATUSES = (QpStatus.SOLVED, QpStatus.INFEASIBLE, QpStatus.MAX_ITER, QpStatus.TIME_LIMIT,
               QpStatus.ERROR)
"""QpStatus by the C code (csrc/pcbf.h)."""
_DAQP_FUNCTIONS = ("daqp_update_ldp", "daqp_solve", "daqp_first_violating", "setup_daqp_main",
                   "allocate_daqp_settings", "daqp_default_settings", "free_daqp_workspace",
                   "free_daqp_ldp")
_CLOCK = C.CFUNCTYPE(C.c_double)


def unsupported(parts: FilterParts) -> str | None:
    """Why ``parts`` cannot run natively (None if it can)."""
    from pcbf_rt.symbolic.program import SymbolicEvaluator

    if not isinstance(parts._evaluator, SymbolicEvaluator):
        return "the model is plain Python callables (the native engine needs a symbolic Model)"
    if not isinstance(parts.backend, DaqpBackend):
        return f"backend {parts.backend.name} (the native engine drives DAQP)"
    if not daqp_c.available():
        return (f"DAQP {version('daqp')}'s C interface is not one the engine knows "
                f"(known: {', '.join(daqp_c.SUPPORTED)})")
    return None


class NativeStep:
    """A filter's compiled step, bound to its buffers (module doc).

    Attributes:
        out: The results of the last call (:mod:`pcbf_rt.native.results`), a view of the
            filter's snapshot.
        runtime: The runtime's shared object and how it was obtained.
        model: The model's evaluation functions' shared object and how it was obtained.
        numpy_blas: Whether the step's products call NumPy's BLAS (as the Python engine).
        seconds: Wall time of generating, building or loading and binding [s].
    """

    seconds = 0.0

    def __init__(self, parts: Any, runtime: Built, model: Built,
                 clock: Callable[[], float]) -> None:
        """Bind the runtime and the model's functions to ``parts``' buffers; set DAQP up.

        Raises:
            BuildError: If DAQP's workspace layout does not validate.
        """
        lib, pfx = runtime.lib, runtime.prefix
        self.runtime, self.model = runtime, model
        vp = C.c_void_p
        self._step = self._fn(lib, f"{pfx}step_py", C.c_int, [vp])
        self._cont = self._fn(lib, f"{pfx}cont", C.c_int, [vp])
        self._finish = self._fn(lib, f"{pfx}finish", None, [vp, C.c_int])
        self._reset = self._fn(lib, f"{pfx}reset", C.c_int, [vp])
        self._set_guard = self._fn(lib, f"{pfx}set_guard", None, [vp, C.c_int])
        self._free = self._fn(lib, f"{pfx}free", None, [vp])
        init = self._fn(lib, f"{pfx}init", vp, [C.POINTER(C.c_int), C.POINTER(vp),
                                                 C.POINTER(C.c_double), C.POINTER(C.c_int)])
        out = parts._outputs
        self.out = parts._snap[parts._spec.results]
        se = parts._se
        self._owner = (se.cuts.owner_rows if se is not None else np.zeros(1, dtype=np.int32))
        self._clock_cb = None if clock is time.perf_counter else _CLOCK(clock)
        daqp_lib = daqp_c._LIBS[1] if daqp_c._LIBS is not None else None
        if daqp_lib is None:
            raise BuildError("DAQP's C interface is not available")
        qp = parts.qp
        arrays = (parts._snap, qp.A, qp.lo, qp.hi, qp.q, qp.P, out.rec, out.lmi, out.stats,
                  out.D, out.E, out.g, out.k_next, out.R_next, out.x_next, out.J,
                  parts._reports, self.out, self._owner)
        for arr in arrays:
            if not arr.flags.c_contiguous:
                raise BuildError("a buffer of the filter is not contiguous")
        self._keep = arrays
        ptrs: list[int | None] = [arr.ctypes.data for arr in arrays]
        ptrs.append(C.cast(self._clock_cb, vp).value if self._clock_cb is not None else None)
        ptrs += [C.cast(getattr(daqp_lib, name), vp).value for name in _DAQP_FUNCTIONS]
        blas = numpy_blas.functions()
        self.numpy_blas = blas is not None
        ptrs += list(blas) if blas is not None else [None, None, None]
        for kind in MODEL_FUNCTIONS:
            for suffix in ("", "_work"):
                ptrs.append(C.cast(getattr(model.lib, f"{model.prefix}{kind}{suffix}"),
                                   vp).value)
        bounds = parts.layout.measured_bounds
        self._w_bounds = np.array([b[0] for b in bounds] + [b[1] for b in bounds] + [0.0])
        ptrs.append(self._w_bounds.ctypes.data)
        self._ptrs = (vp * len(ptrs))(*ptrs)
        cfg = config(parts)
        self._cfg = (C.c_int * len(cfg))(*cfg)
        opts = parts.backend.options
        solver, guard = parts._solver, parts._guard
        params = [parts.safe_tol, se.tol if se is not None else 0.0, guard.tau,
                  guard.safe_tol, parts._lmi.tol if parts._lmi is not None else 0.0,
                  opts.verify_tol, PRIMAL_TOL, opts.time_limit, float(opts.max_iter),
                  float(solver.max_rounds), float(parts.policy.value == "raise"),
                  float(guard.enabled)]
        self._params = (C.c_double * len(params))(*params)
        error = C.c_int(0)
        handle = init(self._cfg, self._ptrs, self._params, C.byref(error))
        if not handle:
            raise BuildError(f"DAQP's workspace did not set up or validate in C (code "
                             f"{error.value})")
        self.handle: C.c_void_p | None = vp(handle)
        slot = self._fn(lib, f"{pfx}claim_slot", C.c_int, [vp])(self.handle)
        if slot >= 0:  # the hot path: a zero-argument call that keeps the GIL (PyDLL)
            fast = getattr(C.PyDLL(str(runtime.path)), f"{pfx}step_{slot}")
            fast.restype, fast.argtypes = C.c_int, []
            self.step: Callable[[], int] = fast
        else:
            self.step = functools.partial(self._step, self.handle)

    @staticmethod
    def _fn(lib: C.CDLL, name: str, res: Any, args: list[Any]) -> Any:
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
        return fn

    def cont(self) -> int:
        """Continue the step after naming a bad number found nothing."""
        return int(self._cont(self.handle))

    def finish(self, extra_iterations: int) -> None:
        """Finish a step whose answer the fallback wrote into z."""
        self._finish(self.handle, int(extra_iterations))

    def reset(self) -> None:
        """Forget kept cuts, margins and DAQP's warm start (``SafetyFilter.reset``)."""
        if self._reset(self.handle) != 0:
            raise BuildError("DAQP's workspace did not set up again in C")

    def set_guard(self, on: bool) -> None:
        """Switch the guard's backtracking on or off."""
        self._set_guard(self.handle, int(bool(on)))

    def error_text(self, qp: Any) -> str:
        """The last failed solve's message, as the DAQP backend words it."""
        o = self.out
        kind = int(o[R.ERR_KIND])
        if kind == ERR_ROW:
            row = int(o[R.ERR_ROW])
            return (f"solution violates row {row} ({qp.owner_of_row(row)}) by "
                    f"{o[R.ERR_VALUE]:.3g}")
        if kind == ERR_NONFINITE:
            return "solver returned a non-finite solution"
        if kind == ERR_SETUP:
            return "daqp: the workspace did not set up again"
        return f"daqp returned status {QP_STATUSES[int(o[R.ERR_FLAG])].value}"

    def __del__(self) -> None:
        handle = getattr(self, "handle", None)
        if handle is not None and handle.value:
            self._free(handle)
            self.handle = None


def attach(parts: Any, clock: Callable[[], float]) -> NativeStep:
    """Generate, build (or load) and bind ``parts``' native step.

    Raises:
        BuildError: Why it cannot run natively (module doc of :mod:`pcbf_rt.native.build`).
    """
    why = unsupported(parts)
    if why is not None:
        raise BuildError(why)
    t0 = time.perf_counter()
    runtime, model = build(runtime_source()), build(model_source(parts))
    step = NativeStep(parts, runtime, model, clock)
    step.seconds = time.perf_counter() - t0
    return step
