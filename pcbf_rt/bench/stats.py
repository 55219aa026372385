"""Latency statistics of the per-(scenario, method) result records."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

DEADLINES_US = {"miss_1khz": 1000.0, "miss_10khz": 100.0}
"""Deadline-miss rates reported: the fraction of calls longer than the control period."""
FIELDS = ("scenario", "method", "n", "p50_us", "p90_us", "p99_us", "p999_us", "max_us",
          "mean_us")
"""The stable fields of every result record (more fields may follow them)."""


def summarize(ns: Sequence[int] | np.ndarray) -> dict[str, float | int]:
    """Percentiles, max, mean and deadline-miss rates of call latencies given in [ns].

    Args:
        ns: Latencies of the timed calls [ns].

    Returns:
        ``n``, ``p50_us`` … ``mean_us`` and the miss rates (fractions in [0, 1]).
    """
    us = np.asarray(ns, dtype=np.float64) / 1e3
    if us.size == 0:
        nan = math.nan
        return {"n": 0, "p50_us": nan, "p90_us": nan, "p99_us": nan, "p999_us": nan,
                "max_us": nan, "mean_us": nan, "miss_1khz": nan, "miss_10khz": nan}
    p50, p90, p99, p999 = np.percentile(us, [50.0, 90.0, 99.0, 99.9])
    out: dict[str, float | int] = {
        "n": int(us.size), "p50_us": float(p50), "p90_us": float(p90), "p99_us": float(p99),
        "p999_us": float(p999), "max_us": float(us.max()), "mean_us": float(us.mean())}
    for key, limit in DEADLINES_US.items():
        out[key] = float(np.mean(us > limit))
    return out
