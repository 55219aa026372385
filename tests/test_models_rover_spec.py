"""The rover's registry entry (pcbf_rt/models/rover_spec.py): its ``[model]`` table and field.

Tested: an empty table gets the documented defaults, those of ``rover.make_model``; each bad
value is one ConfigError line naming its key (the centres' shapes, a non-finite coordinate,
b_max above 0.5, a typo); the cross-key check keeps b0 in [b_min, b_max]; a given field
replaces the drawn one; a drawn field follows the table (count, radius, box, clearance from
start and goal, spacing) and its seed; violations count samples inside a disc and inputs
beyond 1.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from pcbf_rt.errors import ConfigError
from pcbf_rt.models import rover
from pcbf_rt.models.rover_spec import CLEAR, ROVER, field_of


def _params(**changes: Any) -> dict[str, Any]:
    return ROVER.params.validate(changes, "model")


def test_an_empty_table_gets_the_defaults_of_make_model() -> None:
    p = _params()
    defaults = rover.make_model.__kwdefaults__
    for key in ("b0", "b_min", "b_max", "mu", "gamma"):
        assert p[key] == defaults[key], key
    assert p["obstacles"] == [] and p["seed"] == 7 and p["n_obstacles"] == 15
    assert p["goal"] == [10.0, 0.0] and p["start"] == [0.0, 0.0, 0.0]
    assert ROVER.name == "rover" and ROVER.input_bounds(p) == (-1.0, 1.0)
    assert ROVER.limits.validate({}, "limits") == {"tol": 1e-9}


@pytest.mark.parametrize(("table", "message"), [
    ({"obstacles": 3}, "model.obstacles = 3: expected an array of [x, y] centres (arrays of 2 "
                       "finite numbers) [m], or [] to draw them"),
    ({"obstacles": [[1, 2], 3.0]}, "model.obstacles = [[1, 2], 3.0]: entry 1 has float; "
                                   "expected an array of [x, y] centres"),
    ({"obstacles": [[1, 2, 3]]}, "model.obstacles = [[1, 2, 3]]: entry 0 has 3 entries; "
                                 "expected an array of [x, y] centres"),
    ({"obstacles": [[1.0, float("inf")]]}, "model.obstacles[0] = Infinity: must be finite"),
    ({"b_max": 0.6}, "model.b_max = 0.6: must be ≤ 0.5"),
    ({"radius": 0.0}, "model.radius = 0.0: must be > 0"),
    ({"n_obstacles": 0}, "model.n_obstacles = 0: "),
    ({"box": [1.0, 2.0, 3.0]}, "model.box = [1.0, 2.0, 3.0]: has 3 entries"),
    ({"sed": 3}, "model.sed: unknown key in model; did you mean 'seed'? allowed keys: "
                 "obstacles, seed, n_obstacles, radius, gap, box, goal, start, b0, b_min, "
                 "b_max, mu, gamma, v_cruise"),
])
def test_a_bad_value_is_one_line_naming_its_key(table: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError) as info:
        ROVER.params.validate(table, "model")
    text = str(info.value)
    assert text.startswith(message) and "\n" not in text, text


def test_b0_must_lie_between_b_min_and_b_max() -> None:
    assert ROVER.check(_params(), {}, 10.0) is None
    assert ROVER.check(_params(b0=0.04), {}, 10.0) == (
        "model.b0", 0.04, "must lie in [b_min, b_max] = [0.05, 0.5]")
    assert ROVER.check(_params(b0=0.3, b_max=0.2), {}, 10.0) == (
        "model.b0", 0.3, "must lie in [b_min, b_max] = [0.05, 0.2]")


def test_a_given_field_replaces_the_drawn_one() -> None:
    p = _params(obstacles=[[3.0, 0.6], [6, -0.6]], radius=0.4)
    assert p["obstacles"] == ((3.0, 0.6), (6.0, -0.6))
    field = field_of(p)
    np.testing.assert_array_equal(field.centres, [[3.0, 0.6], [6.0, -0.6]])
    assert field.radius == 0.4


def test_a_drawn_field_follows_the_table_and_its_seed() -> None:
    p = _params(n_obstacles=6, radius=0.25, gap=0.5, box=[2.0, 8.0, -2.0, 2.0],
                start=[0.5, 0.0, 0.0], goal=[9.0, 0.5])
    field = field_of(p)
    c = field.centres
    assert c.shape == (6, 2) and field.radius == 0.25
    assert np.all((c[:, 0] >= 2.0) & (c[:, 0] <= 8.0) & (c[:, 1] >= -2.0) & (c[:, 1] <= 2.0))
    for point in ([0.5, 0.0], [9.0, 0.5]):  # the disc's edge keeps CLEAR from start and goal
        assert np.min(np.hypot(*(c - point).T)) - 0.25 >= CLEAR
    d = np.hypot(*(c[:, None, :] - c[None, :, :]).transpose(2, 0, 1))
    assert np.min(d[np.triu_indices(6, 1)]) >= 2 * 0.25 + 0.5  # centres 2r + gap apart
    np.testing.assert_array_equal(field_of(p).centres, c)  # reproducible from the seed
    assert not np.array_equal(field_of({**p, "seed": 8}).centres, c)


def test_violations_count_samples_in_a_disc_and_inputs_beyond_one() -> None:
    p = _params(obstacles=[[3.0, 0.0]], radius=0.5)
    x = np.array([[0.0, 0.0, 1.0, 0.0],  # far from the disc
                  [3.2, 0.0, 1.0, 0.0],  # inside it (0.2 from the centre)
                  [3.0, 0.4, 1.0, 0.0]])  # inside it (0.4 < 0.5)
    u = np.array([[0.5, -0.5], [1.5, 0.0], [np.nan, np.nan]])
    traj = SimpleNamespace(x=x, u=u)
    counts = ROVER.violations(traj, p, {}, {"tol": 1e-9})
    assert counts == {"outside_obstacles": 2, "|u|<=1": 1}
