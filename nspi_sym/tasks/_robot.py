"""Helpers shared by the robot-frame tasks: the system's robot, default targets, approach test."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np

from nspi_sym.errors import ModelError, NspiDeprecationWarning

from .activation import activation as make_activation


def robot_of(system):
    """The :class:`nspi_sym.robots.Robot` behind ``system`` (built by ``Robot.system(...)``)."""
    robot = getattr(system, "robot", None)
    if robot is None:
        raise ModelError(
            f"system {system.name!r} is not a robot model; build it with "
            f"nspi_sym.robots.Robot.from_urdf(path).system(control=...)"
        )
    return robot


def need_link(robot, link, what: str) -> str:
    """``link`` checked to be a link of ``robot`` (a clear error if missing or unknown)."""
    if link is None:
        raise ModelError(f"{what}: give link=..., one of {robot.links}")
    robot.frame_position(link)  # raises ModelError naming an unknown link
    return link


def at_neutral(robot, expr: ca.SX) -> np.ndarray:
    """Value of an SX expression of q at the robot's neutral configuration (same shape as ``expr``)."""
    return np.asarray(ca.Function("neutral", [robot.q], [expr])(robot.neutral()), dtype=float)


def moves(robot, link: str) -> bool:
    """True if some movable joint lies between the root and ``link``, or the base floats."""
    if getattr(robot, "floating_base", False):
        return True
    joint = robot.description.parent_joint(link)
    while joint is not None:
        if joint.movable:
            return True
        joint = robot.description.parent_joint(joint.parent)
    return False


def has_rates(system) -> bool:
    """True if the joint velocities are states (acceleration and torque levels), so ḣ = (∂h/∂x) f."""
    return "joint_rates" in system.groups


def rate(system, h: ca.SX) -> ca.SX:
    """ḣ along the drift, (∂h/∂x) f: the rate of h at the current velocity when q̈ = 0."""
    return ca.mtimes(ca.jacobian(h, system.x), system.f)


def robot_activation(system, activation: str, h: ca.SX, bound: ca.SX, approach: bool, sharpness) -> ca.SX:
    """The activation of a robot task's rows h: on where h < ``bound`` and, with ``approach`` (and
    the joint rates states), where h shrinks along the drift, ḣ = (∂h/∂x) f < 0."""
    margins = [bound - h]
    if approach and has_rates(system):
        margins.append(-rate(system, h))
    return make_activation(activation, *margins, sharpness=sharpness)


ROBOT_APPROACHES = ("velocity", None)


def approach_test(approach, who: str) -> bool:
    """Whether a robot task's rows also require the distance to shrink, σ̇ < 0: ``approach`` is
    "velocity" (the drift velocity's test, as :func:`nspi_sym.tasks.obstacle_distance`'s) or
    None (no test). True and False are the deprecated spellings of "velocity" and None."""
    if isinstance(approach, bool):
        new = '"velocity"' if approach else "None"
        warnings.warn(
            f"tasks.{who}(approach={approach}) is deprecated; use tasks.{who}(approach={new})",
            NspiDeprecationWarning,
            stacklevel=3,
        )
        return approach
    if approach not in ROBOT_APPROACHES:
        raise ModelError(f"{who}: approach={approach!r} must be 'velocity' (σ̇ < 0) or None (no approach test)")
    return approach == "velocity"
