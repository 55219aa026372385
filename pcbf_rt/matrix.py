"""Matrix-valued parameters packed into k, and their derivative matrices (paper §4.2, eq. 17–24).

The paper's linear-system example has k = (b, P, K) with b ∈ R, P ∈ S² and K ∈ R^{1×2}. The
runtime keeps k a flat vector; a :class:`MatrixPacking` documents and performs the packing:

* **scalar** fields take one coordinate, named after the field (``"b"``);
* **symmetric** n×n fields store their free upper-triangle entries row by row,
  (0,0), (0,1), …, (0,n−1), (1,1), …, (n−1,n−1), named with 1-based indices (``"P11"``,
  ``"P12"``, ``"P22"``). Coordinate P_ij (i < j) is *both* entries (i, j) and (j, i), so
  ∂P/∂P_ij = e_i e_jᵀ + e_j e_iᵀ and ∂P/∂P_ii = e_i e_iᵀ. The cost μ‖k̇‖² therefore weighs
  an off-diagonal rate once, not twice (it is the entry, not the Frobenius norm);
* **general** r×c fields store all entries row by row, named ``"K11"``, ``"K12"``, … — or with a
  single index (``"K1"``, ``"K2"``) when the matrix is a row or a column vector.

For every field the packing gives the *basis* ∂M/∂k_l of each of its coordinates, shape
(size, rows, cols). Derivatives of matrix expressions in several fields then follow from the
product rule; two ways are offered:

* :class:`DualMatrix` — forward-mode derivatives: ``packing.dual(k)["P"]`` carries the value and
  ∂/∂k_l for every l (shape (n_k, rows, cols)), and ``+ − @ .T`` and scalar products propagate
  them, so ``R2 = P - 2 * b * K.T @ K`` yields all ∂R2/∂k_l with no hand derivation. It allocates
  per operation: convenient for user models and tests.
* :func:`sym_product` — the in-place kernel out_l = L·S_l·M + (L·S_l·M)ᵀ over a stack S, which
  covers every term of eq. 20 and 22 (see ``pcbf_rt.models.lmi`` for the hot-path use).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Union

import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.errors import ProblemError

Kind = Literal["scalar", "symmetric", "general"]


@dataclass(frozen=True)
class Field:
    """One named matrix (or scalar) inside the packed parameter vector.

    Attributes:
        name: Field name (``"P"``).
        kind: ``"scalar"``, ``"symmetric"`` or ``"general"``.
        shape: Matrix shape (rows, cols); (1, 1) for scalars.
        offset: Index of the field's first coordinate in k.
        coord_names: Names of its coordinates, in packing order.
        basis: ∂M/∂k_l for each of its coordinates, shape (size, rows, cols).
    """

    name: str
    kind: Kind
    shape: tuple[int, int]
    offset: int
    coord_names: tuple[str, ...]
    basis: FloatArray

    @property
    def size(self) -> int:
        """Number of packed coordinates."""
        return len(self.coord_names)

    @property
    def slice(self) -> slice:
        """The field's coordinates as a slice of k."""
        return slice(self.offset, self.offset + self.size)

    def get(self, k: FloatArray) -> FloatArray:
        """Unpack the field from ``k`` into a new (rows, cols) array."""
        return np.tensordot(k[self.slice], self.basis, axes=1)

    def get_into(self, k: FloatArray, out: FloatArray) -> None:
        """Unpack the field from ``k`` into ``out`` (shape (rows, cols)) without allocating."""
        if self.kind == "symmetric":
            n = self.shape[0]
            c = self.offset
            for i in range(n):
                for j in range(i, n):
                    out[i, j] = out[j, i] = k[c]
                    c += 1
        else:
            out.reshape(-1)[:] = k[self.slice]

    def pack(self, value: object, out: FloatArray) -> None:
        """Write a matrix value into the field's coordinates of ``out``.

        Args:
            value: Scalar or array of shape ``shape`` (symmetric fields must be symmetric).
            out: Packed vector, shape (n_k,).

        Raises:
            ProblemError: For a wrong shape or a non-symmetric value of a symmetric field.
        """
        arr = np.asarray(value, dtype=np.float64)
        if arr.size == 1 and self.shape == (1, 1):
            arr = arr.reshape(1, 1)
        if arr.shape != self.shape:
            raise ProblemError(f"field {self.name!r} needs shape {self.shape}, got {arr.shape}")
        if self.kind == "symmetric":
            if not np.allclose(arr, arr.T, rtol=1e-12, atol=1e-12):
                raise ProblemError(f"field {self.name!r} must be symmetric")
            out[self.slice] = arr[np.triu_indices(self.shape[0])]
        else:
            out[self.slice] = arr.reshape(-1)


def _sym_basis(n: int) -> tuple[FloatArray, tuple[tuple[int, int], ...]]:
    idx = [(i, j) for i in range(n) for j in range(i, n)]
    basis = np.zeros((len(idx), n, n))
    for l, (i, j) in enumerate(idx):
        basis[l, i, j] = basis[l, j, i] = 1.0
    return basis, tuple(idx)


class MatrixPacking:
    """A documented layout of scalars, symmetric and general matrices in k (module doc).

    Example (the paper's §4.2 parameter, k = (b, P11, P12, P22, K1, K2))::

        packing = MatrixPacking().scalar("b").symmetric("P", 2).general("K", 1, 2)
        packing.names        # ('b', 'P11', 'P12', 'P22', 'K1', 'K2')
        k = packing.pack(b=1e-6, P=P0, K=K0)
        d = packing.dual(k)  # d["P"].value == P0, d["P"].d.shape == (6, 2, 2)
    """

    def __init__(self) -> None:
        self._fields: dict[str, Field] = {}
        self._dim = 0

    def _add(self, name: str, kind: Kind, shape: tuple[int, int], names: Sequence[str],
             basis: FloatArray) -> MatrixPacking:
        if name in self._fields:
            raise ProblemError(f"packing already has a field {name!r}")
        if shape[0] < 1 or shape[1] < 1:
            raise ProblemError(f"field {name!r}: shape must be positive, got {shape}")
        self._fields[name] = Field(name, kind, shape, self._dim, tuple(names), basis)
        self._dim += len(names)
        return self

    def scalar(self, name: str) -> MatrixPacking:
        """Append a scalar field (one coordinate named ``name``); returns self."""
        return self._add(name, "scalar", (1, 1), (name,), np.ones((1, 1, 1)))

    def symmetric(self, name: str, n: int) -> MatrixPacking:
        """Append a symmetric n×n field (n(n+1)/2 upper-triangle coordinates); returns self."""
        basis, idx = _sym_basis(n)
        return self._add(name, "symmetric", (n, n),
                         [f"{name}{i + 1}{j + 1}" for i, j in idx], basis)

    def general(self, name: str, rows: int, cols: int) -> MatrixPacking:
        """Append a general rows×cols field (all entries, row-major); returns self."""
        size = rows * cols
        basis = np.eye(size).reshape(size, rows, cols)
        if rows == 1 or cols == 1:
            names = [f"{name}{i + 1}" for i in range(size)]
        else:
            names = [f"{name}{i + 1}{j + 1}" for i in range(rows) for j in range(cols)]
        return self._add(name, "general", (rows, cols), names, basis)

    @property
    def dim(self) -> int:
        """Length n_k of the packed vector."""
        return self._dim

    @property
    def names(self) -> tuple[str, ...]:
        """Coordinate names in packing order."""
        return tuple(n for f in self._fields.values() for n in f.coord_names)

    @property
    def fields(self) -> tuple[Field, ...]:
        """The fields in packing order."""
        return tuple(self._fields.values())

    def field(self, name: str) -> Field:
        """Return the field called ``name``.

        Raises:
            ProblemError: For an unknown name, listing the known ones.
        """
        try:
            return self._fields[name]
        except KeyError:
            raise ProblemError(f"unknown field {name!r}; fields: "
                               f"{', '.join(self._fields)}") from None

    def pack(self, **values: object) -> FloatArray:
        """Build k from one value per field (every field required).

        Raises:
            ProblemError: For a missing, unknown or mis-shaped field.
        """
        missing = set(self._fields) - set(values)
        extra = set(values) - set(self._fields)
        if missing or extra:
            raise ProblemError(f"pack needs exactly the fields {list(self._fields)}; missing "
                               f"{sorted(missing)}, unknown {sorted(extra)}")
        k = np.zeros(self._dim)
        for name, value in values.items():
            self._fields[name].pack(value, k)
        return k

    def unpack(self, k: FloatArray) -> dict[str, FloatArray]:
        """Return every field of ``k`` as a (rows, cols) array (scalars as (1, 1))."""
        return {name: f.get(np.asarray(k, dtype=np.float64)) for name, f in self._fields.items()}

    def tangent(self, name: str) -> FloatArray:
        """∂M/∂k_l of field ``name`` for *every* coordinate l of k, shape (n_k, rows, cols)."""
        f = self.field(name)
        out = np.zeros((self._dim, *f.shape))
        out[f.slice] = f.basis
        return out

    def dual(self, k: FloatArray) -> dict[str, DualMatrix]:
        """Every field of ``k`` as a :class:`DualMatrix` seeded with its basis."""
        k = np.asarray(k, dtype=np.float64)
        return {name: DualMatrix(f.get(k), self.tangent(name))
                for name, f in self._fields.items()}


Operand = Union["DualMatrix", FloatArray, float, int]


class DualMatrix:
    """A matrix with its derivatives along every parameter coordinate (forward mode).

    Attributes:
        value: The matrix, shape (rows, cols).
        d: ∂value/∂k_l, shape (n_k, rows, cols).
    """

    __array_ufunc__ = None  # ndarray (op) DualMatrix defers to the reflected DualMatrix method

    def __init__(self, value: FloatArray, d: FloatArray) -> None:
        self.value = np.atleast_2d(np.asarray(value, dtype=np.float64))
        self.d = np.asarray(d, dtype=np.float64)
        if self.d.shape[1:] != self.value.shape:
            raise ProblemError(f"DualMatrix: derivative shape {self.d.shape} does not match "
                               f"value shape {self.value.shape}")

    @property
    def n(self) -> int:
        """Number of parameter coordinates."""
        return int(self.d.shape[0])

    @property
    def T(self) -> DualMatrix:
        """Transpose."""
        return DualMatrix(self.value.T, np.swapaxes(self.d, 1, 2))

    def _lift(self, other: Operand) -> DualMatrix:
        if isinstance(other, DualMatrix):
            return other
        arr = np.atleast_2d(np.asarray(other, dtype=np.float64))
        return DualMatrix(arr, np.zeros((self.n, *arr.shape)))

    def __add__(self, other: Operand) -> DualMatrix:
        o = self._lift(other)
        return DualMatrix(self.value + o.value, self.d + o.d)

    __radd__ = __add__

    def __neg__(self) -> DualMatrix:
        return DualMatrix(-self.value, -self.d)

    def __sub__(self, other: Operand) -> DualMatrix:
        return self + (-self._lift(other))

    def __rsub__(self, other: Operand) -> DualMatrix:
        return self._lift(other) - self

    def __matmul__(self, other: Operand) -> DualMatrix:
        o = self._lift(other)
        return DualMatrix(self.value @ o.value, self.d @ o.value + self.value @ o.d)

    def __rmatmul__(self, other: Operand) -> DualMatrix:
        return self._lift(other) @ self

    def __mul__(self, other: Operand) -> DualMatrix:
        """Scalar product: with a number, or where one factor is 1×1 (product rule)."""
        if not isinstance(other, DualMatrix) and np.ndim(other) > 0:
            other = self._lift(other)
        if isinstance(other, DualMatrix):
            if other.value.shape == (1, 1):
                s, ds = float(other.value[0, 0]), other.d[:, 0, 0]
                return DualMatrix(s * self.value,
                                  s * self.d + ds[:, None, None] * self.value[None])
            if self.value.shape == (1, 1):
                return other * self
            raise ProblemError("DualMatrix * needs a scalar factor; use @ for matrix products")
        s = float(other)
        return DualMatrix(s * self.value, s * self.d)

    __rmul__ = __mul__

    def sym(self) -> DualMatrix:
        """Return M + Mᵀ."""
        return self + self.T


def sym_product(left: FloatArray, stack: FloatArray, right: FloatArray,
                out: FloatArray, tmp: FloatArray) -> None:
    """In place: out_l = L·S_l·M + (L·S_l·M)ᵀ for every matrix S_l of a stack.

    This is the derivative of every symmetric product term of §4.2 along packed directions:
    ∂/∂P_l of P·X + XᵀP is sym_product(I, E_l, X); ∂/∂K_l of P·B·K + KᵀBᵀP (eq. 20) is
    sym_product(P·B, F_l, I); ∂/∂K_l of KᵀK (eq. 22) is sym_product(Kᵀ, F_l, I).

    Args:
        left: L, shape (r, a).
        stack: S, shape (n, a, c).
        right: M, shape (c, r).
        out: Output, shape (n, r, r).
        tmp: Scratch, shape (n, r, c).
    """
    np.matmul(left, stack, out=tmp)
    np.matmul(tmp, right, out=out)
    np.add(out, np.swapaxes(out, 1, 2), out=out)  # numpy buffers the overlapping operand

