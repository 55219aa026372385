"""One exception tree for pcbf_rt.

Every error the library raises derives from :class:`PcbfError`. Messages name the offending
argument, constraint or key and, where a finite set is allowed, list the allowed values.
"""

from __future__ import annotations


class PcbfError(Exception):
    """Base class of every error raised by pcbf_rt."""


class ProblemError(PcbfError, ValueError):
    """A problem definition is inconsistent (dimensions, gains, weights)."""


class ModelError(PcbfError):
    """A user-supplied function returned a wrong shape, a non-finite value, or raised.

    Attributes:
        constraint: Name of the constraint (or dynamics term) whose function failed.
    """

    def __init__(self, constraint: str, message: str) -> None:
        super().__init__(f"{constraint}: {message}")
        self.constraint = constraint


class InputError(PcbfError, ValueError):
    """A filter call received a bad argument (non-finite, wrong shape, time going backwards).

    Attributes:
        argument: Name of the offending argument (``"x"``, ``"u_ref"``, ``"t"``, ``"k0"``).
    """

    def __init__(self, argument: str, message: str) -> None:
        super().__init__(f"{argument}: {message}")
        self.argument = argument


class BackendError(PcbfError, ValueError):
    """An unknown or unavailable solver backend was requested."""


class SolverError(PcbfError):
    """A solver backend failed internally (exception, NaN solution, error status)."""


class InfeasibleError(PcbfError):
    """The PCBF-QP was infeasible and the filter's policy is ``"raise"``."""


class UnsafeError(InfeasibleError):
    """A sample is outside the safe set and the filter's policy is ``"raise"``."""


class ConfigError(PcbfError):
    """A scenario configuration is invalid."""


class NativeEngineWarning(UserWarning):
    """A filter asked for the native engine (``engine="auto"``) runs on the Python engine."""
