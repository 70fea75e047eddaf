"""Talos standing on both feet reaches with its right hand a target behind a wall at chest height.

The robot is example-robot-data's Talos (``talos_reduced.urdf`` on a free flyer; head, grippers
and the left arm locked: 21 joints, n_v = 27), gravity ``gravity`` (m/s², world frame), held by
its two soles as flat contacts in the dynamics (:class:`nspi_sym.robots.ContactDynamics`,
Baumgarte terms off: see ``contact_kp``): x = (q, v), u = τ, the 21 joint torques (N·m), and
no torque moves the soles. The hierarchy (``composition="compensated"``, augmented projector,
pseudo-inverses weighted by the joint block W of M(q₀) (``input_metric``), damped by μ =
``damping``, rank threshold 1e-6, which the posture level's dependent rows need):

1. balance (PD, K_p = 25, K_d = 10): the CoM's ground projection held where it starts over the
   soles (``balance="centre"``), or kept ``balance_margin`` (m) inside the support polygon of
   the two soles' rectangles (``"polygon"``, :func:`~nspi_sym.scenarios.talos_soles.sole_polygon`:
   one row per edge, active near it while approaching it). The set-based form leaves the CoM free
   inside: the hand's torques then accelerate the whole body, the model's centre of pressure
   leaves the soles (its contacts are bilateral) and on MuJoCo the robot tips within 30 ms;
   holding the CoM keeps it inside;
2. joint limits (PD, K_p = 400, K_d = 40) of the right arm (14 rows, active within
   ``limit_margin`` of a joint's range while moving toward the limit);
3. collision (PD, K_p = 100, K_d = 20): six spheres of the right forearm and gripper (``SPHERES``)
   against the wall, an axis-aligned box, active within ``threshold`` while approaching it;
4. the hand (the ``gripper_right_base_link`` frame) to ``target`` (m): PD (K_p = 16, K_d = 8) or
   the path integral;
5. posture (PD, K_p = K_d = ``posture_kp``, ``posture_kd``): every joint to its start angle.

Geometry (defaults). Knees bent, the right hand at rest in front of the chest at (0.2, −0.3,
1.05) m; the target 32 cm further forward at (0.52, −0.3, 1.05), 15 cm behind the wall's back
face; between them a wall 4 cm thick, 30 cm wide and 16 cm high, centred at (0.35, −0.3, 1.05).
As for the Panda (panda-reach), the wall's face is a stable local minimum of the hand's distance
within the allowed set, so PD on every level stops in front of it. With the hand at this target
the arm's spheres can be 9 cm from the wall, more than the collision level's safe distance
(benchmarks/bench_humanoid_target_clearance.py; at (0.45, −0.3, 1.05) at most 2 cm, so no pose
the hierarchy holds had the hand within the tolerance).

The path-integral level plans on a reduced model (``pi.rollout="upper_body"``, the default;
:mod:`nspi_sym.scenarios.humanoid_arm`): the right arm as a fixed-base chain (legs, torso, base
and left arm locked at the start pose; 7 joints, torque level, τ = L₀u + g(q) with L₀L₀ᵀ =
M(q₀)), with the same joint-limit, collision, hand and posture levels; the wall and the target
in its root frame where the torso sees them at each control step (``pi.rollout_frame="torso"``,
a parameter map of the state; ``"start"``: the base at the start), its rollouts stepping at
``pi.rollout_dt``. The whole body executes the hand acceleration a the chain predicts for its
estimate ũ_r, a = R(δ_r + Λ_r ũ_r) bounded to ``pi.hand_acceleration_limit``, as v = Λ⁺(a − δ)
(Λ, δ the hand level's terms in the whole body, Λ_r, δ_r in the chain, R the torso's rotation;
Λ⁺ over the right arm's inputs alone with ``pi.executed_by="arm"``;
:class:`nspi_sym.controllers.path_integral.RolloutModel`). ``pi.rollout="whole_body"`` rolls out
the whole-body hierarchy itself (over the lane backend's limit: benchmarks/bench_humanoid_pi_step.py).

Stance metrics (``Setup.margins`` from :mod:`nspi_sym.campaigns.legged`, negative = violated,
each fails a trial): ``base_height`` (m, the base at most ``fall_height`` below its start),
``base_tilt`` (rad, below ``fall_tilt``), ``foot_slip`` (m, each sole within ``slip_tolerance``
of where it started, in the ground plane), ``friction_cone`` and ``normal_force`` (N, the model's
sole forces, μ = ``friction``); and ``joint_limit_margin`` (rad, the right arm's joints). On
MuJoCo (``--plant mujoco``, :func:`mujoco_plant`) the measured sole forces are recorded too.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.campaigns import legged
from nspi_sym.campaigns import scenario_blocks as sc
from nspi_sym.campaigns.presets import load_presets
from nspi_sym.campaigns.scenario import Scenario, ScenarioParam, Setup
from nspi_sym.controllers.path_integral import RolloutModel
from nspi_sym.errors import ConfigError
from nspi_sym.robots import ContactDynamics, Robot
from nspi_sym.task import Task, stack

from . import humanoid_arm as arm
from .panda_reach import robot_system, robots_directory
from .talos_soles import SOLE_RECTANGLE, SOLES, sole_polygon

URDF = "talos_data/robots/talos_reduced.urdf"
HAND = "gripper_right_base_link"
LEFT_ARM = {  # locked by the body (rad)
    "arm_left_1_joint": 0.0,
    "arm_left_2_joint": 0.2,
    "arm_left_3_joint": 0.0,
    "arm_left_4_joint": -0.4,
    "arm_left_5_joint": 0.0,
    "arm_left_6_joint": 0.0,
    "arm_left_7_joint": 0.0,
}
LOCKED = {"head_1_joint": 0.0, "head_2_joint": 0.0, "gripper_left_joint": 0.0, "gripper_right_joint": 0.0, **LEFT_ARM}
RIGHT_ARM = [f"arm_right_{i}_joint" for i in range(1, 8)]
UPPER_BODY = RIGHT_ARM  # the joints of the reduced rollout model and of the joint-limit level
# the start pose: knees bent, the right hand in front of the chest (an IK solution with every
# sphere 6 cm clear of the default wall), the rest at 0 (rad)
START = {
    "leg_left_3_joint": -0.4,
    "leg_left_4_joint": 0.8,
    "leg_left_5_joint": -0.4,
    "leg_right_3_joint": -0.4,
    "leg_right_4_joint": 0.8,
    "leg_right_5_joint": -0.4,
    **dict(zip(RIGHT_ARM, [-0.208, -0.705, 0.612, -1.664, -0.138, 1.08, -0.326])),
}
# collision spheres (centre in the link frame (m), radius (m)) on the forearm's axis from the
# elbow to the wrist and along the gripper (its base, its body, its fingertips)
SPHERES = {
    "arm_right_4_link": [((-0.005, 0.0, -0.066), 0.06), ((-0.012, 0.0, -0.165), 0.055), ((-0.02, 0.0, -0.264), 0.055)],
    HAND: [((0.0, 0.0, 0.03), 0.06), ((0.0, 0.0, -0.06), 0.06), ((0.01, 0.0, -0.115), 0.06)],
}
CHAIN_LINKS = ["torso_2_link", "arm_right_1_link", "arm_right_4_link", "arm_right_7_link", HAND]
JOINT_MARGIN_METRIC = "joint_limit_margin"


def talos(gravity=(0.0, 0.0, -9.81)) -> Robot:
    """Talos on a free flyer, head, grippers and left arm locked (:data:`LOCKED`), with ``gravity``."""
    return Robot.from_urdf(str(robots_directory() / URDF), floating_base=True, locked_joints=LOCKED, gravity=gravity)


def start_configuration(robot: Robot, start: dict) -> np.ndarray:
    """q₀: the joints of ``start`` (rad), the others 0, the soles on the ground (z = 0), the base upright."""
    q0 = robot.neutral()
    for name, value in start.items():
        if name not in robot.joint_names:
            raise ConfigError(f"humanoid-reach: start names {name!r}, not a free joint; joints: {robot.joint_names}")
        q0[7 + robot.joint_names.index(name)] = value
    soles = ca.Function("z", [robot.q], [ca.horzcat(*(robot.frame_position(f)[2] for f in SOLES))])
    q0[2] = -float(np.mean(np.asarray(soles(q0))))
    return q0


PARAMETERS = {
    "gravity": ScenarioParam([0.0, 0.0, -9.81], "gravity in the world frame", "m/s²"),
    "target": ScenarioParam([0.52, -0.3, 1.05], "right hand (gripper_right_base_link) target", "m"),
    "wall_centre": ScenarioParam([0.35, -0.3, 1.05], "centre of the wall (an axis-aligned box)", "m"),
    "wall_half_extents": ScenarioParam([0.02, 0.15, 0.08], "half-extents of the wall along x, y, z", "m"),
    "safe_distance": ScenarioParam(0.06, "desired clearance of an active sphere from the wall", "m", positive=True),
    "threshold": ScenarioParam(
        0.05, "a sphere's row is active within this clearance (and approaching)", "m", positive=True
    ),
    "balance": ScenarioParam(
        "centre",
        "balance level: the CoM held over the soles where it starts ('centre'), or kept inside the soles' "
        "polygon ('polygon', set-based; on MuJoCo the free CoM inside lets the centre of pressure leave the soles)",
        choices=("centre", "polygon"),
    ),
    "input_metric": ScenarioParam(
        "mass",
        "whole body: pseudo-inverses weighted by the joint block of M(q0) ('mass') or Euclidean in τ ('identity')",
        choices=("mass", "identity"),
    ),
    "balance_hold": ScenarioParam(
        "com",
        "balance level: the CoM's ground projection alone ('com'), or with the base upright below it in the same level "
        "('upright': tasks.base_orientation, 3 rows), so that the arm's reaction does not tilt the body",
        choices=("com", "upright"),
    ),
    "balance_margin": ScenarioParam(
        0.03, "the CoM's ground projection kept this far inside the soles' polygon", "m", positive=True
    ),
    **sc.gain_parameters("balance", 25.0, 10.0, "balance task"),
    "limit_margin": ScenarioParam(
        0.1,
        "joint-limit rows active within this fraction of each joint's range, in (0, 0.5)",
        positive=True,
        maximum=0.5,
    ),
    **sc.gain_parameters("limit", 400.0, 40.0, "joint-limit task"),
    **sc.gain_parameters("collision", 100.0, 20.0, "collision task"),
    **sc.gain_parameters("goal", 16.0, 8.0, "hand task (PD)"),
    **sc.gain_parameters("posture", 25.0, 10.0, "posture task"),
    "damping": ScenarioParam(
        1e-3,
        "pseudo-inverse damping μ (0 = exact rank-revealing; the gripper's spheres' rows are nearly parallel)",
        minimum=0.0,
    ),
    "rank_tol": ScenarioParam(1e-6, "pseudo-inverses: singular values below this (relative) count as 0", positive=True),
    # Baumgarte terms enter every level's drift: on MuJoCo's soft contacts the loop through them
    # (the soles' sinking and rebound) diverges within 10 ms, so they are off by default
    **sc.gain_parameters("contact", 0.0, 0.0, "soles' Baumgarte stabilisation"),
    **sc.cost_parameters(100.0, "p − p_target", terminal=1000.0, zone="the wall's zone"),
    "T": ScenarioParam(4.0, "duration", "s", positive=True),
    "dt": ScenarioParam(
        0.01, "control period Δt (explicit Euler on the design model; on MuJoCo 0.02 s diverges)", "s", positive=True
    ),
    "tolerance": ScenarioParam(0.03, "success: hand distance to the target at T within this", "m", positive=True),
    **sc.sampling_parameters(samples=500, noise_variance=0.09, alpha=10.0, horizon=25, task_space=True),
    "pi.rollout": ScenarioParam(
        "upper_body",
        "path integral: the model its rollouts run on, the right arm as a fixed-base chain whose "
        "predicted hand acceleration the whole body executes ('upper_body'), or the whole-body hierarchy",
        choices=("upper_body", "whole_body"),
    ),
    **arm.PARAMETERS,
    "friction": ScenarioParam(1.0, "floor friction coefficient μ (metrics; the MuJoCo floor)", positive=True),
    "fall_height": ScenarioParam(0.1, "fallen: the base this far below its start height", "m", positive=True),
    "fall_tilt": ScenarioParam(0.3, "fallen: the base tilted by more than this", "rad", positive=True),
    "plant.physics_dt": ScenarioParam(0.001, "MuJoCo plant: physics step inside Δt", "s", positive=True),
    "plant.sole_sphere": ScenarioParam(
        0.01, "MuJoCo plant: radius of the five contact spheres under each sole", "m", positive=True
    ),
    "plant.joint_friction": ScenarioParam(
        None,
        "MuJoCo plant: Coulomb friction (frictionloss) of every free joint; None = the URDF's (1 N·m on the torso and "
        "arm joints), which the model does not have",
        "N·m",
        minimum=0.0,
    ),
    "plant.joint_damping": ScenarioParam(
        None,
        "MuJoCo plant: viscous damping of every free joint; None = the URDF's (1 N·m·s/rad on the torso and arm "
        "joints), which the model does not have",
        "N·m·s/rad",
        minimum=0.0,
    ),
    "slip_tolerance": ScenarioParam(
        0.01, "a sole moved more than this in the ground plane slipped", "m", positive=True
    ),
}
PARAMETERS["pi.importance_sampling"] = ScenarioParam(True, "path integral: sample around the warm-started nominal")


@dataclasses.dataclass
class Model:
    """The whole-body model of a build: the robot, its contact dynamics and start state."""

    robot: Robot
    dynamics: ContactDynamics
    q0: np.ndarray
    x0: np.ndarray


def whole_body(values: dict) -> Model:
    robot = talos(values["gravity"])
    q0 = start_configuration(robot, START)
    dyn = ContactDynamics(
        robot,
        [(s, "flat") for s in SOLES],
        q0=q0,
        baumgarte=(values["contact_kp"], values["contact_kd"])
        if values["contact_kp"] or values["contact_kd"]
        else None,
        name="talos_standing",
    )
    return Model(robot, dyn, q0, np.concatenate([q0, np.zeros(robot.nv)]))


def _levels(system, values: dict, hand_ctrl, *, centre, target, q_joints, balance=None):
    """The (balance,) limits, collision, hand and posture levels of ``system`` (the whole body or
    the chain); the hand level's controller ``hand_ctrl``."""
    limits = dataclasses.replace(
        tasks.joint_limits(system, margin=values["limit_margin"], joints=UPPER_BODY), clearance=None
    )
    collision = tasks.collision_distance(
        system,
        links=list(SPHERES),
        spheres=SPHERES,
        obstacle="box",
        centre=centre,
        half_extents=values["wall_half_extents"],
        safe_distance=values["safe_distance"],
        threshold=values["threshold"],
        name="collision",
    )
    hand = tasks.frame_position(system, link=HAND, target=target, name="hand")
    posture = tasks.posture(system, target=q_joints, name="posture")
    pd = ns.PD
    levels = [] if balance is None else [(balance, pd(values["balance_kp"], values["balance_kd"]))]
    levels += [
        (limits, pd(values["limit_kp"], values["limit_kd"])),
        (collision, pd(values["collision_kp"], values["collision_kd"])),
        (hand, hand_ctrl),
        (posture, pd(values["posture_kp"], values["posture_kd"])),
    ]
    return levels


def _with_hand(levels, ctrl):
    """``levels`` with the hand level's controller replaced by ``ctrl``."""
    return [(task, ctrl if task.name == "hand" else c) for task, c in levels]


def _costs(levels, values: dict):
    """L = w‖p − p*‖² + w_c Σ max(0, threshold − σ_i)², φ = w_T‖p − p*‖² and their weights."""
    by_name = {task.name: task for task, _ in levels}
    hand, collision = by_name["hand"], by_name["collision"]
    error = hand.h - hand.params["hand.target"].symbol
    w = ns.parameter("cost.weight", values["cost.weight"])
    w_T = ns.parameter("cost.terminal_weight", values["cost.terminal_weight"])
    w_c = ns.parameter("cost.clearance_weight", values["cost.clearance_weight"])
    intrusion = ca.fmax(0, collision.params["collision.threshold"].symbol - collision.h)
    running = w.symbol * ca.sumsqr(error) + w_c.symbol * ca.sumsqr(intrusion)
    return running, w_T.symbol * ca.sumsqr(error), [w, w_T, w_c]


def _hierarchy(system, levels, values, name, metric=None, damping=None):
    return ns.Hierarchy(
        system,
        levels,
        projector="augmented",
        composition="compensated",
        derivatives="directional",
        damping=values["damping"] if damping is None else damping,
        rank_tol=values["rank_tol"],
        metric=metric,
        name=name,
    )


def joint_metric(model: Model) -> ca.SX:
    """W = the joint block of M(q₀) (kg·m²): the whole-body pseudo-inverses W⁻¹-weighted, so each
    level's torque is the one of least τᵀW⁻¹τ (the light joints are not driven hard)."""
    robot = model.robot
    M = np.asarray(ca.Function("M", [robot.q], [robot.mass_matrix()])(model.q0), dtype=float)
    return ca.SX(ca.DM(M[6:, 6:]))


def balance_task(model: Model, values: dict) -> Task:
    """Level 1: ``balance="centre"`` holds the CoM's ground projection where it starts over the
    soles (:func:`nspi_sym.tasks.support_center`, 2 rows, always active); ``"polygon"`` keeps it
    ``balance_margin`` inside the soles' polygon (:func:`~nspi_sym.scenarios.talos_soles.sole_polygon`, set-based). With
    ``balance_hold="upright"`` the base's orientation (:func:`nspi_sym.tasks.base_orientation`,
    rad, 3 rows, upright desired) is stacked below them in the same level."""
    system, q0, robot = model.dynamics.system, model.q0, model.robot
    if values["balance"] == "polygon":
        com = sole_polygon(system, q0, margin=values["balance_margin"])
    else:
        mid = robot.center_of_mass()[0:2] - sum(robot.frame_position(f)[0:2] for f in SOLES) / len(SOLES)
        start = np.asarray(ca.Function("c", [robot.q], [mid])(q0), dtype=float).ravel()
        com = tasks.support_center(system, feet=list(SOLES), target=start, name="balance")
    if values["balance_hold"] == "com":
        return com
    return stack([com, tasks.base_orientation(system, name="upright")], name="balance")


def _upper_body_pi(model: Model, values: dict, full_hand: Task):
    """The path integral on the upper-body chain: its controller, with ``rollout`` the chain's
    hierarchy and the maps from and to the whole body (whose hand task is ``full_hand``;
    :mod:`nspi_sym.scenarios.humanoid_arm`)."""
    robot, q0, x = model.robot, model.q0, model.dynamics.system.x
    chain = arm.fixed_base_chain(str(robots_directory() / URDF), robot, q0, UPPER_BODY, LOCKED, values["gravity"])
    rows = arm.arm_rows(robot, chain)
    q_r0 = model.x0[rows[: chain.nq]]
    system = robot_system(chain, "torque", "mass", q_r0, gravity_compensation=True)
    to_chain, rotation = arm.torso_frame_map(robot, chain, CHAIN_LINKS[0], x[: robot.nq])
    moving = {"collision.centre": to_chain(values["wall_centre"]), "hand.target": to_chain(values["target"])}
    centre, target = (np.asarray(v, dtype=float).ravel() for v in ca.Function("p", [x], [*moving.values()])(model.x0))
    levels = _levels(system, values, None, centre=list(centre), target=list(target), q_joints=q_r0)
    running, terminal, weights = _costs(levels, values)
    ctrl = sc.level_controller("pi", None, values, running, terminal, weights)
    h_r = _hierarchy(system, _with_hand(levels, ctrl), values, "talos_upper_body", damping=values["pi.rollout_damping"])
    torso = values["pi.rollout_frame"] == "torso"  # the wall and the target as the torso sees them now
    ctrl.rollout = RolloutModel(
        h_r,
        "hand",
        state_map=ca.Function("upper_body_state", [x], [x[rows]], ["x"], ["x_r"]),
        input_map=arm.hand_input_map(
            model.dynamics,
            full_hand,
            h_r.level("hand"),
            system.x,
            rows,
            rotation if torso else None,
            limit=values["pi.hand_acceleration_limit"],
            inputs=None if values["pi.executed_by"] == "body" else [robot.joint_names.index(n) for n in UPPER_BODY],
        ),
        params_map=arm.parameter_map(h_r, x, moving) if torso else None,
        dt=values["pi.rollout_dt"] or None,
        input_limits=(-limit, limit) if (limit := values["pi.rollout_input_limit"]) else None,
    )
    return ctrl


def _joint_margin(model: Model) -> ca.Function:
    """x ↦ the right arm's joints' distances to their limits (rad, negative beyond one)."""
    robot = model.robot
    x = model.dynamics.system.x
    qj = x[7 : robot.nq]
    lo, hi = robot.lower_limits, robot.upper_limits
    rows = [robot.joint_names.index(n) for n in UPPER_BODY]
    margin = ca.vertcat(*(ca.fmin(qj[i] - lo[i], hi[i] - qj[i]) for i in rows))
    return ca.Function("talos_joint_margin", [x], [margin], ["x"], ["margin"])


def stance_limits(values: dict, q0) -> legged.StanceLimits:
    """Fallen: the base ``fall_height`` below its start or tilted beyond ``fall_tilt``; slipped: a
    sole more than ``slip_tolerance`` from its start."""
    return legged.StanceLimits(
        min_base_height=float(q0[2]) - values["fall_height"],
        max_base_tilt=values["fall_tilt"],
        max_foot_slip=values["slip_tolerance"],
    )


def build(values: dict, controller: str) -> Setup:
    if any(e <= 0 for e in values["wall_half_extents"]):
        raise ConfigError(f"humanoid-reach: wall_half_extents={values['wall_half_extents']} must be > 0 (m)")
    model = whole_body(values)
    robot, dyn, q0 = model.robot, model.dynamics, model.q0
    system = dyn.system
    balance = balance_task(model, values)
    pd_hand = ns.PD(values["goal_kp"], values["goal_kd"])
    levels = _levels(
        system, values, pd_hand, centre=values["wall_centre"], target=values["target"], q_joints=q0[7:], balance=balance
    )
    if controller == "pi" and values["pi.rollout"] == "upper_body":
        hand = next(task for task, _ in levels if task.name == "hand")
        levels = _with_hand(levels, _upper_body_pi(model, values, hand))
    elif controller != "pd":
        running, terminal, weights = _costs(levels, values)
        levels = _with_hand(levels, sc.level_controller(controller, pd_hand, values, running, terminal, weights))
    metric = joint_metric(model) if values["input_metric"] == "mass" else None
    h = _hierarchy(system, levels, values, "humanoid_reach", metric)
    points = ca.horzcat(*(robot.frame_position(link) for link in CHAIN_LINKS))
    chain = ca.Function("talos_arm_chain", [robot.q], [points])
    chain = ca.Function("talos_arm_chain", [system.x], [chain(system.x[: robot.nq])], ["x"], ["points"])
    centre, half = np.asarray(values["wall_centre"]), np.asarray(values["wall_half_extents"])
    rows = [robot.joint_names.index(n) for n in UPPER_BODY]
    fields = legged.setup_fields(dyn, stance_limits(values, q0), mu=values["friction"])
    fields["margins"][JOINT_MARGIN_METRIC] = _joint_margin(model)
    return Setup(
        hierarchy=h,
        x0=model.x0,
        T=values["T"],
        dt=values["dt"],
        tolerance=values["tolerance"],
        goal_level="hand",
        goal=tuple(values["target"]),
        chain=chain,
        boxes=[(tuple(centre), tuple(half))],
        joint_limits=(robot.lower_limits[rows], robot.upper_limits[rows], UPPER_BODY),
        **fields,
    )


def mujoco_plant(setup: Setup):
    """Talos of ``setup`` in MuJoCo on a floor (:func:`nspi_sym.campaigns.legged.floor_plant`): the
    locked joints welded at their values, each sole resting on five spheres of radius
    ``plant.sole_sphere`` (its frame's origin and the corners of :data:`SOLE_RECTANGLE`), floor
    friction ``friction``, the elliptic cone with impratio 10, the arm's collision spheres and the wall.
    The joints keep the URDF's damping and friction (``<dynamics>``), which the design model does
    not have, unless ``plant.joint_damping`` / ``plant.joint_friction`` replace them on every free
    joint (the plant's identity records each joint's values)."""
    from nspi_sym.plants import load_spec
    from nspi_sym.plants.mjspec import lock_joints, set_joint_properties

    v = setup.values
    spec = load_spec(str(robots_directory() / URDF))
    lock_joints(spec, LOCKED)
    set_joint_properties(
        spec,
        setup.hierarchy.system.robot.joint_names,
        damping=v["plant.joint_damping"],
        frictionloss=v["plant.joint_friction"],
    )
    r = v["plant.sole_sphere"]
    fwd, back, half = SOLE_RECTANGLE
    corners = [((cx, cy, 0.0), r) for cx, cy in ((fwd, half), (-back, half), (-back, -half), (fwd, -half))]
    return legged.floor_plant(
        setup.hierarchy.system,
        spec,
        list(SOLES),
        r,
        friction=v["friction"],
        physics_dt=v["plant.physics_dt"],
        spheres={**{sole: corners for sole in SOLES}, **SPHERES},
        boxes=setup.boxes,
        description=f"{URDF} on a floor",
    )


PRESETS = load_presets("humanoid-reach")

SCENARIO = Scenario(
    name="humanoid-reach",
    description="Talos standing on two flat soles (contact dynamics, torque level): balance > joint limits > "
    "collision spheres vs a wall (PD) > right hand to a target behind the wall (PD or PI on the upper body) > "
    "posture (PD)",
    parameters=PARAMETERS,
    build_fn=build,
    presets=PRESETS,
    noise_groups=sc.JOINT_NOISE,
    plants={"mujoco": mujoco_plant},
)
