"""A small declarative schema for TOML data: typed keys, defaults, docs and one-line errors.

The scenario schema itself is declared in :mod:`pcbf_rt.config` (the one place it lives);
this module only provides the building blocks. Every check raises
:class:`~pcbf_rt.errors.ConfigError` with one line naming the key path, the bad value and
what is allowed, e.g. ``scenario.dt = -0.01: must be > 0``. Unknown keys are reported with the
closest allowed key (typo detection).
"""

from __future__ import annotations

import difflib
import itertools
import json
import math
import re
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from pcbf_rt.errors import ConfigError

REQUIRED: Any = object()
"""Marker for a key without a default."""

TableCheck = Callable[[dict[str, Any]], "tuple[str, str] | None"]
"""A cross-key check: returns (key, reason) when the validated table is inconsistent."""


def render(value: Any, limit: int = 70) -> str:
    """Render a TOML value compactly for an error message (strings quoted, lists bracketed)."""
    try:
        text = json.dumps(value, ensure_ascii=False, allow_nan=True, default=str)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= limit else text[:limit - 1] + "…"


def _type_name(value: Any) -> str:
    names = {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
             dict: "table"}
    return names.get(type(value), type(value).__name__)


def fail(path: str, value: Any, reason: str) -> ConfigError:
    """Build the one-line error ``path = value: reason``."""
    return ConfigError(f"{path} = {render(value)}: {reason}")


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


class Spec(ABC):
    """A value type of the schema."""

    @abstractmethod
    def describe(self) -> str:
        """Short description of the allowed values (used in errors and docs)."""

    @abstractmethod
    def validate(self, value: Any, path: str) -> Any:
        """Check ``value`` found at ``path`` and return it normalised.

        Raises:
            ConfigError: If the value is not allowed.
        """


@dataclass(frozen=True)
class Number(Spec):
    """A finite real number (TOML integer or float) with optional bounds."""

    gt: float | None = None
    ge: float | None = None
    le: float | None = None

    def describe(self) -> str:
        """E.g. ``number > 0``."""
        parts = ["number"]
        if self.gt is not None:
            parts.append(f"> {self.gt:g}")
        if self.ge is not None:
            parts.append(f"≥ {self.ge:g}")
        if self.le is not None:
            parts.append(f"≤ {self.le:g}")
        return " ".join(parts[:2]) + ("".join(f", {p}" for p in parts[2:]))

    def validate(self, value: Any, path: str) -> float:
        """Return the value as a float."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise fail(path, value, f"expected a {self.describe()}, got {_type_name(value)}")
        x = float(value)
        if not math.isfinite(x):
            raise fail(path, value, f"must be finite; allowed: {self.describe()}")
        if self.gt is not None and not x > self.gt:
            raise fail(path, value, f"must be > {self.gt:g}")
        if self.ge is not None and not x >= self.ge:
            raise fail(path, value, f"must be ≥ {self.ge:g}")
        if self.le is not None and not x <= self.le:
            raise fail(path, value, f"must be ≤ {self.le:g}")
        return x


@dataclass(frozen=True)
class Integer(Spec):
    """A TOML integer with an optional lower bound."""

    ge: int | None = None

    def describe(self) -> str:
        """E.g. ``integer ≥ 0``."""
        return "integer" + (f" ≥ {self.ge}" if self.ge is not None else "")

    def validate(self, value: Any, path: str) -> int:
        """Return the integer."""
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail(path, value, f"expected an {self.describe()}, got {_type_name(value)}")
        if self.ge is not None and value < self.ge:
            raise fail(path, value, f"must be ≥ {self.ge}")
        return value


@dataclass(frozen=True)
class Boolean(Spec):
    """``true`` or ``false``."""

    def describe(self) -> str:
        """Return ``boolean``."""
        return "boolean"

    def validate(self, value: Any, path: str) -> bool:
        """Return the boolean."""
        if not isinstance(value, bool):
            raise fail(path, value, f"expected a boolean (true or false), got {_type_name(value)}")
        return value


@dataclass(frozen=True)
class Text(Spec):
    """A string, optionally one of ``choices`` or matching ``pattern``.

    Attributes:
        choices: Allowed values (exact).
        pattern: Regular expression the whole string must match.
        pattern_doc: Human description of ``pattern``.
        what: Noun used in the "unknown …" message (e.g. ``model``).
    """

    choices: tuple[str, ...] = ()
    pattern: str = ""
    pattern_doc: str = ""
    what: str = "value"

    def describe(self) -> str:
        """E.g. ``one of "a", "b"``."""
        if self.choices:
            return "one of " + ", ".join(f'"{c}"' for c in self.choices)
        return f"string ({self.pattern_doc})" if self.pattern_doc else "string"

    def validate(self, value: Any, path: str) -> str:
        """Return the string."""
        if not isinstance(value, str):
            raise fail(path, value, f"expected a {self.describe()}, got {_type_name(value)}")
        if self.choices and value not in self.choices:
            close = difflib.get_close_matches(value, self.choices, n=1)
            hint = f"did you mean \"{close[0]}\"? " if close else ""
            raise fail(path, value, f"unknown {self.what}; {hint}allowed: "
                                    f"{', '.join(self.choices)}")
        if self.pattern and not re.fullmatch(self.pattern, value):
            raise fail(path, value, f"must be a {self.pattern_doc}")
        return value


@dataclass(frozen=True)
class Numbers(Spec):
    """An array of finite numbers.

    Attributes:
        length: Exact length required (None: any length ≥ ``min_length``).
        min_length: Smallest length allowed.
        increasing: Whether entries must increase strictly.
        each: Bounds every entry must satisfy.
        names: Names of the entries (documentation, e.g. ``("p", "v")``).
    """

    length: int | None = None
    min_length: int = 1
    increasing: bool = False
    each: Number = field(default_factory=Number)
    names: tuple[str, ...] = ()

    def describe(self) -> str:
        """E.g. ``array of 2 numbers (p, v)``."""
        size = f"{self.length}" if self.length is not None else f"≥ {self.min_length}"
        text = f"array of {size} numbers"
        if self.names:
            text += f" ({', '.join(self.names)})"
        if self.increasing:
            text += ", strictly increasing"
        return text

    def validate(self, value: Any, path: str) -> tuple[float, ...]:
        """Return the numbers as a tuple of floats."""
        if not isinstance(value, list):
            raise fail(path, value, f"expected an {self.describe()}, got {_type_name(value)}")
        count = f"{len(value)} {'entry' if len(value) == 1 else 'entries'}"
        if self.length is not None and len(value) != self.length:
            raise fail(path, value, f"has {count}; the model needs {self.describe()}")
        if len(value) < self.min_length:
            raise fail(path, value, f"has {count}; allowed: {self.describe()}")
        out = tuple(self.each.validate(v, f"{path}[{i}]") for i, v in enumerate(value))
        if self.increasing and any(b <= a for a, b in itertools.pairwise(out)):
            raise fail(path, value, "must increase strictly")
        return out


@dataclass(frozen=True)
class Matrix(Spec):
    """A rows × cols array of arrays of finite numbers."""

    rows: int
    cols: int

    def describe(self) -> str:
        """E.g. ``2×2 matrix (array of 2 arrays of 2 numbers)``."""
        return (f"{self.rows}×{self.cols} matrix (array of {self.rows} arrays of {self.cols} "
                f"numbers)")

    def validate(self, value: Any, path: str) -> tuple[tuple[float, ...], ...]:
        """Return the matrix as nested tuples."""
        if not (isinstance(value, list) and len(value) == self.rows
                and all(isinstance(r, list) and len(r) == self.cols for r in value)):
            raise fail(path, value, f"expected a {self.describe()}")
        row = Numbers(length=self.cols)
        return tuple(row.validate(r, f"{path}[{i}]") for i, r in enumerate(value))


@dataclass(frozen=True)
class Key:
    """One key of a table.

    Attributes:
        name: The key.
        spec: Its value type.
        doc: One-line documentation (units in brackets).
        default: Default value, or :data:`REQUIRED`.
    """

    name: str
    spec: Spec
    doc: str
    default: Any = REQUIRED

    @property
    def required(self) -> bool:
        """Whether the key has no default."""
        return self.default is REQUIRED


@dataclass(frozen=True)
class Table(Spec):
    """A TOML table with a fixed set of keys.

    Attributes:
        keys: The allowed keys, in documentation order.
        doc: What the table is for.
        checks: Cross-key checks run after every key validated.
    """

    keys: tuple[Key, ...]
    doc: str = ""
    checks: tuple[TableCheck, ...] = ()

    def describe(self) -> str:
        """Return ``table``."""
        return "table"

    def key(self, name: str) -> Key:
        """The key called ``name``."""
        return next(k for k in self.keys if k.name == name)

    def validate(self, value: Any, path: str) -> dict[str, Any]:
        """Check unknown keys first (typos), then missing, then each value; fill defaults."""
        where = path or "the file"
        if not isinstance(value, Mapping):
            raise fail(path, value, f"expected a table, got {_type_name(value)}")
        names = [k.name for k in self.keys]
        for name in value:
            if name not in names:
                close = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
                hint = f"did you mean '{close[0]}'? " if close else ""
                raise ConfigError(f"{_join(path, name)}: unknown key in {where}; {hint}allowed "
                                  f"keys: {', '.join(names) or '(none)'}")
        out: dict[str, Any] = {}
        for k in self.keys:
            sub = _join(path, k.name)
            if k.name not in value:
                if k.required and not isinstance(k.spec, Table):
                    raise ConfigError(f"{sub}: missing required key; expected {k.spec.describe()}"
                                      f" — {k.doc}")
                if isinstance(k.spec, Table):
                    out[k.name] = k.spec.validate({}, sub)
                elif isinstance(k.spec, Tagged) and k.default is not None:
                    out[k.name] = k.spec.validate(k.default, sub)
                else:
                    out[k.name] = k.default
                continue
            out[k.name] = k.spec.validate(value[k.name], sub)
        for check in self.checks:
            problem = check(out)
            if problem is not None:
                key, reason = problem
                raise fail(_join(path, key), value.get(key, out.get(key)), reason)
        return out

    def reference(self, path: str = "") -> list[tuple[str, str, str, str]]:
        """Rows (key path, type, default, doc) documenting this table and its sub-tables."""
        rows: list[tuple[str, str, str, str]] = []
        for k in self.keys:
            sub = _join(path, k.name)
            if isinstance(k.spec, Table):
                rows.append((sub, "table", "", k.doc))
                rows.extend(k.spec.reference(sub))
                continue
            default = "required" if k.required else ("" if k.default is None
                                                     else render(k.default))
            rows.append((sub, k.spec.describe(), default, k.doc))
        return rows


@dataclass(frozen=True)
class Tagged(Spec):
    """A table whose allowed keys depend on its ``kind`` key (e.g. signal kinds).

    Attributes:
        variants: Kind name → table of the remaining keys.
        what: Noun for the "unknown …" message (e.g. ``leader signal kind``).
    """

    variants: Mapping[str, Table]
    what: str = "kind"

    def describe(self) -> str:
        """E.g. ``table with kind = one of …``."""
        return "table with kind = " + " | ".join(f'"{k}"' for k in self.variants)

    def validate(self, value: Any, path: str) -> dict[str, Any]:
        """Validate ``kind`` then the variant's keys; the result keeps ``kind``."""
        if not isinstance(value, Mapping):
            raise fail(path, value, f"expected a {self.describe()}, got {_type_name(value)}")
        kind_path = _join(path, "kind")
        if "kind" not in value:
            raise ConfigError(f"{kind_path}: missing required key; expected one of "
                              f"{', '.join(self.variants)}")
        kind = Text(choices=tuple(self.variants), what=self.what).validate(value["kind"],
                                                                          kind_path)
        variant = self.variants[kind]
        with_kind = Table((Key("kind", Text(choices=(kind,), what=self.what), "kind"),
                           *variant.keys), variant.doc, variant.checks)
        return with_kind.validate(value, path)
