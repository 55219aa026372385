"""A scenario's inputs as generated C: u_ref(t[, x]), w(t) and the recorded signals.

The stepper calls Python functions for the reference input, the measured inputs and the
recorded signals (:meth:`Scenario.reference`, :meth:`~Scenario.measured`,
:meth:`~Scenario.recorded`). For the exported replay they are traced once with CasADi
symbols: every signal of the scenario is replaced by one whose ``value`` is its CasADi
expression (:meth:`Signal.expr`, the same arithmetic) and whose ``rate`` is that
expression's derivative, the functions are called on symbols t (and x), and the results
become one CasADi Function ``(t, x) -> (u_ref, w, signals)``, generated as C. A function that
does anything else with its arguments than arithmetic CasADi knows cannot be traced; the
export then says why.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from pcbf_rt.signals import Signal
from pcbf_rt.stepper import _feedback

if TYPE_CHECKING:
    from pcbf_rt.config import Scenario

PREFIX = "pcbf_scenario_"
"""Prefix of the generated scenario symbols."""


class TraceError(ValueError):
    """A scenario input that cannot be written as a CasADi expression (the text says why)."""


class _Traced(Signal):
    """A scenario signal whose value and rate are CasADi expressions of the time symbol."""

    def __init__(self, base: Signal) -> None:
        self.base = base
        self.kind = base.kind

    def value(self, t: Any) -> Any:
        """The base signal's expression."""
        return self.base.expr(t)

    def rate(self, t: Any) -> Any:
        """The derivative of the base signal's expression."""
        return ca.jacobian(self.base.expr(t), t)

    def expr(self, t: Any) -> Any:
        """The base signal's expression."""
        return self.base.expr(t)


def _traced(signals: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, s in signals.items():
        if isinstance(s, Signal):
            out[name] = _Traced(s)
        elif isinstance(s, Mapping):
            out[name] = _traced(s)
        else:
            out[name] = s
    return out


def _column(value: Any, n: int, what: str) -> ca.SX:
    """``value`` (a number, CasADi expression or array of them) as an n x 1 SX column."""
    if isinstance(value, ca.SX):
        col = ca.vec(value)
    elif isinstance(value, (ca.DM, int, float, np.floating, np.integer)):
        col = ca.vec(ca.SX(value))
    else:
        items = np.asarray(value, dtype=object).ravel().tolist()
        col = ca.vertcat(*[ca.SX(v) for v in items]) if items else ca.SX(0, 1)
    if col.numel() == 1 and n > 1:  # a scalar reference for every input (np.broadcast_to)
        col = ca.repmat(col, n, 1)
    if col.numel() != n:
        raise TraceError(f"{what} has {col.numel()} entries, the model {n}")
    return col


def _trace(fn: Any, args: list[ca.SX], n: int, what: str) -> ca.SX:
    try:
        return _column(fn(*args), n, what)
    except TraceError:
        raise
    except Exception as exc:  # the scenario's own code may raise anything
        raise TraceError(f"{what} cannot be written as a CasADi expression "
                         f"({type(exc).__name__}: {exc})") from None


def inputs_function(scenario: Scenario) -> tuple[ca.Function, tuple[str, ...]]:
    """The scenario's inputs as one Function (t, x) -> (u_ref, w, signals) (module doc).

    Returns:
        The Function and the names of the recorded signals, in column order.

    Raises:
        TraceError: Naming the input that cannot be traced and why.
    """
    L = scenario.layout
    traced = dataclasses.replace(scenario, signals=_traced(scenario.signals))
    t, x = ca.SX.sym("t"), ca.SX.sym("x", L.n_x)
    try:
        ref, meas, recorded = traced.reference(), traced.measured(), traced.recorded()
    except Exception as exc:
        raise TraceError(f"the scenario's inputs cannot be traced ({type(exc).__name__}: "
                         f"{exc})") from None
    u_ref = _trace(ref, [t, x] if _feedback(ref) else [t], L.n_u, "the reference input u_ref")
    w = ca.SX(0, 1)
    if meas is not None:
        w = _trace(meas, [t, x] if _feedback(meas) else [t], L.n_w, "the measured inputs w")
    names = tuple(recorded)
    sigs = [_trace(recorded[n], [t], 1, f"the recorded signal {n!r}") for n in names]
    sig = ca.vertcat(*sigs) if sigs else ca.SX(0, 1)
    outs = [u_ref, w, sig]
    allowed = [t, *ca.vertsplit(x)]
    for what, e in zip(("u_ref", "w", "the recorded signals"), outs, strict=True):
        free = [str(s) for s in ca.symvar(e) if not any(ca.is_equal(s, a) for a in allowed)]
        if free:
            raise TraceError(f"{what} depends on symbols other than t and x: {', '.join(free)}")
    fn = ca.Function(f"{PREFIX}fn", [t, x], outs, ["t", "x"], ["u_ref", "w", "signals"])
    _check(scenario, fn, names)
    return fn, names


CHECK_TOL = 1e-9
"""Agreement a trace must show with the Python functions, relative above 1: the same
arithmetic rounds alike to ~1e-16, while a trace that lost a dependence (``float()`` of a
symbol is NaN in CasADi, a branch taken on a symbol) differs by O(1) or is NaN."""


def _values(fn: Any, t: float, x: np.ndarray) -> np.ndarray:
    """A scenario input's Python value at (t, x), flat."""
    return np.asarray(fn(t, x) if _feedback(fn) else fn(t), dtype=np.float64).ravel()


def _check(scenario: Scenario, fn: ca.Function, names: tuple[str, ...]) -> None:
    """Compare the traced Function with the scenario's Python inputs at a few (t, x).

    Raises:
        TraceError: Naming the first input whose trace gives another value.
    """
    ref, meas, recorded = scenario.reference(), scenario.measured(), scenario.recorded()
    x0 = np.asarray(scenario.x0, dtype=np.float64)
    for t in (0.0, scenario.horizon / 3.0, scenario.horizon):
        for x in (x0, x0 + 0.1 * (1.0 + np.abs(x0))):
            try:
                want = {"the reference input u_ref": _values(ref, t, x)}
                if meas is not None:
                    want["the measured inputs w"] = _values(meas, t, x)
                for n in names:
                    want[f"the recorded signal {n!r}"] = _values(recorded[n], t, x)
            except Exception:  # a state the scenario's own checks refuse: not a test point
                continue
            u, w, sig = (np.asarray(v, dtype=np.float64).ravel() for v in fn(t, x))
            have = [u, w][:1 + (meas is not None)] + [sig[i:i + 1] for i in range(len(names))]
            for (label, expected), got in zip(want.items(), have, strict=True):
                expected = np.broadcast_to(expected, got.shape)
                bad = np.isfinite(expected) & ~(np.abs(got - expected)
                                                <= CHECK_TOL * (1.0 + np.abs(expected)))
                if np.any(bad):
                    i = int(np.argmax(bad))
                    raise TraceError(
                        f"{label} cannot be written as a CasADi expression: traced with "
                        f"symbols it gives {got[i]:.6g} at t = {t:g}, x = {x.tolist()} "
                        f"where it gives {expected[i]:.6g} (float() of a CasADi symbol is "
                        f"nan; write the input as arithmetic on its arguments)")


def _c_double(v: float) -> str:
    if v != v:
        return "NAN"
    if v in (float("inf"), float("-inf")):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return float(v).hex()


def scenario_sources(scenario: Scenario, fn: ca.Function, header: list[str], composite: bool,
                     safe_tol: float) -> tuple[str, str]:
    """``scenario.c`` and ``scenario.h`` of the replay program.

    Args:
        scenario: The scenario (its start state and number of steps).
        fn: The inputs Function (:func:`inputs_function`).
        header: The CSV columns.
        composite: Whether the CSV has a composite ``h`` column.
        safe_tol: The filter's safe-set tolerance (the final sample's ``safe``).
    """
    cg = ca.CodeGenerator("scenario.c", {"prefix": PREFIX, "with_header": False})
    cg.add(fn)
    n_sig = fn.size1_out(2)
    sizes = [max(1, int(s)) for s in (fn.sz_arg(), fn.sz_res(), fn.sz_iw(), fn.sz_w())]
    x0 = ", ".join(_c_double(float(v)) for v in scenario.x0)
    body = (f"/* Generated by pcbf_rt: the inputs of scenario {scenario.name!r}. */\n"
            "#define casadi_int long long int\n" + cg.dump() + "\n#include \"scenario.h\"\n\n"
            f"const double pcbf_scenario_x0[] = {{{x0}}};\n\n"
            "/* u_ref, w and the recorded signals at (t, x); work arrays static: no allocation */\n"
            "void pcbf_scenario_inputs(double t, const double *x, double *u_ref, double *w,\n"
            "                          double *sig) {\n"
            f"    static const double *arg[{sizes[0]}];\n"
            f"    static double *res[{sizes[1]}];\n"
            f"    static casadi_int iw[{sizes[2]}];\n"
            f"    static double work[{sizes[3]}];\n"
            "    arg[0] = &t;\n    arg[1] = x;\n"
            "    res[0] = u_ref;\n    res[1] = w;\n    res[2] = sig;\n"
            f"    {PREFIX}fn(arg, res, iw, work, 0);\n}}\n")
    columns = ",".join(header).replace("\\", "\\\\").replace('"', '\\"')
    head = (f"/* Generated by pcbf_rt: the scenario {scenario.name!r} of the replay. */\n"
            "#ifndef PCBF_SCENARIO_H\n#define PCBF_SCENARIO_H\n\n"
            f"#define PCBF_SCENARIO_STEPS {scenario.steps}L\n"
            f"#define PCBF_SCENARIO_NSIGNALS {n_sig}\n"
            f"#define PCBF_SCENARIO_COMPOSITE {int(composite)}\n"
            f"#define PCBF_SCENARIO_SAFE_TOL {_c_double(safe_tol)}\n"
            f"#define PCBF_SCENARIO_HEADER \"{columns}\"\n\n"
            "extern const double pcbf_scenario_x0[];\n"
            "void pcbf_scenario_inputs(double t, const double *x, double *u_ref, double *w,\n"
            "                          double *sig);\n\n#endif\n")
    return body, head
