"""Scenario signals as data: leader positions d(t) and reference inputs u_ref(t).

Every signal has ``value(t)`` and ``rate(t)`` (the exact time derivative of the same
definition; right derivative at kinks). Leader profiles must be non-decreasing (the paper's
§4.1 rule 3 and the time-varying ρ remark of §3 need ḋ ≥ 0); :func:`leader_is_monotone`
verifies it.

Configs describe signals as data (a ``kind`` plus its keys, see ``docs/cli.md``);
:func:`from_config` turns such a validated description into a signal. The leader kinds are
:data:`LEADER_KINDS`, the reference-input kinds :data:`REFERENCE_KINDS`.
"""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from pcbf_rt.errors import ProblemError


class Signal(ABC):
    """A scalar function of time."""

    kind: str = "abstract"

    @abstractmethod
    def value(self, t: float) -> float:
        """Value at time t [s]."""

    @abstractmethod
    def rate(self, t: float) -> float:
        """Time derivative at t [1/s] (right derivative at kinks)."""

    @abstractmethod
    def expr(self, t: Any) -> Any:
        """The signal as a CasADi expression of the time symbol ``t``.

        The same arithmetic as :meth:`value`, for symbolic models and generated code.
        """

    def __call__(self, t: float) -> float:
        """Alias for :meth:`value`."""
        return self.value(t)

    def min_rate(self, t_end: float) -> float:
        """Smallest rate over [0, t_end] (exact where the kind knows it)."""
        n = 2001
        return min(self.rate(t_end * i / (n - 1)) for i in range(n))


@dataclass(frozen=True)
class Constant(Signal):
    """``value`` for all t."""

    level: float
    kind: str = field(default="constant", init=False)

    def value(self, t: float) -> float:
        """Return the constant."""
        return self.level

    def rate(self, t: float) -> float:
        """Return 0."""
        return 0.0

    def expr(self, t: Any) -> Any:
        """The constant."""
        return 0.0 * t + self.level

    def min_rate(self, t_end: float) -> float:
        """Return 0."""
        return 0.0


@dataclass(frozen=True)
class Linear(Signal):
    """``start + speed·t``."""

    start: float
    speed: float
    kind: str = field(default="linear", init=False)

    def value(self, t: float) -> float:
        """Return start + speed·t."""
        return self.start + self.speed * t

    def rate(self, t: float) -> float:
        """Return speed."""
        return self.speed

    def expr(self, t: Any) -> Any:
        """Start + speed·t."""
        return self.start + self.speed * t

    def min_rate(self, t_end: float) -> float:
        """Return speed."""
        return self.speed


@dataclass(frozen=True)
class PiecewiseLinear(Signal):
    """Linear interpolation through knots (times ascending); constant outside them."""

    times: tuple[float, ...]
    values: tuple[float, ...]
    kind: str = field(default="piecewise_linear", init=False)

    def __post_init__(self) -> None:
        if len(self.times) != len(self.values) or len(self.times) < 1:
            raise ProblemError("piecewise_linear needs equally many (≥ 1) times and values")
        if any(b <= a for a, b in zip(self.times, self.times[1:], strict=False)):
            raise ProblemError(f"piecewise_linear times must increase strictly, got "
                               f"{list(self.times)}")

    def _segment(self, t: float) -> int:
        return bisect.bisect_right(self.times, t) - 1

    def value(self, t: float) -> float:
        """Interpolated value."""
        ts, vs = self.times, self.values
        if t <= ts[0]:
            return vs[0]
        if t >= ts[-1]:
            return vs[-1]
        i = self._segment(t)
        w = (t - ts[i]) / (ts[i + 1] - ts[i])
        return vs[i] + w * (vs[i + 1] - vs[i])

    def expr(self, t: Any) -> Any:
        """The interpolation as nested ``if_else`` on the segments (value's arithmetic)."""
        import casadi as ca

        ts, vs = self.times, self.values
        out = 0.0 * t + vs[0]
        for i in range(len(ts) - 1):
            w = (t - ts[i]) / (ts[i + 1] - ts[i])
            out = ca.if_else(t >= ts[i], vs[i] + w * (vs[i + 1] - vs[i]), out)
        return ca.if_else(t >= ts[-1], vs[-1], out)

    def rate(self, t: float) -> float:
        """Slope of the segment containing t (right derivative)."""
        ts, vs = self.times, self.values
        if t < ts[0] or t >= ts[-1]:
            return 0.0
        i = self._segment(t)
        return (vs[i + 1] - vs[i]) / (ts[i + 1] - ts[i])

    def min_rate(self, t_end: float) -> float:
        """Smallest segment slope (0 outside the knots)."""
        slopes = [(b - a) / (tb - ta) for a, b, ta, tb in
                  zip(self.values, self.values[1:], self.times, self.times[1:], strict=False)]
        return min([0.0, *slopes]) if slopes else 0.0


@dataclass(frozen=True)
class SinusoidRamp(Signal):
    """``d0 + speed·t + amplitude·sin(omega·t)``; monotone iff speed ≥ |amplitude·omega|."""

    d0: float
    speed: float
    amplitude: float
    omega: float
    kind: str = field(default="sinusoid", init=False)

    def value(self, t: float) -> float:
        """Return the ramp plus sinusoid."""
        return self.d0 + self.speed * t + self.amplitude * math.sin(self.omega * t)

    def expr(self, t: Any) -> Any:
        """d0 + speed·t + amplitude·sin(omega·t)."""
        import casadi as ca

        return self.d0 + self.speed * t + self.amplitude * ca.sin(self.omega * t)

    def rate(self, t: float) -> float:
        """Return speed + amplitude·omega·cos(omega·t)."""
        return self.speed + self.amplitude * self.omega * math.cos(self.omega * t)

    def min_rate(self, t_end: float) -> float:
        """Exact minimum over [0, t_end]: speed + c·min cos(|ω|t) with c = amplitude·omega."""
        c = self.amplitude * self.omega
        if c <= 0.0:
            return self.speed + c  # at t = 0, where cos = 1
        return self.speed + c * math.cos(min(abs(self.omega) * t_end, math.pi))


@dataclass(frozen=True)
class SinusoidSum(Signal):
    """``offset + Σ aᵢ cos(ωᵢ t + φᵢ)`` (e.g. the LMI example's 0.5 + cos 6t)."""

    offset: float
    amplitudes: tuple[float, ...] = ()
    omegas: tuple[float, ...] = ()
    phases: tuple[float, ...] = ()
    kind: str = field(default="sinusoid_sum", init=False)

    def __post_init__(self) -> None:
        n = len(self.amplitudes)
        if len(self.omegas) != n or (self.phases and len(self.phases) != n):
            raise ProblemError("sinusoid_sum needs equally many amplitudes, omegas (and phases)")

    def _phase(self, i: int) -> float:
        return self.phases[i] if self.phases else 0.0

    def value(self, t: float) -> float:
        """Return the sum."""
        return self.offset + sum(a * math.cos(w * t + self._phase(i)) for i, (a, w) in
                                 enumerate(zip(self.amplitudes, self.omegas, strict=True)))

    def expr(self, t: Any) -> Any:
        """Offset + Σ aᵢ cos(ωᵢ t + φᵢ), summed as :meth:`value` sums (the terms first)."""
        import casadi as ca

        terms = 0.0 * t
        for i, (a, w) in enumerate(zip(self.amplitudes, self.omegas, strict=True)):
            terms = terms + a * ca.cos(w * t + self._phase(i))
        return self.offset + terms

    def rate(self, t: float) -> float:
        """Return the derivative of the sum."""
        return -sum(a * w * math.sin(w * t + self._phase(i)) for i, (a, w) in
                    enumerate(zip(self.amplitudes, self.omegas, strict=True)))


@dataclass(frozen=True)
class PiecewiseConstant(Signal):
    """``values[i]`` on [times[i], times[i+1]); ``values[0]`` before times[0]."""

    times: tuple[float, ...]
    values: tuple[float, ...]
    kind: str = field(default="piecewise_constant", init=False)

    def __post_init__(self) -> None:
        if len(self.times) != len(self.values) or len(self.times) < 1:
            raise ProblemError("piecewise_constant needs equally many (≥ 1) times and values")
        if any(b <= a for a, b in zip(self.times, self.times[1:], strict=False)):
            raise ProblemError("piecewise_constant times must increase strictly")

    def value(self, t: float) -> float:
        """Return the value of the interval containing t."""
        i = bisect.bisect_right(self.times, t) - 1
        return self.values[max(i, 0)]

    def rate(self, t: float) -> float:
        """Return 0 (a reference input needs no derivative)."""
        return 0.0

    def expr(self, t: Any) -> Any:
        """Nested ``if_else`` on the intervals."""
        import casadi as ca

        out = 0.0 * t + self.values[0]
        for ti, vi in zip(self.times[1:], self.values[1:], strict=True):
            out = ca.if_else(t >= ti, vi, out)
        return out


@dataclass(frozen=True)
class Minimum(Signal):
    """``min(a(t), b(t))`` of two signals, e.g. the sudden stop d = min(2 + t, 10)."""

    a: Signal
    b: Signal
    kind: str = field(default="min", init=False)

    def value(self, t: float) -> float:
        """Return the smaller value."""
        return min(self.a.value(t), self.b.value(t))

    def expr(self, t: Any) -> Any:
        """Fmin of the two expressions."""
        import casadi as ca

        return ca.fmin(self.a.expr(t), self.b.expr(t))

    def rate(self, t: float) -> float:
        """Rate of the smaller signal (right derivative at the switch)."""
        va, vb = self.a.value(t), self.b.value(t)
        if va < vb:
            return self.a.rate(t)
        if vb < va:
            return self.b.rate(t)
        return min(self.a.rate(t), self.b.rate(t))


@dataclass(frozen=True)
class RateOf(Signal):
    """The time derivative of another signal (e.g. a measured range rate)."""

    base: Signal
    kind: str = field(default="rate", init=False)

    def value(self, t: float) -> float:
        """Return the base signal's rate."""
        return self.base.rate(t)

    def rate(self, t: float) -> float:
        """Not needed of a measured rate; NaN."""
        return math.nan

    def expr(self, t: Any) -> Any:
        """The derivative of the base's expression."""
        import casadi as ca

        return ca.jacobian(self.base.expr(t), t)


def leader_is_monotone(signal: Signal, t_end: float) -> bool:
    """Whether a leader profile never moves backwards on [0, t_end] (ḋ ≥ 0)."""
    return signal.min_rate(t_end) >= 0.0


def piecewise_linear(times: Sequence[float], values: Sequence[float]) -> PiecewiseLinear:
    """Convenience constructor taking any sequences."""
    return PiecewiseLinear(tuple(float(t) for t in times), tuple(float(v) for v in values))


def _floats(values: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


_LEADER_BUILDERS: dict[str, Callable[[Mapping[str, Any]], Signal]] = {
    "constant": lambda p: Constant(float(p["position"])),
    "linear": lambda p: Linear(float(p["start"]), float(p["speed"])),
    "piecewise_linear": lambda p: PiecewiseLinear(_floats(p["times"]), _floats(p["positions"])),
    "sinusoid": lambda p: SinusoidRamp(float(p["d0"]), float(p["speed"]),
                                       float(p["amplitude"]), float(p["omega"])),
}
_REFERENCE_BUILDERS: dict[str, Callable[[Mapping[str, Any]], Signal]] = {
    "constant": lambda p: Constant(float(p["value"])),
    "sinusoid": lambda p: SinusoidSum(float(p["offset"]), _floats(p["amplitudes"]),
                                      _floats(p["omegas"]), _floats(p.get("phases") or ())),
    "piecewise_constant": lambda p: PiecewiseConstant(_floats(p["times"]), _floats(p["values"])),
}
_SIGNAL_BUILDERS: dict[str, Callable[[Mapping[str, Any]], Signal]] = {
    "constant": _REFERENCE_BUILDERS["constant"],
    "linear": _LEADER_BUILDERS["linear"],
    "piecewise_linear": lambda p: PiecewiseLinear(_floats(p["times"]), _floats(p["values"])),
    "piecewise_constant": _REFERENCE_BUILDERS["piecewise_constant"],
    "sinusoid": _REFERENCE_BUILDERS["sinusoid"],
}
_BUILDERS = {"leader": _LEADER_BUILDERS, "reference": _REFERENCE_BUILDERS,
             "signal": _SIGNAL_BUILDERS}

LEADER_KINDS: tuple[str, ...] = tuple(_LEADER_BUILDERS)
"""Config kinds of a leader position d(t) [m]:

* ``constant`` {position}: d = position;
* ``linear`` {start, speed}: d = start + speed·t;
* ``piecewise_linear`` {times, positions}: linear through the knots, constant outside;
* ``sinusoid`` {d0, speed, amplitude, omega}: d = d0 + speed·t + amplitude·sin(omega·t).
"""
REFERENCE_KINDS: tuple[str, ...] = tuple(_REFERENCE_BUILDERS)
"""Config kinds of a reference input u_ref(t):

* ``constant`` {value}: u_ref = value;
* ``sinusoid`` {offset, amplitudes, omegas, phases?}: offset + Σ aᵢ cos(ωᵢ t + φᵢ);
* ``piecewise_constant`` {times, values}: values[i] on [times[i], times[i+1]).
"""
ROLES: tuple[str, ...] = tuple(_BUILDERS)
"""Signal roles a config can describe: ``leader``, ``reference`` and ``signal`` (a user
model's measured input; its kind ``rate`` is resolved by the config against another signal)."""


def from_config(role: str, data: Mapping[str, Any]) -> Signal:
    """Build a signal from its config description.

    ḋ (``rate``) comes exactly from the same definition, so a leader described once gives both
    the position used by ρ1 and the speed used by its rows.

    Args:
        role: ``"leader"`` or ``"reference"`` (the kinds differ per role).
        data: Mapping with ``kind`` and that kind's keys (see :data:`LEADER_KINDS`,
            :data:`REFERENCE_KINDS`); values already type-checked (``pcbf_rt.config``).

    Returns:
        The signal.

    Raises:
        ProblemError: For an unknown role or kind, a missing key, or inconsistent knots.
    """
    builders = _BUILDERS.get(role)
    if builders is None:
        raise ProblemError(f"unknown signal role {role!r}; allowed: {', '.join(ROLES)}")
    kind = data.get("kind")
    build = builders.get(kind) if isinstance(kind, str) else None
    if build is None:
        raise ProblemError(f"unknown {role} signal kind {kind!r}; allowed: "
                           f"{', '.join(builders)}")
    try:
        return build(data)
    except KeyError as exc:
        raise ProblemError(f"{role} signal of kind {kind!r} needs key {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise ProblemError(f"{role} signal of kind {kind!r}: {exc}") from None
