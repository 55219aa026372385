"""Parameter spaces for the PCBF parameter k (paper Definition 2, design §1).

The paper lets k live on a differentiable manifold. The runtime represents k by a point in
R^dim and k̇ by a tangent vector in R^tangent_dim; the filter integrates with
``retract(k, dt·k̇)``. Euclidean space is the trivial case; Lie groups (e.g. SE(2)) become new
classes implementing the same protocol. A space may also offer
``retract_floats(k, dk) -> list[float]``, the same map on Python floats; the filter then takes
the full step without array round trips (it must return exactly what ``retract`` writes).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from pcbf_rt.errors import ProblemError

FloatArray = NDArray[np.float64]


@runtime_checkable
class ParameterSpace(Protocol):
    """A parameter manifold as seen by the filter.

    Attributes:
        dim: Length of the stored parameter vector k.
        tangent_dim: Length of the parameter velocity k̇ (a tangent vector).
    """

    dim: int
    tangent_dim: int

    def retract(self, k: FloatArray, dk: FloatArray, out: FloatArray) -> None:
        """Move from ``k`` along tangent step ``dk`` and write the result into ``out``.

        Args:
            k: Current parameter, shape (dim,).
            dk: Tangent step (already multiplied by the time step), shape (tangent_dim,).
            out: Output buffer, shape (dim,). May alias neither ``k`` nor ``dk``.
        """
        ...


class Euclidean:
    """The flat parameter space R^dim: ``retract(k, dk) = k + dk``."""

    def __init__(self, dim: int) -> None:
        """Create R^dim.

        Args:
            dim: Number of parameter coordinates (≥ 1).

        Raises:
            ProblemError: If ``dim`` is not a positive integer.
        """
        if not isinstance(dim, int) or dim < 1:
            raise ProblemError(f"Euclidean dim must be a positive integer, got {dim!r}")
        self.dim = dim
        self.tangent_dim = dim

    def retract(self, k: FloatArray, dk: FloatArray, out: FloatArray) -> None:
        """Write ``k + dk`` into ``out`` (see :meth:`ParameterSpace.retract`)."""
        np.add(k, dk, out=out)

    def retract_floats(self, k: list[float], dk: list[float]) -> list[float]:
        """``k + dk`` on Python floats (the filter's optional fast path; same IEEE sums)."""
        return [a + b for a, b in zip(k, dk, strict=True)]

    def __repr__(self) -> str:
        return f"Euclidean({self.dim})"
