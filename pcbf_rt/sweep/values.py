"""The values a sweep assigns to a key path: literals, draws, expressions, repeats.

A value in ``[random]`` (and, nested, inside another value) is one of

* a literal (number, string, boolean) — used as it is;
* ``{dist = "uniform", low = a, high = b}`` — a uniform draw on [a, b);
* ``{dist = "log_uniform", low = a, high = b}`` — log-uniform on [a, b), 0 < a ≤ b;
* ``{dist = "choice", values = [v₁, …], weights = [w₁, …]}`` — one of the values (each itself
  a value, e.g. a whole signal table with draws inside), with optional weights (default equal);
* ``{expr = "…"}`` — an expression (:mod:`pcbf_rt.sweep.expr`) of values set before it;
* ``{repeat = n, each = v}`` — an array of n values (n itself a value: a literal, a choice or
  an expression); inside ``each``, expressions see the element index as ``i``;
* any other table or array — built in place key by key (element by element), so a later
  key's expression can read an earlier one (``signals.leader.speed`` inside the leader).

Values are compiled when the sweep file is read (:func:`compile_value`, one-line errors) and
drawn per case (:func:`place`).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pcbf_rt.errors import ConfigError
from pcbf_rt.sweep import keypath
from pcbf_rt.sweep.expr import Context, Expression, compile_expression, log_uniform, uniform
from pcbf_rt.sweep.keypath import KeyPath

DISTRIBUTIONS = ("uniform", "log_uniform", "choice")
"""The ``dist`` names."""
MARKERS = ("dist", "expr", "repeat")
"""Keys that make a table a value description rather than a literal table."""


class Pending:
    """Marks an array element or table not drawn yet (reading it is an error)."""


PENDING = Pending()


@dataclass(frozen=True)
class Literal:
    """A value used as it is."""

    value: Any


@dataclass(frozen=True)
class Uniform:
    """A uniform (or log-uniform) draw on [low, high)."""

    low: float
    high: float
    log: bool = False


@dataclass(frozen=True)
class Choice:
    """One of ``options`` with probabilities ``weights`` (normalised)."""

    options: tuple[Node, ...]
    weights: tuple[float, ...]


@dataclass(frozen=True)
class Derived:
    """An expression of values set before."""

    expression: Expression


@dataclass(frozen=True)
class Repeat:
    """An array of ``length`` values ``each`` (``i`` = the element index)."""

    length: Node
    each: Node


@dataclass(frozen=True)
class TableOf:
    """A table built key by key."""

    items: tuple[tuple[str, Node], ...]


@dataclass(frozen=True)
class ArrayOf:
    """An array built element by element."""

    items: tuple[Node, ...]


Node = Literal | Uniform | Choice | Derived | Repeat | TableOf | ArrayOf


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value):
        raise ConfigError(f"{where} = {value!r}: expected a finite number")
    return float(value)


def _only(table: dict[str, Any], allowed: tuple[str, ...], where: str) -> None:
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{where}.{key}: unknown key; allowed keys: {', '.join(allowed)}")
    for key in allowed:
        if key not in table and key != "weights":
            raise ConfigError(f"{where}.{key}: missing required key")


def compile_value(raw: Any, where: str) -> Node:
    """Compile a value description (module doc).

    Args:
        raw: The TOML value.
        where: Its location, for errors (e.g. ``[random] "model.mu"``).

    Raises:
        ConfigError: One line naming ``where``: an unknown ``dist``, a bad bound, weights
            that do not match, an invalid expression.
    """
    if isinstance(raw, list):
        return ArrayOf(tuple(compile_value(v, f"{where}[{i}]") for i, v in enumerate(raw)))
    if not isinstance(raw, dict):
        return Literal(raw)
    marks = [m for m in MARKERS if m in raw]
    if len(marks) > 1:
        raise ConfigError(f"{where}: a value has one of {', '.join(MARKERS)}, not "
                          f"{' and '.join(marks)}")
    if not marks:
        return TableOf(tuple((k, compile_value(v, f"{where}.{k}")) for k, v in raw.items()))
    mark = marks[0]
    if mark == "expr":
        _only(raw, ("expr",), where)
        return Derived(compile_expression(raw["expr"], where))
    if mark == "repeat":
        _only(raw, ("repeat", "each"), where)
        return Repeat(compile_value(raw["repeat"], f"{where}.repeat"),
                      compile_value(raw["each"], f"{where}.each"))
    dist = raw["dist"]
    if dist not in DISTRIBUTIONS:
        raise ConfigError(f"{where}.dist = {dist!r}: unknown distribution; allowed: "
                          f"{', '.join(DISTRIBUTIONS)}")
    if dist == "choice":
        _only(raw, ("dist", "values", "weights"), where)
        values = raw["values"]
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{where}.values: expected a non-empty array of values")
        weights = raw.get("weights", [1.0] * len(values))
        if not isinstance(weights, list) or len(weights) != len(values):
            raise ConfigError(f"{where}.weights: expected an array of {len(values)} numbers "
                              f"(one per value)")
        w = [_number(x, f"{where}.weights[{i}]") for i, x in enumerate(weights)]
        if any(x < 0 for x in w) or sum(w) <= 0:
            raise ConfigError(f"{where}.weights = {weights}: must be ≥ 0 with a positive sum")
        total = sum(w)
        return Choice(tuple(compile_value(v, f"{where}.values[{i}]")
                            for i, v in enumerate(values)), tuple(x / total for x in w))
    _only(raw, ("dist", "low", "high"), where)
    low, high = _number(raw["low"], f"{where}.low"), _number(raw["high"], f"{where}.high")
    if not low <= high:
        raise ConfigError(f"{where}: low = {low:g} > high = {high:g}")
    if dist == "log_uniform" and not low > 0:
        raise ConfigError(f"{where}.low = {low:g}: log_uniform needs 0 < low ≤ high")
    return Uniform(low, high, log=dist == "log_uniform")


def draws(node: Node) -> bool:
    """Whether a value draws random numbers (so a redraw can change it)."""
    if isinstance(node, (Uniform, Choice)):
        return True
    if isinstance(node, Derived):
        return node.expression.draws
    if isinstance(node, Repeat):
        return draws(node.length) or draws(node.each)
    if isinstance(node, TableOf):
        return any(draws(n) for _, n in node.items)
    if isinstance(node, ArrayOf):
        return any(draws(n) for n in node.items)
    return False


class Drawer:
    """Places values into one case's config tree (``vars`` is a table of that tree)."""

    def __init__(self, tree: dict[str, Any]) -> None:
        self.tree = tree

    def lookup(self, path: KeyPath) -> Any:
        """The value at ``path``; KeyError if missing or not drawn yet."""
        value = keypath.get(self.tree, path)
        if value is PENDING or (isinstance(value, list) and any(v is PENDING for v in value)):
            raise KeyError(path.text)
        return value

    def place(self, node: Node, path: KeyPath, rng: np.random.Generator,
              index: int | None = None) -> None:
        """Draw ``node`` and set it at ``path``.

        Raises:
            ConfigError: A key path that cannot be set (message names the path).
            ExprError: An expression that cannot be evaluated.
        """
        if isinstance(node, Literal):
            keypath.assign(self.tree, path, copy.deepcopy(node.value))
        elif isinstance(node, Uniform):
            draw = log_uniform if node.log else uniform
            keypath.assign(self.tree, path, draw(rng, node.low, node.high))
        elif isinstance(node, Choice):
            pick = int(rng.choice(len(node.options), p=node.weights))
            self.place(node.options[pick], path, rng, index)
        elif isinstance(node, Derived):
            ctx = Context(self.lookup, rng, index)
            keypath.assign(self.tree, path, node.expression.evaluate(ctx))
        elif isinstance(node, TableOf):
            keypath.assign(self.tree, path, {})
            for key, child in node.items:
                self.place(child, path.child(key), rng, index)
        elif isinstance(node, ArrayOf):
            keypath.assign(self.tree, path, [PENDING] * len(node.items))
            for j, child in enumerate(node.items):
                self.place(child, path.child(j), rng, index)
        else:
            self._repeat(node, path, rng, index)

    def _repeat(self, node: Repeat, path: KeyPath, rng: np.random.Generator,
                index: int | None = None) -> None:
        """A repeat: its length (which sees an enclosing repeat's ``i``), then each element."""
        keypath.assign(self.tree, path, PENDING)
        self.place(node.length, path, rng, index)
        n = keypath.get(self.tree, path)
        if isinstance(n, float) and n.is_integer():
            n = int(n)
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ConfigError(f"{path.text}: repeat = {n!r}: expected an integer ≥ 0")
        keypath.assign(self.tree, path, [PENDING] * n)
        for j in range(n):
            self.place(node.each, path.child(j), rng, j)
