"""A PCBF-QP problem written as CasADi expressions (paper eq. 1–2, 9, 12–13, 20–25).

    m = Model("unicycle", mu=1.0, alpha=5.0, alpha_rho=2.0)
    px, py, th = ca.vertsplit(m.state("px", "py", "theta"))
    v, om = ca.vertsplit(m.input("v", "omega", lo=(-1, -3), hi=(1, 3)))
    k = m.param("cx", "cy", init=(0.8, 0.0))
    m.dynamics(ca.vertcat(v * ca.cos(th), v * ca.sin(th), om))    # ẋ = f(x) + g(x)u
    m.barrier("keep_out", ca.sumsqr(ca.vertcat(px, py) - k) - 1.0)
    m.rho("inside", 0.25 - ca.sumsqr(k - centre(m.t)))

The user writes values only; :mod:`pcbf_rt.symbolic.derive` derives every derivative the
rows need (∂h/∂x, ∂h/∂k in tangent coordinates, ∂h/∂t, ∂h/∂w, ∂ρ/∂k, ∂ρ/∂t, ∂R/∂k_l, ∂R/∂t)
and the one-step values of the sample-exact check. What each declaration may depend on:

========================  =========================================================
declaration               may depend on
========================  =========================================================
dynamics ẋ                x, u (affine in u: ẋ = f(x) + g(x)u, eq. 1)
barrier piece h_j         x, k, t, w
parameter constraint ρ_i  k, t, w
matrix constraint R       k, t
custom row coefficients   x, k, t, w, dt and :meth:`Model.imposed` flags
========================  =========================================================
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from pcbf_rt.constraints.inputs import InputPolytope
from pcbf_rt.errors import ProblemError
from pcbf_rt.symbolic.checks import as_sx
from pcbf_rt.symbolic.parts import Extra, Lmi, Measured, Piece, Rho, Row, _gain_or_fn, _names
from pcbf_rt.symbolic.spaces import EUCLIDEAN, ParamBlock, matrix_block

SX = ca.SX
Expr = Any
"""A CasADi SX expression, or anything ``ca.SX`` accepts (floats, nested lists)."""
Coefs = Expr | Mapping[str, Expr] | None


@dataclass
class Model:
    """A PCBF-QP problem as symbolic expressions (compiled by :class:`~pcbf_rt.SafetyFilter`).

    Attributes:
        name: Problem name (records, generated code).
        mu: Weight μ > 0 on ‖k̇‖²_V (eq. 9).
        alpha: α of the barrier rows: a gain γ (α(y) = γy) or a function of an SX y.
        alpha_rho: α_ρ of the parameter rows, likewise.
        W: Input weight, SPD (m, m) (identity by default).
        V: Parameter-velocity weight, SPD (n_kd, n_kd) (identity by default).
        lmi_refine: Refinement rows per LMI (None: the size's default, docs/lmi.md §2).
        lmi_tol: Refinement tolerance on λ_min(Ṙ + γ_R R).
        lmi_predict: Predicted cut per 2×2 LMI (docs/lmi.md §2).
    """

    name: str = "model"
    mu: float = 1.0
    alpha: float | Callable[[SX], Expr] = 1.0
    alpha_rho: float | Callable[[SX], Expr] = 1.0
    W: Any = None
    V: Any = None
    lmi_refine: int | None = None
    lmi_tol: float = 1e-6
    lmi_predict: bool = True
    t: SX = field(init=False)
    dt: SX = field(init=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.mu, (int, float)) and math.isfinite(self.mu) and self.mu > 0):
            raise ProblemError(f"mu must be finite and > 0, got {self.mu!r}")
        self.alpha_fn = _gain_or_fn(self.alpha, "alpha")
        self.alpha_rho_fn = _gain_or_fn(self.alpha_rho, "alpha_rho")
        self.t = SX.sym("t")
        """Time t [s] (a scalar symbol)."""
        self.dt = SX.sym("dt")
        """The control period dt [s] (for custom rows' sampled-data terms)."""
        self.state_names: tuple[str, ...] = ()
        self.input_names: tuple[str, ...] = ()
        self.x, self.u = SX(0, 1), SX(0, 1)
        self.blocks: list[ParamBlock] = []
        self.measured_inputs: list[Measured] = []
        self.xdot: SX | None = None
        self.polytope: InputPolytope | None = None
        self._box: tuple[list[float], list[float]] = ([], [])
        self.pieces: list[Piece] = []
        self.rhos: list[Rho] = []
        self.lmis: list[Lmi] = []
        self.extras: list[Extra] = []
        self.flags: dict[str, SX] = {}
        self.retract_fn: Callable[[SX, SX], Expr] | None = None
        self.version = 0
        """Bumped by every declaration: a compiled form is reused only for the same version."""

    # ----------------------------------------------------------------- symbols
    def state(self, *names: str) -> SX:
        """Declare the state coordinates x (once); returns x, shape (n, 1)."""
        if self.state_names:
            raise ProblemError(f"model {self.name!r}: state declared twice")
        self.state_names = _names(names, "state")
        self.x = SX.sym("x", len(names))
        self.version += 1
        return self.x

    def input(self, *names: str, lo: Expr = None, hi: Expr = None) -> SX:
        """Declare the inputs u (once), optionally with box bounds lo ≤ u ≤ hi; returns u."""
        if self.input_names:
            raise ProblemError(f"model {self.name!r}: inputs declared twice")
        self.input_names = _names(names, "input")
        self.u = SX.sym("u", len(names))
        n = len(names)
        lo_v = np.broadcast_to(np.asarray(-math.inf if lo is None else lo, float), (n,))
        hi_v = np.broadcast_to(np.asarray(math.inf if hi is None else hi, float), (n,))
        if lo is not None or hi is not None:
            self.polytope = InputPolytope.box(lo_v.tolist(), hi_v.tolist())
        self.version += 1
        return self.u

    def input_polytope(self, A_u: Any, b_u: Any) -> None:
        """Set the input set U = {u : A_u u ≤ b_u} (eq. 2) instead of a box."""
        self.polytope = InputPolytope.polytope(A_u, b_u)
        self.version += 1

    def param(self, *names: str, init: Expr = None) -> SX:
        """Declare Euclidean parameter coordinates (appended to k); returns them, shape (n, 1).

        Args:
            *names: Coordinate names.
            init: Initial values k(0) of these coordinates (0 by default).
        """
        block = ParamBlock.euclidean(_names(names, "param"), init)
        return self._add_block(block).sym

    def param_so2(self, name: str, angle: float = 0.0) -> SX:
        """Declare a rotation parameter q ∈ SO(2) starting at ``angle`` [rad].

        Stored as (c, s) = (cos θ, sin θ), coordinates ``<name>_c``, ``<name>_s``; its k̇ is
        one angular velocity and the k-step the exponential map (:mod:`pcbf_rt.symbolic.lie`).
        Returns (c, s), shape (2, 1).
        """
        from pcbf_rt.symbolic.lie import so2_block

        return self._add_block(so2_block(name, angle)).sym

    def param_se2(self, name: str, pose: Expr = (0.0, 0.0, 0.0)) -> SX:
        """Declare a pose parameter q ∈ SE(2) starting at ``pose`` = (x, y, θ) [m, m, rad].

        Stored as (x, y, c, s); its k̇ is the body-frame twist (v_x, v_y, ω) and the k-step
        the exponential map (:mod:`pcbf_rt.symbolic.lie`). Returns (x, y, c, s), shape (4, 1).
        """
        from pcbf_rt.symbolic.lie import se2_block

        return self._add_block(se2_block(name, pose)).sym

    def param_symmetric(self, name: str, n: int, init: Expr = None) -> SX:
        """Declare a symmetric n×n matrix parameter (its n(n+1)/2 upper-triangle entries).

        Coordinates are named ``<name><i><j>`` (1-based, i ≤ j) in row order; an off-diagonal
        coordinate is both entries (i, j) and (j, i). Returns the symmetric SX matrix.
        """
        block, mat = matrix_block(name, n, n, symmetric=True, init=init)
        self._add_block(block)
        return mat

    def param_matrix(self, name: str, rows: int, cols: int, init: Expr = None) -> SX:
        """Declare a general rows×cols matrix parameter (entries row by row); returns it.

        Coordinates are named ``<name><i><j>``, or ``<name><i>`` for a row or column vector.
        """
        block, mat = matrix_block(name, rows, cols, symmetric=False, init=init)
        self._add_block(block)
        return mat

    def param_block(self, block: ParamBlock) -> SX:
        """Declare a parameter block on any parameter space (e.g. a Lie group); returns it."""
        return self._add_block(block).sym

    def _add_block(self, block: ParamBlock) -> ParamBlock:
        taken = set(self.param_names)
        for n in block.names:
            if n in taken:
                raise ProblemError(f"model {self.name!r}: parameter {n!r} declared twice")
        self.blocks.append(block)
        self.version += 1
        return block

    def measured(self, name: str, *, bounds: tuple[float, float] | None = None,
                 rate: str | tuple[float, float] | None = None) -> SX:
        """Declare a measured input w_l, passed to every call as ``flt(x, u_ref, t, w)``.

        Args:
            name: Its name.
            bounds: Bounds (lo, hi) on its value (e.g. a leader's speed ≥ 0).
            rate: Its rate: the name of another measured input that is its derivative (e.g.
                range and range rate), or bounds (lo, hi) on the rate. The rows use it where
                a function of time would use ∂/∂t, and the sample-exact check takes the worst
                next value these bounds allow (docs/sampled.md).

        Returns:
            The scalar symbol.
        """
        if any(w.name == name for w in self.measured_inputs):
            raise ProblemError(f"model {self.name!r}: measured input {name!r} declared twice")
        lo, hi = bounds if bounds is not None else (-math.inf, math.inf)
        if not lo <= hi:
            raise ProblemError(f"measured input {name!r}: bounds {bounds} are empty")
        if isinstance(rate, tuple) and not rate[0] <= rate[1]:
            raise ProblemError(f"measured input {name!r}: rate bounds {rate} are empty")
        sym = SX.sym(name)
        self.measured_inputs.append(Measured(name, sym, (float(lo), float(hi)), rate))
        self.version += 1
        return sym

    # ------------------------------------------------------------ declarations
    def dynamics(self, xdot: Expr) -> None:
        """Set ẋ = f(x) + g(x)u (eq. 1) as one expression in x and u (checked affine in u)."""
        self.xdot = as_sx(xdot)
        self.version += 1

    def barrier(self, name: str, expr: Expr, *, activity_margin: float = math.inf,
                sampled_margin: float = 0.0, rows: Sequence[Row] | None = None,
                sample_exact: bool | None = None,
                relative_degree: int | str | None = None,
                alphas: Sequence[float | Callable[[SX], Expr]] = ()) -> None:
        """Add a barrier piece h_j(x, k, t, w); h = min_j h_j (eq. 12).

        A piece of relative degree r > 1 (u appears first in its r-th time derivative) gets
        the high-order chain φ_0 = h, φ_j = L_f φ_{j−1} + ∂φ_{j−1}/∂t + α_j(φ_{j−1}) and one
        row per level (docs/hocbf.md §1): φ_j + ∂φ_{j−1}/∂k·k̇ ≥ 0 for j = 1..r−1, and the
        rate row of φ_{r−1} with the model's α.

        Args:
            name: Unique piece name.
            expr: h_j as an expression.
            activity_margin: The piece is imposed while h_j ≤ min_i h_i + margin (∞: always).
            sampled_margin: Constant c_j ≥ 0 [1/s²] added as c_j·dt to the default row.
            rows: Custom rows replacing the default row of eq. 9 (docs/design.md §3).
            sample_exact: Check the one-step condition after each solve and cut the row where
                it misses (docs/sampled.md); default: on for the default row, off for custom
                rows (which carry their own discretisation). A default row that is exact by
                construction (h affine in (x, k, t), constant f and g, a Euclidean k, no
                measured input) is never checked: it needs nothing more.
            relative_degree: r ≥ 1, or ``"auto"``: the smallest r with L_g L_f^{r−1} h ≠ 0
                (checked at compile time either way; a wrong r is a ``ProblemError``). Unset:
                1 without the check (eq. 9, where k̇ may act through ∂h/∂k alone).
            alphas: α_1..α_{r−1} of the chain: gains γ (α(y) = γy) or functions of an SX y
                (which may use k); levels not given use the model's ``alpha``.
        """
        self._check_margins(name, activity_margin, sampled_margin)
        custom = tuple(rows) if rows is not None else None
        if relative_degree is not None and relative_degree != "auto" and not (
                isinstance(relative_degree, int) and not isinstance(relative_degree, bool)
                and relative_degree >= 1):
            raise ProblemError(f"barrier piece {name!r}: relative_degree must be an integer "
                               f"≥ 1 or 'auto', got {relative_degree!r}")
        if custom is not None and (relative_degree not in (None, 1) or alphas):
            raise ProblemError(f"barrier piece {name!r}: custom rows and a high-order chain "
                               f"(relative_degree, alphas) exclude each other")
        fns = tuple(_gain_or_fn(a, f"barrier piece {name!r}: alphas[{i}]")
                    for i, a in enumerate(alphas))
        gains = tuple(float(a) if isinstance(a, (int, float)) else None for a in alphas)
        self.pieces.append(Piece(self._new(name), as_sx(expr), float(activity_margin),
                                 float(sampled_margin), custom,
                                 custom is None if sample_exact is None else bool(sample_exact),
                                 relative_degree, fns, gains))
        self.version += 1

    def rho(self, name: str, expr: Expr, *, sampled_margin: float = 0.0,
            rows: Sequence[Row] | None = None, sample_exact: bool | None = None) -> None:
        """Add a scalar parameter constraint ρ_i(k, t, w) ≥ 0 (eq. 13); arguments as barrier."""
        self._check_margins(name, math.inf, sampled_margin)
        custom = tuple(rows) if rows is not None else None
        self.rhos.append(Rho(self._new(name), as_sx(expr), float(sampled_margin), custom,
                             custom is None if sample_exact is None else bool(sample_exact)))
        self.version += 1

    def lmi(self, name: str, R: Expr, *, gamma: float = 1.0) -> None:
        """Add a matrix constraint R(k, t) ⪰ 0 (symmetric r×r), imposed by eigen-cuts (eq. 25).

        Args:
            name: Unique name.
            R: The symmetric matrix expression.
            gamma: γ_R of α_R(y) = γ_R·y [1/s].
        """
        if not (math.isfinite(gamma) and gamma > 0):
            raise ProblemError(f"LMI {name!r}: gamma must be finite and > 0, got {gamma!r}")
        self.lmis.append(Lmi(self._new(name), as_sx(R), float(gamma)))
        self.version += 1

    def row(self, name: str, *, u: Coefs = None, kdot: Coefs = None, lo: Expr = -math.inf,
            hi: Expr = math.inf, soft: bool = True) -> None:
        """Add an extra row lo ≤ a_u·u + a_k·k̇ ≤ hi with expression coefficients.

        Args:
            name: Unique row name.
            u: Coefficients of u (see :class:`Row`).
            kdot: Coefficients of k̇ (see :class:`Row`).
            lo: Lower bound expression.
            hi: Upper bound expression.
            soft: Whether the infeasibility slack may relax the row (docs/design.md §6); a
                hard row must be one that k̇ = 0 and some u ∈ U always satisfy.
        """
        self.extras.append(Extra(self._new(name), Row(u, kdot, lo, hi, "always"), bool(soft)))
        self.version += 1

    def imposed(self, piece: str) -> SX:
        """1 while barrier piece ``piece`` is imposed this step, else 0 (for custom rows).

        Usable before the piece is declared; resolved when the model compiles.
        """
        if piece not in self.flags:
            self.flags[piece] = SX.sym(f"imposed_{piece}")
        return self.flags[piece]

    def retraction(self, fn: Callable[[SX, SX], Expr]) -> None:
        """Replace the parameter step k⁺ = retract(k, ξ) (ξ = dt·k̇) by ``fn(k, ξ)``.

        It must be a retraction: fn(k, 0) = k and ∂fn/∂ξ(k, 0) = I (checked at compile time).
        """
        self.retract_fn = fn
        self.version += 1

    def at_next_time(self, expr: Expr) -> SX:
        """``expr`` with t replaced by t + dt (for custom rows' step-average rates)."""
        e = as_sx(expr)
        for w in self.measured_inputs:
            if ca.depends_on(e, w.sym):
                raise ProblemError(f"at_next_time: the expression depends on measured input "
                                   f"{w.name!r}, whose next value is unknown; use "
                                   f"next_lower / next_upper")
        return ca.substitute(e, self.t, self.t + self.dt)

    def next_lower(self, w: SX) -> SX:
        """The lowest value measured input ``w`` can take at the next sample (declared bounds)."""
        from pcbf_rt.symbolic.measured import next_range

        return next_range(self, w)[0]

    def next_upper(self, w: SX) -> SX:
        """The highest value measured input ``w`` can take at the next sample."""
        from pcbf_rt.symbolic.measured import next_range

        return next_range(self, w)[1]

    # ------------------------------------------------------------------ views
    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of k's coordinates, in packing order."""
        return tuple(n for b in self.blocks for n in b.names)

    @property
    def k(self) -> SX:
        """The whole parameter vector k, shape (n_k, 1)."""
        return ca.vertcat(*[b.sym for b in self.blocks]) if self.blocks else SX(0, 1)

    @property
    def k0(self) -> np.ndarray:
        """The declared initial parameter k(0), shape (n_k,)."""
        return np.concatenate([b.init for b in self.blocks]) if self.blocks else np.zeros(0)

    @property
    def w(self) -> SX:
        """The measured inputs w, shape (n_w, 1)."""
        return ca.vertcat(*[m.sym for m in self.measured_inputs]) if self.measured_inputs \
            else SX(0, 1)

    @property
    def euclidean(self) -> bool:
        """Whether every parameter block is Euclidean and no retraction was given."""
        return self.retract_fn is None and all(b.space is EUCLIDEAN for b in self.blocks)

    def _new(self, name: str) -> str:
        if not isinstance(name, str) or not name:
            raise ProblemError(f"names must be non-empty strings, got {name!r}")
        used = ({p.name for p in self.pieces} | {r.name for r in self.rhos}
                | {m.name for m in self.lmis} | {e.name for e in self.extras})
        if name in used:
            raise ProblemError(f"model {self.name!r}: the name {name!r} is used twice")
        return name

    @staticmethod
    def _check_margins(name: str, activity: float, sampled: float) -> None:
        if not activity >= 0:
            raise ProblemError(f"{name!r}: activity_margin must be ≥ 0 (inf = always)")
        if not (math.isfinite(sampled) and sampled >= 0):
            raise ProblemError(f"{name!r}: sampled_margin must be finite and ≥ 0")
