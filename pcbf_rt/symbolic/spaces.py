"""Parameter blocks of a symbolic model and the spaces they live on (paper Definition 2).

k is the concatenation of blocks. Each block stores ``dim`` coordinates, moves along a tangent
vector of ``tangent_dim`` coordinates, and advances by its space's retraction
k_b⁺ = retract(k_b, ξ_b) with ξ = dt·k̇ (docs/design.md §1). Euclidean blocks (plain
coordinates, symmetric and general matrices) use k_b + ξ_b.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from pcbf_rt.errors import ProblemError

SX = ca.SX


@dataclass(frozen=True)
class Space:
    """A parameter space as symbolic maps.

    Attributes:
        name: Name (error messages, ``repr``).
        dim: Stored coordinates per block (``None``: any, as for Euclidean).
        tangent_dim: Tangent coordinates per block (``None``: the block's ``dim``).
        retract: (k_b, ξ_b) → k_b⁺ as SX.
        project: k_b → the nearest point of the space (for values off it), or None.
    """

    name: str
    dim: int | None
    tangent_dim: int | None
    retract: Callable[[SX, SX], SX]
    project: Callable[[np.ndarray], np.ndarray] | None = None


EUCLIDEAN = Space("R^n", None, None, lambda k, xi: k + xi)
"""The flat space: k⁺ = k + ξ."""


@dataclass(frozen=True)
class ParamBlock:
    """One block of the parameter vector.

    Attributes:
        names: Coordinate names.
        sym: The coordinates as one SX column.
        init: Initial values, shape (dim,).
        space: The space the block lives on.
    """

    names: tuple[str, ...]
    sym: SX
    init: np.ndarray
    space: Space = EUCLIDEAN

    @classmethod
    def euclidean(cls, names: tuple[str, ...], init: Any = None) -> ParamBlock:
        """Plain Euclidean coordinates with initial values ``init`` (0 by default)."""
        return cls(names, SX.sym(names[0] if len(names) == 1 else "k", len(names)),
                   _init(names, init))

    @property
    def dim(self) -> int:
        """Stored coordinates."""
        return len(self.names)

    @property
    def tangent_dim(self) -> int:
        """Tangent coordinates."""
        return self.dim if self.space.tangent_dim is None else self.space.tangent_dim


def _init(names: tuple[str, ...], init: Any) -> np.ndarray:
    n = len(names)
    if init is None:
        return np.zeros(n)
    arr = np.asarray(init, dtype=np.float64).reshape(-1)
    if arr.size == 1 and n > 1:
        arr = np.full(n, float(arr[0]))
    if arr.shape != (n,) or not np.isfinite(arr).all():
        raise ProblemError(f"parameters {list(names)}: init must be {n} finite numbers, got "
                           f"{np.asarray(init).tolist()}")
    return arr


def matrix_block(name: str, rows: int, cols: int, *, symmetric: bool,
                 init: Any = None) -> tuple[ParamBlock, SX]:
    """A matrix parameter packed into a block, and the SX matrix users index.

    Symmetric n×n: the upper-triangle entries row by row, named ``<name><i><j>`` (1-based);
    general: every entry row by row, named ``<name><i><j>``, or ``<name><i>`` for a vector.

    Args:
        name: Matrix name.
        rows: Rows.
        cols: Columns (= rows if symmetric).
        symmetric: Symmetric packing.
        init: Initial matrix (shape (rows, cols)) or packed coordinates.

    Returns:
        The block and the matrix expression.
    """
    if not (isinstance(rows, int) and isinstance(cols, int) and rows >= 1 and cols >= 1):
        raise ProblemError(f"matrix parameter {name!r}: size must be positive integers")
    if symmetric and rows != cols:
        raise ProblemError(f"symmetric parameter {name!r} must be square")
    if symmetric:
        idx = [(i, j) for i in range(rows) for j in range(i, cols)]
    else:
        idx = [(i, j) for i in range(rows) for j in range(cols)]
    vector = not symmetric and (rows == 1 or cols == 1)
    names = tuple(f"{name}{i + j + 1}" if vector else f"{name}{i + 1}{j + 1}" for i, j in idx)
    sym = SX.sym(name, len(idx))
    mat = SX(rows, cols)
    for c, (i, j) in enumerate(idx):
        mat[i, j] = sym[c]
        if symmetric:
            mat[j, i] = sym[c]
    packed = None
    if init is not None:
        arr = np.asarray(init, dtype=np.float64)
        if arr.shape == (rows, cols):
            if symmetric and not np.allclose(arr, arr.T):
                raise ProblemError(f"symmetric parameter {name!r}: init is not symmetric")
            packed = np.array([arr[i, j] for i, j in idx])
        else:
            packed = arr.reshape(-1)
    return ParamBlock(names, sym, _init(names, packed)), mat
