"""A filter call on the native engine (pcbf_rt/filter_native.py): arguments, records, rare paths.

Two tiny symbolic models, each compiled once for the native engine:

* ``wall``: ẋ = u, |u| ≤ 1, h = c − x, and ρ = d − c with a measured wall position d (bounds
  [0, 10], rate bounds [−1, 1]); it exercises w on the native path and, from a start past the
  wall, the unsafe, relaxed, hold and raise paths;
* ``root``: no measured input and a piece √(4 − x) − 1, whose rows are NaN for x > 4 (the
  named-bad-number path).

Every native result is compared with the Python engine's on the same calls, exactly (the native
step rounds as NumPy does; test_native.py states why): equal statuses, counters, error text and
the whole snapshot up to the native step's own results at its tail.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pytest

from pcbf_rt import InputError, Model, ModelError, SafetyFilter, UnsafeError
from pcbf_rt.backends.base import QpStatus
from pcbf_rt.filter_native import (
    QP_STATUSES,
    STEP_BAD_INPUT,
    STEP_BAD_NUMBERS,
    STEP_FALLBACK,
    STEP_FLAGGED,
    STEP_UNSAFE_RAISE,
)
from pcbf_rt.record import StepRecord, StepStatus

HEADER = Path(__file__).resolve().parents[1] / "pcbf_rt" / "native" / "csrc" / "pcbf.h"
DT = 0.01


def _wall() -> Model:
    m = Model("native_wall", mu=0.5, alpha=2.0, alpha_rho=1.0)
    x = m.state("p")
    m.input("u", lo=-1.0, hi=1.0)
    k = m.param("c", init=0.5)
    d = m.measured("d", bounds=(0.0, 10.0), rate=(-1.0, 1.0))
    m.dynamics(m.u)
    m.barrier("wall", k[0] - x[0])
    m.rho("below", d - k[0])
    return m


def _root() -> Model:
    m = Model("native_root", mu=0.5, alpha=2.0, alpha_rho=1.0)
    x = m.state("p")
    m.input("u", lo=-1.0, hi=1.0)
    k = m.param("c", init=1.0)
    m.dynamics(m.u)
    m.barrier("wall", k[0] - x[0])
    m.barrier("root", ca.sqrt(4.0 - x[0]) - 1.0)
    m.rho("cap", 2.0 - k[0])
    return m


def _native(make: Callable[[], Model], **kw: Any) -> SafetyFilter:
    flt = SafetyFilter(make(), dt=DT, engine="native", **kw)
    assert flt.engine.startswith("native: "), flt.engine
    return flt


def _pair(make: Callable[[], Model], **kw: Any) -> tuple[SafetyFilter, SafetyFilter]:
    """(native, python) filters of one model."""
    return _native(make, **kw), SafetyFilter(make(), dt=DT, engine="python", **kw)


def _same(a: StepRecord, b: StepRecord) -> None:
    for name in ("t", "status", "qp_status", "h", "slack", "iterations", "solves",
                 "guard_scale", "error", "deadline_missed", "safe", "rounds"):
        assert getattr(a, name) == getattr(b, name), (name, getattr(a, name), getattr(b, name))
    end = a.spec.results.start
    np.testing.assert_array_equal(a.data[:end], b.data[:end])


def _wall_at(t: float) -> float:
    return 1.0 - 0.5 * t  # moves towards the plant at 0.5 m/s, inside the declared rate bounds


def test_the_codes_match_the_native_header() -> None:
    """The Python side reads the step's outcomes and QP statuses by the C enums' values."""
    text = HEADER.read_text(encoding="utf-8")

    def enum(first: str) -> list[str]:
        body = re.search(r"enum\s*\{([^}]*\b" + first + r"\b[^}]*)\}", text)
        assert body is not None, first
        items = re.sub(r"/\*.*?\*/", "", body.group(1), flags=re.S).split(",")
        return [item.split("=")[0].strip() for item in items if item.strip()]

    qp = enum("QP_SOLVED")
    assert len(qp) == len(QP_STATUSES) == len(set(QP_STATUSES)) == len(QpStatus)
    for name, status in zip(qp, QP_STATUSES, strict=True):
        assert name == "QP_" + status.name, (name, status)
    steps = enum("STEP_DONE")
    codes = {"STEP_BAD_NUMBERS": STEP_BAD_NUMBERS, "STEP_UNSAFE_RAISE": STEP_UNSAFE_RAISE,
             "STEP_FALLBACK": STEP_FALLBACK, "STEP_BAD_INPUT": STEP_BAD_INPUT,
             "STEP_FLAGGED": STEP_FLAGGED}
    assert steps[0] == "STEP_DONE"
    assert {name: steps.index(name) for name in codes} == codes


def test_a_moving_wall_gives_the_python_engines_records_step_for_step() -> None:
    nat, py = _pair(_wall)
    x = np.zeros(1)
    statuses = set()
    for i in range(120):
        t = i * DT
        w = np.array([_wall_at(t)])
        u_nat, u_py = nat(x, np.array([1.0]), t, w), py(x, np.array([1.0]), t, w)
        np.testing.assert_array_equal(u_nat, u_py)
        _same(nat.last, py.last)
        statuses.add(nat.last.status)
        x = py.predicted_state()
    assert statuses == {StepStatus.OPTIMAL}
    rec = nat.last
    assert rec.w[0] == _wall_at(rec.t) and rec.rho[0] == rec.w[0] - rec.k[0]
    assert rec.k[0] < 0.5 and rec.x[0] <= rec.k[0]  # the wall pushed c and x back through ρ
    np.testing.assert_array_equal(nat.k, py.k)


def _strided(a: np.ndarray) -> np.ndarray:
    view = np.repeat(a, 2)[::2]
    assert view.strides == (2 * a.itemsize,)  # every other float64 of a longer buffer
    return view


def _read_only(a: np.ndarray) -> np.ndarray:
    b = a.copy()
    b.setflags(write=False)
    return b


@pytest.mark.parametrize("form", ["lists", "python floats", "float32", "integers", "strided",
                                  "read-only"])
def test_every_accepted_argument_form_gives_the_float64_step(form: str) -> None:
    """Arguments that are not float64 vectors of the right length go through the Python
    checks into the same buffers, and float64 vectors that are strided views or read-only
    are copied as they are: the same step, bit for bit."""
    ref, flt = _native(_wall), _native(_wall)
    x, u_ref, w = np.array([0.0]), np.array([1.0]), np.array([2.0])
    convert = {"lists": lambda a: a.tolist(), "python floats": lambda a: float(a[0]),
               "float32": lambda a: a.astype(np.float32),
               "integers": lambda a: a.astype(np.int64), "strided": _strided,
               "read-only": _read_only}[form]
    for i in range(5):
        t = i * DT
        expect = ref(x, u_ref, t, w)
        got = flt(convert(x), convert(u_ref), t, convert(w))
        np.testing.assert_array_equal(got, expect)
        _same(flt.last, ref.last)
        x = ref.predicted_state().round(0)  # stays integral, so every form is exact


@pytest.mark.parametrize(("args", "argument", "message"), [
    ((np.array([np.nan]), np.array([1.0]), np.array([2.0])), "x", "must be finite, got [nan]"),
    ((np.array([0.0]), np.array([np.inf]), np.array([2.0])), "u_ref", "must be finite"),
    ((np.array([0.0]), np.array([1.0]), np.array([np.nan])), "w", "must be finite"),
    ((np.array([0.0]), np.array([1.0]), np.array([11.0])), "w",
     "d = 11.0 is outside its declared bounds [0, 10]"),
    (([0.0], [1.0], [-1.0]), "w", "d = -1.0 is outside its declared bounds [0, 10]"),
    ((np.array([0.0]), np.array([1.0]), None), "w", "required: the measured inputs (d)"),
    ((np.zeros(2), np.array([1.0]), np.array([2.0])), "x", "must have shape (1,), got (2,)"),
    ((np.array([0.0]), np.array([1.0]), np.array([2.0, 2.0])), "w",
     "must have shape (1,), got (2,)"),
])
def test_a_bad_argument_is_named_as_the_python_engine_names_it_and_changes_nothing(
        args: tuple, argument: str, message: str) -> None:
    """Non-finite float64 vectors and w outside its bounds are caught in C, the rest before
    the call; either way the error is the Python engine's, and the filter continues as if the
    call had not been made."""
    (nat, py), twin = _pair(_wall), _native(_wall)
    x, u_ref = np.zeros(1), np.array([1.0])
    for i in range(3):
        for flt in (nat, twin):
            flt(x, u_ref, i * DT, np.array([2.0]))
    k, last = nat.k, nat.last
    errors = []
    for flt in (nat, py):
        with pytest.raises(InputError) as err:
            flt(*args[:2], 3 * DT, args[2])
        errors.append(err.value)
    assert [e.argument for e in errors] == [argument, argument]
    assert str(errors[0]) == str(errors[1])
    assert str(errors[0]).startswith(f"{argument}: ") and message in str(errors[0])
    assert np.array_equal(nat.k, k) and nat.last is last
    for i in range(3, 8):
        np.testing.assert_array_equal(nat(x, u_ref, i * DT, np.array([2.0])),
                                      twin(x, u_ref, i * DT, np.array([2.0])))
        _same(nat.last, twin.last)


def test_measured_inputs_given_to_a_model_without_them_are_refused() -> None:
    nat, py = _pair(_root)
    for flt in (nat, py):
        with pytest.raises(InputError, match=re.escape(
                "w: the model 'native_root' has no measured inputs; omit w")) as err:
            flt([0.0], [0.5], 0.0, [1.0])
        assert err.value.argument == "w" and flt.last is None


def test_a_non_finite_row_is_named_by_its_piece_and_changes_nothing() -> None:
    """x = 5: √(4 − x) is NaN, so the native step stops and Python names the declaration."""
    nat, py = _pair(_root)
    nat([0.0], [0.5], 0.0)
    k, last = nat.k, nat.last
    messages = []
    for flt in (nat, py):
        with pytest.raises(ModelError) as err:
            flt([5.0], [0.5], DT)
        assert err.value.constraint == "root"
        messages.append(str(err.value))
    assert messages[0] == messages[1] and messages[0].startswith("root: row not finite")
    assert np.array_equal(nat.k, k) and nat.last is last


def test_a_sample_past_the_wall_is_unsafe_and_the_raise_policy_raises_before_stepping() -> None:
    """x = 0.501 > c = 0.5: h = −1e-3 < −safe_tol. The QP is still solvable (c may move
    out), so the step is ``unsafe``, never ``optimal``; ``raise`` raises with the worst value
    named and leaves the filter as it was."""
    nat, py = _pair(_wall)
    for flt in (nat, py):
        flt([0.501], [0.5], 0.0, [2.0])
    assert nat.last.status is StepStatus.UNSAFE and not nat.last.safe
    assert nat.last.qp_status is QpStatus.SOLVED
    _same(nat.last, py.last)
    strict, strict_py = _pair(_wall, infeasible="raise")
    texts = []
    for flt in (strict, strict_py):
        with pytest.raises(UnsafeError) as err:
            flt([3.0], [0.5], 0.0, [2.0])
        texts.append(str(err.value))
        assert flt.last is None and np.array_equal(flt.k, [0.5])
    assert texts[0] == texts[1] == (
        "sample at t=0.0 is outside the safe set: wall = -2.5, smallest margin -2.5 < −1e-06 "
        "(safe_tol)")


@pytest.mark.parametrize(("policy", "status", "slack", "kdot"), [
    ("slack", StepStatus.RELAXED, 5.0, -1.0),
    ("hold", StepStatus.HOLD, 4.0, 0.0),
])
def test_an_infeasible_step_runs_the_fallback_as_the_python_engine_does(
        policy: str, status: StepStatus, slack: float, kdot: float) -> None:
    """x = 3, c = d = 0.5 (ρ = 0): the barrier row −u + ċ ≥ 5 needs ċ ≥ 4 while the ρ row
    allows ċ ≤ −1 (the worst wall rate). ``slack`` brakes (u = −1) with ċ = −1 and slack
    5 − (1 − 1) = 5; ``hold`` keeps ċ = 0 with shortfall 5 − 1 = 4. Exact to 1e-9 (DAQP's
    row accuracy on these two-row problems), equal across the engines exactly."""
    nat, py = _pair(_wall, infeasible=policy)
    for flt in (nat, py):
        flt([3.0], [0.5], 0.0, [0.5])
    rec = nat.last
    assert rec.status is status and rec.qp_status is QpStatus.INFEASIBLE and not rec.safe
    assert rec.slack == pytest.approx(slack, abs=1e-9)
    assert rec.u[0] == pytest.approx(-1.0, abs=1e-9)
    assert rec.kdot[0] == pytest.approx(kdot, abs=1e-9)
    assert rec.error.startswith("daqp returned status infeasible")
    _same(rec, py.last)


def test_the_record_is_built_once_when_read_and_dropped_by_reset() -> None:
    nat = _native(_wall)
    assert nat.last is None
    u = nat([0.0], [1.0], 0.0, [2.0])
    rec = nat.last
    assert isinstance(rec, StepRecord) and nat.last is rec  # built on the first read, kept
    np.testing.assert_array_equal(rec.u, u)
    data, u_then = rec.data.copy(), u.copy()
    nat([0.4], [-1.0], DT, [3.0])
    assert nat.last is not rec and rec.t == 0.0 and nat.last.t == DT
    np.testing.assert_array_equal(rec.data, data)  # a snapshot, not a view of live buffers
    np.testing.assert_array_equal(u, u_then)
    nat.reset()
    assert nat.last is None and np.array_equal(nat.k, [0.5])
