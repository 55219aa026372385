"""The exception tree (pcbf_rt/errors.py): one base class, ValueError where documented, and
messages that name the argument or constraint, raised from the real call sites."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

import pcbf_rt
from pcbf_rt import errors
from pcbf_rt.backends import make_backend


def _classes() -> list[type]:
    return [c for _, c in inspect.getmembers(errors, inspect.isclass)
            if c.__module__ == errors.__name__]


def test_every_error_derives_from_pcbf_error_and_is_exported() -> None:
    found = _classes()
    assert len(found) == 10
    for cls in found:
        assert getattr(pcbf_rt, cls.__name__) is cls
        if cls is errors.NativeEngineWarning:
            assert issubclass(cls, UserWarning) and not issubclass(cls, errors.PcbfError)
        else:
            assert issubclass(cls, errors.PcbfError)


def test_value_errors_are_the_documented_ones() -> None:
    value_errors = {c.__name__ for c in _classes() if issubclass(c, ValueError)}
    assert value_errors == {"ProblemError", "InputError", "BackendError"}
    assert issubclass(errors.UnsafeError, errors.InfeasibleError)


def test_named_errors_prefix_and_keep_the_name() -> None:
    e = errors.ModelError("leash", "value is not finite (nan)")
    assert str(e) == "leash: value is not finite (nan)" and e.constraint == "leash"
    i = errors.InputError("u_ref", "must be finite")
    assert str(i) == "u_ref: must be finite" and i.argument == "u_ref"


def test_an_unknown_backend_is_a_value_error_listing_the_allowed() -> None:
    with pytest.raises(ValueError, match=r"'cplex'.*daqp") as err:
        make_backend("cplex")
    assert isinstance(err.value, errors.BackendError)


def _filter(**kw) -> pcbf_rt.SafetyFilter:
    """ẋ = u ∈ [0.5, 1], h = 1 − x, α = 1: the row u ≤ h is infeasible once h < 0.5."""
    piece = pcbf_rt.SmoothPiece("wall", lambda x, k, t: 1.0 - x[0],
                                lambda x, k, t: np.array([-1.0]), lambda x, k, t: np.zeros(1))
    p = pcbf_rt.Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                        inputs=pcbf_rt.InputPolytope.box(0.5, 1.0), params=1, barrier=[piece])
    return pcbf_rt.SafetyFilter(p, dt=0.01, infeasible="raise", **kw)


def test_the_raise_policy_raises_infeasible_and_unsafe_errors() -> None:
    flt = _filter()
    flt([0.0], [1.0], 0.0)
    k, last = flt.k, flt.last
    with pytest.raises(errors.InfeasibleError, match=r"^PCBF-QP not solved at t=0\.01 ") as err:
        flt([0.9], [1.0], 0.01)  # h = 0.1: u ≤ 0.1 and u ≥ 0.5
    assert not isinstance(err.value, errors.UnsafeError)
    with pytest.raises(errors.UnsafeError, match=r"outside the safe set: wall = -0\.5"):
        flt([1.5], [1.0], 0.02)  # h = −0.5: outside the safe set
    assert flt.k.tolist() == k.tolist() and flt.last is last  # state unchanged


def test_a_raising_user_function_is_a_model_error_naming_it() -> None:
    def boom(x, k, t):
        raise RuntimeError("no")

    piece = pcbf_rt.SmoothPiece("wall", boom, lambda x, k, t: np.array([-1.0]),
                                lambda x, k, t: np.zeros(1))
    p = pcbf_rt.Problem(f=lambda x: np.zeros(1), g=lambda x: np.ones((1, 1)), n_x=1,
                        inputs=pcbf_rt.InputPolytope.box(-1.0, 1.0), params=1,
                        barrier=[piece])
    flt = pcbf_rt.SafetyFilter(p, dt=0.01)
    with pytest.raises(errors.ModelError) as err:
        flt([0.0], [0.0], 0.0)
    assert err.value.constraint == "wall" and str(err.value).startswith("wall: ")
