"""Backend registry: names → backend classes."""

from __future__ import annotations

from pcbf_rt.backends.base import Backend, SolverOptions
from pcbf_rt.errors import BackendError

NAMES = ("daqp", "osqp", "proxsuite", "piqp")
"""Warm-started compiled backends; ``qpsolvers:<solver>`` is accepted as well."""


def create(name: str, options: SolverOptions | None = None) -> Backend:
    """Create the backend called ``name`` (see :func:`pcbf_rt.backends.base.make_backend`)."""
    if name == "daqp":
        from pcbf_rt.backends.daqp_ import DaqpBackend

        return DaqpBackend(options)
    if name == "osqp":
        from pcbf_rt.backends.osqp_ import OsqpBackend

        return OsqpBackend(options)
    if name == "proxsuite":
        from pcbf_rt.backends.proxsuite_ import ProxsuiteBackend

        return ProxsuiteBackend(options)
    if name == "piqp":
        from pcbf_rt.backends.piqp_ import PiqpBackend

        return PiqpBackend(options)
    if isinstance(name, str) and name.startswith("qpsolvers:"):
        from pcbf_rt.backends.qpsolvers_ import QpsolversBackend

        return QpsolversBackend(name.split(":", 1)[1], options)
    raise BackendError(f"unknown backend {name!r}; allowed: {', '.join(NAMES)}, "
                       f"qpsolvers:<solver>")
