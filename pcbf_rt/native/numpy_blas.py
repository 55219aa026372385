"""The BLAS functions NumPy itself calls, for a native step that rounds as the Python engine.

NumPy's matmul and dot go to its bundled BLAS (``scipy-openblas``, the 64-bit-integer
interface with the ``scipy_`` prefix and ``64_`` suffix in the PyPI wheels). The native step
calls the same three functions (dgemm, dgemv, ddot) with the arguments NumPy would pass
(``csrc/linalg.c``), so both engines round identically; this module finds them in the
process. Where NumPy uses another BLAS the step computes with its own loops and the engine
says so.
"""

from __future__ import annotations

import ctypes
from functools import cache
from pathlib import Path

NAMES = (("scipy_cblas_dgemm64_", "scipy_cblas_dgemv64_", "scipy_cblas_ddot64_"),
         ("cblas_dgemm64_", "cblas_dgemv64_", "cblas_ddot64_"))
"""Symbol sets of 64-bit-integer CBLAS builds, in order of preference."""


def _loaded_blas() -> list[Path]:
    """Shared objects with 'blas' in their name mapped into this process (NumPy's)."""
    import numpy  # noqa: F401  (NumPy's BLAS is loaded with it)

    paths: list[Path] = []
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return paths
    for line in maps.splitlines():
        part = line.rpartition(" ")[2]
        if part.startswith("/") and "blas" in part.rpartition("/")[2].lower():
            p = Path(part)
            if p not in paths:
                paths.append(p)
    return paths


@cache
def functions() -> tuple[int, int, int] | None:
    """Addresses of NumPy's (dgemm, dgemv, ddot), or None if not found."""
    for path in _loaded_blas():
        try:
            lib = ctypes.CDLL(str(path))
        except OSError:
            continue
        for names in NAMES:
            try:
                fns = [getattr(lib, n) for n in names]
            except AttributeError:
                continue
            return tuple(ctypes.cast(f, ctypes.c_void_p).value or 0 for f in fns)  # type: ignore[return-value]
    return None
