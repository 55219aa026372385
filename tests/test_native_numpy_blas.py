"""NumPy's own BLAS functions found in the process (pcbf_rt/native/numpy_blas.py).

Tested: the shared objects listed are mapped BLAS libraries; the three addresses are those
of the symbols of one preferred name set in one of them; calling the ddot found gives
``np.dot``'s result bit for bit (the very function NumPy calls); the lookup is cached.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from pcbf_rt.native import numpy_blas


def test_the_listed_libraries_are_mapped_blas_objects() -> None:
    paths = numpy_blas._loaded_blas()
    assert len(paths) == len(set(paths))
    for p in paths:
        assert p.is_absolute() and p.exists() and "blas" in p.name.lower()


def _found() -> tuple[int, int, int]:
    fns = numpy_blas.functions()
    if fns is None:
        pytest.skip("NumPy's BLAS has none of the 64-bit CBLAS names here")
    return fns


def test_the_addresses_are_one_name_set_of_one_library() -> None:
    fns = _found()
    assert len(set(fns)) == 3 and all(fns)
    for path in numpy_blas._loaded_blas():
        lib = ctypes.CDLL(str(path))
        for names in numpy_blas.NAMES:
            try:
                here = tuple(ctypes.cast(getattr(lib, n), ctypes.c_void_p).value
                             for n in names)
            except AttributeError:
                continue
            assert here == fns  # the first set found is the one returned
            return
    pytest.fail("no listed library exports the returned functions")


def test_the_ddot_found_is_numpys_bit_for_bit() -> None:
    ddot = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_int64, ctypes.c_void_p, ctypes.c_int64,
                            ctypes.c_void_p, ctypes.c_int64)(_found()[2])
    rng = np.random.default_rng(3)
    for n in (1, 7, 64, 1001):  # short and long: the kernel's unrolled and tail paths
        a, b = rng.standard_normal(n), rng.standard_normal(n)
        got = ddot(n, a.ctypes.data, 1, b.ctypes.data, 1)
        assert got == float(np.dot(a, b)), n


def test_the_lookup_is_cached() -> None:
    assert numpy_blas.functions() is numpy_blas.functions()
