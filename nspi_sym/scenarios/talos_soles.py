"""Talos's flat soles: their contact rectangles and the set-based balance task over their support
polygon (``humanoid-reach``'s ``balance="polygon"``).

Each sole's contact rectangle is (forward, back, half width) = :data:`SOLE_RECTANGLE` (m) in the
sole frame; its corners, in the world (m), are functions of q.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from nspi_sym import tasks
from nspi_sym.errors import ConfigError, ModelError
from nspi_sym.params import ParameterSet, parameter
from nspi_sym.robots.contact import convex_hull
from nspi_sym.task import Task
from nspi_sym.tasks.contacts import edge_distances

SOLES = ("left_sole_link", "right_sole_link")
# the soles' contact rectangle in each sole frame: (forward, back, half width) (m)
SOLE_RECTANGLE = (0.10, 0.10, 0.065)


def sole_corners(robot, rectangle=SOLE_RECTANGLE) -> list[ca.SX]:
    """The world positions (SX of q, m) of the four corners of each sole's contact rectangle."""
    fwd, back, half = rectangle
    out = []
    for sole in SOLES:
        p, R = robot.frame_position(sole), robot.frame_rotation(sole)
        for cx, cy in ((fwd, half), (-back, half), (-back, -half), (fwd, -half)):
            out.append(p + ca.mtimes(R, ca.DM([cx, cy, 0.0])))
    return out


def sole_polygon(
    system, q0, margin: float = 0.03, rectangle=SOLE_RECTANGLE, approach: str | None = "velocity", name: str = "balance"
) -> Task:
    """Set-based balance task on flat feet: the CoM's ground projection c kept ``margin`` (m)
    inside the support polygon of the soles' rectangles (``rectangle`` = (forward, back, half
    width) in each sole frame). One row per edge (p_i, p_j) of the convex hull of the corners at
    ``q0``, σ_ij = (p_j − p_i) × (c − p_i) / ‖p_j − p_i‖ (m, positive inside), desired ``margin``,
    active while σ_ij < margin and c approaches the edge: the maths of
    :func:`nspi_sym.tasks.support_polygon`, whose polygon corners are frames, with sole corners.
    Parameter ``{name}.margin``."""
    robot = system.robot
    if approach not in ("velocity", None):
        raise ConfigError(f"sole_polygon: approach={approach!r} must be 'velocity' or None")
    corners = [c[0:2] for c in sole_corners(robot, rectangle)]
    at_q0 = np.array([np.asarray(v, dtype=float).ravel() for v in ca.Function("c", [robot.q], corners)(q0)])
    hull = convex_hull(at_q0)
    if len(hull) < 3:
        raise ModelError(f"sole_polygon: the sole corners {at_q0.round(3).tolist()} span no polygon at q0")
    h = edge_distances(corners, at_q0, hull, robot.center_of_mass()[0:2])
    m = parameter(f"{name}.margin", margin)
    target = m.symbol * ca.SX.ones(h.size1(), 1)
    margins = [target - h]
    if approach == "velocity":  # and c moves toward the edge along the drift: σ̇ = (∂σ/∂x) f < 0
        margins.append(-ca.mtimes(ca.jacobian(h, system.x), system.f))
    act = tasks.hard_activation(*margins)
    return Task(name=name, h=h, target=target, params=ParameterSet([m]), activation=act)
