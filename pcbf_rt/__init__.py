"""pcbf_rt: a real-time safety filter with parametrized control barrier functions (PCBF-QP).

The public API: write a problem as a symbolic :class:`Model` (or, for models that cannot be
written as expressions, a callable :class:`Problem`), compile it once into a
:class:`SafetyFilter`, call the filter every control step, and replay closed loops with
:func:`simulate`.
"""

from pcbf_rt.backends.base import QpStatus, SolverOptions
from pcbf_rt.classk import Linear
from pcbf_rt.constraints.barrier import BarrierPiece, SmoothPiece
from pcbf_rt.constraints.inputs import InputPolytope
from pcbf_rt.constraints.matrix_constraint import LmiConstraint, MatrixConstraint
from pcbf_rt.constraints.param import ParamConstraint, ScalarParamConstraint
from pcbf_rt.errors import (
    BackendError,
    ConfigError,
    InfeasibleError,
    InputError,
    ModelError,
    NativeEngineWarning,
    PcbfError,
    ProblemError,
    SolverError,
    UnsafeError,
)
from pcbf_rt.filter import SafetyFilter
from pcbf_rt.params import Euclidean, ParameterSpace
from pcbf_rt.problem import Problem
from pcbf_rt.record import InfeasiblePolicy, StepRecord, StepStatus
from pcbf_rt.stepper import Trajectory, simulate
from pcbf_rt.symbolic import Model, Row

__version__ = "0.2.0"

__all__ = [
    "BackendError",
    "BarrierPiece",
    "ConfigError",
    "Euclidean",
    "InfeasibleError",
    "InfeasiblePolicy",
    "InputError",
    "InputPolytope",
    "Linear",
    "LmiConstraint",
    "MatrixConstraint",
    "Model",
    "ModelError",
    "NativeEngineWarning",
    "ParamConstraint",
    "ParameterSpace",
    "PcbfError",
    "Problem",
    "ProblemError",
    "QpStatus",
    "Row",
    "SafetyFilter",
    "ScalarParamConstraint",
    "SmoothPiece",
    "SolverError",
    "SolverOptions",
    "StepRecord",
    "StepStatus",
    "Trajectory",
    "UnsafeError",
    "__version__",
    "simulate",
]
