"""A user's model function as a registry entry (``package.module:function`` or an entry point).

The function takes the config's ``[model]`` table as keyword arguments and returns a
:class:`~pcbf_rt.symbolic.Model` (or a callable :class:`~pcbf_rt.problem.Problem`); its keyword
defaults declare the table's keys and their types (``float``, ``int``, ``bool``, lists of
numbers; a parameter without a default is required). Its ``[signals]`` table has a
``reference`` (one signal, or one per input name when there are several inputs) and one
signal per measured input, named like it; a measured input that is another's rate can use
the kind ``rate`` (``of = "<signal>"``).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from pcbf_rt.config_schema import REFERENCE, SIGNAL, TOL
from pcbf_rt.errors import ConfigError
from pcbf_rt.evaluation import ModelLayout
from pcbf_rt.models.registry import ModelSpec, Params, Signals
from pcbf_rt.schema import REQUIRED, Boolean, Integer, Key, Number, Numbers, Spec, Table, Text


def _spec_of(p: inspect.Parameter) -> Spec:
    ann, default = p.annotation, p.default
    if ann is not p.empty and isinstance(ann, type):
        kind: type = ann
    else:  # unannotated (Parameter.empty is itself a class): the default says the type
        kind = type(default) if default is not p.empty else float
    if isinstance(ann, str):
        kind = {"float": float, "int": int, "bool": bool, "str": str}.get(ann, type(default))
    if kind is bool:
        return Boolean()
    if kind is int and not (default is not p.empty and isinstance(default, float)):
        return Integer()
    if kind in (list, tuple):
        return Numbers(min_length=0)
    if kind is str:
        return Text()
    return Number()


def params_table(fn: Callable[..., Any], name: str) -> Table:
    """The ``[model]`` table a model function declares through its keyword parameters."""
    keys = []
    for p in inspect.signature(fn).parameters.values():
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        default = REQUIRED if p.default is p.empty else (
            list(p.default) if isinstance(p.default, tuple) else p.default)
        keys.append(Key(p.name, _spec_of(p), f"keyword argument of {name}", default))
    return Table(tuple(keys), doc=f"keyword arguments of {name}")


def signals_table(layout: ModelLayout) -> Table:
    """``reference`` and one signal per measured input, for a built user model."""
    zero = {"kind": "constant", "value": 0.0}
    if layout.n_u == 1:
        ref = Key("reference", REFERENCE, "reference input u_ref(t)", zero)
    else:
        ref = Key("reference", Table(tuple(Key(n, REFERENCE, f"u_ref of input {n}", zero)
                                           for n in layout.input_names)),
                  "reference input per input name")
    return Table((ref, *[Key(n, SIGNAL, f"measured input {n}(t)") for n in
                         layout.measured_names]))


def reference_of(layout: ModelLayout, signals: Signals) -> Callable[[float], Any]:
    """u_ref(t) from the ``reference`` signal(s)."""
    ref = signals["reference"]
    if isinstance(ref, Mapping):
        parts = [ref[n] for n in layout.input_names]
        return lambda t: np.array([s.value(t) for s in parts])
    return lambda t: ref.value(t)


def measured_of(layout: ModelLayout, signals: Signals) -> Callable[[float], Any] | None:
    """w(t) from the signals named like the measured inputs (None without measured inputs)."""
    if not layout.measured_names:
        return None
    parts = [signals[n] for n in layout.measured_names]
    return lambda t: np.array([s.value(t) for s in parts])


def spec_of_function(fn: Callable[..., Any], name: str, origin: str) -> ModelSpec:
    """Wrap a model function (module doc) as a :class:`ModelSpec`."""
    table = params_table(fn, name)

    def build(params: Params, signals: Signals) -> Any:
        try:
            return fn(**dict(params))
        except ConfigError:
            raise
        except Exception as exc:  # the user's code may raise anything: one line
            raise ConfigError(f"model {name!r} ({origin}) raised {type(exc).__name__}: "
                              f"{exc}") from None

    doc = (inspect.getdoc(fn) or "").strip().splitlines()
    return ModelSpec(name=name, summary=doc[0] if doc else f"user model ({origin})",
                     build=build, params=table, signals=Table(()), limits=Table((TOL,)),
                     origin=origin)
