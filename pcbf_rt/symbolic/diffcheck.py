"""The derivatives a symbolic model's rows use, as numeric functions (for finite-difference checks).

:func:`derivative_functions` gives, for every barrier piece, parameter constraint and entry of
every matrix constraint, its value and the derived ∂/∂x, ∂/∂k (tangent coordinates), ∂/∂t and
∂/∂w — the same expressions :mod:`pcbf_rt.symbolic.derive` puts in the rows — together with
the model's retraction, so :func:`pcbf_rt.jacobian.check_jacobians` can compare them with
central differences of the values.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from pcbf_rt.symbolic.derive import _retract, _Symbols, _tangent_jac
from pcbf_rt.symbolic.model import Model


@dataclass(frozen=True)
class DerivativeFunctions:
    """Numeric functions of (x, k, t, w) for a model's values and derived derivatives.

    Attributes:
        names: One name per value: pieces, ρ, then ``<lmi>[i,j]`` per matrix entry.
        values: (x, k, t, w) → the values, shape (n_values, 1).
        derivatives: (x, k, t, w) → (∂/∂x, ∂/∂k tangent, ∂/∂t, ∂/∂w) of the values.
        retract: (k, ξ) → k⁺.
        n_kd: Tangent dimension.
    """

    names: tuple[str, ...]
    values: ca.Function
    derivatives: ca.Function
    retract: ca.Function
    n_kd: int


def derivative_functions(model: Model) -> DerivativeFunctions:
    """The value and derivative functions of ``model`` (module doc)."""
    sy = _Symbols(model)
    exprs, names = [], []
    for p in model.pieces:
        exprs.append(p.expr)
        names.append(p.name)
    for c in model.rhos:
        exprs.append(c.expr)
        names.append(c.name)
    for L in model.lmis:
        r = L.R.size1()
        for j in range(r):
            for i in range(r):
                exprs.append(L.R[i, j])
                names.append(f"{L.name}[{i},{j}]")
    v = ca.vertcat(*exprs)
    args = [sy.x, sy.k, sy.t, sy.w]
    values = ca.Function("values", args, [v])
    derivatives = ca.Function("derivatives", args,
                              [ca.jacobian(v, sy.x), _tangent_jac(sy, v), ca.jacobian(v, sy.t),
                               ca.jacobian(v, sy.w)])
    retract = ca.Function("retract", [sy.k, sy.xi], [_retract(model, sy.k, sy.xi)])
    return DerivativeFunctions(tuple(names), values, derivatives, retract, sy.n_kd)
