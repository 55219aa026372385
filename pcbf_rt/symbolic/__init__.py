"""The symbolic front end: models written as CasADi expressions, derivatives derived.

:class:`Model` declares symbols and expressions; :func:`pcbf_rt.symbolic.derive.derive`
turns a model into the two functions of the evaluation contract (:mod:`pcbf_rt.evaluation`).
"""

from pcbf_rt.symbolic.model import Model, Row
from pcbf_rt.symbolic.spaces import ParamBlock, Space

__all__ = ["Model", "ParamBlock", "Row", "Space"]
