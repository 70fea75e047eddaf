"""nspi_sym: task-hierarchical robot control by null-space projection with PD, path-integral
and iLQR task controllers, derived symbolically with CasADi and compiled to C.

Layers, each importing only those above it (``tests/test_layout.py`` checks this):

1. :mod:`nspi_sym.errors`, then :mod:`nspi_sym.codegen` (compiled evaluation, its cache, the
   lane emitter);
2. the core, flat here: :mod:`.system`, :mod:`.params`, :mod:`.derive`, :mod:`.linalg`,
   :mod:`.task`, :mod:`.hierarchy`, :mod:`.models`, :mod:`.plant`, :mod:`.controller`,
   :mod:`.simulate`; then the task library
   :mod:`nspi_sym.tasks`;
3. :mod:`nspi_sym.controllers` (PD, path integral, iLQR, whole-problem iLQR);
4. :mod:`nspi_sym.campaigns` (scenarios, trials, campaigns, reports) and the scenario
   registry :mod:`nspi_sym.scenarios`;
5. the CLI: :mod:`nspi_sym.cli` and :mod:`nspi_sym.commands`.
"""

from . import models
from .codegen.compile import BatchEvaluator, BufferedCall, compile_function
from .controller import Controller
from .controllers.ilqr import ILQR
from .controllers.path_integral import PathIntegral, Sampler
from .controllers.pd import PD
from .deploy import export
from .derive import TaskTerms, derive
from .errors import (
    CampaignError,
    CompileError,
    ConfigError,
    DerivationError,
    ModelError,
    NspiDeprecationWarning,
    NspiError,
)
from .hierarchy import Hierarchy, Level
from .params import Parameter, ParameterSet, parameter
from .plant import DesignPlant, Disturbed, Plant, Predicted
from .simulate import SimulationResult, simulate
from .system import Agent, ControlAffineSystem, compose
from .task import Task, stack

__version__ = "0.1.0"

__all__ = [
    "Agent",
    "BatchEvaluator",
    "BufferedCall",
    "CampaignError",
    "CompileError",
    "ConfigError",
    "ControlAffineSystem",
    "Controller",
    "DerivationError",
    "DesignPlant",
    "Disturbed",
    "Hierarchy",
    "ILQR",
    "Level",
    "ModelError",
    "NspiDeprecationWarning",
    "NspiError",
    "PD",
    "Parameter",
    "Plant",
    "Predicted",
    "PathIntegral",
    "Sampler",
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
