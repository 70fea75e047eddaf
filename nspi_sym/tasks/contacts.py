"""Tasks on contact frames: hold the contact frames, put the centre of mass over the feet, keep it
inside their support polygon.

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
from nspi_sym.robots.contact import contact_list, convex_hull
from nspi_sym.task import Task, stack

from ._robot import approach_test, robot_activation, robot_of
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


def edge_distances(points: list[ca.SX], at_q0: np.ndarray, hull: np.ndarray, c: ca.SX) -> ca.SX:
    """σ_ij = (p_j − p_i) × (c − p_i) / ‖p_j − p_i‖ (m, positive inside) for each edge (p_i, p_j) of
    ``hull`` (the convex hull of ``at_q0``, the points' ground positions at q0, counter-clockwise):
    the signed distances of the ground point ``c`` (SX, 2) to the edges' lines, with the corners
    ``points`` (SX, 2 each) at the current state."""
    order = [int(np.argmin(np.linalg.norm(at_q0 - corner, axis=1))) for corner in hull]
    rows = []
    for a, b in zip(order, order[1:] + order[:1]):
        edge, off = points[b] - points[a], c - points[a]
        rows.append((edge[0] * off[1] - edge[1] * off[0]) / ca.norm_2(edge))
    return ca.vertcat(*rows)


def support_polygon(
    system,
    feet=None,
    margin: float = 0.03,
    q0=None,
    activation: str = "hard",
    sharpness: float = 200.0,
    approach: str | None = "velocity",
    name: str = "support_polygon",
) -> Task:
    """Set-based balance task: the ground projection c of the centre of mass kept ``margin`` (m)
    inside the support polygon of the ``feet`` frames. One row per edge (p_i, p_j) of the polygon,

        σ_ij = (p_j − p_i) × (c − p_i) / ‖p_j − p_i‖   (m, the signed distance of c to the edge's
        line, positive inside; the feet's ground positions p at the current state),

    desired ``margin``, each active while σ_ij < margin and (with the rates as states) c moves
    toward that edge, σ̇ < 0 (``approach="velocity"``; None: no approach test). Inside the polygon
    the smallest row is :func:`~nspi_sym.robots.contact.support_polygon_margin`. The edges are
    those of the feet's convex hull, counter-clockwise, at ``q0`` (default: the neutral
    configuration): a foot inside the hull there has no edge. Parameter ``{name}.margin``.
    """
    robot = robot_of(system)
    approach = approach_test(approach, "support_polygon")
    if feet is None or isinstance(feet, str) or len(feet) < 3:
        raise ModelError(
            f"support_polygon: feet={feet!r} must be at least three frame names of {robot.name!r}: a polygon "
            f"needs three corners (for two feet or one, use support_center)"
        )
    items = contact_list(robot, list(feet), who="support_polygon")
    ground = [robot.frame_position(c.frame)[0:2] for c in items]
    at_q0 = np.array([v.ravel() for v in _at(robot, q0, ground)])
    hull = convex_hull(at_q0)
    if len(hull) < 3:
        raise ModelError(
            f"support_polygon: the feet {[c.frame for c in items]} are on one line at q0 (ground positions "
            f"{at_q0.round(4).tolist()}): they span no polygon; give q0 where they do"
        )
    h = edge_distances(ground, at_q0, hull, robot.center_of_mass()[0:2])
    m = parameter(f"{name}.margin", margin)
    target = m.symbol * ca.SX.ones(h.size1(), 1)
    act = robot_activation(system, activation, h, target, approach, sharpness)
    return Task(name=name, h=h, target=target, params=ParameterSet([m]), activation=act, smooth=activation == "smooth")
