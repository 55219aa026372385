"""Latency statistics of the benchmark's result records (pcbf_rt.bench.stats)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pcbf_rt.bench import stats

PERCENTILES = {"p50_us": 50.0, "p90_us": 90.0, "p99_us": 99.0, "p999_us": 99.9}


def test_percentiles_are_numpys_percentiles_of_the_samples_in_microseconds() -> None:
    rng = np.random.default_rng(7)
    ns = rng.lognormal(mean=9.0, sigma=0.8, size=5001).astype(np.int64)
    s = stats.summarize(ns)
    us = ns / 1e3
    for key, q in PERCENTILES.items():
        # rel 1e-12: only the rounding of the ns → µs conversion may differ
        assert s[key] == pytest.approx(float(np.percentile(us, q)), rel=1e-12), key
    assert s["max_us"] == pytest.approx(float(us.max()), rel=1e-12)
    assert s["mean_us"] == pytest.approx(float(us.mean()), rel=1e-12)
    assert s["n"] == ns.size


def test_percentiles_interpolate_linearly_between_order_statistics() -> None:
    """10, 20, 30, 40, 50 µs (given shuffled): the q-th percentile sits at rank q/100·(n − 1)."""
    s = stats.summarize([40_000, 10_000, 50_000, 30_000, 20_000])
    # abs 1e-9 µs: values like 49.96 are not exact binary fractions
    assert s["p50_us"] == pytest.approx(30.0, abs=1e-9)
    assert s["p90_us"] == pytest.approx(46.0, abs=1e-9)
    assert s["p99_us"] == pytest.approx(49.6, abs=1e-9)
    assert s["p999_us"] == pytest.approx(49.96, abs=1e-9)
    assert s["max_us"] == 50.0 and s["mean_us"] == 30.0


def test_a_call_lasting_exactly_the_control_period_is_not_a_deadline_miss() -> None:
    ns = [100_000, 100_001, 1_000_000, 1_000_001]  # 100 µs, just over, 1 ms, just over
    s = stats.summarize(ns)
    assert s["miss_10khz"] == 0.75  # everything longer than 100 µs
    assert s["miss_1khz"] == 0.25  # only the call longer than 1000 µs


def test_miss_rates_are_fractions_of_all_calls_for_every_deadline() -> None:
    ns = np.array([50_000] * 6 + [500_000] * 3 + [5_000_000])
    s = stats.summarize(ns)
    assert set(stats.DEADLINES_US) <= set(s)
    for key, limit_us in stats.DEADLINES_US.items():
        assert s[key] == float(np.mean(ns / 1e3 > limit_us)), key
    assert (s["miss_10khz"], s["miss_1khz"]) == (0.4, 0.1)


def test_one_sample_is_every_percentile_and_the_max_and_the_mean() -> None:
    s = stats.summarize(np.array([2_500], dtype=np.int64))
    assert s["n"] == 1
    assert {s[k] for k in (*PERCENTILES, "max_us", "mean_us")} == {2.5}


def test_no_samples_give_n_zero_and_nan_for_every_other_field() -> None:
    empty, full = stats.summarize([]), stats.summarize([1_000, 2_000])
    assert set(empty) == set(full)
    assert empty["n"] == 0
    assert all(math.isnan(v) for k, v in empty.items() if k != "n")


def test_a_summary_has_every_stable_field_but_the_names_as_json_numbers() -> None:
    s = stats.summarize([1_000, 3_000, 2_000])
    assert set(stats.FIELDS) - set(s) == {"scenario", "method"}
    assert type(s["n"]) is int
    assert all(type(v) is float for k, v in s.items() if k != "n")  # no numpy scalars
    assert stats.FIELDS[:2] == ("scenario", "method")
