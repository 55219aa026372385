"""LMI constraint types R(k, t) ⪰ 0 and the symmetric eigen-decomposition they need.

:class:`MatrixConstraint` is what a model implements (R and its derivatives written in place);
:class:`LmiConstraint` wraps user callables. The row block that turns them into eigen-cuts is
:class:`pcbf_rt.constraints.lmi.LmiRows` (paper eq. 25; design §4), which re-exports these.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from pcbf_rt.constraints._checks import call_array
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.constraints.lmi_small import eig2
from pcbf_rt.errors import ModelError, ProblemError


def sym_eig(M: FloatArray, w: FloatArray, V: FloatArray) -> None:
    """Ascending eigenvalues ``w`` and orthonormal eigenvectors ``V`` (columns) of symmetric M.

    2×2 matrices (every LMI of §4.2) use the closed form through the rotation angle
    θ = ½·atan2(2m12, m11 − m22), which is exact to rounding and ~20× cheaper than LAPACK
    through numpy; larger ones call ``numpy.linalg.eigh``.

    Args:
        M: Symmetric matrix, shape (r, r) (only the upper triangle is read for r = 2).
        w: Output eigenvalues, shape (r,).
        V: Output eigenvectors, shape (r, r).
    """
    if M.shape[0] == 2:
        w[0], w[1], c, s = eig2((float(M[0, 0]), float(M[0, 1]), float(M[1, 1])))
        V[0, 0], V[1, 0] = -s, c
        V[0, 1], V[1, 1] = c, s
        return
    lam, vec = np.linalg.eigh(M)
    w[:] = lam
    V[:] = vec


class MatrixConstraint(ABC):
    """One matrix-valued parameter constraint R(k, t) ⪰ 0, R ∈ S^r.

    Attributes:
        name: Unique name (report columns are ``<name>.eig0`` …).
        size: r, the side of R.
        time_varying: Whether ∂R/∂t can be nonzero (otherwise it is never evaluated).
        depends_on: Tangent coordinates l with ∂R/∂k_l possibly ≠ 0 (None = all); the rows'
            sparsity pattern is declared from it.
    """

    name: str
    size: int
    time_varying: bool = False
    depends_on: Sequence[int] | None = None

    @abstractmethod
    def evaluate(self, k: FloatArray, t: float, R: FloatArray, dR: FloatArray,
                 dRt: FloatArray) -> None:
        """Write R(k, t) and its derivatives in place.

        Args:
            k: Parameter, shape (n_k,).
            t: Time in [s].
            R: Output R(k, t), shape (r, r), symmetric.
            dR: Output ∂R/∂k_l for every tangent coordinate l, shape (n_kd, r, r).
            dRt: Output ∂R/∂t in [1/s], shape (r, r) (left untouched if not time-varying).
        """

    def value2(self, k: list[float], t: float) -> tuple[float, float, float]:
        """Optional float path for r = 2: R(k, t) as (r11, r12, r22), k given as floats.

        The sample-exact guard uses it instead of :meth:`value` when a subclass overrides it
        (the §4.2 LMIs do: no array writes on candidate k). Not overridden here.

        Raises:
            NotImplementedError: Always, in the base class.
        """
        raise NotImplementedError

    def evaluate2(self, k: list[float], t: float) -> tuple[float, ...]:
        """Optional float path for r = 2, time-invariant: R and ∂R/∂k on Python floats.

        :class:`~pcbf_rt.constraints.lmi.LmiRows` calls it instead of :meth:`evaluate` when
        every LMI of the block overrides it (the §4.2 LMIs do), and writes all their numbers
        with one array assignment. :func:`write2` turns the tuple into :meth:`evaluate`'s
        arrays, so an implementation can define :meth:`evaluate` through it.

        Args:
            k: Parameter as floats, length n_k.
            t: Time in [s].

        Returns:
            (r11, r12, r22, then ∂r11/∂k_l, ∂r12/∂k_l, ∂r22/∂k_l for l = 0 … n_kd − 1), length
            3 + 3·n_kd.

        Raises:
            NotImplementedError: Always, in the base class.
        """
        raise NotImplementedError

    def value(self, k: FloatArray, t: float, R: FloatArray) -> None:
        """Write R(k, t) into ``R`` (shape (r, r)); the guard calls this on candidate k.

        The default evaluates everything into scratch buffers; override when R is cheaper alone.
        """
        dR, dRt = self._scratch
        self.evaluate(k, t, R, dR, dRt)

    _n_kd: int = 0
    _scratch: tuple[FloatArray, FloatArray] = (np.zeros((0, 0, 0)), np.zeros((0, 0)))

    def set_dims(self, n_kd: int) -> None:
        """Record the tangent dimension and allocate scratch (called at compile time)."""
        self._n_kd = n_kd
        self._scratch = (np.zeros((n_kd, self.size, self.size)), np.zeros((self.size, self.size)))


def write2(v: Sequence[float], R: FloatArray, dR: FloatArray) -> None:
    """Write :meth:`MatrixConstraint.evaluate2`'s tuple into R (2, 2) and ∂R/∂k (n_kd, 2, 2)."""
    r11, r12, r22 = v[0], v[1], v[2]
    R[0, 0], R[0, 1], R[1, 0], R[1, 1] = r11, r12, r12, r22
    d12 = v[4::3]
    dR[:, 0, 0] = v[3::3]
    dR[:, 0, 1] = d12
    dR[:, 1, 0] = d12
    dR[:, 1, 1] = v[5::3]


class LmiConstraint(MatrixConstraint):
    """An LMI constraint defined by user callables of ``(k, t)`` (checked each call)."""

    def __init__(
        self,
        name: str,
        size: int,
        value: Callable[[FloatArray, float], Any],
        grad_k: Callable[[FloatArray, float], Any],
        grad_t: Callable[[FloatArray, float], Any] | None = None,
        *,
        depends_on: Sequence[int] | None = None,
    ) -> None:
        """Create the constraint.

        Args:
            name: Unique name.
            size: r ≥ 1.
            value: R(k, t) → shape (r, r), symmetric.
            grad_k: ∂R/∂k_l stacked → shape (n_kd, r, r) (see ``pcbf_rt.matrix`` helpers).
            grad_t: ∂R/∂t → shape (r, r); omit when time-invariant.
            depends_on: See :class:`MatrixConstraint`.
        """
        if not (isinstance(size, int) and size >= 1):
            raise ProblemError(f"LMI {name!r}: size must be a positive integer, got {size!r}")
        self.name = name
        self.size = size
        self._value = value
        self._grad_k = grad_k
        self._grad_t = grad_t
        self.time_varying = grad_t is not None
        self.depends_on = depends_on

    def evaluate(self, k: FloatArray, t: float, R: FloatArray, dR: FloatArray,
                 dRt: FloatArray) -> None:
        """Call the user functions and copy their checked results into the buffers."""
        r = self.size
        self.value(k, t, R)
        dR[:] = call_array(self.name, "grad_k", self._grad_k, (self._n_kd, r, r), k, t)
        if self._grad_t is not None:
            dRt[:] = call_array(self.name, "grad_t", self._grad_t, (r, r), k, t)

    def value(self, k: FloatArray, t: float, R: FloatArray) -> None:
        """Write the checked, symmetric R(k, t) into ``R``."""
        r = self.size
        val = call_array(self.name, "value", self._value, (r, r), k, t)
        if not np.allclose(val, val.T, rtol=1e-10, atol=1e-12):
            raise ModelError(self.name, "value must be a symmetric matrix")
        R[:] = val
