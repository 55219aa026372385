"""Sweep files: which base config, which axes (``[grid]``, ``[random]``), which options.

    base = "acc_sudden_stop.toml"        # relative to this file, or a shipped config's name

    [sweep]                               # optional
    name = "acc_gains"                    # default: the file name without .toml
    trajectories = "failing"              # "failing" | "all" | "none"

    [grid]                                # key path → list of values (the Cartesian product)
    "model.mu" = [0.05, 0.1, 0.2]
    "scenario.dt" = [0.001, 0.01]

    [random]                              # seeded draws, `samples` per grid point
    samples = 20
    seed = 7
    "initial.x[1]" = {dist = "uniform", low = 0.0, high = 2.0}

Reading a sweep file validates its own keys and compiles every value
(:mod:`pcbf_rt.sweep.values`); the cases themselves are validated as configs by
:mod:`pcbf_rt.sweep.cases`. Every error is one line naming the file and the key.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pcbf_rt.config_schema import NAME_PATTERN, TOP_LEVEL
from pcbf_rt.errors import ConfigError
from pcbf_rt.schema import Integer, Key, Table, Text, render
from pcbf_rt.sweep import keypath
from pcbf_rt.sweep.expr import Expression, compile_expression
from pcbf_rt.sweep.keypath import VARS, KeyPath
from pcbf_rt.sweep.values import Node, compile_value, draws

__all__ = ["SweepPlan", "load_sweep", "parse_sweep"]

TRAJECTORIES = ("failing", "all", "none")
"""Which cases' trajectories a sweep writes."""
ROOTS = (*TOP_LEVEL, VARS)
"""Tables a key path may start with."""
RANDOM_OPTIONS = ("samples", "seed", "require")

SWEEP = Table((
    Key("name", Text(pattern=NAME_PATTERN, pattern_doc="name of letters, digits, '_', '.', '-'"),
        "sweep name (default: the file name without .toml)", None),
    Key("description", Text(), "one line describing the sweep", ""),
    Key("trajectories", Text(choices=TRAJECTORIES, what="choice"),
        "whose trajectory.csv to write: failing cases, all, or none", "failing"),
    Key("max_redraws", Integer(ge=0), "start redraws per case before the case is an error",
        1000),
), doc="sweep options")
"""The ``[sweep]`` table (its ``map`` key is checked separately: it holds key paths)."""


@dataclass(frozen=True)
class SweepPlan:
    """A read and checked sweep file.

    Attributes:
        source: The sweep file (as given).
        name: Sweep name.
        description: One line.
        base: The base config file.
        base_raw: The base config's TOML data.
        grid: (key path, values) per grid axis, in file order (the first varies slowest).
        random: (key path, compiled value) per random entry, in file order.
        samples: Random draws per grid point (1 without ``[random]`` entries).
        seed: Seed of the random draws.
        require: Conditions every start must meet (else it is redrawn).
        trajectories: ``failing``, ``all`` or ``none``.
        max_redraws: Redraws of a case's start before it is an error.
        map_axes: The two key paths of the min-h map (fewer when fewer axes vary).
    """

    source: str
    name: str
    description: str
    base: str
    base_raw: dict[str, Any]
    grid: tuple[tuple[KeyPath, tuple[Any, ...]], ...]
    random: tuple[tuple[KeyPath, Node], ...]
    samples: int
    seed: int
    require: tuple[Expression, ...]
    trajectories: str
    max_redraws: int
    map_axes: tuple[str, ...]

    @property
    def grid_points(self) -> int:
        """Number of grid points (1 without a grid)."""
        return math.prod(len(v) for _, v in self.grid)

    @property
    def cases(self) -> int:
        """Number of cases: grid points × samples."""
        return self.grid_points * self.samples

    @property
    def varied(self) -> tuple[str, ...]:
        """Every varied key path, grid first, then random, in file order."""
        return (*(p.text for p, _ in self.grid), *(p.text for p, _ in self.random))

    @property
    def redraws_start(self) -> bool:
        """Whether some random entry draws the start (so a rejected start can be redrawn)."""
        return any(p.root == "initial" and draws(n) for p, n in self.random)

    def grid_values(self, point: int) -> list[tuple[KeyPath, Any]]:
        """The (key path, value) of each axis at grid point ``point`` (mixed radix)."""
        out = []
        for path, values in reversed(self.grid):
            point, j = divmod(point, len(values))
            out.append((path, values[j]))
        return out[::-1]


def _read(path: Path, what: str) -> dict[str, Any]:
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, not a {what}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: invalid TOML: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None


def load_sweep(path: str | Path) -> SweepPlan:
    """Read and check a sweep file (nothing is built or run).

    Raises:
        ConfigError: One line ``<file>: <key>: <what is wrong>``.
    """
    p = Path(path)
    return parse_sweep(_read(p, "sweep file"), str(p), p.parent)


def _base_path(base: Any, folder: Path) -> Path:
    from pcbf_rt.cli import shipped_dir

    if not isinstance(base, str) or not base:
        raise ConfigError(f"base = {render(base)}: expected the base config's file name "
                          f"(relative to the sweep file) or a shipped config's name")
    local = folder / base
    if local.is_file():
        return local
    shipped = shipped_dir() / f"{base.removesuffix('.toml')}.toml"
    if "/" not in base and shipped.is_file():
        return shipped
    names = sorted(f.stem for f in shipped_dir().glob("*.toml"))
    raise ConfigError(f"base = {render(base)}: no such file next to the sweep file "
                      f"({local}) and no shipped config of that name; shipped: "
                      f"{', '.join(names)}")


def _path(key: str, table: str) -> KeyPath:
    where = f"[{table}] {key!r}"
    if "." not in key:
        raise ConfigError(f"{where}: not a key path; write key paths quoted, e.g. "
                          f"\"model.mu\" = …, \"initial.x[0]\" = …")
    try:
        path = keypath.parse(key)
    except ConfigError as exc:
        raise ConfigError(f"[{table}] {exc}") from None
    if path.root not in ROOTS:
        close = difflib.get_close_matches(path.root, ROOTS, n=1)
        hint = f"did you mean '{close[0]}'? " if close else ""
        raise ConfigError(f"{where}: unknown table {path.root!r}; {hint}allowed: "
                          f"{', '.join(ROOTS)}")
    return path


def parse_sweep(raw: dict[str, Any], source: str = "<sweep>", folder: Path | None = None
                ) -> SweepPlan:
    """Check sweep data (as read from TOML) and compile its values.

    Args:
        raw: The TOML data.
        source: Name of the file, the prefix of every error.
        folder: Folder the base config's path is relative to (default: the current one).

    Raises:
        ConfigError: ``<source>: <key>: <what is wrong>``.
    """
    try:
        return _parse(raw, source, folder or Path.cwd())
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def _parse(raw: dict[str, Any], source: str, folder: Path) -> SweepPlan:
    allowed = ("base", "sweep", "grid", "random")
    for key in raw:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f"did you mean '{close[0]}'? " if close else ""
            raise ConfigError(f"{key}: unknown key in the sweep file; {hint}allowed keys: "
                              f"{', '.join(allowed)}")
    if "base" not in raw:
        raise ConfigError("base: missing required key; expected the base config, e.g. "
                          "base = \"acc_sudden_stop.toml\"")
    base = _base_path(raw["base"], folder)
    base_raw = _read(base, "base config")
    options_raw = raw.get("sweep", {})
    if not isinstance(options_raw, dict):
        raise ConfigError(f"sweep = {render(options_raw)}: expected a table")
    map_raw = options_raw.get("map")
    options = SWEEP.validate({k: v for k, v in options_raw.items() if k != "map"}, "sweep")
    grid = _grid(raw.get("grid", {}))
    random, samples, seed, require = _random(raw.get("random", {}))
    if not grid and not random:
        raise ConfigError("grid, random: the sweep varies nothing; give a [grid] of key path "
                          "→ values and/or [random] draws")
    paths = [p.text for p, _ in grid] + [p.text for p, _ in random]
    for text in paths:
        if paths.count(text) > 1:
            raise ConfigError(f"{text!r}: given in both [grid] and [random]")
    plan = SweepPlan(
        source=source, name=options["name"] or Path(source).stem.replace(" ", "_"),
        description=options["description"], base=str(base), base_raw=base_raw, grid=grid,
        random=random, samples=samples, seed=seed, require=require,
        trajectories=options["trajectories"], max_redraws=options["max_redraws"],
        map_axes=_map_axes(map_raw, grid, random))
    if not re.fullmatch(NAME_PATTERN, plan.name):
        raise ConfigError(f"sweep.name: missing, and the file name {Path(source).stem!r} is "
                          f"not a valid name; give one of letters, digits, '_', '.', '-'")
    return plan


def _grid(raw: Any) -> tuple[tuple[KeyPath, tuple[Any, ...]], ...]:
    if not isinstance(raw, dict):
        raise ConfigError(f"grid = {render(raw)}: expected a table of key path → values")
    out = []
    for key, values in raw.items():
        path = _path(key, "grid")
        if not isinstance(values, list) or not values:
            raise ConfigError(f"[grid] {key!r} = {render(values)}: expected a non-empty array "
                              f"of values")
        out.append((path, tuple(values)))
    return tuple(out)


def _random(raw: Any) -> tuple[tuple[tuple[KeyPath, Node], ...], int, int,
                                tuple[Expression, ...]]:
    if not isinstance(raw, dict):
        raise ConfigError(f"random = {render(raw)}: expected a table")
    entries = [(k, v) for k, v in raw.items() if k not in RANDOM_OPTIONS]
    if not entries:
        for key in RANDOM_OPTIONS:
            if key in raw:
                raise ConfigError(f"[random] {key}: given, but [random] has no entries")
        return (), 1, 0, ()
    if "samples" not in raw:
        raise ConfigError("[random] samples: missing required key; expected an integer ≥ 1 "
                          "(draws per grid point)")
    samples = Integer(ge=1).validate(raw["samples"], "[random] samples")
    seed = Integer(ge=0).validate(raw.get("seed", 0), "[random] seed")
    req = raw.get("require", [])
    if not isinstance(req, list):
        raise ConfigError(f"[random] require = {render(req)}: expected an array of "
                          f"expressions")
    require = tuple(compile_expression(r, f"[random] require[{i}]") for i, r in enumerate(req))
    out = []
    for key, value in entries:
        path = _path(key, "random")
        out.append((path, compile_value(value, f"[random] {key!r}")))
    return tuple(out), samples, seed, require


def _map_axes(raw: Any, grid: Sequence[tuple[KeyPath, Any]],
              random: Sequence[tuple[KeyPath, Node]]) -> tuple[str, ...]:
    varied = [p.text for p, _ in grid] + [p.text for p, _ in random]
    if raw is None:
        return tuple(varied[:2])
    if not (isinstance(raw, list) and 1 <= len(raw) <= 2 and all(isinstance(k, str)
                                                                  for k in raw)):
        raise ConfigError(f"sweep.map = {render(raw)}: expected one or two varied key paths")
    for key in raw:
        if key not in varied:
            raise ConfigError(f"sweep.map = {render(raw)}: {key!r} is not a varied key; "
                              f"varied: {', '.join(varied)}")
    return tuple(raw)
