"""The cases of a sweep (pcbf_rt/sweep/cases.py): keys, labels, draws, redraws and the screen.

Sweeps vary the shipped adaptive-cruise config. Its start x = (p, 0) with k = (−0.25, 1) is
inside the safe set exactly for −0.25 ≤ p ≤ 0.25 (h2 = p − p0 ≥ 0 and h0 = p0 − p + ½(v0² − v²)
≥ 0 at v = 0), so a start p drawn uniformly on [−2, 2] is redrawn until it lands there; the
redraw counts are checked against a replay of the documented start stream
``default_rng([seed, sample, 1])``. Draws are compared exactly (the same calls on equal
generators).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pcbf_rt.errors import ConfigError
from pcbf_rt.sweep.cases import (
    LABEL_CHARS,
    SAFE_SET,
    Case,
    Screen,
    config_key,
    draft,
    label,
    resolve,
    where,
)
from pcbf_rt.sweep.spec import SweepPlan, parse_sweep

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SEED = 5
START: dict[str, Any] = {"dist": "uniform", "low": -2.0, "high": 2.0}


def _plan(data: dict[str, Any], base: str = "acc_sudden_stop") -> SweepPlan:
    return parse_sweep({"base": base, **data}, "s.toml", CONFIGS)


def _drawn_plan() -> SweepPlan:
    return _plan({"grid": {"model.mu": [0.1, 0.2]},
                  "random": {"samples": 2, "seed": SEED, "initial.x[0]": START,
                             "signals.reference.value": {"dist": "uniform", "low": -1.0,
                                                         "high": 1.0}}})


def _replayed_redraws(sample: int) -> tuple[int, float]:
    """Draws of the start stream until p lands in [−0.25, 0.25]: (rejected, accepted p)."""
    rng = np.random.default_rng([SEED, sample, 1])
    rejected = 0
    while True:
        p = float(rng.uniform(START["low"], START["high"]))
        if -0.25 <= p <= 0.25:
            return rejected, p
        rejected += 1


def test_the_key_hashes_the_canonical_config_without_its_name() -> None:
    cfg = {"scenario": {"name": "a", "dt": 0.01, "horizon": 1.0}, "model": {"mu": 0.1}}
    key = config_key(cfg)
    assert re.fullmatch(r"[0-9a-f]{16}", key)
    assert cfg["scenario"]["name"] == "a"  # the caller's config is untouched
    renamed = {"model": {"mu": 0.1}, "scenario": {"horizon": 1.0, "dt": 0.01, "name": "b"}}
    assert config_key(renamed) == key  # neither the name nor the key order counts
    assert config_key({**cfg, "model": {"mu": 0.1000001}}) != key
    assert config_key({"scenario": "not a table"}) == config_key({"scenario": "not a table"})
    assert re.fullmatch(r"[0-9a-f]{16}", config_key({"model": {"x": math.nan}}))


def test_labels_show_values_compactly_and_are_cut() -> None:
    assert label({"model.mu": 0.123456789, "filter.guard": True, "filter.backend": "osqp",
                  "model.n": 3, "initial.x": [0.0, 1.5]}) == (
        'model.mu=0.123457, filter.guard=True, filter.backend=osqp, model.n=3, '
        'initial.x=[0.0, 1.5]')
    long = label({f"model.key{i}": 1.0 / 3.0 for i in range(20)})
    assert len(long) == LABEL_CHARS and long.endswith("…")
    assert label({}) == ""
    assert where(_drawn_plan(), 3, "model.mu=0.2") == "s.toml: case 3 (model.mu=0.2)"


def test_draft_places_the_grid_point_and_every_draw() -> None:
    plan = _drawn_plan()
    tree, values, _ = draft(plan, 3, np.random.default_rng([SEED, 1, 1]))  # point 1, sample 1
    assert list(values) == ["model.mu", "initial.x[0]", "signals.reference.value"]
    assert values["model.mu"] == 0.2 and tree["model"]["mu"] == 0.2
    main = np.random.default_rng([SEED, 1, 0])
    assert values["signals.reference.value"] == float(main.uniform(-1.0, 1.0))
    start = np.random.default_rng([SEED, 1, 1])
    assert values["initial.x[0]"] == float(start.uniform(-2.0, 2.0))
    assert tree["initial"]["x"][0] == values["initial.x[0]"] and tree["vars"] == {}
    assert plan.base_raw["model"]["mu"] == 0.1  # the base config is copied, not changed


def test_a_new_start_draw_changes_nothing_but_the_start() -> None:
    plan = _drawn_plan()
    a = draft(plan, 0, np.random.default_rng(1))[1]
    b = draft(plan, 0, np.random.default_rng(2))[1]
    assert a["initial.x[0]"] != b["initial.x[0]"]
    assert a["signals.reference.value"] == b["signals.reference.value"]
    assert a["model.mu"] == b["model.mu"]


def test_draft_refuses_an_index_out_of_range_and_a_base_with_vars() -> None:
    plan = _drawn_plan()
    with pytest.raises(ConfigError, match=re.escape("s.toml: case 4: out of range (0 … 3)")):
        draft(plan, 4, np.random.default_rng(0))
    with pytest.raises(ConfigError, match=re.escape("s.toml: case -1: out of range")):
        draft(plan, -1, np.random.default_rng(0))
    bad = copy.deepcopy(plan.base_raw)
    bad["vars"] = {"gap": 1.0}
    plan = dataclasses.replace(plan, base_raw=bad)
    with pytest.raises(ConfigError, match=r"vars: a config has no table 'vars'$"):
        draft(plan, 0, np.random.default_rng(0))


@pytest.mark.parametrize("index", range(4))
def test_resolve_redraws_starts_outside_the_safe_set_by_the_start_stream(index: int) -> None:
    plan = _drawn_plan()
    case, scenario = resolve(plan, index)
    rejected, p = _replayed_redraws(index % plan.samples)
    assert isinstance(case, Case) and case.index == index
    assert case.redraws_safe == rejected and case.redraws_require == 0
    assert case.values["initial.x[0]"] == p and scenario.x0 == (p, 0.0)
    assert case.key == config_key(case.config)
    assert case.config["scenario"]["name"] == f"s-{case.key}" == scenario.name
    assert case.label == label(case.values)
    assert "vars" not in case.config


def test_every_grid_point_gets_the_same_draws_of_a_sample() -> None:
    plan = _drawn_plan()
    first, second = resolve(plan, 0)[0], resolve(plan, 2)[0]  # sample 0 at both grid points
    assert first.values["model.mu"] == 0.1 and second.values["model.mu"] == 0.2
    for key in ("initial.x[0]", "signals.reference.value"):
        assert first.values[key] == second.values[key]
    assert first.redraws_safe == second.redraws_safe and first.key != second.key


def test_a_false_require_is_redrawn_with_the_start_and_counted() -> None:
    plan = _plan({"random": {"samples": 1, "seed": 2, "require": ["initial.x[0] > 0.2"],
                             "initial.x[0]": {"dist": "uniform", "low": 0.0, "high": 0.25}}})
    case, _ = resolve(plan, 0)
    rng = np.random.default_rng([2, 0, 1])
    draws = [float(rng.uniform(0.0, 0.25)) for _ in range(case.redraws_require + 1)]
    assert all(d <= 0.2 for d in draws[:-1]) and draws[-1] > 0.2
    assert case.values["initial.x[0]"] == draws[-1] and case.redraws_safe == 0


def test_without_a_start_draw_a_false_require_is_the_cases_error() -> None:
    plan = _plan({"random": {"samples": 1, "require": ["model.mu > 1"],
                             "model.mu": {"dist": "uniform", "low": 0.1, "high": 0.2}}})
    with pytest.raises(ConfigError) as err:
        resolve(plan, 0)
    assert re.fullmatch(r"s\.toml: case 0 \(model\.mu=0\.\d+\): require\[0\] 'model\.mu > 1' "
                        r"is false, and no \[random\] entry under initial\. draws the start "
                        r"again", str(err.value))


def test_a_case_gives_up_after_max_redraws_naming_the_last_reason() -> None:
    plan = _plan({"sweep": {"max_redraws": 2},
                  "random": {"samples": 1, "initial.x[0]": {"dist": "uniform", "low": 5.0,
                                                            "high": 6.0}}})
    with pytest.raises(ConfigError) as err:
        resolve(plan, 0)
    assert re.fullmatch(r"s\.toml: case 0 \(initial\.x\[0\]=5\.\d+\): no admissible start in 3 "
                        r"redraws \(3 outside the safe set, 0 failing require; "
                        r"sweep\.max_redraws = 2\); last: start outside the safe set: "
                        r"h = -5\.\d+ < 0", str(err.value))


def test_any_other_validation_error_is_the_case_error_at_once() -> None:
    plan = _plan({"grid": {"model.mu": [0.1, -1.0]}})
    assert resolve(plan, 0)[0].redraws_safe == 0
    with pytest.raises(ConfigError) as err:
        resolve(plan, 1)
    assert str(err.value) == "s.toml: case 1 (model.mu=-1): model.mu = -1.0: must be > 0"


def test_the_screen_tests_starts_of_an_unchanged_case_only() -> None:
    plan = _drawn_plan()
    screen = Screen(plan)
    cfg = copy.deepcopy(plan.base_raw)
    assert screen.outside(cfg) is None  # nothing learnt yet: unknown
    screen.learn(cfg)

    def start(x: list[float], k: list[float] | None = None) -> dict[str, Any]:
        out = copy.deepcopy(cfg)
        out["initial"] = {"x": x, **({"k": k} if k is not None else {})}
        out["scenario"] = {**out["scenario"], "name": "renamed"}  # the name does not count
        return out

    assert screen.outside(start([3.0, 0.0])) == f"{SAFE_SET}: h = -2.75 < 0"
    assert screen.outside(start([0.0, 0.0], [-0.25, -1.0])) == f"{SAFE_SET}: min ρ = -1 < 0"
    assert screen.outside(start([0.1, 0.0])) is None  # inside: the full validation decides
    assert screen.outside(start(["x", 0.0])) is None  # malformed: the full validation says
    other = start([3.0, 0.0])
    other["model"] = {**other["model"], "mu": 0.2}
    assert screen.outside(other) is None  # another case: not screened


def test_the_screen_sees_a_negative_lmi_eigenvalue() -> None:
    """R3 = P − diag(2b, 0) loses positive definiteness for a large b, while h = b − ½xᵀPx
    grows: only λ_min says the start is outside."""
    plan = _plan({"random": {"samples": 1, "initial.x[0]": {"dist": "uniform", "low": -0.1,
                                                            "high": 0.1}}},
                 base="lmi_double_integrator")
    screen = Screen(plan)
    cfg = copy.deepcopy(plan.base_raw)
    screen.learn(cfg)
    assert screen.scenario is not None
    k = list(screen.scenario.layout.k0)
    k[0] = 10.0
    cfg["initial"] = {**cfg["initial"], "k": k}
    reason = screen.outside(cfg)
    assert reason is not None and re.fullmatch(
        re.escape(SAFE_SET) + r": min λ_min = -\d+(\.\d+)? < 0", reason)
