"""The rover model as a config entry: keys of its ``[model]`` table, its field, its limits.

The obstacle field is either given (``model.obstacles``, an array of [x, y] centres) or drawn
from ``model.seed`` (``n_obstacles`` discs in ``box``, :func:`pcbf_rt.models.rover.generate_field`).
The true safety limits counted as violations: every sample outside every disc
(``outside_obstacles``) and |u_i| ≤ 1 (``|u|<=1``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pcbf_rt.config_schema import TOL
from pcbf_rt.models import rover
from pcbf_rt.models.registry import Limits, ModelSpec, Params, Signals
from pcbf_rt.models.rover_reference import goal_reference
from pcbf_rt.schema import Integer, Key, Number, Numbers, Spec, Table, fail

CLEAR = 0.5
"""Least distance from the start and the goal to a drawn disc's edge [m]."""


@dataclass(frozen=True)
class Centres(Spec):
    """An array of [x, y] disc centres (empty: draw the field from the seed)."""

    def describe(self) -> str:
        """The allowed values."""
        return "array of [x, y] centres (arrays of 2 finite numbers) [m], or [] to draw them"

    def validate(self, value: Any, path: str) -> tuple[tuple[float, float], ...]:
        """Return the centres as pairs of floats."""
        if not isinstance(value, list):
            raise fail(path, value, f"expected an {self.describe()}")
        out = []
        for i, c in enumerate(value):
            if not (isinstance(c, list) and len(c) == 2):
                got = f"{len(c)} entries" if isinstance(c, list) else type(c).__name__
                raise fail(path, value, f"entry {i} has {got}; expected an {self.describe()}")
            x, y = (Number().validate(v, f"{path}[{i}]") for v in c)
            out.append((x, y))
        return tuple(out)


_MAKE = rover.make_model.__kwdefaults__ or {}
_KEYS = (
    Key("obstacles", Centres(), "disc centres o_j [m]; [] draws n_obstacles from seed", []),
    Key("seed", Integer(ge=0), "seed of the drawn field", 7),
    Key("n_obstacles", Integer(ge=1), "number N of drawn discs", 15),
    Key("radius", Number(gt=0), "radius r_j of every disc [m]", 0.3),
    Key("gap", Number(ge=0), "least free space between two drawn discs [m]", 0.8),
    Key("box", Numbers(length=4, names=("x_lo", "x_hi", "y_lo", "y_hi")),
        "box the drawn centres lie in [m]", [1.0, 9.0, -2.5, 2.5]),
    Key("goal", Numbers(length=2, names=("x1", "x2")), "goal point of u_ref [m]", [10.0, 0.0]),
    Key("start", Numbers(length=3, names=("x1", "x2", "x4")),
        "start pose, q(0) [m, m, rad] (initial.x is (x1, x2, 0, x4))", [0.0, 0.0, 0.0]),
    Key("b0", Number(gt=0), "b(0), the start level of D_h(k)", _MAKE["b0"]),
    Key("b_min", Number(gt=0), "lower bound of b (keeps ∂σ_D/∂b finite)", _MAKE["b_min"]),
    Key("b_max", Number(gt=0, le=0.5), "upper bound of b (≤ 0.5: h is a CBF)", _MAKE["b_max"]),
    Key("mu", Number(gt=0), "weight μ on ‖k̇‖²", _MAKE["mu"]),
    Key("gamma", Number(gt=0), "α(y) = α_ρ(y) = γ·y [1/s]", _MAKE["gamma"]),
    Key("v_cruise", Number(gt=0), "cruise speed of u_ref [m/s]", 0.6),
)


def field_of(params: Params) -> rover.Field:
    """The obstacle field a validated ``[model]`` table describes."""
    given = params["obstacles"]
    if given:
        return rover.Field(np.array(given, dtype=float).reshape(-1, 2), params["radius"])
    start, goal = params["start"], params["goal"]
    return rover.generate_field(params["seed"], params["n_obstacles"], params["radius"],
                                params["box"], params["gap"],
                                [start[:2], goal], CLEAR)


def _build(params: Params, signals: Signals) -> Any:
    return rover.make_model(field_of(params), start=params["start"], b0=params["b0"],
                            b_min=params["b_min"], b_max=params["b_max"], mu=params["mu"],
                            gamma=params["gamma"])


def _reference(params: Params, signals: Signals) -> Callable[..., Any]:
    return goal_reference(params["goal"], field_of(params), v_cruise=params["v_cruise"])


def _violations(traj: Any, params: Params, signals: Signals, limits: Limits
                ) -> dict[str, int]:
    return rover.violations(traj.x, traj.u, field_of(params), tol=limits["tol"])


def _check(params: Params, signals: Signals, horizon: float) -> tuple[str, Any, str] | None:
    if not params["b_min"] <= params["b0"] <= params["b_max"]:
        return ("model.b0", params["b0"], f"must lie in [b_min, b_max] = [{params['b_min']:g}, "
                                          f"{params['b_max']:g}]")
    return None


ROVER = ModelSpec(
    name="rover",
    summary="a rover among disc obstacles: D_h(k) carried by a pose q ∈ SE(2), one "
            "separating hyperplane per disc (docs/rover.md)",
    build=_build, params=Table(_KEYS, doc="rover in clutter (docs/rover.md)"),
    signals=Table(()), limits=Table((TOL,), doc="counted: outside_obstacles, |u|<=1"),
    violations=_violations, reference=_reference, check=_check, figure="generic",
    input_bounds=lambda p: (-1.0, 1.0))
"""The registry entry of the rover."""
