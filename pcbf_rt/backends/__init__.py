"""QP solver backends behind one protocol (see :mod:`pcbf_rt.backends.base`)."""

from pcbf_rt.backends.base import Backend, QpStatus, SolverOptions, make_backend
from pcbf_rt.backends.registry import NAMES

__all__ = ["NAMES", "Backend", "QpStatus", "SolverOptions", "make_backend"]
