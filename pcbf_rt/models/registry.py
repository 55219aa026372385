"""The model registry: what a scenario config's ``scenario.model`` may name.

A name resolves, in this order, to

1. a built-in model (:mod:`pcbf_rt.models.builtin`: ``acc``, ``acc_causal``, ``lmi``, …);
2. a model a Python package registers under the entry point group ``pcbf_rt.models``
   (``[project.entry-points."pcbf_rt.models"] name = "package.module:attribute"``);
3. a reference ``package.module:attribute`` to a model in an importable module.

Resolving 2 or 3 *imports that module and runs its code* (never ``eval``): name only code you
trust. The attribute is a :class:`ModelSpec`, or a function ``f(**model_table) -> Model``
whose keyword defaults declare the config's ``[model]`` keys (:mod:`pcbf_rt.models.user`).
"""

from __future__ import annotations

import difflib
import importlib
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from pcbf_rt.errors import ConfigError
from pcbf_rt.schema import Table
from pcbf_rt.signals import Signal

Params = Mapping[str, Any]
"""The validated ``[model]`` table of a config."""
Signals = Mapping[str, Any]
"""The scenario's signals by name (a :class:`~pcbf_rt.signals.Signal`, or a mapping of them
for per-input references)."""
Limits = Mapping[str, Any]
"""The validated ``[limits]`` table: the true safety limits counted as violations."""
GROUP = "pcbf_rt.models"
"""The entry point group packages register models under."""
_REFERENCE = re.compile(r"[A-Za-z_][\w.]*:[A-Za-z_]\w*")


@dataclass(frozen=True)
class ModelSpec:
    """How a config becomes a problem, its signals, and what counts as a violation.

    Attributes:
        name: Registry name (``scenario.model``).
        summary: One line for ``pcbf-rt list``.
        build: (model table, signals) → a :class:`~pcbf_rt.symbolic.Model` or
            :class:`~pcbf_rt.problem.Problem`.
        params: The schema of the ``[model]`` table.
        signals: The schema of the ``[signals]`` table.
        limits: The schema of the ``[limits]`` table.
        violations: (trajectory, model table, signals, limits) → samples breaking each true
            safety limit; None: the model declares none (unsafe steps still count).
        reference: (model table, signals) → u_ref as a function of t or (t, x); None: the
            ``reference`` signal(s).
        measured: (model table, signals) → the measured inputs w as a function of t; None:
            the signals named like the measured inputs.
        recorded: (model table, signals) → extra scenario signals written as CSV columns.
        check: (model table, signals, horizon) → None, or (key path, value, reason) of a
            config the model rejects (e.g. a leader that moves backwards).
        figure: Which figures :mod:`pcbf_rt.plots` draws (``acc``, ``lmi`` or ``generic``).
        input_bounds: Model table → (u_min, u_max) drawn in the figures.
        origin: Where the spec came from (``built-in``, an entry point, a module).
    """

    name: str
    summary: str
    build: Callable[[Params, Signals], Any]
    params: Table
    signals: Table
    limits: Table
    violations: Callable[[Any, Params, Signals, Limits], dict[str, int]] | None = None
    reference: Callable[[Params, Signals], Callable[..., Any]] | None = None
    measured: Callable[[Params, Signals], Callable[[float], Any]] | None = None
    recorded: Callable[[Params, Signals], dict[str, Callable[[float], float]]] | None = None
    check: Callable[[Params, Signals, float], tuple[str, Any, str] | None] | None = None
    figure: str = "generic"
    input_bounds: Callable[[Params], tuple[float, float]] | None = None
    origin: str = "built-in"


def builtin() -> dict[str, ModelSpec]:
    """The built-in models by name."""
    from pcbf_rt.models.builtin import MODELS

    return MODELS


def registered() -> dict[str, metadata.EntryPoint]:
    """Models registered by installed packages (entry point group ``pcbf_rt.models``)."""
    return {ep.name: ep for ep in metadata.entry_points(group=GROUP)}


def names() -> tuple[str, ...]:
    """Built-in and registered model names."""
    return (*builtin(), *[n for n in registered() if n not in builtin()])


def _as_spec(obj: Any, name: str, origin: str) -> ModelSpec:
    if isinstance(obj, ModelSpec):
        return obj
    if callable(obj):
        from pcbf_rt.models.user import spec_of_function

        return spec_of_function(obj, name, origin)
    raise ConfigError(f"{name!r} ({origin}) is a {type(obj).__name__}, not a ModelSpec or a "
                      f"function returning a pcbf_rt.Model")


def get(name: str) -> ModelSpec:
    """The model ``name`` refers to (module doc).

    Raises:
        ConfigError: One line: an unknown name (listing the known ones), a module that
            cannot be imported, a missing attribute, or an attribute that is not a model.
    """
    models = builtin()
    if name in models:
        return models[name]
    eps = registered()
    if name in eps:
        origin = f"entry point {eps[name].value}"
        try:
            obj = eps[name].load()
        except Exception as exc:  # a third-party package may raise anything on import
            raise ConfigError(f"model {name!r} ({origin}) failed to load: "
                              f"{type(exc).__name__}: {exc}") from None
        return _as_spec(obj, name, origin)
    if ":" not in name:
        close = difflib.get_close_matches(name, names(), n=1)
        hint = f'did you mean "{close[0]}"? ' if close else ""
        raise ConfigError(f"unknown model; {hint}known: {', '.join(names())}, or "
                          f"'package.module:function'")
    if not _REFERENCE.fullmatch(name):
        raise ConfigError(f"model reference {name!r} must be 'package.module:function'")
    module, attr = name.split(":")
    try:
        mod = importlib.import_module(module)
    except Exception as exc:  # the module's own code may raise anything
        raise ConfigError(f"model {name!r}: cannot import {module!r}: "
                          f"{type(exc).__name__}: {exc}") from None
    if not hasattr(mod, attr):
        raise ConfigError(f"model {name!r}: module {module!r} has no attribute {attr!r}")
    return _as_spec(getattr(mod, attr), name, f"module {module}")


def signal_of(signals: Signals, name: str) -> Signal:
    """The signal called ``name`` (a :class:`~pcbf_rt.signals.Signal`)."""
    sig = signals[name]
    if not isinstance(sig, Signal):  # pragma: no cover - the schema guarantees it
        raise ConfigError(f"signals.{name} is not a signal")
    return sig
