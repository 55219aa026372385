"""Class-K functions α and α_ρ used in the PCBF-QP rows (paper eq. 5, 9).

Any callable ``float -> float`` is accepted; :class:`Linear` is the default ``α(y) = γ·y``
and is evaluated without a Python-level function call on the hot path.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pcbf_rt.errors import ProblemError

ClassKFunction = Callable[[float], float]


@dataclass(frozen=True, slots=True)
class Linear:
    """Linear class-K function ``α(y) = gamma·y``.

    Attributes:
        gamma: Gain in [1/s], finite and > 0.
    """

    gamma: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gamma) and self.gamma > 0):
            raise ProblemError(f"class-K gain gamma must be finite and > 0, got {self.gamma!r}")

    def __call__(self, y: float) -> float:
        """Evaluate ``gamma·y``."""
        return self.gamma * y


def as_class_k(value: float | ClassKFunction, what: str) -> ClassKFunction:
    """Turn a gain or a callable into a class-K function.

    Args:
        value: A positive gain (→ :class:`Linear`) or a callable ``float -> float``.
        what: Name used in error messages (e.g. ``"alpha"``).

    Returns:
        The class-K function.

    Raises:
        ProblemError: If ``value`` is neither a positive number nor callable.
    """
    if isinstance(value, Linear):
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if not (math.isfinite(value) and value > 0):
            raise ProblemError(f"{what}: gain must be finite and > 0, got {value!r}")
        return Linear(float(value))
    if callable(value):
        return value
    raise ProblemError(f"{what}: expected a positive gain or a callable, got {value!r}")
