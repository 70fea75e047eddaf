"""Tasks on contact frames: hold the contact frames, put the centre of mass over the feet.

For systems built by :meth:`nspi_sym.robots.Robot.system` or by
:class:`nspi_sym.robots.contact.ContactDynamics` (whose ``system`` already holds its contacts:
there a contact frame's acceleration does not depend on the torques, and :func:`support_center`
places the CoM over them). Positions in m, world frame; orientations as rotation vectors (rad).
"""

from __future__ import annotations

import re

import casadi as ca
import numpy as np

from nspi_sym.checks import vector
from nspi_sym.errors import ModelError
from nspi_sym.params import ParameterSet, parameter
from nspi_sym.robots.contact import contact_list
from nspi_sym.task import Task, stack

from ._robot import robot_of
from .frames import frame_orientation, frame_position


def _at(robot, q0, exprs: list[ca.SX]) -> list[np.ndarray]:
    """Values of SX expressions of q at ``q0`` (default: the robot's neutral configuration)."""
    names = getattr(robot, "coordinate_names", robot.joint_names)
    q = robot.neutral() if q0 is None else vector(q0, robot.nq, "q0", owner="contact_frames: ", hint=f" ({names})")
    return [np.asarray(v, dtype=float) for v in ca.Function("at", [robot.q], exprs)(q)]


def contact_frames(system, contacts=None, q0=None, name: str = "contact_frames") -> Task:
    """σ = the contact frames' placements: each point contact's world position p (m, 3 rows), each
    flat contact's position and orientation error log(R*ᵀ R) (rad, 3 more rows); desired: their
    placements at ``q0`` (default: the neutral configuration).

    ``contacts`` as for :class:`~nspi_sym.robots.contact.ContactDynamics` (frame names, or
    ``(frame, "point" | "flat")`` pairs). At the top of a hierarchy on a system without contact
    constraints (e.g. a floating base at the acceleration level) this task holds the feet.
    Parameters: ``{name}_{frame}_position.target`` (3) and, for flat contacts,
    ``{name}_{frame}_orientation.target`` (3, a rotation vector).
    """
    robot = robot_of(system)
    if contacts is None:
        raise ModelError(f"contact_frames: give contacts=[...], frame names of {robot.name!r} (e.g. its feet)")
    items = contact_list(robot, contacts, who="contact_frames")
    frames = [robot.frame_position(c.frame) for c in items] + [robot.frame_rotation(c.frame) for c in items]
    values = _at(robot, q0, frames)
    parts = []
    for k, c in enumerate(items):
        label = re.sub(r"\W", "_", c.frame)
        parts.append(frame_position(system, link=c.frame, target=values[k].ravel(), name=f"{name}_{label}_position"))
        if c.kind == "flat":
            parts.append(
                frame_orientation(
                    system, link=c.frame, target=values[len(items) + k], name=f"{name}_{label}_orientation"
                )
            )
    return stack(parts, name=name)


def support_center(system, feet=None, target=(0.0, 0.0), name: str = "support_center") -> Task:
    """σ = c_xy − (1/n) Σ_i p_i,xy (m, 2): the ground projection of the centre of mass c relative to
    the mean of the ``feet`` frames' ground projections (the vertex centroid of their support
    polygon); desired ``target`` (m, default 0: the CoM over the middle of the feet).

    Parameter ``{name}.target`` (2).
    """
    robot = robot_of(system)
    if feet is None or isinstance(feet, str) or not feet:
        raise ModelError(f"support_center: feet={feet!r} must be a list of frame names of {robot.name!r} (its feet)")
    items = contact_list(robot, list(feet), who="support_center")
    mean = sum(robot.frame_position(c.frame)[0:2] for c in items) / len(items)
    h = robot.center_of_mass()[0:2] - mean
    g = parameter(f"{name}.target", target)
    if g.size != 2:
        raise ModelError(f"support_center: target={target!r} must be 2 numbers (m), the CoM's x, y from the feet")
    return Task(name=name, h=h, target=g.symbol, params=ParameterSet([g]))
