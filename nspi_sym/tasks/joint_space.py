"""Joint-space tasks of robots: joint limits (set-based) and posture.

For systems built by :meth:`nspi_sym.robots.Robot.system`. Joint positions in rad (revolute,
continuous) or m (prismatic).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from nspi_sym.checks import renamed
from nspi_sym.errors import ModelError
from nspi_sym.params import ParameterSet, parameter
from nspi_sym.task import Task

from ._robot import approach_test, robot_activation, robot_of
from .arm import arm_posture, is_planar_arm


def _joint_coordinates(robot) -> ca.SX:
    """The joints' coordinates, in the order of ``robot.joint_names`` (a floating base's come first in q)."""
    return getattr(robot, "q_joints", robot.q)


def _joint_rows(robot, joints) -> list[int]:
    names = robot.joint_names
    if joints is None:
        return list(range(len(names)))
    unknown = [j for j in joints if j not in names]
    if unknown:
        raise ModelError(f"joints {unknown} are not movable joints of the robot; they are {names}")
    return [names.index(j) for j in joints]


def joint_limits(
    system,
    margin: float = 0.1,
    joints=None,
    activation: str = "hard",
    sharpness: float = 50.0,
    approach: str | None = "velocity",
    name: str = "joint_limits",
) -> Task:
    """Set-based joint-limit task: for each joint i with finite limits [l_i, u_i], two rows

        σ = u_i − q_i  and  σ = q_i − l_i  (distance to each limit, rad or m), desired m_i = ``margin`` · (u_i − l_i),

    each active while σ < m_i and (when the velocities are states) the joint moves toward that
    limit, σ̇ < 0 (``approach="velocity"``, the default; None: no approach test). ``margin`` is a fraction of each joint's range (0 < margin < 0.5), so one
    number serves revolute (rad) and prismatic (m) joints. Continuous joints have no rows.
    ``joints``: names (default all). No ``clearance``: that is reserved for distances to obstacle
    surfaces (m), and σ < 0 means a violated limit. Parameter:
    ``{name}.margin`` (the fraction).
    """
    robot = robot_of(system)
    approach = approach_test(approach, "joint_limits")
    rows_q = [i for i in _joint_rows(robot, joints) if np.isfinite(robot.lower_limits[i])]
    if not rows_q:
        raise ModelError(f"joint_limits: none of the joints {robot.joint_names} has finite position limits")
    if not 0 < margin < 0.5:
        raise ModelError(f"joint_limits: margin={margin} is a fraction of each joint's range; it must be in (0, 0.5)")
    lo, hi = robot.lower_limits, robot.upper_limits
    flat = [robot.joint_names[i] for i in rows_q if not hi[i] > lo[i]]
    if flat:
        raise ModelError(f"joint_limits: joints {flat} have an empty range (lower = upper); lock them instead")
    m = parameter(f"{name}.margin", margin)
    q = _joint_coordinates(robot)
    h = ca.vertcat(*[e for i in rows_q for e in (hi[i] - q[i], q[i] - lo[i])])
    ranges = ca.SX(np.repeat([hi[i] - lo[i] for i in rows_q], 2))
    target = m.symbol * ranges
    act = robot_activation(system, activation, h, target, approach, sharpness)
    return Task(
        name=name,
        h=h,
        target=target,
        params=ParameterSet([m]),
        activation=act,
        smooth=activation == "smooth",
    )


def posture(system, target=None, joints=None, name: str = "posture", *, centre=None) -> Task:
    """σ = q (selected ``joints``, default all), desired ``target`` (default: the middle of each
    joint's range, 0 for continuous joints). Parameter: ``{name}.centre``. ``centre=`` is the
    deprecated name of ``target``.

    On a planar arm (:func:`nspi_sym.models.planar_arm`) σ = q of every joint, ``target``
    default 0 (``joints`` must be None).
    """
    target = renamed("tasks.posture", "centre", "target", centre, target)
    if is_planar_arm(system):
        if joints is not None:
            raise ModelError("posture: a planar arm's posture covers every joint; give joints=None")
        return arm_posture(system, target, name)
    centre = target
    robot = robot_of(system)
    rows = _joint_rows(robot, joints)
    lo, hi = robot.lower_limits[rows], robot.upper_limits[rows]
    bounded = np.isfinite(lo) & np.isfinite(hi)
    default = np.zeros(len(rows))
    default[bounded] = 0.5 * (lo[bounded] + hi[bounded])
    c = parameter(f"{name}.centre", default if centre is None else centre)
    if c.size != len(rows):
        raise ModelError(f"posture: centre needs {len(rows)} values (one per joint), got {c.size}")
    return Task(
        name=name,
        h=ca.vertcat(*(_joint_coordinates(robot)[i] for i in rows)),
        target=c.symbol,
        params=ParameterSet([c]),
    )
