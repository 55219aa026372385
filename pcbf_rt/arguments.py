"""Checks of the filter call's arguments (t, x, u_ref): shape, type and finiteness.

The filter inlines the common case of t (a float in order) and calls these for everything
else (the vectors' common case is :func:`check_vector`'s first branch); they raise
:class:`~pcbf_rt.errors.InputError` naming the argument and leave the filter untouched.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.errors import InputError

_F64 = np.dtype(np.float64)


def check_time(t: Any, t_last: float) -> float:
    """``t`` as a float that is finite and not before ``t_last`` (the previous call's).

    Args:
        t: Time [s], anything ``float`` accepts.
        t_last: Time of the previous call [s] (−inf before the first).

    Raises:
        InputError: Naming ``t``.
    """
    try:
        tf = float(t)
    except (TypeError, ValueError):
        raise InputError("t", f"must be a finite float [s], got {t!r}") from None
    if not math.isfinite(tf):
        raise InputError("t", f"must be finite, got {tf}")
    if tf < t_last:
        raise InputError("t", f"went backwards: {tf} < previous {t_last}")
    return tf


def check_vector(value: Any, size: int, argument: str, out: FloatArray,
                 out_flat: memoryview[float] | None = None) -> list[float]:
    """Copy ``value`` into ``out`` after checking shape (size,) and finiteness.

    Args:
        value: A vector, or a scalar when size is 1.
        size: Required length.
        argument: Name used in the error (``x``, ``u_ref``).
        out: Destination, shape (size,).
        out_flat: A flat memoryview of ``out``: the common case (a float64 vector of the right
            shape with a finite sum) is then copied item by item, faster than ``np.copyto``
            at a filter's sizes.

    Returns:
        The values as Python floats.

    Raises:
        InputError: Naming ``argument``; ``out`` is untouched then.
    """
    arr: FloatArray | None
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (size,):
        if out_flat is not None:
            fast: list[float] = value.tolist()
            if math.isfinite(sum(fast)):
                for i, v in enumerate(fast):
                    out_flat[i] = v
                return fast
        arr = value  # the common case: no conversion
    elif type(value) is float and size == 1:
        arr = None
    else:
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(argument, f"must be a float vector of shape ({size},), got "
                                       f"{value!r}") from None
        if arr.shape != (size,):
            if arr.size == size and arr.ndim <= 1:
                arr = arr.reshape(size)
            else:
                raise InputError(argument, f"must have shape ({size},), got {arr.shape}")
    vals: list[float] = [value] if arr is None else arr.tolist()
    # a sum of floats is finite iff every term is, unless it overflows (then look closer)
    if not math.isfinite(sum(vals)) and not all(map(math.isfinite, vals)):
        raise InputError(argument, f"must be finite, got {vals}")
    if arr is None:
        out[0] = value
    else:
        np.copyto(out, arr)
    return vals


def check_measured(w: Any, layout: Any, out: FloatArray, scratch: FloatArray) -> None:
    """Copy the measured inputs ``w`` into ``out`` after checking shape, finiteness, bounds.

    Args:
        w: Measured inputs, shape (n_w,), or None.
        layout: The problem's :class:`~pcbf_rt.evaluation.ModelLayout` (names and bounds).
        out: Destination, shape (n_w,).
        scratch: Preallocated buffer of shape (n_w,) that holds the values while the bounds
            are checked.

    Raises:
        InputError: Naming ``w`` (and the measured input whose value is out of its declared
            bounds); ``out`` is untouched then.
    """
    names = layout.measured_names
    if not names:
        raise InputError("w", f"the model {layout.name!r} has no measured inputs; omit w")
    if w is None:
        raise InputError("w", f"required: the measured inputs ({', '.join(names)})")
    vals = check_vector(w, len(names), "w", scratch)
    for name, v, (lo, hi) in zip(names, vals, layout.measured_bounds, strict=True):
        if not lo <= v <= hi:
            raise InputError("w", f"{name} = {v!r} is outside its declared bounds "
                                  f"[{lo:g}, {hi:g}]")
    out[:] = vals
