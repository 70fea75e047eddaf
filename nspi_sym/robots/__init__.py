"""URDF robots as symbolic models: kinematics, dynamics and control-affine systems.

* :mod:`.urdf`: parse a URDF (standard-library XML) into a plain kinematic-tree description;
* :mod:`.kinematics`: symbolic (SX) world placements of every link frame;
* :mod:`.dynamics`: CRBA for M(q), RNEA for b(q, v), an LᵀDL factorisation solve for M⁻¹;
* :mod:`.spheres`: collision spheres fitted to a link's collision geometry;
* :mod:`.robot`: :class:`Robot`, the user-facing model and its ``system(control=...)``;
* :mod:`.floating`: :class:`FloatingBaseRobot`, a free-flyer root (``Robot.from_urdf(path, floating_base=True)``);
* :mod:`.com`: the centre of mass and its Jacobian;
* :mod:`.contact`: :class:`ContactDynamics`, a floating base held by contact frames (τ-affine, forces λ(x, τ)).

This subpackage imports only the core (:mod:`nspi_sym.system`, ``.errors``, ``.params``, ``.task``).
"""

from .contact import Contact, ContactDynamics, support_polygon_margin
from .floating import FloatingBaseRobot
from .robot import CONTROL_LEVELS, DEFAULT_GRAVITY, Robot
from .urdf import RobotDescription, parse_urdf

__all__ = [
    "CONTROL_LEVELS",
    "Contact",
    "ContactDynamics",
    "DEFAULT_GRAVITY",
    "FloatingBaseRobot",
    "Robot",
    "RobotDescription",
    "parse_urdf",
    "support_polygon_margin",
]
