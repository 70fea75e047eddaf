"""Level controllers: what chooses each level's input u_k in a hierarchy.

* :mod:`.base`: the controller protocol. *Inline* controllers (PD) write u_k into the
  hierarchy's SX expression (``level_law``); *external* ones (path integral, iLQR) bind a
  run-time policy to a level whose u_k is a free input (``bind`` → :class:`~.base.Policy`).
* :mod:`.pd`: the PD task law, the paper's eq. (q ddot PD).
* :mod:`.path_integral`: the path-integral controller and its compiled sampler.
* :mod:`.ilqr`: iLQR (problem, generated passes, solver loop, hierarchy level).
* :mod:`.whole_problem`: iLQR on the whole problem with the tasks as costs (no hierarchy).
* :mod:`.smoothing`: Savitzky–Golay / low-pass smoothing of a sampled level input.
* :mod:`.mppi`: plain MPPI on the whole system with the tasks as costs (no hierarchy), on the
  path-integral sampler.
* :mod:`.contact_forces`: the contact-force level, a QP that keeps a legged robot's contact forces
  inside their linearised cones (:mod:`.contact_forces_cone`), an input filter of the controller.

May import the core (``nspi_sym.system``, ``.hierarchy``, ``.simulate``, ...) and
:mod:`nspi_sym.codegen`; never :mod:`nspi_sym.campaigns` or the CLI.
"""

from .base import ExternalController, Policy, scalar_cost
from .contact_forces import ContactForceFilter
from .ilqr import ILQR
from .path_integral import PathIntegral, Sampler
from .pd import PD

__all__ = ["ILQR", "PD", "ContactForceFilter", "ExternalController", "PathIntegral", "Policy", "Sampler", "scalar_cost"]
