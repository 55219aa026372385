"""The native engine: a filter's whole step as one compiled C call (docs/native.md).

:mod:`~pcbf_rt.native.codegen` writes the C source of a filter's step,
:mod:`~pcbf_rt.native.build` compiles and caches it, :mod:`~pcbf_rt.native.engine` binds it
to the filter's buffers. ``SafetyFilter(..., engine="auto")`` uses it where it can.
"""

from pcbf_rt.native.build import BuildError, cache_dir

__all__ = ["BuildError", "cache_dir"]
