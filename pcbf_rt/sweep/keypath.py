"""Key paths into a config: ``model.mu``, ``signals.leader.speed``, ``initial.x[1]``.

A key path names one value of a scenario config (the TOML data as read): dotted table keys,
each optionally followed by integer indices into an array. Paths whose first part is ``vars``
name auxiliary values of a sweep (they are not written into the config; expressions read
them). Setting a table key creates the tables on the way; an index must exist already.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from pcbf_rt.errors import ConfigError

_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")
_INDEX = re.compile(r"\[(\d+)\]")
VARS = "vars"
"""The first part of an auxiliary key path (``vars.gap``)."""

Step = str | int


@dataclass(frozen=True, slots=True)
class KeyPath:
    """A parsed key path.

    Attributes:
        text: The path as written.
        steps: Table keys (str) and array indices (int), in order.
    """

    text: str
    steps: tuple[Step, ...]

    @property
    def root(self) -> str:
        """The first table key (``model``, ``initial``, ``vars`` …)."""
        return str(self.steps[0])

    def child(self, step: Step) -> KeyPath:
        """The path one key or index deeper."""
        text = f"{self.text}[{step}]" if isinstance(step, int) else f"{self.text}.{step}"
        return KeyPath(text, (*self.steps, step))

    def under(self, other: KeyPath) -> bool:
        """Whether this path is ``other`` or inside it."""
        return self.steps[:len(other.steps)] == other.steps


def parse(text: str) -> KeyPath:
    """Parse ``a.b[0].c``.

    Raises:
        ConfigError: If the text is not a key path.
    """
    if not isinstance(text, str) or not text:
        raise ConfigError(f"key path {text!r}: expected dotted keys like model.mu or "
                          f"initial.x[0]")
    steps: list[Step] = []
    for part in text.split("."):
        m = _PART.fullmatch(part)
        if m is None:
            raise ConfigError(f"key path {text!r}: {part!r} is not a key (letters, digits, "
                              f"'_', then optional [index]); e.g. model.mu, initial.x[0]")
        steps.append(m.group(1))
        steps.extend(int(i) for i in _INDEX.findall(m.group(2)))
    return KeyPath(text, tuple(steps))


def get(tree: Any, path: KeyPath) -> Any:
    """The value at ``path``.

    Raises:
        KeyError: With the path prefix that is missing, if there is no such value.
    """
    node = tree
    done = KeyPath(path.root, (path.root,))
    for i, step in enumerate(path.steps):
        if i:
            done = done.child(step)
        if isinstance(step, int):
            if not isinstance(node, list) or step >= len(node):
                raise KeyError(done.text)
            node = node[step]
        else:
            if not isinstance(node, dict) or step not in node:
                raise KeyError(done.text)
            node = node[step]
    return node


def assign(tree: dict[str, Any], path: KeyPath, value: Any) -> None:
    """Set ``path`` to ``value``, creating missing tables on the way.

    Raises:
        ConfigError: If a step goes through a value that is not a table (or not an array,
            for an index), or an index is past the end of its array.
    """
    node: Any = tree
    where = ""
    for step, nxt in zip(path.steps, (*path.steps[1:], None), strict=True):
        last = nxt is None
        if isinstance(step, int):
            if not isinstance(node, list):
                raise ConfigError(f"{path.text}: {where} is not an array, so it has no "
                                  f"entry [{step}]")
            if step >= len(node):
                raise ConfigError(f"{path.text}: {where} has {len(node)} entries, so it has "
                                  f"no entry [{step}]")
            if last:
                node[step] = value
            else:
                node = node[step]
            where = f"{where}[{step}]"
            continue
        if not isinstance(node, dict):
            raise ConfigError(f"{path.text}: {where} is not a table, so it has no key "
                              f"{step!r}")
        where = f"{where}.{step}" if where else step
        if last:
            node[step] = value
        else:
            if step not in node:
                if isinstance(nxt, int):
                    raise ConfigError(f"{path.text}: {where} is not in the base config; set "
                                      f"the whole array ({where} = [...])")
                node[step] = {}
            node = node[step]


def remove(tree: dict[str, Any], path: KeyPath) -> None:
    """Delete the table key at ``path`` if present (indices are not removed)."""
    try:
        parent = get(tree, KeyPath(path.text, path.steps[:-1])) if len(path.steps) > 1 else tree
    except KeyError:
        return
    last = path.steps[-1]
    if isinstance(parent, dict) and isinstance(last, str):
        parent.pop(last, None)
