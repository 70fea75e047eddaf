"""nspi_sym: task-hierarchical robot control by null-space projection with PD, path-integral
and iLQR task controllers, derived symbolically with CasADi and compiled to C."""

from . import models
from .codegen.export import export
from .compile import BatchEvaluator, BufferedCall, compile_function
from .derive import TaskTerms, derive
from .errors import CompileError, ConfigError, DerivationError, ModelError, NspiError
from .hierarchy import Hierarchy, Level
from .ilqr import ILQR
from .params import Parameter, ParameterSet, parameter
from .path_integral import PathIntegral
from .pd import PD
from .simulate import SimulationResult, simulate
from .system import Agent, ControlAffineSystem, compose
from .task import Task, stack

__version__ = "0.1.0"

__all__ = [
    "Agent",
    "BatchEvaluator",
    "BufferedCall",
    "CompileError",
    "ConfigError",
    "ControlAffineSystem",
    "DerivationError",
    "Hierarchy",
    "ILQR",
    "Level",
    "ModelError",
    "NspiError",
    "PD",
    "Parameter",
    "PathIntegral",
    "ParameterSet",
    "SimulationResult",
    "Task",
    "TaskTerms",
    "compile_function",
    "compose",
    "derive",
    "export",
    "models",
    "parameter",
    "simulate",
    "stack",
]
