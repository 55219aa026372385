"""Arithmetic expressions of a sweep file (``{expr = "..."}``), evaluated without ``eval``.

An expression is written in Python's expression syntax but only this subset is accepted
(checked when the sweep file is read): numbers, ``True``/``False``; the names ``pi``, ``e``,
``inf`` and ``i`` (the element index inside a ``repeat``); key paths into the case's config
or its auxiliary values (``initial.k[1]``, ``signals.leader.speed``, ``vars.gap``; an index
may itself be an expression, ``signals.leader.times[i - 1]``); ``+ - * / // % **``; unary
``-``/``+``/``not``; comparisons; ``and``/``or``; ``a if c else b``; and calls of
:data:`FUNCTIONS` (``sqrt``, ``min`` …) and of the draws ``uniform(low, high)`` and
``log_uniform(low, high)``, which draw from the entry's random stream.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pcbf_rt.errors import ConfigError
from pcbf_rt.sweep.keypath import KeyPath

ROOTS = ("scenario", "initial", "model", "filter", "signals", "limits", "vars")
"""Names an expression's key paths may start with."""
CONSTANTS: dict[str, float] = {"pi": math.pi, "e": math.e, "inf": math.inf}

FUNCTIONS: dict[str, Callable[..., Any]] = {
    "min": min, "max": max, "abs": abs, "round": round, "len": len, "sum": sum,
    "sqrt": math.sqrt, "exp": math.exp, "log": math.log, "log10": math.log10,
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "floor": math.floor, "ceil": math.ceil,
}
"""Pure functions an expression may call."""
DRAWS = ("uniform", "log_uniform")
"""Random draws an expression may call (they use the entry's random stream)."""

_BIN: dict[type[ast.operator], Callable[[Any, Any], Any]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.Div: operator.truediv, ast.FloorDiv: operator.floordiv, ast.Mod: operator.mod,
    ast.Pow: operator.pow,
}
_UNARY: dict[type[ast.unaryop], Callable[[Any], Any]] = {
    ast.USub: operator.neg, ast.UAdd: operator.pos, ast.Not: operator.not_,
}
_CMP: dict[type[ast.cmpop], Callable[[Any, Any], Any]] = {
    ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge,
    ast.Eq: operator.eq, ast.NotEq: operator.ne,
}


class ExprError(Exception):
    """An expression failed while being evaluated (message without the entry's name)."""


@dataclass(frozen=True)
class Context:
    """What an expression sees.

    Attributes:
        lookup: Key path → value (raises ``KeyError`` with the missing prefix).
        rng: The entry's random stream (for ``uniform`` and ``log_uniform``).
        index: The element index ``i`` inside a ``repeat`` (None outside one).
    """

    lookup: Callable[[KeyPath], Any]
    rng: np.random.Generator
    index: int | None = None


def uniform(rng: np.random.Generator, low: float, high: float) -> float:
    """A uniform draw on [low, high)."""
    if not (math.isfinite(low) and math.isfinite(high) and low <= high):
        raise ExprError(f"uniform({low!r}, {high!r}): needs finite low ≤ high")
    return float(rng.uniform(low, high))


def log_uniform(rng: np.random.Generator, low: float, high: float) -> float:
    """A draw whose logarithm is uniform on [log low, log high)."""
    if not (math.isfinite(low) and math.isfinite(high) and 0 < low <= high):
        raise ExprError(f"log_uniform({low!r}, {high!r}): needs finite 0 < low ≤ high")
    return float(math.exp(rng.uniform(math.log(low), math.log(high))))


@dataclass(frozen=True)
class Expression:
    """A checked expression.

    Attributes:
        text: The source text.
        tree: Its syntax tree (only accepted node kinds).
        draws: Whether it calls a random draw.
    """

    text: str
    tree: ast.expr
    draws: bool

    def evaluate(self, ctx: Context) -> Any:
        """The value of the expression.

        Raises:
            ExprError: A missing key, a bad operand or a math domain error.
        """
        try:
            return _eval(self.tree, ctx)
        except ExprError:
            raise
        except (ArithmeticError, ValueError, TypeError) as exc:
            raise ExprError(f"{type(exc).__name__}: {exc}") from None


def compile_expression(text: Any, where: str) -> Expression:
    """Parse and check an expression.

    Raises:
        ConfigError: One line naming ``where`` for a syntax error or a construct outside
            the accepted subset.
    """
    if not isinstance(text, str):
        raise ConfigError(f"{where}: expr must be a string, got {text!r}")
    try:
        tree = ast.parse(text, mode="eval").body
    except SyntaxError as exc:
        raise ConfigError(f"{where}: expr {text!r}: invalid syntax: {exc.msg}") from None
    draws = _check(tree, text, where)
    return Expression(text, tree, draws)


def _check(node: ast.AST, text: str, where: str) -> bool:
    """Reject node kinds outside the subset; return whether a draw is called."""
    def bad(what: str) -> ConfigError:
        return ConfigError(f"{where}: expr {text!r}: {what} is not allowed; allowed: numbers, "
                           f"key paths, arithmetic, comparisons, 'if/else', and calls of "
                           f"{', '.join([*FUNCTIONS, *DRAWS])}")

    draws = False
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.keywords:
            raise bad("this call")
        if node.func.id not in FUNCTIONS and node.func.id not in DRAWS:
            raise bad(f"the function {node.func.id!r}")
        draws = node.func.id in DRAWS
        return any([_check(a, text, where) for a in node.args]) or draws
    if isinstance(node, (ast.Attribute, ast.Subscript)):
        base: ast.expr = node
        subs: list[ast.expr] = []
        while isinstance(base, (ast.Attribute, ast.Subscript)):
            if isinstance(base, ast.Subscript):
                subs.append(base.slice)
            base = base.value
        if not (isinstance(base, ast.Name) and base.id in ROOTS):
            raise bad("a key path not starting with " + "/".join(ROOTS))
        return any([_check(s, text, where) for s in subs])
    if isinstance(node, ast.Name):
        if node.id not in CONSTANTS and node.id != "i":
            raise bad(f"the name {node.id!r} (a key path starts with {'/'.join(ROOTS)})")
        return False
    if isinstance(node, ast.Constant):
        if isinstance(node.value, (bool, int, float)):
            return False
        raise bad(f"the constant {node.value!r}")
    allowed = (ast.BinOp, ast.UnaryOp, ast.Compare, ast.BoolOp, ast.IfExp)
    if not isinstance(node, allowed):
        raise bad(type(node).__name__)
    if isinstance(node, ast.BinOp) and type(node.op) not in _BIN:
        raise bad(f"the operator {type(node.op).__name__}")
    if isinstance(node, ast.UnaryOp) and type(node.op) not in _UNARY:
        raise bad(f"the operator {type(node.op).__name__}")
    if isinstance(node, ast.Compare) and any(type(op) not in _CMP for op in node.ops):
        raise bad("this comparison")
    for child in ast.iter_child_nodes(node):
        if isinstance(child, (ast.operator, ast.unaryop, ast.cmpop, ast.boolop)):
            continue
        draws = _check(child, text, where) or draws
    return draws


def _path(top: ast.expr, ctx: Context) -> KeyPath:
    steps: list[str | int] = []
    node: ast.expr = top
    while isinstance(node, (ast.Attribute, ast.Subscript)):
        if isinstance(node, ast.Attribute):
            steps.append(node.attr)
        else:
            idx = _eval(node.slice, ctx)
            if isinstance(idx, bool) or not isinstance(idx, int) or idx < 0:
                raise ExprError(f"index {idx!r} is not an integer ≥ 0")
            steps.append(idx)
        node = node.value
    assert isinstance(node, ast.Name)  # checked by _check
    steps.append(node.id)
    steps.reverse()
    text = steps[0]
    for s in steps[1:]:
        text = f"{text}[{s}]" if isinstance(s, int) else f"{text}.{s}"
    return KeyPath(str(text), tuple(steps))


def _eval(node: ast.expr, ctx: Context) -> Any:
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name):
        if node.id == "i":
            if ctx.index is None:
                raise ExprError("'i' is only defined inside a repeat")
            return ctx.index
        if node.id in ROOTS:
            return _lookup(KeyPath(node.id, (node.id,)), ctx)
        return CONSTANTS[node.id]
    if isinstance(node, (ast.Attribute, ast.Subscript)):
        return _lookup(_path(node, ctx), ctx)
    if isinstance(node, ast.BinOp):
        return _BIN[type(node.op)](_eval(node.left, ctx), _eval(node.right, ctx))
    if isinstance(node, ast.UnaryOp):
        return _UNARY[type(node.op)](_eval(node.operand, ctx))
    if isinstance(node, ast.Compare):
        left = _eval(node.left, ctx)
        for op, right_node in zip(node.ops, node.comparators, strict=True):
            right = _eval(right_node, ctx)
            if not _CMP[type(op)](left, right):
                return False
            left = right
        return True
    if isinstance(node, ast.BoolOp):  # Python's: the deciding operand, later ones not evaluated
        value: Any = None
        for operand in node.values:
            value = _eval(operand, ctx)
            if bool(value) is not isinstance(node.op, ast.And):
                return value
        return value
    if isinstance(node, ast.IfExp):
        return _eval(node.body, ctx) if _eval(node.test, ctx) else _eval(node.orelse, ctx)
    if isinstance(node, ast.Call):
        assert isinstance(node.func, ast.Name)
        args = [_eval(a, ctx) for a in node.args]
        name = node.func.id
        if name == "uniform":
            return uniform(ctx.rng, *_two(name, args))
        if name == "log_uniform":
            return log_uniform(ctx.rng, *_two(name, args))
        return FUNCTIONS[name](*args)
    raise ExprError(f"cannot evaluate {type(node).__name__}")  # pragma: no cover - checked


def _two(name: str, args: list[Any]) -> tuple[float, float]:
    if len(args) != 2:
        raise ExprError(f"{name}() takes (low, high), got {len(args)} arguments")
    return float(args[0]), float(args[1])


def _lookup(path: KeyPath, ctx: Context) -> Any:
    try:
        return ctx.lookup(path)
    except KeyError as exc:
        raise ExprError(f"{exc.args[0]} is not set (neither in the base config nor drawn "
                        f"before this entry)") from None
