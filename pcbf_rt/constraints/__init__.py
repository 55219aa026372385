"""Constraint kinds: one row block per module (design §2, style lesson 1)."""

from pcbf_rt.constraints.barrier import BarrierPiece, MinBarrier, SmoothPiece
from pcbf_rt.constraints.base import Layout, RowBlock, StepContext
from pcbf_rt.constraints.inputs import InputPolytope, InputRows
from pcbf_rt.constraints.param import ParamConstraint, ParamRows, ScalarParamConstraint

__all__ = [
    "BarrierPiece",
    "InputPolytope",
    "InputRows",
    "Layout",
    "MinBarrier",
    "ParamConstraint",
    "ParamRows",
    "RowBlock",
    "ScalarParamConstraint",
    "SmoothPiece",
    "StepContext",
]
