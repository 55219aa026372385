"""The callable front end: a PCBF-QP problem written as Python functions (paper eq. 1–2, 9, 13).

For models that cannot be written as CasADi expressions (:mod:`pcbf_rt.symbolic` is the main
front end and derives every derivative itself). A :class:`Problem` gathers the control-affine
dynamics ẋ = f(x) + g(x)u, the input polytope, the parameter space, the barrier pieces
(h = min_j h_j), the scalar and matrix parameter constraints, the class-K functions and the
cost ‖u − u_ref‖²_W + μ‖k̇‖²_V. Every derivative is the user's (check them with
:func:`pcbf_rt.jacobian.check_jacobians`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pcbf_rt.classk import ClassKFunction, Linear, as_class_k
from pcbf_rt.constraints._checks import call_array
from pcbf_rt.constraints.barrier import BarrierPiece, SmoothPiece
from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.constraints.inputs import InputPolytope
from pcbf_rt.constraints.lmi_layout import DEFAULT_TOL
from pcbf_rt.constraints.matrix_constraint import MatrixConstraint
from pcbf_rt.constraints.param import ParamConstraint, ScalarParamConstraint
from pcbf_rt.errors import InputError, ProblemError
from pcbf_rt.evaluation import spd
from pcbf_rt.params import Euclidean, ParameterSpace


@dataclass
class Problem:
    """A PCBF-QP safety-filter problem written with Python callables.

    Attributes:
        f: Drift f(x) → shape (n,).
        g: Input matrix g(x) → shape (n, m).
        n_x: State dimension n.
        inputs: Input polytope U (its column count is m).
        params: Parameter space (an int means Euclidean of that dimension).
        barrier: Pieces h_j of h = min_j h_j (eq. 12).
        rho: Scalar parameter constraints ρ_i(k, t) ≥ 0.
        lmis: Matrix constraints R(k, t) ⪰ 0 (eq. 20–25), imposed by eigen-cuts.
        mu: Weight μ > 0 on ‖k̇‖²_V.
        W: Input weight, SPD (m, m); identity by default.
        V: Parameter-velocity weight, SPD (n_kd, n_kd); identity by default.
        alpha: α of the barrier rows: a gain (linear γ·y) or a callable.
        alpha_rho: α_ρ of the parameter rows: a gain or a callable.
        gamma_R: γ_R of the LMI condition Ṙ + γ_R R ⪰ 0 (eq. 25) [1/s].
        lmi_refine: Refinement rows per LMI (None: the size's default, docs/lmi.md §2).
        lmi_predict: Predicted cut per 2×2 LMI (docs/lmi.md §2).
        k0: Default initial parameter, shape (n_k,).
        state_names: Names of the state coordinates (for records and CSV).
        input_names: Names of the inputs.
        param_names: Names of the parameter coordinates.
        name: Problem name.
    """

    f: Callable[[FloatArray], Any]
    g: Callable[[FloatArray], Any]
    n_x: int
    inputs: InputPolytope
    params: ParameterSpace | int
    barrier: Sequence[BarrierPiece]
    rho: Sequence[ParamConstraint] = ()
    lmis: Sequence[MatrixConstraint] = ()
    mu: float = 1.0
    W: Any = None
    V: Any = None
    alpha: float | ClassKFunction = 1.0
    alpha_rho: float | ClassKFunction = 1.0
    gamma_R: float = 1.0
    lmi_refine: int | None = None
    lmi_predict: bool = True
    k0: Any = None
    state_names: Sequence[str] | None = None
    input_names: Sequence[str] | None = None
    param_names: Sequence[str] | None = None
    name: str = "problem"
    _space: ParameterSpace = field(init=False, repr=False)
    _alpha: ClassKFunction = field(init=False, repr=False)
    _alpha_rho: ClassKFunction = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if isinstance(self.params, int):
            self.params = Euclidean(self.params)
        if not isinstance(self.params, ParameterSpace):
            raise ProblemError("params must be an int or a ParameterSpace (dim, tangent_dim, "
                               "retract)")
        self._space = self.params
        if not isinstance(self.n_x, int) or self.n_x < 1:
            raise ProblemError(f"n_x must be a positive integer, got {self.n_x!r}")
        if not (isinstance(self.mu, (int, float)) and np.isfinite(self.mu) and self.mu > 0):
            raise ProblemError(f"mu must be finite and > 0, got {self.mu!r}")
        if not (math.isfinite(self.gamma_R) and self.gamma_R > 0):
            raise ProblemError(f"gamma_R must be finite and > 0, got {self.gamma_R!r}")
        self.mu = float(self.mu)
        self.W = spd("W", self.W, self.n_u)
        self.V = spd("V", self.V, self.params.tangent_dim)
        self._alpha = as_class_k(self.alpha, "alpha")
        self._alpha_rho = as_class_k(self.alpha_rho, "alpha_rho")
        self.barrier = tuple(self.barrier)
        self.rho = tuple(self.rho)
        self.lmis = tuple(self.lmis)
        if not self.barrier:
            raise ProblemError("a barrier needs at least one piece")
        names = [p.name for p in self.barrier] + [c.name for c in self.rho] + [
            c.name for c in self.lmis]
        if len(set(names)) != len(names):
            raise ProblemError(f"piece and constraint names must be unique, got {names}")
        for piece in self.barrier:
            if isinstance(piece, SmoothPiece):
                piece.set_dims(self.n_x, self.params.tangent_dim)
        for c in self.rho:
            if isinstance(c, ScalarParamConstraint):
                c.set_dims(self.params.tangent_dim)
        for L in self.lmis:
            L.set_dims(self.params.tangent_dim)
        self.k0 = self.check_k(self.params.dim * [0.0] if self.k0 is None else self.k0, "k0")
        self.state_names = self._names(self.state_names, "x", self.n_x, "state_names")
        self.input_names = self._names(self.input_names, "u", self.n_u, "input_names")
        self.param_names = self._names(self.param_names, "k", self.params.dim, "param_names")

    @staticmethod
    def _names(names: Sequence[str] | None, prefix: str, size: int, what: str) -> tuple[str, ...]:
        if names is None:
            return tuple(f"{prefix}{i}" for i in range(size))
        if len(names) != size:
            raise ProblemError(f"{what} must have {size} entries, got {len(names)}")
        return tuple(names)

    @property
    def n_u(self) -> int:
        """Input dimension m."""
        return self.inputs.n_u

    @property
    def space(self) -> ParameterSpace:
        """The parameter space (always a :class:`ParameterSpace` after construction)."""
        return self._space

    @property
    def alpha_fn(self) -> ClassKFunction:
        """The barrier's class-K function α."""
        return self._alpha

    @property
    def alpha_rho_fn(self) -> ClassKFunction:
        """The parameter constraints' class-K function α_ρ."""
        return self._alpha_rho

    def gains(self) -> tuple[tuple[str, float], ...]:
        """(what, γ) of every linear class-K function (for the bound γ·dt ≤ 1)."""
        out = []
        if isinstance(self._alpha, Linear):
            out.append(("alpha", self._alpha.gamma))
        if self.rho and isinstance(self._alpha_rho, Linear):
            out.append(("alpha_rho", self._alpha_rho.gamma))
        if self.lmis:
            out.append(("gamma_R", float(self.gamma_R)))
        return tuple(out)

    def lmi_options(self) -> tuple[int | None, float, bool]:
        """(n_refine, tol, predict) of the LMI block."""
        return self.lmi_refine, DEFAULT_TOL, self.lmi_predict

    def check_k(self, k: Any, argument: str = "k") -> FloatArray:
        """Return ``k`` as a finite float array of shape (n_k,) or raise InputError."""
        arr = np.array(k, dtype=np.float64).reshape(-1) if np.ndim(k) <= 1 else None
        if arr is None or arr.shape != (self.space.dim,):
            raise InputError(argument, f"must have shape ({self.space.dim},), got "
                                       f"{np.shape(k)}")
        if not np.isfinite(arr).all():
            raise InputError(argument, f"must be finite, got {arr.tolist()}")
        return arr

    def drift(self, x: FloatArray) -> FloatArray:
        """Return f(x), checked, shape (n,)."""
        return call_array("dynamics.f", "f", self.f, (self.n_x,), x)

    def input_matrix(self, x: FloatArray) -> FloatArray:
        """Return g(x), checked, shape (n, m)."""
        return call_array("dynamics.g", "g", self.g, (self.n_x, self.n_u), x)

    def xdot(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """Return f(x) + g(x)·u (paper eq. 1), shape (n,)."""
        return self.drift(x) + self.input_matrix(x) @ u

    def compile(self) -> Any:
        """This problem as a :class:`~pcbf_rt.evaluation.Program` (the callable evaluator)."""
        from pcbf_rt.callables import compile_problem

        return compile_problem(self)
