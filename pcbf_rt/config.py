"""Scenario configs: validation and runnable scenarios.

    scenario = load("configs/acc_sudden_stop.toml")   # validates everything, runs nothing
    traj = scenario.run()                               # fixed-step closed loop → Trajectory
    traj = scenario.run(backend="osqp", dt=0.001)       # same scenario, overridden

A config names a model (:mod:`pcbf_rt.models.registry`: built-in, registered by a package, or
``package.module:function``) and gives its data as TOML (read with :mod:`tomllib`); the config
itself contains no code. Validation happens before anything runs and raises
:class:`~pcbf_rt.errors.ConfigError` with one line naming the file, the key path, the bad
value and what is allowed. Besides types and keys it rejects: dimensions that do not match
the model, ``dt`` not in (0, horizon] or with γ·dt > 1 for a gain of the model, more steps
than ``scenario.max_steps``, what the model itself rejects (a leader that moves backwards),
a start outside the safe set (h < 0, some ρ < 0, or λ_min of an LMI < 0 at t = 0), and a
start where a piece's declared relative degree r does not hold (L_g L_f^{r−1} h = 0). The
keys are declared in :mod:`pcbf_rt.config_schema` and each model's tables.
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
from pcbf_rt.config_schema import NAME_PATTERN, SCENARIO, schema, top_level
from pcbf_rt.errors import ConfigError, PcbfError
from pcbf_rt.evaluation import ModelLayout
from pcbf_rt.filter import SafetyFilter
from pcbf_rt.filter_parts import as_program
from pcbf_rt.models import registry
from pcbf_rt.models.registry import ModelSpec
from pcbf_rt.schema import Table, fail, render
from pcbf_rt.signals import RateOf, Signal, from_config
from pcbf_rt.stepper import Trajectory, simulate
from pcbf_rt.symbolic import Model
from pcbf_rt.symbolic.degree import check_start

__all__ = ["Scenario", "load", "parse", "reference_rows"]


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
        signals: Signals by name.
        data: The whole validated config (defaults filled in).
        raw: The TOML data as read, overrides applied (for re-validation with more).
        problem: The model's problem (a symbolic model or a callable problem).
        layout: Its compiled layout (names, dimensions).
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
    signals: Mapping[str, Any]
    data: Mapping[str, Any]
    raw: Mapping[str, Any]
    problem: Any
    layout: ModelLayout

    @property
    def steps(self) -> int:
        """Number of filter calls of a run."""
        return max(1, round(self.horizon / self.dt))

    def make_filter(self, backend: str | None = None) -> SafetyFilter:
        """Compile the safety filter (backend set up, k = k0)."""
        f = self.data["filter"]
        s = f["solver"]
        return SafetyFilter(
            self.problem, backend or self.backend, self.dt, k0=np.array(self.k0),
            infeasible=f["infeasible"], guard=f["guard"], sample_exact=f["sample_exact"],
            safe_tol=f["safe_tol"],
            solver_options=SolverOptions(eps=s["eps"], max_iter=s["max_iter"],
                                         time_limit=s["time_limit"]),
            max_refine_rounds=f["max_refine_rounds"], deadline=f["deadline"],
            engine=f["engine"])

    def reference(self) -> Callable[..., Any]:
        """u_ref as a function of t (or of t and x for a model's own feedback reference)."""
        if self.model.reference is not None:
            return self.model.reference(self.params, self.signals)
        from pcbf_rt.models.user import reference_of

        return reference_of(self.layout, self.signals)

    def measured(self) -> Callable[[float], Any] | None:
        """The measured inputs w(t) (None for a model without them)."""
        if self.model.measured is not None:
            return self.model.measured(self.params, self.signals)
        from pcbf_rt.models.user import measured_of

        return measured_of(self.layout, self.signals)

    def recorded(self) -> dict[str, Callable[[float], float]]:
        """Scenario signals written as trajectory columns (e.g. the leader position d)."""
        return self.model.recorded(self.params, self.signals) if self.model.recorded else {}

    def with_overrides(self, *, backend: str | None = None, dt: float | None = None) -> Scenario:
        """The same scenario re-validated with another backend and/or step.

        Raises:
            ConfigError: If the override is not allowed (message names the key).
        """
        return parse(self.raw, self.source, backend=backend, dt=dt, default_name=self.name)

    def run(self, backend: str | None = None, dt: float | None = None,
            progress: Callable[[int, int], None] | None = None,
            chunk: int | None = None,
            on_chunk: Callable[[Trajectory], None] | None = None) -> Trajectory:
        """Replay the scenario with the fixed-step stepper (chunked: see :func:`simulate`)."""
        if backend is not None or dt is not None:
            return self.with_overrides(backend=backend, dt=dt).run(
                progress=progress, chunk=chunk, on_chunk=on_chunk)
        return simulate(self.make_filter(), np.array(self.x0), self.horizon, self.reference(),
                        measured=self.measured(), signals=self.recorded(), progress=progress,
                        chunk=chunk, on_chunk=on_chunk)

    def violations(self, traj: Trajectory) -> dict[str, int]:
        """Samples of ``traj`` breaking each true safety limit (``[limits]``)."""
        if self.model.violations is None:
            return {}
        return self.model.violations(traj, self.params, self.signals, self.data["limits"])


def load(path: str | Path, *, backend: str | None = None, dt: float | None = None) -> Scenario:
    """Read, validate and build the scenario in a TOML file (nothing runs).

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
          dt: float | None = None, default_name: str | None = None,
          max_steps: int | None = None) -> Scenario:
    """Validate config data (as read from TOML) and build the scenario.

    Args:
        raw: The TOML data.
        source: Name of the file, used as the prefix of every error.
        backend: Override of ``filter.backend``.
        dt: Override of ``scenario.dt`` [s].
        default_name: Scenario name when ``scenario.name`` is absent.
        max_steps: Override of ``scenario.max_steps``.

    Raises:
        ConfigError: ``<source>: <key path> = <value>: <what is allowed>``.
    """
    data = copy.deepcopy(dict(raw))
    overridden: list[str] = []
    for key, table, value in (("dt", "scenario", dt), ("backend", "filter", backend),
                              ("max_steps", "scenario", max_steps)):
        if value is not None:
            _subtable(data, table)[key] = value
            overridden.append(f"{table}.{key}")
    try:
        return _build(data, copy.deepcopy(data), source, default_name or Path(source).stem)
    except ConfigError as exc:
        msg = str(exc)
        note = next((f" (from the {k.split('.')[1]} override)"
                     for k in overridden if msg.startswith(k + " ")), "")
        raise ConfigError(f"{source}: {msg}{note}") from None


def _subtable(data: dict[str, Any], key: str) -> dict[str, Any]:
    table = data.get(key)
    if not isinstance(table, dict):
        table = data[key] = {}
    return table


def _signals(table: Table, given: Any, raw: Mapping[str, Any]) -> dict[str, Any]:
    """Validate and build the ``[signals]`` table (``rate`` kinds resolved last)."""
    desc = table.validate(given if given is not None else {}, "signals")
    out: dict[str, Any] = {}
    rates = []
    for name, d in desc.items():
        if isinstance(d, Mapping) and "kind" not in d:  # per-input references
            out[name] = {n: _one(f"{name}.{n}", v, raw) for n, v in d.items()}
        elif d.get("kind") == "rate":
            rates.append((name, d))
        else:
            out[name] = _one(name, d, raw)
    for name, d in rates:
        base = out.get(d["of"])
        if not isinstance(base, Signal):
            raise fail(f"signals.{name}.of", d["of"], f"no signal of that name; signals: "
                                                      f"{', '.join(out)}")
        out[name] = RateOf(base)
    return out


def _one(name: str, desc: Mapping[str, Any], raw: Mapping[str, Any]) -> Signal:
    role = name if name in ("leader", "reference") else (
        "reference" if name.startswith("reference.") else "signal")
    try:
        return from_config(role, desc)
    except PcbfError as exc:
        raise fail(f"signals.{name}", raw.get("signals", {}).get(name), str(exc)) from None


def _build(data: dict[str, Any], raw: dict[str, Any], source: str, default_name: str
           ) -> Scenario:
    # Unknown top-level keys first (typos like [senario]), then which model, then the rest.
    top_level().validate(data, "")
    scenario = SCENARIO.validate(data.get("scenario", {}), "scenario")
    try:
        spec = registry.get(scenario["model"])
    except ConfigError as exc:
        raise fail("scenario.model", scenario["model"], str(exc)) from None
    params = spec.params.validate(data.get("model", {}), "model")
    signals: dict[str, Any] = {}
    if spec.signals.keys or spec.origin == "built-in":
        signals = _signals(spec.signals, data.get("signals"), raw)
    horizon, step = scenario["horizon"], scenario["dt"]
    if spec.check is not None and (bad := spec.check(params, signals, horizon)) is not None:
        key, value, reason = bad
        raise fail(key, value if value is not None else _lookup(raw, key), reason)
    try:
        problem = spec.build(params, signals)
        layout = as_program(problem).layout
    except ConfigError:
        raise
    except PcbfError as exc:
        raise ConfigError(f"model: {exc}") from None
    if not spec.signals.keys and spec.origin != "built-in":
        from pcbf_rt.models.user import signals_table

        table = signals_table(layout)
        signals = _signals(table, data.get("signals"), raw)
    else:
        table = spec.signals
    cfg = schema(spec, layout, table).validate(data, "")
    steps = max(1, round(horizon / step))
    if steps > scenario["max_steps"]:
        raise fail("scenario.horizon", horizon, f"with dt = {step:g} s this is {steps:,} steps, "
                   f"more than scenario.max_steps = {scenario['max_steps']:,}; raise "
                   f"scenario.max_steps (or pass --max-steps) for a longer run")
    for what, gamma in layout.gains:
        if gamma * step > 1.0:
            raise fail("scenario.dt", step, f"must be ≤ {1.0 / gamma:.6g} s for the "
                       f"{spec.name} model's sample-exact rows (γ·dt ≤ 1 with {what} = "
                       f"{gamma:g})")
    k0 = cfg["initial"]["k"]
    if k0 is None:
        k0 = tuple(float(v) for v in layout.k0)
    out = Scenario(
        name=scenario["name"] or default_name, description=scenario["description"],
        source=source, model=spec, horizon=horizon, dt=step, x0=cfg["initial"]["x"], k0=k0,
        backend=cfg["filter"]["backend"], params=params, signals=signals, data=cfg, raw=raw,
        problem=problem, layout=layout)
    if scenario["name"] is None and not re.fullmatch(NAME_PATTERN, default_name):
        raise fail("scenario.name", None, "missing, and the file name is not a valid scenario "
                                          "name; give one of letters, digits, '_', '.', '-'")
    _check_start(out)
    return out


def _lookup(raw: Mapping[str, Any], path: str) -> Any:
    node: Any = raw
    for part in path.split("."):
        node = node.get(part) if isinstance(node, Mapping) else None
    return node


def _check_start(scenario: Scenario) -> None:
    """Reject a start outside the safe set: h < 0, ρ_i < 0 or λ_min(R) < 0 at t = 0.

    Also reject one where a piece's declared relative degree r does not hold (L_g L_f^{r−1} h
    vanishes there, :func:`pcbf_rt.symbolic.degree.check_start`).
    """
    try:
        flt = scenario.make_filter()
    except PcbfError as exc:
        raise ConfigError(f"filter: cannot compile the filter: {exc}") from None
    x, k = np.array(scenario.x0), np.array(scenario.k0)
    measured = scenario.measured()
    w = None if measured is None else measured(0.0)
    try:
        pieces, rho, margin = flt.values(x, k, 0.0, w)
    except PcbfError as exc:
        raise ConfigError(f"initial: the model cannot be evaluated at the start: {exc}") from None
    L = scenario.layout
    h = float(pieces.min())
    if not h >= 0.0:
        j = int(np.argmin(pieces))
        raise ConfigError(
            f"initial = {render({'x': list(x), 'k': list(k)})}: start outside the safe set: "
            f"h = {h:.4g} < 0 (piece {L.piece_names[j]}); allowed: starts with "
            f"h(x0, k0, 0) ≥ 0")
    for name, value in zip(L.rho_names, rho, strict=True):
        if not value >= 0.0:
            raise fail("initial.k", list(k), f"start outside the safe set: {name}(k0, 0) = "
                                             f"{value:.4g} < 0; allowed: every ρ(k0, 0) ≥ 0")
    if not margin >= 0.0:
        raise fail("initial.k", list(k), f"start outside the safe set: min λ_min of the LMIs "
                                         f"({', '.join(L.lmi_names)}) at k0 = {margin:.4g} < 0; "
                                         f"allowed: every LMI R(k0, 0) ⪰ 0")
    if isinstance(scenario.problem, Model):  # a declared relative degree holds at the start
        try:
            check_start(scenario.problem, x, k, 0.0, w)
        except PcbfError as exc:
            raise ConfigError(f"initial = {render({'x': list(x), 'k': list(k)})}: {exc}"
                              ) from None


def reference_rows() -> dict[str, list[tuple[str, str, str, str]]]:
    """Documentation rows (key, type, default, doc) of each built-in model's config schema."""
    from pcbf_rt.models.builtin import MODELS
    from pcbf_rt.signals import Constant

    out = {}
    for name, spec in MODELS.items():
        sig = {"leader": Constant(20.0), "reference": Constant(0.0)}
        layout = as_program(spec.build(spec.params.validate({}, "model"), sig)).layout
        out[name] = schema(spec, layout, spec.signals).reference()
    return out
