"""The Franka Panda in MuJoCo, built from the example-robot-data URDF the controller's model reads.

:func:`panda_plant` compiles the URDF of ``system.robot`` (the panda-reach robot: the Panda of
``example-robot-data``, found under the package's cmeel share folder, fingers locked at 0) in
MuJoCo. The finger joints are removed, so the fingers are welded to the hand at 0 with their
mass; the arm's 7 joints get torque motors (ctrl = L₀u, ``system.input_matrix``) and MuJoCo
compensates gravity with its own model (τ = L₀u + g(q), as the Panda's controller does). The
wall of panda-reach (``wall_centre``, ``wall_half_extents`` of the scenario's values) is a box
geom, and the collision spheres (``spheres``: {link: [(centre in the link frame, radius)]},
panda-reach's ``SPHERES``) are sphere geoms of their links, the only geoms that touch it.

Joint properties (``joint_properties``):

* ``"menagerie"`` (the real robot as MuJoCo Menagerie models it, ``franka_emika_panda/panda.xml``):
  armature 0.1 kg·m² and damping 1 N·m·s/rad on each arm joint (its ``<default class="panda">``
  joint), the ``implicitfast`` integrator (its ``<option>``), MuJoCo's default step 2 ms; no
  friction loss. Actuator force limits 87 N·m on joints 1–4 and 12 N·m on joints 5–7: the
  Menagerie's ``forcerange`` and the URDF's ``<limit effort>``; here they clip each joint's
  total motor torque, gravity compensation included.
* ``"design"`` (what the controller's model assumes): no armature, no damping, no friction,
  no force limits, the ``rk4`` integrator with a 1 ms step; MuJoCo then follows the design
  model ẋ = f(x) + G(x)u (M(q) and g(q) agree with :mod:`nspi_sym.robots` to rounding).

The URDF's own joint damping (0.003 N·m·s/rad) is replaced in both. Joint limits stay (the
URDF's ranges, MuJoCo's soft limit constraints).

This module imports only :mod:`nspi_sym.plants.mujoco`, :mod:`nspi_sym.system` and
:mod:`nspi_sym.errors`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nspi_sym import checks
from nspi_sym.errors import ConfigError
from nspi_sym.system import ControlAffineSystem

from .mjspec import add_box, add_motors, add_spheres, integrator_value, load_spec, lock_joints, set_joint_properties
from .mujoco import MujocoPlant

ARM_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
# MuJoCo Menagerie franka_emika_panda/panda.xml: <joint armature="0.1" damping="1">,
# <option integrator="implicitfast"/>, forcerange 87 (actuators 1-4) and 12 (5-7) N·m;
# the example-robot-data URDF: <limit effort="87.0"> (joints 1-4), effort="12.0" (5-7).
MENAGERIE = {
    "armature": 0.1,  # kg·m²
    "damping": 1.0,  # N·m·s/rad
    "frictionloss": 0.0,
    "integrator": "implicitfast",
    "physics_dt": 0.002,  # s, MuJoCo's default timestep (panda.xml sets none)
    "force_limits": [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0],  # N·m
}
DESIGN = {
    "armature": 0.0,
    "damping": 0.0,
    "frictionloss": 0.0,
    "integrator": "rk4",
    "physics_dt": 0.001,
    "force_limits": None,
}
JOINT_PROPERTIES = {"menagerie": MENAGERIE, "design": DESIGN}
TCP_OFFSET = 0.1034  # m: panda_hand_tcp in the panda_hand frame (the URDF's fixed joint)


def panda_plant(
    system: ControlAffineSystem,
    values: dict | None = None,
    *,
    joint_properties: str = "menagerie",
    spheres: dict | None = None,
    physics_dt: float | None = None,
    integrator: str | None = None,
    urdf=None,
    armature: float | None = None,
    damping: float | None = None,
    frictionloss: float | None = None,
    mass_scale: float = 1.0,
    payload: float = 0.0,
) -> MujocoPlant:
    """The Panda of ``system`` (panda-reach's torque-level robot system) as a MuJoCo plant.

    ``values``: the scenario's values; ``wall_centre`` and ``wall_half_extents`` (m), when given,
    make the wall. ``spheres``: the collision spheres of the links (without them nothing
    touches the wall). ``joint_properties``: ``"menagerie"`` or ``"design"`` (module docstring);
    ``physics_dt`` (s) and ``integrator`` override its step and integrator. ``urdf``: the file
    (default: the one ``system.robot`` was read from).

    Model error (the difference between the controller's model and this robot):
    ``armature`` (kg·m²), ``damping`` (N·m·s/rad) and ``frictionloss`` (N·m) on every arm joint
    override ``joint_properties``'; ``mass_scale`` multiplies every link's mass and rotational
    inertia (its centre of mass stays), while the gravity compensation keeps the nominal model
    (the firmware's); ``payload`` (kg) is a point mass at the tool centre point
    (``panda_hand_tcp``, 0.1034 m along the hand's z axis) that nobody compensates.
    """
    if joint_properties not in JOINT_PROPERTIES:
        raise ConfigError(f"joint_properties={joint_properties!r} must be one of {list(JOINT_PROPERTIES)}")
    robot = getattr(system, "robot", None)
    if robot is None or getattr(system, "control", None) != "torque":
        raise ConfigError(
            f"panda_plant needs the torque-level robot system of panda-reach (x = (q, v), τ = L₀u + g(q)); "
            f"system {system.name!r} has control={getattr(system, 'control', None)!r}"
        )
    props = dict(JOINT_PROPERTIES[joint_properties])
    for name, value in (("armature", armature), ("damping", damping), ("frictionloss", frictionloss)):
        if value is not None:
            props[name] = checks.non_negative(value, name, owner="panda_plant: ")
    mass_scale = checks.non_negative(mass_scale, "mass_scale", owner="panda_plant: ")
    if mass_scale == 0:
        raise ConfigError("mass_scale=0 removes the robot's inertia; give a factor > 0 (1 = the URDF's masses)")
    payload = checks.non_negative(payload, "payload", owner="panda_plant: ")
    values = dict(values or {})
    source = urdf if urdf is not None else robot.description.source
    if source == "<string>":
        raise ConfigError("panda_plant: the robot was read from XML text; pass urdf=<path of the Panda URDF>")
    spec = load_spec(source)
    lock_joints(spec, {j.name: 0.0 for j in spec.joints if j.name not in robot.joint_names})
    set_joint_properties(spec, armature=props["armature"], damping=props["damping"], frictionloss=props["frictionloss"])
    joints = list(robot.joint_names)
    limits = props["force_limits"]
    if limits is not None and joints != ARM_JOINTS:
        raise ConfigError(f"joint_properties={joint_properties!r} are the Panda's {ARM_JOINTS}; the robot has {joints}")
    add_motors(spec, joints, limits)
    if "wall_centre" in values or "wall_half_extents" in values:
        add_box(spec, values["wall_centre"], values["wall_half_extents"], name="wall")
    add_spheres(spec, spheres or {})
    if mass_scale != 1.0:
        for body in spec.bodies:
            if body.name != spec.worldbody.name:
                body.mass = body.mass * mass_scale
                body.inertia = np.asarray(body.inertia) * mass_scale
                if np.any(body.fullinertia):
                    body.fullinertia = np.asarray(body.fullinertia) * mass_scale
    if payload > 0:
        hand = {b.name: b for b in spec.bodies}.get("panda_hand")
        if hand is None:
            raise ConfigError("payload: the MuJoCo model has no body 'panda_hand' to carry it")
        r = 0.02  # m, the payload as a small solid sphere: I = 2/5 m r²
        hand.add_body(name="payload", pos=[0.0, 0.0, TCP_OFFSET], mass=payload, inertia=[0.4 * payload * r * r] * 3)
    spec.option.integrator = integrator_value(integrator or props["integrator"])
    if "gravity" in values:
        spec.option.gravity = np.asarray(values["gravity"], dtype=float)
    plant = MujocoPlant(
        system,
        spec,
        physics_dt=physics_dt or props["physics_dt"],
        gravity_compensation=bool(getattr(system, "gravity_compensation", False)),
        description=f"panda ({joint_properties}) from {'/'.join(Path(source).parts[-3:])}",
    )
    if mass_scale != 1.0 or payload > 0:
        model = plant.model
        for b in range(1, model.nbody):
            name = model.body(b).name
            model.body_gravcomp[b] = 0.0 if name == "payload" else 1.0 / mass_scale
    plant.model_error = {
        "armature": props["armature"],
        "damping": props["damping"],
        "frictionloss": props["frictionloss"],
        "mass_scale": mass_scale,
        "payload": payload,
    }
    return plant
