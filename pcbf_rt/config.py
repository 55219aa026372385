"""Scenario configs: the TOML schema (declared once, here), validation, and runnable scenarios.

    scenario = load("configs/acc_sudden_stop.toml")   # validates everything, runs nothing
    traj = scenario.run()                               # fixed-step closed loop → Trajectory
    traj = scenario.run(backend="osqp", dt=0.001)       # same scenario, overridden

A config names a model from :mod:`pcbf_rt.models.registry` and gives its data as TOML
(read with :mod:`tomllib`); no code, no ``eval``. Validation happens before anything runs and
raises :class:`~pcbf_rt.errors.ConfigError` with one line naming the file, the key path, the
bad value and what is allowed. Besides types and keys it rejects: dimensions that do not match
the model, ``dt`` not in (0, min(horizon, the model's proven step)], a leader that moves
backwards (ḋ < 0 somewhere on [0, horizon], paper §4.1 rule 3), and a start outside the safe
set (h < 0, some ρ < 0, or λ_min of an LMI < 0 at t = 0). Every key is listed in
``docs/cli.md``; the keys themselves are declared once, in :mod:`pcbf_rt.config_schema`.
"""

from __future__ import annotations

import copy
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pcbf_rt.backends.base import SolverOptions
from pcbf_rt.config_schema import (
    LEADER,
    LIMIT_TABLES,
    MODEL_TABLES,
    NAME_PATTERN,
    RATE_KEY,
    REFERENCE,
    SCENARIO,
    SIGNAL_TABLES,
    reference_rows,
    schema,
    top_level,
)
from pcbf_rt.errors import ConfigError, PcbfError
from pcbf_rt.filter import SafetyFilter
from pcbf_rt.models import registry
from pcbf_rt.models.registry import ModelSpec
from pcbf_rt.problem import Problem
from pcbf_rt.schema import fail, render
from pcbf_rt.signals import Signal, from_config, leader_is_monotone
from pcbf_rt.stepper import Trajectory, simulate

__all__ = ["LEADER", "LIMIT_TABLES", "MODEL_TABLES", "REFERENCE", "SIGNAL_TABLES", "Scenario",
           "load", "parse", "reference_rows", "schema"]


@dataclass(frozen=True)
class Scenario:
    """A validated, runnable scenario.

    Attributes:
        name: Scenario name (output folder name).
        description: One-line description.
        source: File the scenario came from (or ``"<data>"``).
        model: The registry entry.
        horizon: Final time [s].
        dt: Control period [s].
        x0: Start state.
        k0: Start parameter.
        backend: Backend name.
        params: The validated ``[model]`` table.
        signals: Signals by role.
        data: The whole validated config (defaults filled in).
        raw: The TOML data as read, overrides applied (for re-validation with more).
        problem: The model's problem.
    """

    name: str
    description: str
    source: str
    model: ModelSpec
    horizon: float
    dt: float
    x0: tuple[float, ...]
    k0: tuple[float, ...]
    backend: str
    params: Mapping[str, Any]
    signals: Mapping[str, Signal]
    data: Mapping[str, Any]
    raw: Mapping[str, Any]
    problem: Problem

    @property
    def steps(self) -> int:
        """Number of filter calls of a run."""
        return max(1, round(self.horizon / self.dt))

    def make_filter(self) -> SafetyFilter:
        """Compile the safety filter (backend set up, k = k0)."""
        f = self.data["filter"]
        s = f["solver"]
        return SafetyFilter(
            self.problem, self.backend, self.dt, k0=np.array(self.k0),
            infeasible=f["infeasible"], guard=f["guard"],
            solver_options=SolverOptions(eps=s["eps"], max_iter=s["max_iter"],
                                         time_limit=s["time_limit"]),
            max_refine_rounds=f["max_refine_rounds"], deadline=f["deadline"])

    def reference(self, t: float) -> float:
        """The reference input u_ref(t)."""
        return self.signals["reference"].value(t)

    def with_overrides(self, *, backend: str | None = None, dt: float | None = None) -> Scenario:
        """The same scenario re-validated with another backend and/or step.

        Raises:
            ConfigError: If the override is not allowed (message names the key).
        """
        return parse(self.raw, self.source, backend=backend, dt=dt, default_name=self.name)

    def run(self, backend: str | None = None, dt: float | None = None,
            progress: Callable[[int, int], None] | None = None) -> Trajectory:
        """Replay the scenario with the fixed-step stepper.

        Args:
            backend: Backend override.
            dt: Step override [s].
            progress: Called as ``progress(step, steps)`` after each step.

        Returns:
            The trajectory.
        """
        if backend is not None or dt is not None:
            return self.with_overrides(backend=backend, dt=dt).run(progress=progress)
        flt = self.make_filter()
        return simulate(flt, np.array(self.x0), self.horizon, self.reference, progress=progress)

    def violations(self, traj: Trajectory) -> dict[str, int]:
        """Samples of ``traj`` breaking each true safety limit (``[limits]``)."""
        return self.model.violations(traj, self.params, self.signals, self.data["limits"])


def load(path: str | Path, *, backend: str | None = None, dt: float | None = None) -> Scenario:
    """Read, validate and build the scenario in a TOML file (nothing runs).

    Args:
        path: The config file.
        backend: Override of ``filter.backend``.
        dt: Override of ``scenario.dt`` [s].

    Returns:
        The scenario.

    Raises:
        ConfigError: One line ``<file>: <key path> = <value>: <what is allowed>``.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            raw = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such config file") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, not a config file") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: invalid TOML: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from None
    return parse(raw, str(p), backend=backend, dt=dt, default_name=p.stem)


def parse(raw: Mapping[str, Any], source: str = "<data>", *, backend: str | None = None,
          dt: float | None = None, default_name: str | None = None) -> Scenario:
    """Validate config data (as read from TOML) and build the scenario.

    Args:
        raw: The TOML data.
        source: Name of the file, used as the prefix of every error.
        backend: Override of ``filter.backend``.
        dt: Override of ``scenario.dt`` [s].
        default_name: Scenario name when ``scenario.name`` is absent.

    Returns:
        The scenario.

    Raises:
        ConfigError: ``<source>: <key path> = <value>: <what is allowed>``.
    """
    data = copy.deepcopy(dict(raw))
    overridden: list[str] = []
    if dt is not None:
        _subtable(data, "scenario")["dt"] = dt
        overridden.append("scenario.dt")
    if backend is not None:
        _subtable(data, "filter")["backend"] = backend
        overridden.append("filter.backend")
    try:
        return _build(data, copy.deepcopy(data), source, default_name or Path(source).stem)
    except ConfigError as exc:
        msg = str(exc)
        note = next((f" (from the {k.split('.')[1]} override)" for k in overridden
                     if msg.startswith(k + " ")), "")
        raise ConfigError(f"{source}: {msg}{note}") from None


def _subtable(data: dict[str, Any], key: str) -> dict[str, Any]:
    table = data.get(key)
    if not isinstance(table, dict):
        table = data[key] = {}
    return table


def _build(data: dict[str, Any], raw: dict[str, Any], source: str, default_name: str
           ) -> Scenario:
    # Unknown top-level keys first (typos like [senario]), then which model, then the rest.
    top_level().validate(data, "")
    scenario = SCENARIO.validate(data.get("scenario", {}), "scenario")
    spec = registry.get(scenario["model"])
    cfg = schema(spec).validate(data, "")
    params = cfg["model"]

    signals: dict[str, Signal] = {}
    for role, desc in cfg["signals"].items():
        try:
            signals[role] = from_config(role, desc)
        except PcbfError as exc:
            raise fail(f"signals.{role}", raw.get("signals", {}).get(role), str(exc)) from None
    horizon, step = scenario["horizon"], scenario["dt"]
    leader = signals.get("leader")
    if leader is not None and not leader_is_monotone(leader, horizon):
        desc = cfg["signals"]["leader"]
        key = RATE_KEY.get(desc["kind"])
        raise fail(f"signals.leader.{key}" if key else "signals.leader",
                   raw["signals"]["leader"].get(key) if key else desc,
                   f"the leader moves backwards (min ḋ = {leader.min_rate(horizon):.4g} m/s on "
                   f"[0, {horizon:g}] s); the theory needs ḋ ≥ 0 (paper §4.1 rule 3)")
    max_dt = spec.max_dt(params)
    if step > max_dt:
        raise fail("scenario.dt", step, f"must be ≤ {max_dt:.6g} s for the {spec.name} model's "
                                        f"sampled-data rows (γ·dt ≤ 1 with the [model] gains)")
    try:
        problem = spec.build(params, signals)
    except PcbfError as exc:
        raise ConfigError(f"model: {exc}") from None
    k0 = cfg["initial"]["k"]
    if k0 is None:
        k0 = tuple(float(v) for v in problem.k0)
    out = Scenario(
        name=scenario["name"] or default_name, description=scenario["description"],
        source=source, model=spec, horizon=horizon, dt=step, x0=cfg["initial"]["x"], k0=k0,
        backend=cfg["filter"]["backend"], params=params, signals=signals, data=cfg, raw=raw,
        problem=problem)
    if scenario["name"] is None and not _valid_name(default_name):
        raise fail("scenario.name", None, "missing, and the file name is not a valid scenario "
                                          "name; give one of letters, digits, '_', '.', '-'")
    _check_start(out)
    return out


def _valid_name(name: str) -> bool:
    return re.fullmatch(NAME_PATTERN, name) is not None


def _check_start(scenario: Scenario) -> None:
    """Reject a start outside the safe set: h < 0, ρ_i < 0 or λ_min(R) < 0 at t = 0."""
    try:
        flt = scenario.make_filter()
    except PcbfError as exc:
        raise ConfigError(f"filter: cannot compile the filter: {exc}") from None
    x = np.array(scenario.x0)
    k = np.array(scenario.k0)
    pieces = np.zeros(len(flt.barrier.pieces))
    h = flt.barrier.evaluate(x, k, 0.0, pieces)
    if not h >= 0.0:
        j = int(np.argmin(pieces))
        raise ConfigError(
            f"initial = {render({'x': list(x), 'k': list(k)})}: start outside the safe set: "
            f"h = {h:.4g} < 0 (piece {flt.barrier.pieces[j].name}); allowed: starts with "
            f"h(x0, k0, 0) ≥ 0")
    rho = np.zeros(len(flt.rho_rows.constraints))
    flt.rho_rows.evaluate(k, 0.0, rho)
    for c, value in zip(flt.rho_rows.constraints, rho, strict=True):
        if not value >= 0.0:
            raise fail("initial.k", list(k), f"start outside the safe set: {c.name}(k0, 0) = "
                                             f"{value:.4g} < 0; allowed: every ρ(k0, 0) ≥ 0")
    for block in flt.blocks[3:]:  # the filter's compiled copies of the problem's blocks
        margin = block.guard_margin(k, 0.0)
        if not margin >= 0.0:
            raise fail("initial.k", list(k), f"start outside the safe set: min λ_min of the "
                                             f"LMIs of block '{block.name}' at k0 = "
                                             f"{margin:.4g} < 0; allowed: every LMI "
                                             f"R(k0, 0) ⪰ 0")
