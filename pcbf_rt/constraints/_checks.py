"""Validation of values returned by user callables (shape and finiteness)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pcbf_rt.errors import ModelError

FloatArray = NDArray[np.float64]


def call_scalar(name: str, what: str, fn: Callable[..., Any], *args: Any) -> float:
    """Call ``fn(*args)`` and return a finite float, or raise :class:`ModelError` naming ``name``.

    Args:
        name: Constraint name for the error message.
        what: Which function of the constraint (``"value"``, ``"grad_t"``, ...).
        fn: The user callable.
        *args: Arguments passed through.

    Returns:
        The value as a Python float.
    """
    try:
        out = fn(*args)
    except Exception as exc:  # a user function may raise anything: report it by name
        raise ModelError(name, f"{what} raised {type(exc).__name__}: {exc}") from exc
    try:
        val = float(out)
    except (TypeError, ValueError) as exc:
        shape = getattr(out, "shape", None)
        raise ModelError(name, f"{what} must return a scalar, got shape {shape}") from exc
    if not math.isfinite(val):
        raise ModelError(name, f"{what} returned a non-finite value {val}")
    return val


def call_array(
    name: str, what: str, fn: Callable[..., Any], shape: tuple[int, ...], *args: Any
) -> FloatArray:
    """Call ``fn(*args)`` and return a finite float array of ``shape``, or raise ModelError.

    Args:
        name: Constraint name for the error message.
        what: Which function of the constraint.
        fn: The user callable.
        shape: Required shape.
        *args: Arguments passed through.

    Returns:
        The result as a float64 array (not copied if it already is one).
    """
    try:
        out = fn(*args)
    except Exception as exc:  # a user function may raise anything: report it by name
        raise ModelError(name, f"{what} raised {type(exc).__name__}: {exc}") from exc
    if type(out) is np.ndarray and out.dtype == np.float64:
        arr = out
    else:
        try:
            arr = np.asarray(out, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ModelError(name, f"{what} must return a float array of shape {shape}, got "
                                   f"{type(out).__name__}") from exc
    if arr.shape != shape:
        if arr.size == math.prod(shape) and arr.ndim <= 1 and len(shape) == 1:
            arr = arr.reshape(shape)
        else:
            raise ModelError(name, f"{what} must return shape {shape}, got {arr.shape}")
    if not all_finite(arr):
        raise ModelError(name, f"{what} returned non-finite values {arr.tolist()}")
    return arr


def all_finite(arr: FloatArray) -> bool:
    """Fast finiteness test for small arrays.

    ``vdot(a, a)`` is NaN or inf iff some entry is (or on overflow above ≈ 1e154, where the
    exact test decides); one BLAS call is several times cheaper than ``isfinite(a).all()``.
    """
    if math.isfinite(float(np.vdot(arr, arr))):
        return True
    return bool(np.isfinite(arr).all())


def first_bad_row(A: FloatArray, lo: FloatArray, hi: FloatArray) -> int | None:
    """Index of the first row no solver may see, or None.

    That is a row with a non-finite coefficient, a NaN bound, a lower bound +inf or an upper
    bound −inf.

    Args:
        A: Rows, shape (n, n_z).
        lo: Lower bounds, shape (n,).
        hi: Upper bounds, shape (n,).
    """
    bad = ~np.isfinite(A).all(axis=1) | np.isnan(lo) | np.isnan(hi)
    bad |= (lo == math.inf) | (hi == -math.inf)
    return int(np.flatnonzero(bad)[0]) if bad.any() else None
