"""A worker's caches: one compiled filter per structure, shared by cases and reset between
them, with the same results as a fresh filter (bit for bit, timings aside)."""

from __future__ import annotations

from pathlib import Path

from pcbf_rt.outputs import summarize
from pcbf_rt.sweep import execute
from pcbf_rt.sweep.cases import resolve
from pcbf_rt.sweep.spec import parse_sweep

ROOT = Path(__file__).resolve().parents[1]
TIMING = {"wall_s", "solve_us"}


def test_cases_of_one_structure_share_a_filter_and_match_a_fresh_one() -> None:
    plan = parse_sweep({
        "base": "acc_sudden_stop",
        "grid": {"model.mu": [0.1, 0.3]},
        "random": {"samples": 3, "seed": 1,
                   "scenario.horizon": {"dist": "uniform", "low": 2.0, "high": 4.0},
                   "signals.reference.value": {"dist": "uniform", "low": -2.0, "high": 2.0},
                   "initial.x[1]": {"dist": "uniform", "low": 0.0, "high": 0.5}}},
        "s.toml", ROOT / "configs")
    scenarios = [resolve(plan, i)[1] for i in range(plan.cases)]
    keys = [execute.structure_key(s) for s in scenarios]
    assert len(set(keys[:3])) == 1 and len(set(keys[3:])) == 1 and keys[0] != keys[3]
    assert execute.build_reads(scenarios[0]) == frozenset({"leader"})  # not the reference
    filters = [execute.filter_for(s) for s in scenarios]
    assert filters[0] is filters[1] is filters[2] and filters[3] is filters[5]
    assert filters[0] is not filters[3]
    for i in (2, 0, 4):  # shared filters, reused out of order
        case, sc = resolve(plan, i)
        row = execute.execute(plan, case, sc, 0.0).row
        fresh = execute.flatten(summarize(sc, sc.run()))
        for field, value in fresh.items():
            if field.split(".")[0] not in TIMING:
                assert row[field] == value, (i, field)


def test_a_structure_key_changes_with_what_is_compiled_in() -> None:
    base = {"base": "acc_sudden_stop", "random": {"samples": 1}}

    def key(**values):
        data = {**base, "random": {**base["random"], **values}}
        if not values:
            data["grid"] = {"model.mu": [0.1]}
        return execute.structure_key(resolve(parse_sweep(data, "s.toml", ROOT / "configs"),
                                             0)[1])

    same = key(**{"initial.x": [0.0, 0.1], "scenario.horizon": 5.0,
                  "limits.tol": 1e-6, "signals.reference.value": 0.3})
    assert same == key(**{"model.mu": 0.1})
    for changed in ({"model.mu": 0.2}, {"scenario.dt": 0.02}, {"filter.backend": "osqp"},
                    {"signals.leader.positions": [2.0, 11.0]}, {"filter.guard": False}):
        assert key(**changed) != same, changed


def test_two_cases_of_one_config_each_run_as_themselves() -> None:
    """Cases 0 and 1 draw the same config (the only random entry is a constant): a run of
    case 0 is case 0 whether both were validated here or neither was."""
    plan = parse_sweep({"base": "acc_sudden_stop", "grid": {"model.mu": [0.1]},
                        "random": {"samples": 2, "scenario.horizon": 0.3}}, "s.toml",
                       ROOT / "configs")
    first, second = execute.validate(plan, 0), execute.validate(plan, 1)
    assert first.key == second.key
    assert execute.run(plan, 0, first.key).row["case"] == 0
    assert execute.run(plan, 1, second.key).row["case"] == 1
    execute.forget()
    assert execute.run(plan, 0, first.key).row["case"] == 0
