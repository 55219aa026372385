"""Constraint kinds: the QP's row blocks and the callable front end's constraint classes."""

from pcbf_rt.constraints.barrier import BarrierPiece, SmoothPiece
from pcbf_rt.constraints.base import Layout, RowBlock
from pcbf_rt.constraints.inputs import InputPolytope, InputRows
from pcbf_rt.constraints.matrix_constraint import LmiConstraint, MatrixConstraint
from pcbf_rt.constraints.param import ParamConstraint, ScalarParamConstraint

__all__ = [
    "BarrierPiece",
    "InputPolytope",
    "InputRows",
    "Layout",
    "LmiConstraint",
    "MatrixConstraint",
    "ParamConstraint",
    "RowBlock",
    "ScalarParamConstraint",
    "SmoothPiece",
]
