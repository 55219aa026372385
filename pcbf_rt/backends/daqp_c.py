"""DAQP's C API through ctypes: one warm workspace, update and solve without Python objects.

On a QP as small as the adaptive cruise's, most of what ``daqp.Model`` costs per update +
solve is Python overhead rather than DAQP's own work (figures in docs/design.md §4):
``update`` converts each array with ``np.ascontiguousarray``
and ``solve`` builds an info dict and copies x and λ. The extension module exports DAQP's C
functions, so this module calls ``daqp_update_ldp`` and ``daqp_solve`` directly on a workspace
it owns, with the solution written straight into the backend's ``z`` (the same C code and
data, so bit-for-bit the same answers as ``daqp.Model``, at a fraction of its overhead).

The structs mirror ``daqp/csrc/include/types.h`` and ``api.h`` of DAQP 0.11.0. A mismatched
layout would be memory corruption, so :func:`load` uses this path only for that version and
:class:`DaqpWorkspace` validates the layout on every setup before writing anything through
it: the workspace must report the problem's dimensions and pointer, and the settings it
allocated must equal ``daqp_default_settings``. Otherwise the backend keeps ``daqp.Model``.
"""

from __future__ import annotations

import ctypes as C
from importlib.metadata import version
from typing import Any

import numpy as np

from pcbf_rt.constraints.base import FloatArray

SUPPORTED = ("0.11.0",)
"""DAQP versions whose struct layouts this module mirrors."""

UPDATE_M, UPDATE_v, UPDATE_d, UPDATE_sense = 2, 4, 8, 16  # constants.h
_dp, _ip = C.POINTER(C.c_double), C.POINTER(C.c_int)


class Problem(C.Structure):
    """``DAQPProblem``."""

    _fields_ = [("n", C.c_int), ("m", C.c_int), ("ms", C.c_int), ("H", _dp), ("f", _dp),
                ("A", _dp), ("bupper", _dp), ("blower", _dp), ("sense", _ip),
                ("break_points", _ip), ("nh", C.c_int), ("problem_type", C.c_int)]


class Settings(C.Structure):
    """``DAQPSettings``."""

    _fields_ = [("primal_tol", C.c_double), ("dual_tol", C.c_double),
                ("zero_tol", C.c_double), ("pivot_tol", C.c_double),
                ("progress_tol", C.c_double), ("cycle_tol", C.c_int), ("iter_limit", C.c_int),
                ("fval_bound", C.c_double), ("eps_prox", C.c_double),
                ("eta_prox", C.c_double), ("rho_soft", C.c_double),
                ("rel_subopt", C.c_double), ("abs_subopt", C.c_double),
                ("sing_tol", C.c_double), ("refactor_tol", C.c_double),
                ("time_limit", C.c_double), ("w_soft", C.c_double),
                ("eq_reduction", C.c_int), ("presolve", C.c_int)]


class Result(C.Structure):
    """``DAQPResult``."""

    _fields_ = [("x", _dp), ("lam", _dp), ("fval", C.c_double), ("soft_slack", C.c_double),
                ("exitflag", C.c_int), ("iter", C.c_int), ("nodes", C.c_int),
                ("solve_time", C.c_double), ("setup_time", C.c_double)]


_vp = C.c_void_p
_WORKSPACE_FIELDS: list[tuple[str, Any]] = [
    ("qp", C.POINTER(Problem)), ("n", C.c_int), ("m", C.c_int), ("ms", C.c_int),
    ("M", _dp), ("dupper", _dp), ("dlower", _dp), ("Rinv", _dp), ("v", _dp), ("sense", _ip),
    ("scaling", _dp), ("RinvD", _dp), ("x", _dp), ("xold", _dp), ("lam", _dp),
    ("lam_star", _dp), ("u", _dp), ("fval", C.c_double), ("L", _dp), ("D", _dp),
    ("xldl", _dp), ("zldl", _dp), ("reuse_ind", C.c_int), ("WS", _ip), ("n_active", C.c_int),
    ("iterations", C.c_int), ("sing_ind", C.c_int), ("prox_mask", _ip), ("n_prox", C.c_int),
    ("soft_slack", C.c_double), ("settings", C.POINTER(Settings)), ("bnb", _vp),
    ("outer_iter", C.c_int), ("hierarchy", _vp), ("avi", _vp), ("eq", _vp), ("timer", _vp),
    ("Mu", _dp), ("rho_ls", _dp), ("rho_us", _dp), ("w_ls", _dp), ("w_us", _dp),
    ("state", C.c_int)]


class Workspace(C.Structure):
    """``DAQPWorkspace``.

    Only ``n``, ``m``, ``ms``, ``qp``, ``sense`` and ``settings`` are read here; the other
    fields fix their offsets.
    """

    _fields_ = _WORKSPACE_FIELDS


def load() -> tuple[Any, Any] | None:
    """The DAQP extension module as two ``ctypes.CDLL`` handles, or None.

    The first has typed entry points (setup, checked); the second untyped ``daqp_update_ldp``
    and ``daqp_solve`` for the hot path, called only with the ``byref`` arguments
    :class:`DaqpWorkspace` builds (ctypes' argument conversion would be about half the cost of
    an update + solve).
    None when DAQP's version is not in :data:`SUPPORTED` or a symbol is missing.
    """
    try:
        import daqp

        if version("daqp") not in SUPPORTED:
            return None
        lib, hot = C.CDLL(daqp.__file__), C.CDLL(daqp.__file__)
        hot.daqp_update_ldp.restype = C.c_int
        hot.daqp_solve.restype = None
        hot.daqp_first_violating.restype = C.c_int
        for name, res, args in (
                ("allocate_daqp_settings", None, [C.POINTER(Workspace)]),
                ("setup_daqp_main", C.c_int, [C.POINTER(Problem), C.POINTER(Workspace), _dp,
                                              C.c_int]),
                ("daqp_update_ldp", C.c_int, [C.c_int, C.POINTER(Workspace),
                                              C.POINTER(Problem)]),
                ("daqp_solve", None, [C.POINTER(Result), C.POINTER(Workspace)]),
                ("daqp_default_settings", None, [C.POINTER(Settings)]),
                ("free_daqp_workspace", None, [C.POINTER(Workspace)]),
                ("free_daqp_ldp", None, [C.POINTER(Workspace)])):
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = res, args
    except (ImportError, OSError, AttributeError):
        return None
    return lib, hot


_LIBS = load()


def available() -> bool:
    """Whether the direct path can be used with the installed DAQP."""
    return _LIBS is not None


def _ptr(arr: FloatArray) -> Any:
    return arr.ctypes.data_as(_dp)


class DaqpWorkspace:
    """A DAQP workspace set up on fixed buffers; :meth:`solve` updates and solves warm.

    The arrays are referenced, not copied: the caller refreshes them in place between solves
    (exactly what ``daqp.Model`` does with contiguous float64 input).

    Attributes:
        z: Primal solution buffer, shape (n,); written by each solve.
        iterations: Iterations of the last solve.
        fval: Objective of the last solve (NaN on DAQP 0.11's infinite-bound quirk).
    """

    def __init__(self, H: FloatArray, f: FloatArray, A: FloatArray, bupper: FloatArray,
                 blower: FloatArray, z: FloatArray, *, iter_limit: int, primal_tol: float,
                 time_limit: float) -> None:
        """Set DAQP up on the buffers (A row-major (m, n), all rows general constraints).

        Raises:
            RuntimeError: If the library is unavailable, setup fails, or the workspace layout
                does not validate (nothing has been written through it then).
        """
        if _LIBS is None:
            raise RuntimeError("DAQP's C API is not available for this DAQP version")
        lib, hot = _LIBS
        for arr in (H, f, A, bupper, blower, z):
            if arr.dtype != np.float64 or not arr.flags.c_contiguous:
                raise RuntimeError("DAQP buffers must be C-contiguous float64")
        m, n = A.shape
        self._keep = (H, f, A, bupper, blower, z)
        self._sense0 = np.zeros(m, dtype=np.intc)
        self._lam = np.zeros(max(m, 1))
        self.z = z
        qp = Problem(n, m, 0, _ptr(H), _ptr(f), _ptr(A), _ptr(bupper), _ptr(blower),
                     self._sense0.ctypes.data_as(_ip), None, 0, 0)
        work = Workspace()
        lib.allocate_daqp_settings(work)
        if not work.settings:
            raise RuntimeError("DAQP workspace layout mismatch: no settings pointer")
        defaults = Settings()
        lib.daqp_default_settings(defaults)
        if bytes(work.settings.contents) != bytes(defaults):
            lib.free_daqp_workspace(work)
            raise RuntimeError("DAQP workspace layout mismatch: settings differ from defaults")
        setup_time = C.c_double(0.0)
        flag = lib.setup_daqp_main(qp, work, C.byref(setup_time), 0)
        if flag < 0:
            lib.free_daqp_workspace(work)
            lib.free_daqp_ldp(work)
            raise RuntimeError(f"daqp setup returned exit flag {flag}")
        self._lib, self._qp = lib, qp
        self._work: Workspace | None = work
        if (work.n, work.m, work.ms) != (n, m, 0) or not work.sense or C.cast(
                work.qp, _vp).value != C.addressof(qp):
            self.close()
            raise RuntimeError("DAQP workspace layout mismatch: dimensions or problem pointer")
        s = work.settings.contents
        s.iter_limit = iter_limit
        s.primal_tol = primal_tol
        if time_limit > 0:
            s.time_limit = time_limit
        # as daqp.Model.update: after a structural update the working set is DAQP's own
        qp.sense = work.sense
        # the hot path's calls and their prebuilt arguments
        self.res = Result(_ptr(z), _ptr(self._lam), 0.0, 0.0, 0, 0, 0, 0.0, 0.0)
        self.update_fn, self.solve_fn = hot.daqp_update_ldp, hot.daqp_solve
        self.update_args = (UPDATE_M | UPDATE_v | UPDATE_d | UPDATE_sense, C.byref(work),
                            C.byref(qp))
        self.solve_args = (C.byref(self.res), C.byref(work))
        self.check_fn = hot.daqp_first_violating
        self.check_args = (_ptr(z), _ptr(A), _ptr(bupper), _ptr(blower), n, m, 0,
                           C.c_double(0.0))
        self._check_tol = 0.0
        self.m = m
        self.iterations = 0
        self.fval = 0.0

    def solve(self) -> int:
        """Refresh DAQP's data from the buffers and solve from the last working set.

        Returns:
            DAQP's exit flag (> 0 solved); ``z``, ``iterations`` and ``fval`` are updated.
        """
        flag: int = self.update_fn(*self.update_args)
        if flag < 0:
            return flag
        self.solve_fn(*self.solve_args)
        res = self.res
        self.iterations = res.iter
        self.fval = res.fval
        return int(res.exitflag)

    def rows_hold(self, tol: float) -> bool:
        """Whether blower − tol ≤ A z ≤ bupper + tol for every row (DAQP's own C loop).

        NaN in z passes this test (its comparisons are false): check finiteness first.

        Args:
            tol: Absolute tolerance.
        """
        args = self.check_args
        if tol != self._check_tol:  # the backend's tolerance is fixed: set once
            args[-1].value = self._check_tol = tol
        return bool(self.check_fn(*args) == self.m)

    def close(self) -> None:
        """Free DAQP's allocations (idempotent)."""
        work = getattr(self, "_work", None)
        if work is not None:
            self._lib.free_daqp_workspace(work)
            self._lib.free_daqp_ldp(work)
            self._work = None

    def __del__(self) -> None:
        self.close()
