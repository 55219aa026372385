"""A symbolic model compiled into the evaluation contract (:mod:`pcbf_rt.evaluation`).

:func:`compile_model` derives the two CasADi Functions once per model version
(:mod:`pcbf_rt.symbolic.derive`); every filter gets its own :class:`SymbolicEvaluator`, which
evaluates them through CasADi's buffer interface: the input vector and every output buffer are
registered once, and a step's evaluation is one call with no argument conversion.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from pcbf_rt.errors import ProblemError
from pcbf_rt.evaluation import Evaluator, ModelLayout, Outputs, Program, spd
from pcbf_rt.symbolic.derive import Derived, derive
from pcbf_rt.symbolic.model import Model


class SymbolicEvaluator(Evaluator):
    """Evaluates a derived model's functions through ``casadi.Function.buffer``."""

    def __init__(self, layout: ModelLayout, derived: Derived, inp: np.ndarray) -> None:
        super().__init__(layout, inp)
        self.derived = derived
        self._rbuf, self._rows = derived.rows_fn.buffer()
        self._nbuf, self._next = derived.next_fn.buffer()
        self._cbuf, self._cut = derived.cut_fn.buffer()
        for buf in (self._rbuf, self._nbuf, self._cbuf):
            _register(buf.set_arg, 0, self.inp)

    def bind(self, out: Outputs) -> None:
        """Register every output buffer with the three functions (sizes checked first)."""
        super().bind(out)
        for i, arr in enumerate((out.A, out.lo, out.hi, out.A2, out.lo2, out.hi2, out.rec,
                                 out.lmi, out.q, out.stats)):
            _register(self._rbuf.set_res, i, arr)
        for i, arr in enumerate((out.D, out.E, out.g, out.k_next, out.R_next, out.x_next)):
            _register(self._nbuf.set_res, i, arr)
        _register(self._cbuf.set_res, 0, out.J)

    def rows(self) -> None:
        """Evaluate the rows function into the bound buffers."""
        self._rows()

    def next(self) -> None:
        """Evaluate the one-step function into the bound buffers."""
        self._next()

    def cut(self) -> None:
        """Evaluate the cut Jacobian into the bound buffer."""
        self._cut()

    def calls(self) -> tuple[Callable[[], None], Callable[[], None]]:
        """The row and one-step evaluations as zero-argument C-level callables (hot path)."""
        return self._rows, self._next


def _register(setter: Any, i: int, arr: np.ndarray) -> None:
    """Register ``arr`` (contiguous float64, written in place) as argument or result ``i``.

    CasADi's buffer setters take the memory view alone (the stubs' size argument is not part
    of the Python binding).
    """
    setter(i, memoryview(arr.reshape(-1)))  # type: ignore[arg-type]


def _gains(model: Model) -> tuple[tuple[str, float], ...]:
    out = []
    if isinstance(model.alpha, (int, float)):
        out.append(("alpha", float(model.alpha)))
    if model.rhos and isinstance(model.alpha_rho, (int, float)):
        out.append(("alpha_rho", float(model.alpha_rho)))
    out += [(f"gamma of LMI {L.name!r}", L.gamma) for L in model.lmis]
    out += [(f"alphas[{i}] of barrier piece {p.name!r}", a) for p in model.pieces
            for i, a in enumerate(p.gains) if a is not None]
    return tuple(out)


def compile_model(model: Model) -> Program:
    """Derive ``model``'s functions and layout (cached until the model changes).

    Raises:
        ProblemError: For an invalid model (the message names the declaration).
    """
    cached = getattr(model, "_program", None)
    if cached is not None and cached[0] == model.version:
        return cached[1]
    n_u = model.u.numel()
    n_kd = sum(b.tangent_dim for b in model.blocks)
    W = spd("W", model.W, max(n_u, 1))
    V = spd("V", model.V, max(n_kd, 1))
    _check_retraction_size(model, n_kd)  # before derive, which substitutes it
    derived = derive(model, ca.DM(W))
    if model.polytope is None:
        raise ProblemError(f"model {model.name!r}: give the input set (Model.input(lo=, hi=) "
                           f"or Model.input_polytope)")
    if model.polytope.n_u != n_u:
        raise ProblemError(f"input polytope has {model.polytope.n_u} columns, the model "
                           f"{n_u} inputs")
    layout = ModelLayout(
        name=model.name, state_names=model.state_names, input_names=model.input_names,
        param_names=model.param_names,
        measured_names=tuple(m.name for m in model.measured_inputs), n_kd=n_kd,
        piece_names=tuple(p.name for p in model.pieces),
        rho_names=tuple(c.name for c in model.rhos),
        lmi_names=tuple(L.name for L in model.lmis), lmi_sizes=derived.lmi_sizes,
        lmi_depends=derived.lmi_depends, rows=derived.rows, inputs=model.polytope, W=W, V=V,
        mu=float(model.mu), k0=model.k0, gains=_gains(model),
        measured_bounds=tuple(m.bounds for m in model.measured_inputs),
        lmi_options=(model.lmi_refine, model.lmi_tol, model.lmi_predict),
        unit_pairs=_unit_pairs(model), piece_degrees=derived.piece_degrees)
    if layout.n_in != derived.n_in:  # pragma: no cover - one layout, two places
        raise ProblemError("internal: evaluator input layout mismatch")
    _check_retraction(model, derived, layout)

    def make(inp: np.ndarray) -> Evaluator:
        return SymbolicEvaluator(layout, derived, inp)

    program = Program(layout, make, model)
    model._program = (model.version, program)  # type: ignore[attr-defined]
    return program


def _unit_pairs(model: Model) -> tuple[tuple[int, int], ...]:
    from pcbf_rt.symbolic.lie import SE2, SO2

    out, at = [], 0
    for b in model.blocks:
        if b.space is SO2:
            out.append((at, at + 1))
        elif b.space is SE2:
            out.append((at + 2, at + 3))
        at += b.dim
    return tuple(out)


def _check_retraction_size(model: Model, n_kd: int) -> None:
    """A custom retraction must return as many coordinates as k has."""
    if model.retract_fn is None:
        return
    n_k = model.k.numel()
    R = ca.vec(ca.SX(model.retract_fn(model.k, ca.SX.sym("xi", n_kd))))
    if R.numel() != n_k:
        raise ProblemError(f"retraction must return {n_k} coordinates, got {R.numel()}")


def _check_retraction(model: Model, derived: Derived, layout: ModelLayout) -> None:
    """A custom retraction must satisfy R(k, 0) = k and ∂R/∂ξ(k, 0) = I (at k0)."""
    if model.retract_fn is None:
        return
    k, xi = model.k, ca.SX.sym("xi", layout.n_kd)
    R = ca.vec(ca.SX(model.retract_fn(k, xi)))
    if R.numel() != layout.n_k:
        raise ProblemError(f"retraction must return {layout.n_k} coordinates, got {R.numel()}")
    fn = ca.Function("retract_check", [k, xi], [R, ca.jacobian(R, xi)])
    at, jac = (np.asarray(v, dtype=float) for v in fn(model.k0, np.zeros(layout.n_kd)))
    if not (np.allclose(at.ravel(), model.k0, atol=1e-12)
            and jac.shape == (layout.n_k, layout.n_kd)
            and np.allclose(jac, np.eye(layout.n_k, layout.n_kd), atol=1e-12)):
        raise ProblemError("the retraction must satisfy retract(k, 0) = k and "
                           "∂retract/∂ξ(k, 0) = I (checked at k0)")
