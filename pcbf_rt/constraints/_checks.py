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
    arr = np.asarray(out, dtype=np.float64)
    if arr.shape != shape:
        if arr.size == math.prod(shape) and arr.ndim <= 1 and len(shape) == 1:
            arr = arr.reshape(shape)
        else:
            raise ModelError(name, f"{what} must return shape {shape}, got {arr.shape}")
    if not math.isfinite(float(arr.sum())) and not np.isfinite(arr).all():
        raise ModelError(name, f"{what} returned non-finite values {arr.tolist()}")
    return arr
