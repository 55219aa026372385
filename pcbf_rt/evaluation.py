"""The batched evaluation contract: one call writes every number a step's rows need.

A front end (symbolic models, :mod:`pcbf_rt.symbolic`; plain callables, :mod:`pcbf_rt.callables`)
compiles a problem into a :class:`Program`: the :class:`ModelLayout` (dimensions, names, the
smooth rows and LMIs) and an :class:`Evaluator` factory. An evaluator owns one flat input
vector,

    inp = (x, k, t, w, dt, u_ref, s, z)       (offsets in :class:`ModelLayout`)

and fills caller-owned buffers (:class:`Outputs`) with three calls, each of which reads only
``inp`` and writes only the bound buffers:

* :meth:`Evaluator.rows` — the smooth rows' coefficients and bounds (pieces, ρ, extra rows,
  with the margins s), the record's piece and ρ values and imposed flags, the LMIs' vec R,
  ∂vec R/∂k (C × n_kd, row-major) and right-hand sides, q = (−2W·u_ref, 0), the safe-set margin
  min(h_j, ρ_i, λ_min R_l of LMIs up to 2×2) and a checksum that is finite iff the model's
  numbers are;
* :meth:`Evaluator.next` — at the answer z: the one-step condition D and truncation E per row,
  the guard margins (ρ_i and λ_min R_l at k⁺), k⁺, vec R(k⁺) of LMIs larger than 2×2 and x̂⁺;
* :meth:`Evaluator.cut` — at the answer z: ∂D/∂z of the pieces' and ρ rows (the sample-exact
  cuts, :mod:`pcbf_rt.sampled`; called only on a step whose answer misses a one-step
  condition).

The layout is flat and fixed at compile time, so a generated C function can fill the same
buffers (the native engine).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pcbf_rt.constraints.base import FloatArray
from pcbf_rt.constraints.inputs import InputPolytope
from pcbf_rt.errors import ProblemError


@dataclass(frozen=True)
class RowSpec:
    """Where one smooth row comes from.

    Attributes:
        owner: The piece, constraint or extra row it belongs to.
        kind: ``"piece"``, ``"rho"`` or ``"row"``.
        soft: Whether the infeasibility slack may relax it (docs/design.md §6).
        checked: Whether the one-step check (and its margin) applies (docs/sampled.md).
        pattern: Which columns of z it may touch, length n_z.
        affine: Whether its one-step condition D is affine in z (a cut is then exact; a
            checked row only).
    """

    owner: str
    kind: str
    soft: bool
    checked: bool
    pattern: tuple[bool, ...]
    affine: bool = False


@dataclass(frozen=True)
class ModelLayout:
    """Dimensions, names and row layout of a compiled problem.

    Attributes:
        name: Problem name.
        state_names: Names of x's coordinates (length n_x).
        input_names: Names of u's coordinates (length n_u).
        param_names: Names of k's coordinates (length n_k).
        measured_names: Names of w's coordinates (length n_w).
        n_kd: Tangent dimension of k̇.
        piece_names: Barrier pieces h_j (eq. 12).
        rho_names: Scalar parameter constraints ρ_i (eq. 13).
        lmi_names: Matrix constraints R_l (eq. 20–25).
        lmi_sizes: Side r of each R_l.
        lmi_depends: Tangent coordinates each R_l depends on.
        rows: The smooth rows in order (pieces, ρ, extra rows).
        inputs: The input polytope U (eq. 2).
        W: Input weight, shape (n_u, n_u).
        V: Parameter-velocity weight, shape (n_kd, n_kd).
        mu: Weight μ on ‖k̇‖²_V.
        k0: Default initial parameter, shape (n_k,).
        gains: (what, γ) of every linear class-K function, for the bound γ·dt ≤ 1.
        measured_bounds: (lo, hi) of each measured input (checked on every call).
        lmi_options: The LMI block's (n_refine, tol, predict) (:mod:`pcbf_rt.constraints.lmi`).
        unit_pairs: Indices (c, s) of k's rotations, which must stay unit vectors
            (:mod:`pcbf_rt.symbolic.lie`).
        piece_degrees: Relative degree of each barrier piece (1 unless high-order).
    """

    name: str
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    param_names: tuple[str, ...]
    measured_names: tuple[str, ...]
    n_kd: int
    piece_names: tuple[str, ...]
    rho_names: tuple[str, ...]
    lmi_names: tuple[str, ...]
    lmi_sizes: tuple[int, ...]
    lmi_depends: tuple[tuple[int, ...], ...]
    rows: tuple[RowSpec, ...]
    inputs: InputPolytope
    W: FloatArray
    V: FloatArray
    mu: float
    k0: FloatArray
    gains: tuple[tuple[str, float], ...] = ()
    measured_bounds: tuple[tuple[float, float], ...] = ()
    lmi_options: tuple[int | None, float, bool] = (None, 1e-6, True)
    unit_pairs: tuple[tuple[int, int], ...] = ()
    piece_degrees: tuple[int, ...] = ()
    offsets: dict[str, slice] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        sizes = (("x", self.n_x), ("k", self.n_k), ("t", 1), ("w", self.n_w), ("dt", 1),
                 ("u_ref", self.n_u), ("s", self.n_s), ("z", self.n_z))
        offsets, at = {}, 0
        for key, n in sizes:
            offsets[key] = slice(at, at + n)
            at += n
        object.__setattr__(self, "offsets", offsets)

    @property
    def n_x(self) -> int:
        """State dimension."""
        return len(self.state_names)

    @property
    def n_u(self) -> int:
        """Input dimension."""
        return len(self.input_names)

    @property
    def n_k(self) -> int:
        """Stored parameter dimension."""
        return len(self.param_names)

    @property
    def n_w(self) -> int:
        """Measured-input dimension."""
        return len(self.measured_names)

    @property
    def n_z(self) -> int:
        """Decision variables m + n_kd."""
        return self.n_u + self.n_kd

    @property
    def n_s(self) -> int:
        """Smooth rows."""
        return len(self.rows)

    @property
    def n_main(self) -> int:
        """Smooth rows of pieces and ρ (the extra rows follow them in ``rows``)."""
        return sum(1 for r in self.rows if r.kind != "row")

    @property
    def n_in(self) -> int:
        """Length of the input vector."""
        return self.offsets["z"].stop

    @property
    def n_lmi_data(self) -> int:
        """Length of the LMI data block: C·(n_kd + 2), C = Σ r_l²."""
        return sum(r * r for r in self.lmi_sizes) * (self.n_kd + 2)

    @property
    def n_big(self) -> int:
        """Length of vec R(k⁺) of the LMIs larger than 2×2."""
        return sum(r * r for r in self.lmi_sizes if r > 2)


@dataclass
class Outputs:
    """The caller-owned buffers an evaluator writes (each C-contiguous float64).

    Attributes:
        A: The pieces' and ρ rows' coefficients, shape (n_main, n_z).
        lo: Their lower bounds, shape (n_main,).
        hi: Their upper bounds, shape (n_main,).
        A2: The extra rows' coefficients, shape (n_s − n_main, n_z) (after the LMI rows in
            the QP).
        lo2: Their lower bounds.
        hi2: Their upper bounds.
        rec: Piece values, imposed flags (1/0) and ρ values, shape (2·n_p + n_ρ,).
        lmi: vec R, ∂vec R/∂k, rhs of the LMIs, shape (n_lmi_data,).
        q: Linear cost, shape (n_z,).
        stats: (safe-set margin, checksum), shape (2,).
        D: One-step condition per row [1/s·units of φ] (+inf where unchecked), shape (n_s,).
        E: Truncation per row (row value at z minus D; 0 where unchecked), shape (n_s,).
        g: Guard margins ρ_i(k⁺) and λ_min R_l(k⁺) (NaN for r > 2), shape (n_ρ + n_lmi,).
        k_next: k⁺, shape (n_k,).
        R_next: vec R_l(k⁺) of the LMIs larger than 2×2, shape (n_big,).
        x_next: x̂⁺, shape (n_x,).
        J: ∂D/∂z of the pieces' and ρ rows at z (0 where unchecked), shape (n_main, n_z).
    """

    A: FloatArray
    lo: FloatArray
    hi: FloatArray
    A2: FloatArray
    lo2: FloatArray
    hi2: FloatArray
    rec: FloatArray
    lmi: FloatArray
    q: FloatArray
    stats: FloatArray
    D: FloatArray
    E: FloatArray
    g: FloatArray
    k_next: FloatArray
    R_next: FloatArray
    x_next: FloatArray
    J: FloatArray

    def check(self, layout: ModelLayout) -> None:
        """Raise unless every buffer has the size the layout needs, C-contiguous float64.

        A generated evaluator writes blindly: a wrong size would write past a buffer.
        """
        n_p, n_r = len(layout.piece_names), len(layout.rho_names)
        n_m, n_e = layout.n_main, layout.n_s - layout.n_main
        need = {"A": n_m * layout.n_z, "lo": n_m, "hi": n_m, "A2": n_e * layout.n_z,
                "lo2": n_e, "hi2": n_e,
                "rec": 2 * n_p + n_r, "lmi": layout.n_lmi_data, "q": layout.n_z, "stats": 2,
                "D": layout.n_s, "E": layout.n_s, "g": n_r + len(layout.lmi_names),
                "k_next": layout.n_k, "R_next": layout.n_big, "x_next": layout.n_x,
                "J": n_m * layout.n_z}
        for name, size in need.items():
            arr = getattr(self, name)
            if arr.size != size or arr.dtype != np.float64 or not arr.flags.c_contiguous:
                raise ProblemError(f"evaluator buffer {name!r}: need {size} contiguous "
                                   f"float64, got {arr.size} ({arr.dtype})")


class Evaluator(ABC):
    """One filter's evaluation of a compiled problem (module doc).

    Attributes:
        layout: The problem's layout.
        inp: The input vector, shape (n_in,); the filter writes it in place.
    """

    def __init__(self, layout: ModelLayout, inp: FloatArray) -> None:
        """Evaluate from ``inp`` (a C-contiguous float64 buffer of length n_in, kept)."""
        if inp.shape != (layout.n_in,) or inp.dtype != np.float64 or not inp.flags.c_contiguous:
            raise ProblemError(f"evaluator input must be {layout.n_in} contiguous float64")
        self.layout = layout
        self.inp = inp
        self.out: Outputs | None = None

    def view(self, key: str) -> FloatArray:
        """The part ``key`` (x, k, t, w, dt, u_ref, s, z) of :attr:`inp` (a view)."""
        return self.inp[self.layout.offsets[key]]

    def bind(self, out: Outputs) -> None:
        """Write into ``out`` from now on (checked once)."""
        out.check(self.layout)
        self.out = out

    @abstractmethod
    def rows(self) -> None:
        """Fill the row outputs from :attr:`inp` (module doc)."""

    @abstractmethod
    def next(self) -> None:
        """Fill the one-step outputs from :attr:`inp` (its z is the answer)."""

    @abstractmethod
    def cut(self) -> None:
        """Fill ``J`` = ∂D/∂z at :attr:`inp`'s z (module doc)."""

    def name_bad(self) -> str | None:
        """After a non-finite checksum: the declaration whose numbers are not finite, if any.

        The default inspects the bound buffers; front ends may say more.
        """
        return None


@dataclass(frozen=True)
class Program:
    """A compiled problem: its layout and how to make an evaluator for one filter.

    Attributes:
        layout: Dimensions, names, rows.
        make_evaluator: Builds an evaluator reading the given input vector.
        source: The problem it came from (a :class:`~pcbf_rt.symbolic.Model` or
            :class:`~pcbf_rt.problem.Problem`).
    """

    layout: ModelLayout
    make_evaluator: Callable[[FloatArray], Evaluator]
    source: object = None


def spd(name: str, mat: object, size: int) -> FloatArray:
    """A symmetric positive definite weight of shape (size, size); identity for None.

    A scalar or a length-``size`` row is taken as the diagonal.

    Raises:
        ProblemError: Wrong shape, not symmetric, or not positive definite.
    """
    if mat is None:
        return np.eye(size)
    arr = np.atleast_2d(np.asarray(mat, dtype=np.float64))
    if size > 1 and arr.shape in ((1, size), (1, 1)):
        arr = np.diag(np.broadcast_to(arr.ravel(), (size,)))
    if arr.shape != (size, size):
        raise ProblemError(f"{name} must have shape ({size}, {size}), got {arr.shape}")
    if not np.allclose(arr, arr.T) or np.linalg.eigvalsh(arr).min() <= 0:
        raise ProblemError(f"{name} must be symmetric positive definite")
    return arr
