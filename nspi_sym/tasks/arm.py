"""Tasks of the planar n-link arm (:func:`nspi_sym.models.planar_arm`)."""

from __future__ import annotations

import warnings

import casadi as ca

from nspi_sym.errors import ModelError, NspiDeprecationWarning
from nspi_sym.params import ParameterSet, parameter
from nspi_sym.task import Task

from .activation import activation as make_activation


def _lengths(system) -> list[float]:
    lengths = getattr(system, "link_lengths", None)
    if lengths is None:
        raise ModelError(
            f"system {system.name!r} is not a planar arm (no link_lengths); build it with models.planar_arm"
        )
    return lengths


def link_point(system, link: int) -> ca.SX:
    """Planar position (m) of the end of link ``link`` (1-based; n = the end effector)."""
    lengths = _lengths(system)
    if not 1 <= link <= len(lengths):
        raise ModelError(f"link={link} must be between 1 and {len(lengths)}")
    q = system.select("joints")
    angle, px, py = 0, 0, 0
    for i in range(link):
        angle = angle + q[i]
        px = px + lengths[i] * ca.cos(angle)
        py = py + lengths[i] * ca.sin(angle)
    return ca.vertcat(px, py)


def is_planar_arm(system) -> bool:
    """Whether ``system`` is a planar arm of :func:`nspi_sym.models.planar_arm` (not a URDF robot)."""
    return getattr(system, "link_lengths", None) is not None and getattr(system, "robot", None) is None


def arm_point_position(system, link=None, target=None, name: str = "frame_position") -> Task:
    """σ = the planar position (m) of the end of ``link`` (1-based, default the end effector),
    desired ``target`` (m, default (1.5, 1.5)): :func:`nspi_sym.tasks.frame_position` on a planar arm."""
    lengths = _lengths(system)
    g = parameter(f"{name}.target", (1.5, 1.5) if target is None else target)
    if g.size != 2:
        raise ModelError(f"frame_position: target={target!r} must be 2 numbers (m) on a planar arm")
    h = link_point(system, len(lengths) if link is None else link)
    return Task(name=name, h=h, target=g.symbol, params=ParameterSet([g]))


def arm_posture(system, target=None, name: str = "posture") -> Task:
    """σ = q (rad) of every joint, desired ``target`` (rad, default 0), keeping the joints near
    mid-range: :func:`nspi_sym.tasks.posture` on a planar arm. Parameter ``{name}.centre``."""
    n = len(_lengths(system))
    c = parameter(f"{name}.centre", [0.0] * n if target is None else target)
    if c.size != n:
        raise ModelError(f"posture: target needs {n} values, got {c.size}")
    return Task(name=name, h=system.select("joints"), target=c.symbol, params=ParameterSet([c]))


def end_effector_position(system, target=(1.5, 1.5), name: str = "end_effector") -> Task:
    """Deprecated: ``tasks.frame_position(system, target=..., name="end_effector")``."""
    warnings.warn(
        "tasks.end_effector_position(system, ...) is deprecated; use tasks.frame_position(system, target=..., "
        "name='end_effector')",
        NspiDeprecationWarning,
        stacklevel=2,
    )
    return arm_point_position(system, None, target, name)


def joint_centering(system, centre=None, name: str = "joint_centering") -> Task:
    """Deprecated: ``tasks.posture(system, target=..., name="joint_centering")``."""
    warnings.warn(
        "tasks.joint_centering(system, ...) is deprecated; use tasks.posture(system, target=..., "
        "name='joint_centering')",
        NspiDeprecationWarning,
        stacklevel=2,
    )
    return arm_posture(system, centre, name)


def link_point_obstacle(
    system,
    link: int = 2,
    centre=(1.0, 1.0),
    radius: float = 0.3,
    safe_distance: float = 0.6,
    threshold: float = 0.5,
    activation: str = "hard",
    sharpness: float = 20.0,
    name: str = "elbow_obstacle",
) -> Task:
    """σ = ‖p_link − c‖ (m) for the end point of ``link`` (e.g. the elbow), desired ``safe_distance``.

    Active while ‖p_link − c‖ < ``threshold`` and the point moves toward c (its velocity
    J q̇ has a positive component along c − p).
    """
    p = link_point(system, link)
    c = parameter(f"{name}.centre", centre)
    r = parameter(f"{name}.radius", radius)
    d_safe = parameter(f"{name}.safe_distance", safe_distance)
    d_on = parameter(f"{name}.threshold", threshold)
    diff = p - c.symbol
    dist = ca.norm_2(diff)
    velocity = ca.mtimes(ca.jacobian(p, system.x), system.f)
    toward = ca.dot(-diff, velocity)
    act = make_activation(activation, d_on.symbol - dist, toward, sharpness=sharpness)
    return Task(
        name=name,
        h=dist,
        target=d_safe.symbol,
        params=ParameterSet([c, r, d_safe, d_on]),
        activation=act,
        clearance=dist - r.symbol,
        smooth=activation == "smooth",
    )
