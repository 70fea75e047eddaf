"""Solo12 on three feet touching a target behind a low obstacle with its front-left foot.

The robot is example-robot-data's Solo12 (``solo12.urdf``, 2.5 kg, hips 39 cm apart along the body,
legs of two 16 cm links) on a free-flyer base, a :class:`nspi_sym.robots.Robot` whose joint
ranges are the scenario's :data:`JOINT_RANGES` (the URDF's ±10 rad are placeholders). Three feet
(front right, hind left, hind right: :data:`STANCE`) are held by the contact-consistent dynamics
(:class:`~nspi_sym.robots.ContactDynamics`, point contacts, Baumgarte K_p = 0, K_d = 40 1/s: MuJoCo's
soft contacts sink below the anchors, and a position term asks for accelerations that never come):
x = (q, v) (19 + 18), u = τ − τ_g(q) with τ the 12 joint torques (N·m) and τ_g their gravity
torques fed forward (:func:`gravity_fed_forward`), and 18 − 9 = 9 directions of motion remain (the
base's pose and the swing leg). The hierarchy, highest
priority first (``composition="compensated"``: each level corrects what the levels above do to its
task; the paper's projected composition drifts on a legged robot):

* the feet contacts, in the dynamics;
* ``support_polygon`` (PD): the CoM's ground projection kept ``balance_margin`` inside the stance
  feet's triangle (:func:`nspi_sym.tasks.support_polygon`, a row per edge, active near it);
* ``base`` (PD): the base upright (:func:`~nspi_sym.tasks.base_orientation`) and the CoM at its
  start (:func:`~nspi_sym.tasks.center_of_mass`, x, y and z): with the base's six directions held,
  the swing leg's three are the swing foot's (without the CoM's x, y the path integral's input
  swung the CoM out of the triangle before the polygon's rows could stop it);
* ``joint_limits`` (PD): the swing leg's joints (:data:`SWING_JOINTS`) within ``limit_margin`` of
  their range's ends (the stance legs' motion is the base's, held above);
* ``collision`` (PD): the swing leg's foot sphere (r = 1.6 cm, the foot's) and three shin spheres
  (:data:`SPHERES`) against the obstacle, an axis-aligned box (``obstacle_centre``,
  ``obstacle_half_extents``), clearance ``safe_distance`` wanted within ``threshold``; and the
  foot's sphere against the floor (the plane 1.6 cm below the feet frames' z = 0, where the
  sphere touches it), ``floor_safe_distance`` wanted within ``floor_threshold``. The floor's row
  is a guard, not an obstacle: it is not in the trial's clearance (a foot may touch the ground);
* ``swing_foot``: the front-left foot frame to ``target`` (m): PD or the path integral with
  L = w‖p − p*‖² + w_c Σ_i max(0, threshold − σ_i)² + w_c max(0, d_f − σ_f)² + w_q Σ_j e_j²
  + w_v ‖q̇‖² (the obstacle's rows, the floor's below d_f, the swing joints inside their
  joint-limit band, their rates), φ = w_T‖p − p*‖²;
* ``posture`` (PD): the joints to their start, in what freedom is left.

The path integral plans on a reduced model (``pi.rollout="swing_leg"``, the default): the swing
leg as a fixed-base chain rooted at the base link (:func:`swing_leg`; the other joints locked at
the start, the base where it starts: the base level holds it upright and the CoM in place, so it
moves a few mm), at the torque level with τ = L₀u + g(q), L₀L₀ᵀ = M(q₀), its input clipped to
±``pi.input_limit`` in the rollouts, with the same joint-limit, collision (obstacle and floor),
foot and posture levels, the geometry shifted into the base's start frame. Its estimate ũ_r is
executed by the whole body as the foot acceleration it predicts (:func:`legged.chain_maps`);
``pi.rollout="whole_body"`` rolls out the whole-body hierarchy itself (its rollout step is over
the SIMD lanes kernel's size, so the step is slow).

Geometry (defaults). The start (:func:`start_configuration`, solved once by least squares on the
design model): the three stance feet where Solo12 stands (knees at 0.8/−1.6 rad), the swing foot
lifted ``lift`` (2 cm) above its place, the base upright at its standing height, the CoM's ground
projection ``start_margin`` (7 cm) inside the stance triangle. The target lies ``reach`` (15 cm)
ahead of the swing foot's start, 1 cm above the ground; between them stands the obstacle, a 2 cm
thick, 20 cm wide box from the floor to 2.5 cm above the feet frames' z = 0, its centre 4.5 cm
ahead. The geometry is one where the target can be touched with the leg clear of the box: at
the target (the one inverse-kinematics solution inside the joint ranges, knee bent backward),
every sphere is 2.5 cm or more from the box; with a taller or nearer box the shin crosses it. For
a robot whose hips stand 22 cm high, "PD stalls" means: it stops in front of the obstacle's face,
at least 5 cm from the target (the face is a stable local minimum of the foot's distance within
the allowed set, as the Panda's wall is); the way to the target is over the top, which the path
integral is to find. Δt = 20 ms, T = 3 s; success: the swing foot within ``tolerance`` (2 cm) of the
target at T, no collision with the obstacle, and the stance margins of
:mod:`nspi_sym.campaigns.legged` held: base above ``min_base_height``, tilted at most
``max_base_tilt``, no stance foot more than 1 cm from its start, every model contact force
inside its friction cone (``friction``, μ = 1) and pushing (f_n ≥ 0). With
``contact_force_filter`` a QP below the contacts
(:class:`~nspi_sym.controllers.contact_forces.ContactForceFilter`, the levels' priority order)
changes the composed input as little as it must to keep each stance foot's inscribed pyramid
``contact_force_filter.margin`` (N) inside.

MuJoCo plant (``plant=mujoco``): :func:`nspi_sym.campaigns.legged.floor_plant`: the URDF on a free
joint, 1.6 cm spheres at the four feet (the floor 1.6 cm below the feet frames' z = 0, so the
stance spheres rest on it), the swing leg's shin spheres, the obstacle, floor friction μ, the
elliptic cone with impratio 10, ``plant.physics_dt`` steps; it records each foot's measured ground
force per control step.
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
from nspi_sym.controllers.contact_forces import ContactForceFilter
from nspi_sym.controllers.path_integral import RolloutModel
from nspi_sym.errors import ConfigError
from nspi_sym.robots import ContactDynamics, Robot
from nspi_sym.task import stack

from .panda_reach import robot_system
from .solo12 import (
    FEET,
    FOOT_RADIUS,
    STANCE,
    SWING,
    SWING_FOOT,
    SWING_JOINTS,
    q_function,
    solo12,
    start_configuration,
    urdf_path,
    urdf_text,
)

# the swing leg's collision spheres (centre in the link frame (m), radius (m)): the foot's own and
# three along the shin (the lower leg runs from the knee to the foot at (0, 0.008, −0.16))
SPHERES = {
    SWING_FOOT: [((0.0, 0.0, 0.0), FOOT_RADIUS)],
    f"{SWING}_LOWER_LEG": [((0.0, 0.008 * s, -0.16 * s), 0.012) for s in (0.25, 0.5, 0.75)],
}
# the robot drawn: one polyline through the legs, the swing leg last (legged.chain_function)
CHAIN_LEGS = [
    [f"{leg}_SHOULDER", f"{leg}_UPPER_LEG", f"{leg}_LOWER_LEG", f"{leg}_FOOT"] for leg in ("FL", "FR", "HR", "HL")
]


PARAMETERS = {
    "gravity": ScenarioParam([0.0, 0.0, -9.81], "gravity in the world frame", "m/s²"),
    "lift": ScenarioParam(
        0.02, "start: the swing foot's height above its standing place", "m", minimum=0.0, maximum=0.1
    ),
    "start_margin": ScenarioParam(
        0.07, "start: the CoM's ground projection this far inside the stance triangle", "m", minimum=0.0, maximum=0.09
    ),
    "reach": ScenarioParam(
        0.15, "the target's distance ahead (+x) of the swing foot's start", "m", minimum=0.0, maximum=0.3
    ),
    "target_height": ScenarioParam(
        0.01, "the target's height above the ground (the feet frames' z = 0)", "m", minimum=0.0
    ),
    "obstacle_offset": ScenarioParam(
        0.045, "the obstacle's centre this far ahead of the swing foot's start", "m", positive=True
    ),
    "obstacle_half_extents": ScenarioParam(
        [0.01, 0.1, 0.0205], "the obstacle's half-extents along x, y, z (it stands on the floor)", "m"
    ),
    "safe_distance": ScenarioParam(0.03, "desired clearance of an active sphere from the obstacle", "m", positive=True),
    "floor_safe_distance": ScenarioParam(
        0.01,
        "desired clearance of the swing foot's sphere from the floor when its row is active",
        "m",
        positive=True,
        maximum=0.05,
    ),
    "floor_threshold": ScenarioParam(
        0.02,
        "the swing foot's floor row is active within this clearance (and approaching)",
        "m",
        positive=True,
        maximum=0.05,
    ),
    "threshold": ScenarioParam(
        0.025, "a sphere's row is active within this clearance (and approaching)", "m", positive=True
    ),
    "balance_margin": ScenarioParam(
        0.025, "the CoM kept this far inside the stance triangle (support_polygon rows)", "m", positive=True
    ),
    "limit_margin": ScenarioParam(
        0.1, "joint-limit rows active within this fraction of each joint's range", positive=True, maximum=0.5
    ),
    "baumgarte": ScenarioParam([0.0, 40.0], "contact drift stabilisation (K_p, K_d)", "1/s², 1/s", minimum=0.0),
    **sc.gain_parameters("balance", 100.0, 20.0, "support-polygon task"),
    **sc.gain_parameters("base", 100.0, 20.0, "base task (orientation, CoM height)"),
    **sc.gain_parameters("limit", 400.0, 40.0, "joint-limit task"),
    **sc.gain_parameters("collision", 400.0, 40.0, "collision task (the obstacle's and the floor's rows)"),
    **sc.gain_parameters("goal", 25.0, 10.0, "swing-foot task (PD)"),
    **sc.gain_parameters("posture", 4.0, 4.0, "posture task"),
    "damping": ScenarioParam(
        0.01,
        "pseudo-inverse damping μ of the whole body (at 1e-3 a knee reaching its joint-limit band blew MuJoCo up)",
        minimum=0.0,
    ),
    "projector": ScenarioParam("augmented", "null-space projector", choices=("successive", "augmented")),
    **sc.cost_parameters(1000.0, "p − p_target", terminal=1e4, zone="the obstacle's zone"),
    "cost.velocity_weight": ScenarioParam(
        0.0, "running cost + w_v ‖q̇‖²: the swing leg's joint rates", "s/rad²", minimum=0.0, maximum=1e9
    ),
    "cost.limit_weight": ScenarioParam(
        1000.0,
        "running cost + w_q Σ e_j²: the swing leg's joints inside their joint-limit band",
        "1/(rad² s)",
        minimum=0.0,
        maximum=1e9,
    ),
    "T": ScenarioParam(3.0, "duration", "s", positive=True),
    "dt": ScenarioParam(0.02, "time step Δt (explicit Euler)", "s", positive=True),
    "tolerance": ScenarioParam(0.02, "success: the swing foot within this of the target at T", "m", positive=True),
    "friction": ScenarioParam(
        1.0, "the floor's friction coefficient μ (MuJoCo's floor, the cone margin)", positive=True
    ),
    "contact_force_filter": ScenarioParam(
        False,
        "keep the stance feet's forces inside their friction pyramids (μ = friction) with a QP below the contacts "
        "(controllers.ContactForceFilter, in the levels' priority order)",
    ),
    "contact_force_filter.margin": ScenarioParam(
        1.0, "contact-force filter: each pyramid row kept this far inside", "N", minimum=0.0
    ),
    "min_base_height": ScenarioParam(0.12, "success: the base above this height (fallen below)", "m", positive=True),
    "max_base_tilt": ScenarioParam(0.35, "success: the base tilted at most this", "rad", positive=True),
    "max_foot_slip": ScenarioParam(0.01, "success: every stance foot within this of its start", "m", positive=True),
    **sc.sampling_parameters(samples=2000, noise_variance=0.05, alpha=1.0, horizon=50, task_space=True),
    "pi.rollout": ScenarioParam(
        "swing_leg",
        "path integral: the model its rollouts run on, the swing leg as a fixed-base chain whose predicted "
        "foot acceleration the whole body executes ('swing_leg'), or the whole-body hierarchy ('whole_body')",
        choices=("swing_leg", "whole_body"),
    ),
    "pi.rollout_damping": ScenarioParam(
        0.001, "path integral: pseudo-inverse damping μ of the leg chain's hierarchy", minimum=0.0, maximum=1.0
    ),
    "pi.input_limit": ScenarioParam(
        0.5,
        "path integral: the leg chain's input u (τ = L₀u + g(q), L₀L₀ᵀ = M(q₀)) clipped to ±this in its rollouts",
        positive=True,
        maximum=1e3,
    ),
    "plant.physics_dt": ScenarioParam(0.0005, "MuJoCo plant: physics step inside Δt", "s", positive=True),
}
PARAMETERS["cost.clearance_weight"] = dataclasses.replace(PARAMETERS["cost.clearance_weight"], default=1e4)
PARAMETERS["pi.importance_sampling"] = ScenarioParam(
    True, "path integral: sample around the warm-started nominal input"
)
PARAMETERS["pi.ess_target"] = sc.ess_target_parameter(0.1, "path integral")


def geometry(values: dict, q0: np.ndarray, robot) -> dict:
    """The swing foot's start (m), the target (m), the obstacle's centre and half-extents (m) and the
    floor's height (m)."""
    foot = np.asarray(q_function(robot, [robot.frame_position(SWING_FOOT)])(q0), dtype=float).ravel()
    half = np.asarray(values["obstacle_half_extents"], dtype=float)
    if np.any(half <= 0):
        raise ConfigError(f"quadruped-reach: obstacle_half_extents={half.tolist()} must be > 0 (m)")
    if values["obstacle_offset"] + half[0] >= values["reach"]:
        raise ConfigError(
            f"quadruped-reach: the obstacle (obstacle_offset={values['obstacle_offset']} m, half-thickness "
            f"{half[0]} m) must end before the target (reach={values['reach']} m): give a larger reach"
        )
    centre = np.array([foot[0] + values["obstacle_offset"], foot[1], half[2] - FOOT_RADIUS])  # on the floor
    target = np.array([foot[0] + values["reach"], foot[1], values["target_height"]])
    floor = -FOOT_RADIUS  # the floor's plane, where the swing foot's sphere touches it (feet frames at z = 0)
    return {"foot": foot, "target": target, "centre": centre, "half": half, "floor": floor}


def joint_gravity(robot) -> ca.SX:
    """τ_g(q) (N·m, one per joint): the joint rows of the generalized gravity g(q) = b(q, 0), the
    torques that hold each joint's subtree against gravity."""
    g = ca.substitute(robot.bias_forces(), robot.v, ca.SX.zeros(robot.nv))
    return g[6:]


def gravity_fed_forward(dyn) -> ns.ControlAffineSystem:
    """``dyn.system`` with the input u = τ − τ_g(q) (:func:`joint_gravity`): f ← f + G τ_g, so a
    level's zero input holds the swing leg up (the path integral's samples start from zero and
    would otherwise let it fall, about 20 cm in 0.2 s) and the PD levels see the same drift."""
    s, robot = dyn.system, dyn.robot
    system = ns.ControlAffineSystem(
        x=s.x, u=s.u, f=s.f + ca.mtimes(s.G, joint_gravity(robot)), G=s.G, q=s.q, name=f"{s.name}_gff",
        params=s.params, groups=s.groups,
    )  # fmt: skip
    system.retract, system.project = s.retract, s.project
    system.robot, system.control, system.contacts = robot, "torque", dyn
    return system


def swing_leg(q0, robot: Robot, gravity=(0.0, 0.0, -9.81)) -> Robot:
    """The swing leg (:data:`SWING_JOINTS`) as a fixed-base chain rooted at the base link: every other
    joint of ``robot`` locked at its value in ``q0`` (the whole-body start)."""
    lock = {name: float(q0[7 + k]) for k, name in enumerate(robot.joint_names) if name not in SWING_JOINTS}
    return Robot.from_urdf(urdf_text(), locked_joints=lock, gravity=gravity)


def _leg_levels(system, values: dict, foot_ctrl, *, centre, half, floor, target, q_joints):
    """The joint-limit, collision, swing-foot and posture levels of ``system`` (the whole body or the
    leg chain), the geometry in its frame: the obstacle box (``centre``, ``half``, m), the floor's
    plane z = ``floor`` (m) for the swing foot's sphere, the ``target`` (m)."""
    pd = ns.PD
    limits = tasks.joint_limits(system, margin=values["limit_margin"], joints=SWING_JOINTS)
    box = tasks.collision_distance(
        system,
        links=list(SPHERES),
        spheres=SPHERES,
        obstacle="box",
        centre=list(centre),
        half_extents=list(half),
        safe_distance=values["safe_distance"],
        threshold=values["threshold"],
        name="collision",
    )
    ground = tasks.collision_distance(  # a guard, not an obstacle: the feet may touch the floor (clearance=None)
        system,
        links=[SWING_FOOT],
        spheres={SWING_FOOT: SPHERES[SWING_FOOT]},
        obstacle="plane",
        normal=[0.0, 0.0, 1.0],
        offset=float(floor),
        safe_distance=values["floor_safe_distance"],
        threshold=values["floor_threshold"],
        name="floor",
    )
    ground = dataclasses.replace(ground, clearance=None)
    foot = tasks.frame_position(system, link=SWING_FOOT, target=list(target), name="swing_foot")
    posture = tasks.posture(system, target=q_joints, name="posture")
    return [
        (limits, pd(values["limit_kp"], values["limit_kd"])),
        (stack([box, ground], name="collision"), pd(values["collision_kp"], values["collision_kd"])),
        (foot, foot_ctrl),
        (posture, pd(values["posture_kp"], values["posture_kd"])),
    ], (box, ground, foot)


def _limit_excess(system, margin: float) -> ca.SX:
    """How far (rad) each swing-leg joint is inside the ``margin`` band (a fraction of its range) at
    either end of its range: max(0, q_lo + m(q_hi − q_lo) − q) and max(0, q − q_hi + m(q_hi − q_lo))."""
    robot = system.robot
    names = list(robot.joint_names)
    index = [names.index(j) for j in SWING_JOINTS]
    q = robot.q if len(names) == robot.nq else robot.q_joints
    lo, hi = np.asarray(robot.lower_limits)[index], np.asarray(robot.upper_limits)[index]
    band = margin * (hi - lo)
    q = ca.vertcat(*(q[i] for i in index))
    return ca.vertcat(ca.fmax(0, ca.DM(lo + band) - q), ca.fmax(0, q - ca.DM(hi - band)))


def _costs(values: dict, system, box, ground, foot):
    """L = w‖p − p*‖² + w_c Σ_i max(0, threshold − σ_i)² (the obstacle's rows) + w_c max(0, d_f − σ_f)²
    (the floor's row below its desired clearance d_f, the target's height) + w_q Σ_j e_j² (e_j the
    swing-leg joints' excursions into the joint-limit band, :func:`_limit_excess`) + w_v ‖q̇_swing‖²
    (the swing leg's joint rates), φ = w_T‖p − p*‖², and the weights."""
    error = foot.h - foot.params["swing_foot.target"].symbol
    w = ns.parameter("cost.weight", values["cost.weight"])
    w_T = ns.parameter("cost.terminal_weight", values["cost.terminal_weight"])
    w_c = ns.parameter("cost.clearance_weight", values["cost.clearance_weight"])
    w_q = ns.parameter("cost.limit_weight", values["cost.limit_weight"])
    intrusion = ca.vertcat(
        ca.fmax(0, box.params["collision.threshold"].symbol - box.h),
        ca.fmax(0, ground.params["floor.safe_distance"].symbol - ground.h),
    )
    w_v = ns.parameter("cost.velocity_weight", values["cost.velocity_weight"])
    excess = _limit_excess(system, values["limit_margin"])
    rates = _swing_rates(system)
    running = (
        w.symbol * ca.sumsqr(error)
        + w_c.symbol * ca.sumsqr(intrusion)
        + w_q.symbol * ca.sumsqr(excess)
        + w_v.symbol * ca.sumsqr(rates)
    )
    return running, w_T.symbol * ca.sumsqr(error), [w, w_T, w_c, w_q, w_v]


def _swing_rates(system) -> ca.SX:
    """The swing leg's joint rates q̇ (rad/s) in ``system``'s state (the whole body or the chain)."""
    robot = system.robot
    names = list(robot.joint_names)
    v = robot.v if len(names) == robot.nv else robot.v_joints
    return ca.vertcat(*(v[names.index(j)] for j in SWING_JOINTS))


def _with_foot(levels, ctrl):
    return [(task, ctrl if task.name == "swing_foot" else c) for task, c in levels]


def _swing_leg_pi(robot, s, q0, g: dict, values: dict, foot_task):
    """The path integral on the swing leg's chain (:func:`swing_leg`, torque level, τ = L₀u + g(q)
    with L₀L₀ᵀ = M(q₀), its input clipped to ±``pi.input_limit``): its controller, whose
    ``rollout`` is the chain's hierarchy (joint limits > obstacle and floor > foot > posture, the
    geometry shifted into the base's start frame) with the maps of :func:`legged.chain_maps`."""
    chain = swing_leg(q0, robot, values["gravity"])
    index = [robot.joint_names.index(n) for n in chain.joint_names]
    q_r0 = q0[7:][index]
    system = robot_system(chain, "torque", "mass", q_r0, gravity_compensation=True)
    base = q0[:3]  # the base upright at the start: the world's axes, shifted
    levels, (box, ground, foot) = _leg_levels(
        system,
        values,
        None,
        centre=g["centre"] - base,
        half=g["half"],
        floor=g["floor"] - base[2],
        target=g["target"] - base,
        q_joints=q_r0,
    )
    ctrl = sc.level_controller("pi", None, values, *_costs(values, system, box, ground, foot))
    h_r = ns.Hierarchy(
        system,
        _with_foot(levels, ctrl),
        projector=values["projector"],
        damping=values["pi.rollout_damping"],
        derivatives="directional",
        composition="compensated",
        name="solo12_swing_leg",
    )
    state_map, input_map = legged.chain_maps(s, foot_task, h_r, "swing_foot", chain.joint_names, name="swing_leg")
    limit = values["pi.input_limit"] * np.ones(system.nu)
    ctrl.rollout = RolloutModel(
        h_r, "swing_foot", state_map=state_map, input_map=input_map, input_limits=(-limit, limit)
    )
    return ctrl


def build(values: dict, controller: str) -> Setup:
    robot = solo12(values["gravity"])
    q0 = start_configuration(robot, values["lift"], values["start_margin"])
    g = geometry(values, q0, robot)
    dyn = ContactDynamics(robot, STANCE, q0=q0, baumgarte=tuple(values["baumgarte"]), name="solo12_three_feet")
    s = gravity_fed_forward(dyn)
    c0 = np.asarray(q_function(robot, [robot.center_of_mass()])(q0), dtype=float).ravel()
    pd = ns.PD
    balance = tasks.support_polygon(s, STANCE, margin=values["balance_margin"], q0=q0)
    base = [tasks.base_orientation(s), tasks.center_of_mass(s, axes="xyz", target=c0.tolist(), name="com")]
    pd_foot = pd(values["goal_kp"], values["goal_kd"])
    levels, (box, ground, foot) = _leg_levels(
        s, values, pd_foot, centre=g["centre"], half=g["half"], floor=g["floor"], target=g["target"], q_joints=q0[7:]
    )
    if controller == "pi" and values["pi.rollout"] == "swing_leg":
        levels = _with_foot(levels, _swing_leg_pi(robot, s, q0, g, values, foot))
    elif controller != "pd":
        levels = _with_foot(
            levels, sc.level_controller(controller, pd_foot, values, *_costs(values, s, box, ground, foot))
        )
    hierarchy = ns.Hierarchy(
        s,
        [
            (balance, pd(values["balance_kp"], values["balance_kd"])),
            (stack(base, name="base"), pd(values["base_kp"], values["base_kd"])),
            *levels,
        ],
        projector=values["projector"],
        damping=values["damping"],
        derivatives="directional",
        composition="compensated",
        name="quadruped_reach",
    )
    stance = legged.StanceLimits(values["min_base_height"], values["max_base_tilt"], values["max_foot_slip"])
    fields = legged.setup_fields(
        dyn, stance, mu=values["friction"], torque_offset=joint_gravity(robot), plant_feet=FEET
    )
    lo, hi = robot.lower_limits, robot.upper_limits
    q = robot.q_joints
    fields["margins"]["joint_limit_margin"] = ca.Function(
        "solo12_joint_margin", [s.x], [ca.fmin(q - lo, hi - q)], ["x"], ["margin"]
    )
    setup = Setup(
        hierarchy=hierarchy,
        x0=np.concatenate([q0, np.zeros(robot.nv)]),
        T=values["T"],
        dt=values["dt"],
        tolerance=values["tolerance"],
        goal_level="swing_foot",
        goal=tuple(g["target"].tolist()),
        chain=legged.chain_function(s, CHAIN_LEGS, last=0),
        boxes=[(tuple(g["centre"].tolist()), tuple(g["half"].tolist()))],
        joint_limits=(lo, hi, robot.joint_names),
        **fields,
    )
    setup.contact_dynamics = dyn
    if values["contact_force_filter"]:
        setup.input_filter = ContactForceFilter(
            s,
            values["friction"],
            margin=values["contact_force_filter.margin"],
            torque_offset=joint_gravity(robot),
            hierarchy=hierarchy,
        )
    return setup


def mujoco_plant(setup: Setup):
    """Solo12 in MuJoCo on a floor with the obstacle (:func:`nspi_sym.campaigns.legged.floor_plant`)."""
    v = setup.values
    shins = {body: rows for body, rows in SPHERES.items() if body != SWING_FOOT}
    system = setup.hierarchy.system
    robot = system.robot
    return legged.floor_plant(
        system,
        urdf_path(),
        FEET,
        FOOT_RADIUS,
        friction=v["friction"],
        physics_dt=v["plant.physics_dt"],
        spheres=shins,
        boxes=setup.boxes,
        torque_offset=ca.Function("joint_gravity", [system.x], [joint_gravity(robot)]),
        description="solo12.urdf on a floor with a low obstacle",
    )


SCENARIO = Scenario(
    name="quadruped-reach",
    description="Solo12 on three feet (torque level, contact-consistent dynamics): support polygon > base > joint "
    "limits > swing-leg spheres vs a low obstacle (PD) > front-left foot to a target behind it (PD or PI) > posture",
    parameters=PARAMETERS,
    build_fn=build,
    presets=load_presets("quadruped-reach"),
    noise_groups=sc.JOINT_NOISE,
    plants={"mujoco": mujoco_plant},
)
