"""An exported filter's data: the native step's init arguments, mirrored as C.

The exported library runs the same runtime as the native engine (``csrc/``), so it is set up
with the same init arguments: the layout int array and the parameters verbatim, and a pointer
table whose every entry points at the same thing. :class:`Image` reads them from a filter
bound to the native engine: each pointer is either into one of the filter's buffers (the
snapshot whose head is the input vector, the QP, the evaluator's outputs — the buffers are
laid end to end into one array of doubles and one of int32, with their contents at export
time as the initial values), or a function — DAQP's (``workspace.c``'s where DAQP would
allocate), NumPy's BLAS (``blas.c``'s products, which round as NumPy's OpenBLAS), the model's
evaluation (``model.c``) — or NULL. A pointer that is none of these is an error: the export
then does not know the engine it mirrors.
"""

from __future__ import annotations

import ctypes as C
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from pcbf_rt.backends import daqp_c
from pcbf_rt.backends.daqp_ import PRIMAL_TOL
from pcbf_rt.native import numpy_blas
from pcbf_rt.native.codegen import MODEL_FUNCTIONS
from pcbf_rt.native.engine import _DAQP_FUNCTIONS

if TYPE_CHECKING:
    from pcbf_rt.filter import SafetyFilter

MODEL_PREFIX = "pcbf_filter_model_"
"""Prefix of the model's generated functions in an export."""
DAQP_SYMBOLS = {"daqp_update_ldp": "daqp_update_ldp", "daqp_solve": "daqp_solve",
                "daqp_first_violating": "daqp_first_violating",
                "setup_daqp_main": "pcbf_ws_setup",
                "allocate_daqp_settings": "pcbf_ws_allocate_settings",
                "daqp_default_settings": "daqp_default_settings",
                "free_daqp_workspace": "pcbf_ws_free_workspace",
                "free_daqp_ldp": "pcbf_ws_free_ldp"}
"""The C function an export passes for each DAQP function the engine passes (workspace.c)."""
BLAS_SYMBOLS = ("pcbf_ob_dgemm", "pcbf_ob_dgemv", "pcbf_ob_ddot")
"""blas.c's functions for NumPy's (dgemm, dgemv, ddot)."""
ROWS_OUTPUTS = {"REC": 6, "LMI": 7, "STATS": 9}
"""Outputs of the rows function as the runtime's init binds them (step.c): the record's
values, the LMI data and the stats (margin, checksum)."""


class ImageError(ValueError):
    """The native step was set up with something the export cannot mirror."""


def _address(arr: np.ndarray) -> int:
    return int(arr.__array_interface__["data"][0])


@dataclass(frozen=True, slots=True)
class _Region:
    """A run of memory the runtime reaches: its address, length in bytes, element type."""

    start: int
    nbytes: int
    dtype: np.dtype[Any]


def _regions(arrays: tuple[np.ndarray, ...]) -> list[_Region]:
    """The arrays' memory, overlapping views merged (views of one buffer become one run)."""
    spans = sorted((_address(a), _address(a) + a.nbytes, a.dtype) for a in arrays if a.nbytes)
    out: list[list[Any]] = []
    for start, stop, dtype in spans:
        if out and start < out[-1][1]:
            if dtype != out[-1][2]:
                raise ImageError("two buffers of different types share memory")
            out[-1][1] = max(out[-1][1], stop)
        else:
            out.append([start, stop, dtype])
    return [_Region(a, b - a, d) for a, b, d in out]


def _arrays(nat: Any) -> tuple[np.ndarray, ...]:
    """The buffers the native step was given: those it keeps, and its own arrays."""
    out = {id(a): a for a in nat._keep}
    out.update({id(v): v for v in vars(nat).values() if isinstance(v, np.ndarray)})
    return tuple(out.values())


class Image:
    """The init arguments of a native filter, relocatable into C (module doc).

    Attributes:
        cfg: The layout int array.
        params: The parameters.
        mem: Initial values of the double buffers laid end to end.
        imem: Initial values of the int32 buffers.
        slots: Per pointer: C text of its value, in terms of ``mem``, ``imem`` or a function.
    """

    def __init__(self, flt: SafetyFilter) -> None:
        """Read ``flt``'s native step (module doc).

        Raises:
            ImageError: ``flt`` has no native step, or a pointer the export does not know.
        """
        nat = flt._native
        if nat is None:
            raise ImageError("the filter runs on the Python engine")
        self.cfg = [int(v) for v in nat._cfg]
        self.params = [float(v) for v in nat._params]
        arrays = _arrays(nat)
        regions = _regions(arrays)
        self._where: list[tuple[_Region, str, int]] = []
        mem: list[np.ndarray] = []
        imem: list[np.ndarray] = []
        for r in regions:
            data = np.frombuffer(C.string_at(r.start, r.nbytes), dtype=r.dtype)
            if r.dtype == np.float64:
                self._where.append((r, "mem", sum(a.size for a in mem)))
                mem.append(data.copy())
            elif r.dtype == np.int32:
                self._where.append((r, "imem", sum(a.size for a in imem)))
                imem.append(data.copy())
            else:
                raise ImageError(f"a buffer of type {r.dtype} (the export knows float64, int32)")
        self.mem = np.concatenate(mem) if mem else np.zeros(1)
        self.imem = np.concatenate(imem) if imem else np.zeros(1, dtype=np.int32)
        empty = {_address(a) for a in arrays if not a.nbytes}
        functions = self._functions(nat)
        self.slots: list[str] = []
        for i, p in enumerate(nat._ptrs):
            if not p:
                self.slots.append("NULL")
            elif p in functions:
                self.slots.append(f"(void *){functions[p]}")
            elif (at := self._locate(p)) is not None:
                self.slots.append(f"{at[0]} + {at[1]}")
            elif p in empty:
                self.slots.append("mem")  # an empty buffer: never read
            else:
                raise ImageError(f"pointer {i} of the native step is neither one of the "
                                 f"filter's buffers nor a function the export knows")

    @staticmethod
    def _functions(nat: Any) -> dict[int, str]:
        """Addresses of the functions the engine passes, and the export's C name of each."""
        out: dict[int, str] = {}
        lib = daqp_c._LIBS[1] if daqp_c._LIBS is not None else None
        if lib is not None:
            for name in _DAQP_FUNCTIONS:
                address = C.cast(getattr(lib, name), C.c_void_p).value
                if address and name in DAQP_SYMBOLS:
                    out[address] = DAQP_SYMBOLS[name]
        blas = numpy_blas.functions()
        if blas is not None:
            out.update(zip(blas, BLAS_SYMBOLS, strict=True))
        for kind in MODEL_FUNCTIONS:
            for suffix in ("", "_work"):
                fn = getattr(nat.model.lib, f"{nat.model.prefix}{kind}{suffix}")
                address = C.cast(fn, C.c_void_p).value
                if address:
                    out[address] = f"{MODEL_PREFIX}{kind}{suffix}"
        return out

    def _locate(self, address: int) -> tuple[str, int] | None:
        for r, name, offset in self._where:
            if r.start <= address < r.start + r.nbytes:
                step = r.dtype.itemsize
                if (address - r.start) % step:
                    return None
                return name, offset + (address - r.start) // step
        return None

    def offset(self, arr: np.ndarray) -> int:
        """Where ``arr`` (a float64 view of a buffer of the step) starts in ``mem``.

        Raises:
            ImageError: ``arr`` is not in the step's double buffers.
        """
        at = self._locate(_address(arr)) if arr.nbytes else ("mem", 0)
        if at is None or at[0] != "mem" or arr.dtype != np.float64:
            raise ImageError("a buffer the exported API reads is not one of the native step's")
        return at[1]


def c_double(v: float) -> str:
    """``v`` as an exact C double literal (hexadecimal; INFINITY / NAN)."""
    if v != v:
        return "NAN"
    if v in (float("inf"), float("-inf")):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return float(v).hex()


def _array(ctype: str, name: str, values: Any, fmt: Any = c_double) -> str:
    items = [fmt(v) for v in np.asarray(values).ravel().tolist()] or ["0"]
    lines = [", ".join(items[i:i + 6]) for i in range(0, len(items), 6)]
    body = ",\n    ".join(lines)
    return f"static const {ctype} {name}[{len(items)}] = {{\n    {body}\n}};\n"


def filter_source(flt: SafetyFilter, image: Image, digest: str, title: str) -> str:
    """``pcbf_filter.c``: the filter's data as C, then the API (``csrc/export/filter.c``).

    Args:
        flt: The filter (on the native engine) the image was read from.
        image: Its init arguments.
        digest: The export's content hash (the runtime's ``digest()``).
        title: The comment line naming the scenario.
    """
    L, qp, spec, out = flt.layout, flt.qp, flt._spec, flt._outputs
    snap = flt._snap
    names = {b.name for b in qp.blocks}
    model = qp.row_of("model")
    extra = qp.row_of("rows") if "rows" in names else None
    o = L.offsets
    slack = flt.fallback._slack_qp
    big, off = [], 0
    for r in L.lmi_sizes:
        if r > 2:
            big.append((r, off))
        off += r * r
    defines = {
        "NMEM": image.mem.size, "NIMEM": image.imem.size, "NSLOTS": len(image.slots),
        "OFF_INP": image.offset(snap), "OFF_X": o["x"].start, "OFF_K": o["k"].start,
        "OFF_T": o["t"].start, "OFF_W": o["w"].start, "OFF_DT": o["dt"].start,
        "OFF_UREF": o["u_ref"].start, "OFF_Z": o["z"].start, "NIN": L.n_in,
        "OFF_KNEXT": image.offset(snap[spec.k_next]),
        "OFF_PIECES": image.offset(snap[spec.pieces]), "OFF_RHO": image.offset(snap[spec.rho]),
        "OFF_REPORTS": image.offset(flt._reports), "OFF_XNEXT": image.offset(out.x_next),
        "OFF_A": image.offset(qp.A), "OFF_LO": image.offset(qp.lo),
        "OFF_HI": image.offset(qp.hi), "OFF_Q": image.offset(qp.q),
        "OFF_REC": image.offset(out.rec), "NREC": out.rec.size,
        "OFF_LMI": image.offset(out.lmi), "NLMI_DATA": out.lmi.size,
        "NZ": qp.n_z, "NROWS": qp.n_rows, "NS": slack.n_slack,
        "ROW_MODEL": model.start, "ROW_MODEL_END": model.stop,
        "ROW_EXTRA": extra.start if extra else 0, "ROW_EXTRA_END": extra.stop if extra else 0,
        "POLICY_RAISE": int(flt.policy.value == "raise"),
        "FB_ITER_LIMIT": flt.fallback.options.max_iter,
        "NBIG": len(big), "BIG_RMAX": max((r for r, _ in big), default=1),
        **{f"ROWS_{k}": v for k, v in ROWS_OUTPUTS.items()},
    }
    floats = {"DEADLINE": flt.deadline, "FB_PRIMAL_TOL": PRIMAL_TOL,
              "FB_VERIFY_TOL": flt.fallback.options.verify_tol}
    lines = [f"/* {title} */", "/* Generated by pcbf_rt: this filter's data, then the API. */",
             "#define PCBF_STANDALONE 1", "#define PCBF_PREFIX pcbf_filter_rt_",
             f'#define PCBF_DIGEST "{digest}"',
             '#define PCBF_FILTER_API __attribute__((visibility("default")))',
             '#include "runtime.c"', '#include "utils.h" /* DAQP\'s daqp_update_ldp */',
             '#include "pcbf_filter.h"', "", "/* the model's evaluation (model.c) */"]
    for kind in MODEL_FUNCTIONS:
        lines.append(f"int {MODEL_PREFIX}{kind}(const double **arg, double **res, "
                     f"pcbf_casadi_int *iw, double *w, int mem);")
        lines.append(f"int {MODEL_PREFIX}{kind}_work(pcbf_casadi_int *sz_arg, "
                     "pcbf_casadi_int *sz_res, pcbf_casadi_int *sz_iw, pcbf_casadi_int *sz_w);")
    lines += ["", '#include "blas.c"', '#include "workspace.c"', '#include "fallback.c"', ""]
    lines += [f"#define PCBF_X_{k} {int(v)}" for k, v in defines.items()]
    lines += [f"#define PCBF_X_{k} {c_double(float(v))}" for k, v in floats.items()]
    text = "\n".join(lines) + "\n\n"
    text += _array("int", "pcbf_x_cfg", image.cfg, str)
    text += _array("double", "pcbf_x_params", image.params)
    text += _array("double", "pcbf_x_mem0", image.mem)
    text += _array("int32_t", "pcbf_x_imem0", image.imem, str)
    bounds = L.measured_bounds or [(0.0, 0.0)]
    text += _array("double", "pcbf_x_w_lo", [b[0] for b in bounds])
    text += _array("double", "pcbf_x_w_hi", [b[1] for b in bounds])
    text += _array("double", "pcbf_x_fb_H", slack.P)
    text += _array("double", "pcbf_x_fb_f", slack.q)
    text += _array("int", "pcbf_x_fb_soft", slack._soft, str)
    text += _array("int", "pcbf_x_big_r", [r for r, _ in big], str)
    text += _array("int", "pcbf_x_big_off", [b for _, b in big], str)
    text += ("\n/* The runtime's pointer table (step.c's P_*), as the native engine fills it. */\n"
             "static void pcbf_x_pointers(double *mem, int32_t *imem, void **p) {\n"
             "    (void)imem;\n")
    text += "".join(f"    p[{i}] = {s};\n" for i, s in enumerate(image.slots))
    text += ("}\n\n/* the export and the runtime agree on the table's and the parameters' "
             "lengths */\n"
             "typedef char pcbf_x_slots_match[PCBF_X_NSLOTS == P_COUNT ? 1 : -1];\n"
             "typedef char pcbf_x_params_match[sizeof pcbf_x_params / sizeof(double) == "
             "PR_COUNT ? 1 : -1];\n\n#include \"filter.c\"\n")
    return text
