"""The cases of a sweep: drawn, keyed by a hash of their config, and validated as configs.

Case ``index`` is grid point ``index // samples`` with random sample ``index % samples``.
Its config is the base config with the grid point's values set, then every ``[random]`` entry
placed in file order. Two seeded streams draw the random values: the *main* stream
``(seed, sample, 0)`` for every entry outside ``initial``, and the *start* stream
``(seed, sample, 1)`` for the entries under ``initial.`` — so every grid point gets the same
draws of a sample (paired comparisons), and a redraw of the start changes nothing else.

A start is redrawn (the whole case re-placed with the main stream restarted and the start
stream continued, so only the start and what is computed from it change) when a
``require`` condition is false, or when the config's own validation rejects the start as
outside the safe set (h < 0, some ρ < 0 or λ_min < 0 at t = 0; :func:`pcbf_rt.config.parse`).
Both are counted. Any other validation error is the case's error, one line naming it.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from pcbf_rt import config
from pcbf_rt.errors import ConfigError, PcbfError
from pcbf_rt.schema import render
from pcbf_rt.sweep import keypath
from pcbf_rt.sweep.expr import Context, ExprError
from pcbf_rt.sweep.keypath import VARS, KeyPath
from pcbf_rt.sweep.values import Drawer

if TYPE_CHECKING:
    from pcbf_rt.config import Scenario
    from pcbf_rt.sweep.spec import SweepPlan

SAFE_SET = "start outside the safe set"
"""The words of :mod:`pcbf_rt.config`'s start check that make a drawn start a redraw."""
LABEL_CHARS = 160
"""Case labels in messages are cut to this many characters."""


@dataclass(frozen=True)
class Case:
    """One drawn and validated case.

    Attributes:
        index: Position in the sweep (grid point × samples + sample).
        key: 16 hex digits of the SHA-256 of the resolved config (without its name).
        label: ``key=value, …`` of the varied keys, for messages.
        values: Varied key path → its value in this case.
        config: The resolved config (TOML data; ``scenario.name`` is ``<sweep>-<key>``).
        redraws_safe: Starts redrawn because they were outside the safe set.
        redraws_require: Starts redrawn because a ``require`` condition was false.
    """

    index: int
    key: str
    label: str
    values: dict[str, Any]
    config: dict[str, Any]
    redraws_safe: int
    redraws_require: int


def config_key(cfg: dict[str, Any]) -> str:
    """The case key: a hash of the config's canonical JSON (``scenario.name`` left out)."""
    data = copy.deepcopy(cfg)
    if isinstance(data.get("scenario"), dict):
        data["scenario"].pop("name", None)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _show(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value) if isinstance(value, (int, str, bool)) else render(value, 40)


def label(values: dict[str, Any]) -> str:
    """``key=value, …`` cut to :data:`LABEL_CHARS` characters."""
    text = ", ".join(f"{k}={_show(v)}" for k, v in values.items())
    return text if len(text) <= LABEL_CHARS else text[:LABEL_CHARS - 1] + "…"


def where(plan: SweepPlan, index: int, text: str) -> str:
    """The prefix of a case's errors: ``<sweep file>: case <i> (<label>)``."""
    return f"{plan.source}: case {index} ({text})"


def draft(plan: SweepPlan, index: int, start: np.random.Generator
          ) -> tuple[dict[str, Any], dict[str, Any], Drawer]:
    """Place the grid values and every random entry of case ``index``.

    Args:
        plan: The sweep.
        index: The case.
        start: The case's start stream (continued across redraws).

    Returns:
        The tree (config and ``vars``), the varied values, and the drawer (for ``require``).

    Raises:
        ConfigError: A key path that cannot be set or an expression that fails, naming the
            case and the entry.
    """
    if not 0 <= index < plan.cases:
        raise ConfigError(f"{plan.source}: case {index}: out of range (0 … {plan.cases - 1})")
    point, sample = divmod(index, plan.samples)
    tree: dict[str, Any] = copy.deepcopy(plan.base_raw)
    if VARS in tree:
        raise ConfigError(f"{plan.base}: vars: a config has no table 'vars'")
    tree[VARS] = {}
    drawer = Drawer(tree)
    grid = plan.grid_values(point)
    main = np.random.default_rng([plan.seed, sample, 0])
    values: dict[str, Any] = {}
    try:
        for path, value in grid:
            keypath.assign(tree, path, copy.deepcopy(value))
            values[path.text] = value
        for path, node in plan.random:
            rng = start if path.root == "initial" else main
            try:
                drawer.place(node, path, rng)
            except ExprError as exc:
                raise ConfigError(f"[random] {path.text!r}: {exc}") from None
            values[path.text] = drawer.lookup(path)
    except ConfigError as exc:
        raise ConfigError(f"{where(plan, index, label(values))}: {exc}") from None
    return tree, values, drawer


def resolve(plan: SweepPlan, index: int) -> tuple[Case, Scenario]:
    """Draw case ``index``, redrawing its start until admissible, and validate it.

    Returns:
        The case and its validated scenario (:func:`pcbf_rt.config.parse`).

    Raises:
        ConfigError: The case's one-line error (``<sweep>: case <i> (<label>): …``), or no
            admissible start within ``max_redraws``.
    """
    start = np.random.default_rng([plan.seed, index % plan.samples, 1])
    screen = Screen(plan)
    safe = failed = 0
    while True:
        tree, values, drawer = draft(plan, index, start)
        text = label(values)
        prefix = where(plan, index, text)
        try:
            reason = _unmet(plan, drawer, start)
        except ConfigError as exc:
            raise ConfigError(f"{prefix}: {exc}") from None
        if reason is None:
            cfg = {k: v for k, v in tree.items() if k != VARS}
            key = config_key(cfg)
            keypath.assign(cfg, KeyPath("scenario.name", ("scenario", "name")),
                           f"{plan.name}-{key}")
            reason = screen.outside(cfg)
            if reason is None:
                try:
                    scenario = config.parse(cfg, prefix)
                except ConfigError as exc:
                    if SAFE_SET not in str(exc) or not plan.redraws_start:
                        raise
                    reason = str(exc).removeprefix(f"{prefix}: ")
                    screen.learn(cfg)
                else:
                    return Case(index, key, text, values, cfg, safe, failed), scenario
            safe += 1
        else:
            failed += 1
            if not plan.redraws_start:
                raise ConfigError(f"{prefix}: {reason}, and no [random] "
                                  f"entry under initial. draws the start again")
        if safe + failed > plan.max_redraws:
            raise ConfigError(f"{prefix}: no admissible start in "
                              f"{safe + failed} redraws ({safe} outside the safe set, "
                              f"{failed} failing require; sweep.max_redraws = "
                              f"{plan.max_redraws}); last: {reason}")


class Screen:
    """A cheap first test of redrawn starts whose case is otherwise unchanged.

    After a start is rejected, the same case with the base config's start is validated
    once; while later draws differ from it only in ``initial``, a draw is first evaluated on
    that scenario's filter with the test of :func:`pcbf_rt.config.parse` (h ≥ 0, every ρ ≥ 0,
    every λ_min ≥ 0 at t = 0) and only a start that passes is validated in full. A start is
    never accepted without the full validation.
    """

    def __init__(self, plan: SweepPlan) -> None:
        self.plan = plan
        self.rest: dict[str, Any] | None = None
        self.filter: Any = None
        self.scenario: Scenario | None = None

    @staticmethod
    def _rest(cfg: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in cfg.items() if k not in ("initial", "scenario")} | {
            "scenario": {k: v for k, v in cfg.get("scenario", {}).items() if k != "name"}}

    def learn(self, cfg: dict[str, Any]) -> None:
        """Build the screening scenario of ``cfg``'s case with the base config's start."""
        rest = self._rest(cfg)
        if self.rest == rest:
            return
        self.rest, self.scenario, self.filter = rest, None, None
        probe = copy.deepcopy(cfg)
        probe["initial"] = copy.deepcopy(self.plan.base_raw.get("initial", {}))
        try:
            self.scenario = config.parse(probe, "<screen>")
            self.filter = self.scenario.make_filter()
        except ConfigError:
            self.rest = None

    def outside(self, cfg: dict[str, Any]) -> str | None:
        """Why ``cfg``'s start is outside the safe set (None: unknown, or inside)."""
        if self.scenario is None or self.rest != self._rest(cfg):
            return None
        initial = cfg.get("initial", {})
        try:
            x = np.array(initial["x"], dtype=np.float64)
            k = np.array(initial.get("k", self.scenario.layout.k0), dtype=np.float64)
            measured = self.scenario.measured()
            w = None if measured is None else measured(0.0)
            pieces, rho, margin = self.filter.values(x, k, 0.0, w)
        except (KeyError, TypeError, ValueError, PcbfError):
            return None  # the full validation says what is wrong
        if not float(np.min(pieces)) >= 0.0:
            return f"{SAFE_SET}: h = {float(np.min(pieces)):.4g} < 0"
        if rho.size and not float(np.min(rho)) >= 0.0:
            return f"{SAFE_SET}: min ρ = {float(np.min(rho)):.4g} < 0"
        if not margin >= 0.0:
            return f"{SAFE_SET}: min λ_min = {margin:.4g} < 0"
        return None


def _unmet(plan: SweepPlan, drawer: Drawer, rng: np.random.Generator) -> str | None:
    """The first ``require`` condition that is false (None if all hold)."""
    for i, cond in enumerate(plan.require):
        try:
            ok = cond.evaluate(Context(drawer.lookup, rng))
        except ExprError as exc:
            raise ConfigError(f"[random] require[{i}] {cond.text!r}: {exc}") from None
        if isinstance(ok, float) and math.isnan(ok):
            ok = False
        if not ok:
            return f"require[{i}] {cond.text!r} is false"
    return None
