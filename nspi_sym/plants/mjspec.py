"""Building the MuJoCo model a :class:`~nspi_sym.plants.mujoco.MujocoPlant` steps: an MJCF or URDF
file or an ``mujoco.MjSpec`` loaded, joints locked, obstacles (:func:`add_box`), a ground
(:func:`add_floor`), a free joint on a floating base's root body, collision spheres on bodies
(:func:`add_spheres`), motors and MuJoCo's own gravity compensation.

Contacts happen only between a sphere and an obstacle (``contype``/``conaffinity``): spheres
have contype 1 and conaffinity 0, obstacles the reverse; every other geom has none.

This module imports only :mod:`nspi_sym.errors` and ``mujoco`` (imported here, so the rest of
the package runs without it).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from nspi_sym.errors import ConfigError, ModelError

try:
    import mujoco
except ImportError:  # pragma: no cover - the optional extra
    mujoco = None

INTEGRATORS = ("euler", "rk4", "implicit", "implicitfast")
SPHERE_CONTYPE, OBSTACLE_CONAFFINITY = 1, 1  # sphere–obstacle only: spheres have conaffinity 0
FLOOR = "floor"  # the geom add_floor adds: ground, not an obstacle


def require_mujoco():
    """The ``mujoco`` module, or a clear :class:`ConfigError` naming the extra to install."""
    if mujoco is None:
        raise ConfigError("the MuJoCo plant needs the 'mujoco' package: pip install 'nspi_sym[mujoco]'")
    return mujoco


def urdf_xml(path) -> str:
    """The URDF at ``path`` as text MuJoCo compiles: ``<mujoco><compiler discardvisual="true"
    fusestatic="false"/></mujoco>`` first in ``<robot>``, ``<visual>``/``<collision>`` elements whose
    mesh file is absent dropped (``package://`` paths are not resolved)."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelError(f"cannot read the URDF {path}: {exc}") from None
    if root.tag != "robot":
        raise ModelError(f"{path} is not a URDF: its root element is <{root.tag}>, not <robot>")
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                mesh = element.find("geometry/mesh")
                if mesh is None:
                    continue
                name = mesh.get("filename", "")
                if name.startswith("package://") or not (path.parent / name).is_file():
                    link.remove(element)
    for old in root.findall("mujoco"):
        root.remove(old)
    extension = ET.Element("mujoco")
    ET.SubElement(extension, "compiler", discardvisual="true", fusestatic="false")
    root.insert(0, extension)
    return ET.tostring(root, encoding="unicode")


def load_spec(model) -> Any:
    """An ``mujoco.MjSpec`` from an MJCF path, a URDF path or an MjSpec (copied, the caller's is kept)."""
    mj = require_mujoco()
    if isinstance(model, mj.MjSpec):
        return model.copy()
    if not isinstance(model, str | os.PathLike):
        raise ConfigError(f"model={model!r} must be an MJCF or URDF path or an mujoco.MjSpec")
    path = Path(model)
    if not path.is_file():
        raise ConfigError(f"model file {path} does not exist")
    try:
        if path.suffix.lower() == ".urdf":
            spec = mj.MjSpec.from_string(urdf_xml(path))
            spec.modelfiledir = str(path.parent)
            return spec
        return mj.MjSpec.from_file(str(path))
    except ValueError as exc:
        raise ModelError(f"MuJoCo cannot load {path}: {exc}") from None


def compile_spec(spec, source: str = "the MjSpec") -> Any:
    """``spec.compile()``, MuJoCo's message in a :class:`ModelError` naming ``source``."""
    try:
        return spec.compile()
    except ValueError as exc:
        raise ModelError(f"MuJoCo cannot compile {source}: {exc}") from None


def lock_joints(spec, locked: Mapping[str, float]) -> None:
    """Remove the joints ``locked`` {name: value (rad or m, a qpos)}: each body welded to its parent
    at that value (mass unchanged); equality constraints that name a removed joint are removed too."""
    mj = require_mujoco()
    joints = {j.name: j for j in spec.joints}
    missing = [n for n in locked if n not in joints]
    if missing:
        raise ModelError(f"locked joints {missing} are not joints of the MuJoCo model; its joints are {list(joints)}")
    for name, value in locked.items():
        joint = joints[name]
        value = float(value) - float(joint.ref)  # the motion from the model's reference pose
        body = joint.parent
        axis = np.asarray(joint.axis, dtype=float) / np.linalg.norm(joint.axis)
        frame = np.asarray(body.quat, dtype=float) / np.linalg.norm(body.quat)
        shift = np.zeros(3)
        if value != 0.0 and joint.type == mj.mjtJoint.mjJNT_SLIDE:
            mj.mju_rotVecQuat(shift, axis * value, frame)
            body.pos = np.asarray(body.pos, dtype=float) + shift
        elif value != 0.0 and joint.type == mj.mjtJoint.mjJNT_HINGE:
            # a turn by value about the axis through the joint's position (body frame)
            turn, quat, moved = np.zeros(4), np.zeros(4), np.zeros(3)
            mj.mju_axisAngle2Quat(turn, axis, value)
            mj.mju_mulQuat(quat, frame, turn)
            anchor = np.asarray(joint.pos, dtype=float)
            mj.mju_rotVecQuat(moved, anchor, turn)
            mj.mju_rotVecQuat(shift, anchor - moved, frame)
            body.pos = np.asarray(body.pos, dtype=float) + shift
            body.quat = quat
        elif value != 0.0:
            raise ModelError(f"locked joint {name!r} must be a hinge or a slide joint to lock at {value}")
        spec.delete(joint)
    for equality in list(spec.equalities):
        if equality.type == mj.mjtEq.mjEQ_JOINT and ({equality.name1, equality.name2} & set(locked)):
            spec.delete(equality)


def set_joint_properties(spec, joints=None, *, armature=None, damping=None, frictionloss=None) -> None:
    """Give the joints named ``joints`` (default: every joint of ``spec``) the drive properties that
    are not None: ``armature`` (kg·m²), viscous ``damping`` (N·m·s/rad) and Coulomb
    ``frictionloss`` (N·m), each ≥ 0; the others keep the model's values (a URDF's
    ``<dynamics damping friction>``)."""
    by_name = {j.name: j for j in spec.joints}
    names = list(by_name) if joints is None else list(joints)
    missing = [n for n in names if n not in by_name]
    if missing:
        raise ModelError(f"joints {missing} are not joints of the MuJoCo model; its joints are {list(by_name)}")
    for label, value in (("armature", armature), ("damping", damping), ("frictionloss", frictionloss)):
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise ConfigError(f"{label}={value!r} must be a finite number >= 0")
    for name in names:
        joint = by_name[name]
        if armature is not None:
            joint.armature = float(armature)
        if damping is not None:
            joint.damping = [float(damping), 0.0, 0.0]
        if frictionloss is not None:
            joint.frictionloss = float(frictionloss)


def add_box(spec, centre, half_extents, name: str = "obstacle") -> Any:
    """An axis-aligned box obstacle (centre, half-extents in m) in the world body."""
    mj = require_mujoco()
    c, h = np.asarray(centre, dtype=float).ravel(), np.asarray(half_extents, dtype=float).ravel()
    if c.size != 3 or h.size != 3 or not np.all(np.isfinite(c)) or not np.all(h > 0):
        raise ConfigError(
            f"box {name!r}: centre={centre!r} and half_extents={half_extents!r} need 3 numbers, sizes > 0"
        )
    return spec.worldbody.add_geom(
        name=name,
        type=mj.mjtGeom.mjGEOM_BOX,
        pos=c,
        size=h,
        contype=0,
        conaffinity=OBSTACLE_CONAFFINITY,
        rgba=[0.8, 0.3, 0.3, 1.0],
    )


def add_floor(spec, friction: float = 1.0, height: float = 0.0) -> Any:
    """A horizontal ground plane at z = ``height`` (m) with sliding friction coefficient
    ``friction``, touched by the collision spheres; its contacts are ground contacts, not collisions."""
    mj = require_mujoco()
    if not (isinstance(friction, int | float) and math.isfinite(friction) and friction >= 0):
        raise ConfigError(f"floor friction={friction!r} must be a number >= 0 (the sliding friction coefficient)")
    return spec.worldbody.add_geom(
        name=FLOOR,
        type=mj.mjtGeom.mjGEOM_PLANE,
        pos=[0.0, 0.0, float(height)],
        size=[0.0, 0.0, 0.05],
        friction=[float(friction), 0.005, 0.0001],
        contype=0,
        conaffinity=OBSTACLE_CONAFFINITY,
        rgba=[0.6, 0.6, 0.6, 1.0],
    )


def add_free_joint(spec, body_name: str) -> None:
    """A free joint on the body ``body_name`` (a child of the world), unless it has one."""
    mj = require_mujoco()
    bodies = {b.name: b for b in spec.bodies}
    if body_name not in bodies:
        raise ModelError(f"floating base {body_name!r} is not a body of the MuJoCo model; it has {list(bodies)}")
    body = bodies[body_name]
    if body.parent.name != spec.worldbody.name:
        raise ModelError(f"floating base {body_name!r} must be a child of the world body, not of {body.parent.name!r}")
    if not any(j.type == mj.mjtJoint.mjJNT_FREE for j in body.joints):
        body.add_freejoint()


def add_spheres(spec, spheres: Mapping[str, list]) -> list:
    """Collision spheres {body: [((x, y, z) centre in the body frame (m), radius (m)), ...]} as
    massless sphere geoms of their bodies, which touch obstacles only; every other geom of a
    moving body loses its contacts (no self-contact)."""
    mj = require_mujoco()
    bodies = {b.name: b for b in spec.bodies}
    missing = [n for n in spheres if n not in bodies]
    if missing:
        raise ModelError(
            f"collision spheres name bodies {missing} the MuJoCo model does not have; it has {list(bodies)}"
        )
    for geom in spec.geoms:
        if geom.parent.name != spec.worldbody.name:
            geom.contype, geom.conaffinity = 0, 0
    out = []
    for body_name, rows in spheres.items():
        for i, (centre, radius) in enumerate(rows):
            out.append(
                bodies[body_name].add_geom(
                    name=f"{body_name}_sphere{i}",
                    type=mj.mjtGeom.mjGEOM_SPHERE,
                    pos=np.asarray(centre, dtype=float),
                    size=[float(radius), 0.0, 0.0],
                    contype=SPHERE_CONTYPE,
                    conaffinity=0,
                    mass=0.0,
                    group=3,
                )
            )
    return out


def add_motors(spec, joints: list[str], force_limits=None) -> None:
    """A torque motor (τ = ctrl, gear 1) per joint in ``joints``; ``force_limits`` (N·m or N, one
    per joint, or None, each or all): the joint's total actuator force (motor + gravity
    compensation) is clipped to ±limit; None: not clipped (a URDF's effort limit removed)."""
    mj = require_mujoco()
    named = {j.name: j for j in spec.joints}
    limits = [None] * len(joints) if force_limits is None else list(force_limits)
    if len(limits) != len(joints):
        raise ConfigError(f"force_limits has {len(limits)} entries for {len(joints)} joints {joints}")
    for name, limit in zip(joints, limits):
        if name not in named:
            raise ModelError(f"motor for joint {name!r}: the MuJoCo model's joints are {list(named)}")
        motor = spec.add_actuator(name=name, target=name, trntype=mj.mjtTrn.mjTRN_JOINT)
        motor.gainprm[0] = 1.0
        if limit is None:
            named[name].actfrclimited = mj.mjtLimited.mjLIMITED_FALSE
        else:
            named[name].actfrclimited = mj.mjtLimited.mjLIMITED_TRUE
            named[name].actfrcrange = [-float(limit), float(limit)]


def compensate_gravity(spec, joints: list[str]) -> None:
    """MuJoCo compensates gravity on every body with its own model; on ``joints`` through the
    actuators (``actgravcomp``), so it counts against their force limits."""
    for body in spec.bodies:
        if body.name != spec.worldbody.name:
            body.gravcomp = 1.0
    for joint in spec.joints:
        if joint.name in joints:
            joint.actgravcomp = 1


def integrator_value(name: str):
    mj = require_mujoco()
    if name not in INTEGRATORS:
        raise ConfigError(f"integrator={name!r} must be one of {list(INTEGRATORS)}")
    return getattr(mj.mjtIntegrator, f"mjINT_{name.upper()}")
