"""The Franka Panda reaching past a wall: joint limits > collision > end effector > posture.

The robot is the Panda of ``example-robot-data`` (its URDF, found under the package's cmeel
share folder without network access; fingers locked at 0), a :class:`nspi_sym.robots.Robot`
at the ``control`` level, gravity ``gravity`` (m/s², world frame). At the torque level (the
default) x = (q, v) and the input u drives the joint torques through τ = L₀u + g(q): L₀L₀ᵀ =
M(q₀) (``input_metric="mass"``, see :func:`robot_system`) and g(q) the gravity torques, added
as the Panda's own controller does (``gravity_compensation``); Λ = J M⁻¹L₀, the paper's
operational-space form. The hierarchy:

* Level 1, joint limits (PD, K_p = 400, K_d = 40): for each of the 7 joints two rows, the
  distances to its lower and upper limit, each active within ``limit_margin`` (a fraction of
  the joint's range) of its limit while moving toward it, desired: that margin.
* Level 2, collision avoidance (PD, K_p = 100, K_d = 20): one row per collision sphere of the
  forearm (links 5–7), the hand and the fingers (``SPHERES`` below, 12 spheres), the clearance
  σ_i = d(x_i) − r_i (m) to an axis-aligned box (the wall), active within ``threshold`` while
  approaching it, desired ``safe_distance``.
* Level 3, the end effector (the ``panda_hand_tcp`` frame) to ``target`` (m): PD (K_p = 16,
  K_d = 8), path integral or iLQR with L = w‖p − p_target‖² (+ w_c Σ max(0, threshold − σ_i)²),
  φ = w_T‖p − p_target‖². iLQR takes them as residuals, L = ½‖r‖² with r = √2 (√w (p − p_target),
  √w_v ṗ, √w_c max(0, threshold − σ)) and φ = ½‖r_H‖² likewise, and so their Gauss–Newton
  Hessian r_xᵀr_x.
* Level 4, posture (PD, K_p = K_d = 4): q → the start configuration, in what freedom is left.

Geometry (defaults). The arm starts at rest in the ready pose, hand pointing down, the tool
centre point at (0.307, 0, 0.487) m; the target is 0.3 m further out at (0.607, 0, 0.487).
Between them stands a wall, an axis-aligned box 4 cm thick, 30 cm wide and 16 cm high
(``wall_centre``, ``wall_half_extents``), across the straight line and wider than the hand.
A flat face in front of a target behind it is a stable local minimum of the end-effector
distance within the allowed set (sliding along the face moves the hand away from the
target), so PD on every level stops in front of the wall. The way to the target is over the
top; the path integral (M = 1000, H = 50 steps = 1 s, importance sampling, task-space input,
ŝ² = 0.09, α = 10, w = 100, w_T = 1000) finds it. Δt = 0.02 s, T = 4 s.

Clearance metrics: ``clearance`` (what summary.json calls ``min_clearance``) is the distance
of the protected spheres to the wall (m, negative inside); the joint-limit margins
(rad, negative beyond a limit) are a separate metric, :data:`JOINT_MARGIN_METRIC`, carried by
``Setup.margins``. Links 0–4 (base, shoulder, upper arm, elbow) are not protected: they stay
behind and above the wall (the measured clearances are of the protected spheres only).

Spheres of the mesh links (centre in the link frame (m), radius (m)): fitted offline to the
package's collision STL meshes (vertices split in 2–3 slabs along the principal axis, one
minimax sphere per slab, radius rounded up to the mm); every mesh vertex is inside a sphere.
Each finger gets one sphere that contains the 28 spheres :mod:`nspi_sym.robots.spheres` fits
to its four boxes: each row costs a δ of about 2700 operations in every rollout step, and the
level's damped inverse is an m × m factorisation (70 rows made the step 400 000 operations).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import casadi as ca
import numpy as np

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.campaigns import scenario_blocks as sc
from nspi_sym.campaigns.presets import load_presets
from nspi_sym.campaigns.sampling_options import mppi_parameters
from nspi_sym.campaigns.scenario import Scenario, ScenarioParam, Setup
from nspi_sym.errors import ConfigError
from nspi_sym.robots import CONTROL_LEVELS, Robot, dynamics

URDF = "panda_description/urdf/panda.urdf"
FINGERS = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
END_EFFECTOR = "panda_hand_tcp"
READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]  # rad, the Panda's usual "ready" pose
SPHERES = {
    "panda_link5": [((0.001, 0.063, 0.004), 0.069), ((0.0, 0.088, -0.178), 0.029), ((0.001, 0.015, -0.229), 0.078)],
    "panda_link6": [((0.012, -0.009, 0.002), 0.068), ((0.088, 0.011, 0.0), 0.077)],
    "panda_link7": [((-0.004, -0.005, 0.073), 0.052), ((0.033, 0.038, 0.074), 0.052)],
    "panda_hand": [((0.0, -0.07, 0.021), 0.054), ((0.0, -0.001, 0.004), 0.033), ((0.0, 0.065, 0.026), 0.051)],
    # one sphere around each finger's four collision boxes (their 28 fitted spheres each)
    "panda_leftfinger": [((0.0, 0.0134, 0.0276), 0.034)],
    "panda_rightfinger": [((0.0, -0.0134, 0.0276), 0.034)],
}
PROTECTED = list(SPHERES)
# the arm drawn in plots and animations: the origins of these frames, joined in order
CHAIN_LINKS = [
    "panda_link0",
    "panda_link1",
    "panda_link3",
    "panda_link4",
    "panda_link5",
    "panda_link7",
    "panda_hand",
    END_EFFECTOR,
]
JOINT_MARGIN_METRIC = "joint_limit_margin"


def robots_directory() -> Path:
    """The ``robots`` folder that ``example-robot-data`` installs (its cmeel share folder)."""
    try:
        import cmeel
    except ImportError:
        cmeel = None
    if cmeel is not None:
        path = Path(os.path.dirname(cmeel.__file__)).parent / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if path.is_dir():
            return path
    raise ConfigError(
        "panda-reach needs the Franka Panda URDF of the 'example-robot-data' package, which is not installed: "
        "pip install example-robot-data (a dev dependency of nspi_sym)"
    )


def panda(gravity=(0.0, 0.0, -9.81)) -> Robot:
    """The Panda of example-robot-data, fingers locked at 0, with ``gravity`` (m/s²)."""
    return Robot.from_urdf(str(robots_directory() / URDF), locked_joints=FINGERS, gravity=gravity)


PARAMETERS = {
    "control": ScenarioParam("torque", "control level of the robot model (u = τ, q̈ or q̇)", choices=CONTROL_LEVELS),
    "input_metric": ScenarioParam(
        "mass",
        "torque level: input u with τ = L₀u, L₀L₀ᵀ = M(q₀) ('mass'), or u = τ ('identity', unstable null space)",
        choices=("mass", "identity"),
    ),
    "gravity_compensation": ScenarioParam(
        True, "torque level: τ = L₀u + g(q), gravity compensated as by the Panda's controller"
    ),
    "gravity": ScenarioParam([0.0, 0.0, -9.81], "gravity in the world frame", "m/s²"),
    "start": ScenarioParam(READY, "initial joint positions q₀ (v₀ = 0)", "rad"),
    "target": ScenarioParam([0.607, 0.0, 0.487], "end-effector (panda_hand_tcp) target", "m"),
    "wall_centre": ScenarioParam([0.457, 0.0, 0.45], "centre of the wall (an axis-aligned box)", "m"),
    "wall_half_extents": ScenarioParam([0.02, 0.15, 0.08], "half-extents of the wall along x, y, z", "m"),
    "safe_distance": ScenarioParam(0.06, "desired clearance of an active sphere from the wall", "m", positive=True),
    "threshold": ScenarioParam(
        0.05, "a sphere's row is active within this clearance (and approaching)", "m", positive=True
    ),
    **sc.gain_parameters("collision", 100.0, 20.0, "collision task"),
    "limit_margin": ScenarioParam(
        0.1,
        "joint-limit rows active within this fraction of each joint's range, in (0, 0.5)",
        positive=True,
        maximum=0.5,
    ),
    **sc.gain_parameters("limit", 400.0, 40.0, "joint-limit task"),
    **sc.gain_parameters("goal", 16.0, 8.0, "end-effector task (PD)"),
    **sc.gain_parameters("posture", 4.0, 4.0, "posture task"),
    "damping": ScenarioParam(0.01, "pseudo-inverse damping μ (0 = exact rank-revealing)", minimum=0.0),
    "projector": ScenarioParam("successive", "null-space projector", choices=("successive", "augmented")),
    "derivatives": ScenarioParam(
        "directional",
        "how the levels' drift terms δ, J̇ are formed: along f by one forward sweep ('directional', a "
        "fraction of the operations for the collision spheres) or as full Jacobians times f ('jacobian')",
        choices=("directional", "jacobian"),
    ),
    **sc.cost_parameters(100.0, "p − p_target", terminal=1000.0, zone="the wall's zone"),
    "cost.velocity_weight": ScenarioParam(
        0.0, "running cost + w_v‖ṗ‖², ṗ the end-effector velocity", "s/m²", minimum=0.0, maximum=sc.MAX_WEIGHT
    ),
    "cost.terminal_velocity_weight": ScenarioParam(
        0.0, "terminal cost + w_Tv‖ṗ‖²", "s²/m²", minimum=0.0, maximum=sc.MAX_WEIGHT
    ),
    "T": ScenarioParam(4.0, "duration", "s", positive=True),
    "dt": ScenarioParam(0.02, "time step Δt (explicit Euler)", "s", positive=True),
    "tolerance": ScenarioParam(
        0.02, "success: end-effector distance to the target at T within this", "m", positive=True
    ),
    **sc.sampling_parameters(samples=1000, noise_variance=0.09, alpha=10.0, horizon=50, task_space=True),
    "model.armature": ScenarioParam(
        0.0,
        "design model: armature of every joint, M + a·I (torque level; MuJoCo Menagerie's Panda: 0.1)",
        "kg·m²",
        minimum=0.0,
        maximum=100.0,
    ),
    "model.damping": ScenarioParam(
        0.0,
        "design model: viscous damping of every joint, b + d·v (torque level; MuJoCo Menagerie's Panda: 1)",
        "N·m·s/rad",
        minimum=0.0,
        maximum=1e4,
    ),
    "plant.joint_properties": ScenarioParam(
        "menagerie",
        "MuJoCo plant: the arm joints' armature, damping, integrator and force limits, MuJoCo Menagerie's "
        "(the real robot) or the design model's (none)",
        choices=("menagerie", "design"),
    ),
    "plant.armature": ScenarioParam(
        None, "MuJoCo plant: armature of every arm joint (None: plant.joint_properties')", "kg·m²", minimum=0.0
    ),
    "plant.damping": ScenarioParam(
        None,
        "MuJoCo plant: viscous damping of every arm joint (None: plant.joint_properties')",
        "N·m·s/rad",
        minimum=0.0,
    ),
    "plant.friction": ScenarioParam(
        None, "MuJoCo plant: dry friction (frictionloss) of every arm joint (None: none)", "N·m", minimum=0.0
    ),
    "plant.mass_scale": ScenarioParam(
        1.0,
        "MuJoCo plant: every link's mass and inertia times this (gravity compensated for the nominal)",
        positive=True,
        maximum=100.0,
    ),
    "plant.payload": ScenarioParam(
        0.0, "MuJoCo plant: an uncompensated point mass at the tool centre point", "kg", minimum=0.0, maximum=100.0
    ),
    "plant.physics_dt": ScenarioParam(
        None, "MuJoCo plant: physics step inside Δt (None: plant.joint_properties')", "s", positive=True
    ),
}
PARAMETERS["pi.importance_sampling"] = ScenarioParam(
    True, "path integral: sample around the warm-started nominal input"
)
PARAMETERS["ilqr.horizon"] = ScenarioParam(50, "iLQR: receding horizon H", "steps", minimum=1, maximum=sc.MAX_STEPS)
# plain MPPI on the whole arm (the tasks as costs, nspi_sym.controllers.mppi): the end effector's
# goal error, the spheres' clearance penalty from the collision threshold on and the joint-limit
# margins (both weighted w_o); no posture cost. M = 384 as the realtime preset's PI; the weights
# and H are the best point of benchmarks/panda_mppi_search.py (2/2 seeds within 2 cm, clear of
# the wall); added after panda-reach's campaigns were stored, so at these defaults it keeps their keys
PARAMETERS.update(
    {
        name: dataclasses.replace(param, later=True)
        for name, param in mppi_parameters(
            samples=384,
            noise_variance=0.02,
            alpha=1.0,
            horizon=50,
            goal_weight=10000.0,
            terminal_weight=10000.0,
            obstacle_weight=1e5,
            margin=0.05,
            task_weight=0.0,
            ess_target=0.1,
        ).items()
    }
)


def robot_system(
    robot: Robot,
    control: str,
    metric: str,
    q0,
    gravity_compensation: bool,
    armature: float = 0.0,
    damping: float = 0.0,
) -> ns.ControlAffineSystem:
    """The robot at ``control`` level; at the torque level τ = L₀ u (+ g(q)).

    ``metric="mass"``: L₀ is the Cholesky factor of M(q₀) (M(q₀) = L₀L₀ᵀ), so ‖u‖² = τᵀM(q₀)⁻¹τ and
    the hierarchy's Euclidean pseudo-inverses of Λ = J M⁻¹L₀ are, at q₀, the dynamically
    consistent ones (τ = Jᵀ(J M⁻¹ Jᵀ)⁻¹ a); ``"identity"``: L₀ = I. ``gravity_compensation``: the
    commanded torque is added to g(q), as the Panda's own controller does (libfranka's torque
    commands exclude gravity): f = (v, −M⁻¹(b − g)).

    ``armature`` (kg·m²) and ``damping`` (N·m·s/rad), the same on every joint, model the drives:
    M ← M + a·I (the rotor inertia reflected through the gear) and b ← b + d·v (viscous friction),
    the joint properties a physics engine's model of the robot has (MuJoCo Menagerie's Panda:
    a = 0.1, d = 1). With both 0 the system is the rigid-body model exactly.
    """
    if control != "torque" or (armature == 0 and damping == 0):
        system = robot.system(control)
        if control != "torque":
            return system
        f_rigid, G_rigid = system.f, system.G
        M_of = robot.mass_matrix()
    else:
        system = robot.system(control)
        n = robot.nv
        M_of = robot.mass_matrix() + armature * ca.SX.eye(n)
        rhs = ca.horzcat(robot.bias_forces() + damping * robot.v, ca.SX.eye(n))
        chain = list(range(-1, n - 1))  # the Panda is a chain: M's LᵀDL keeps its (dense) pattern
        L, d = dynamics.ltdl(M_of, chain)
        sol = dynamics.ltdl_solve(L, d, chain, rhs)
        f_rigid = ca.vertcat(robot.v, -sol[:, 0])
        G_rigid = ca.vertcat(ca.SX.zeros(n, n), sol[:, 1:])
    L0 = np.eye(robot.nv)
    if metric == "mass":
        M0 = np.asarray(ca.Function("M", [robot.q], [M_of])(q0), dtype=float)
        L0 = np.linalg.cholesky(M0)
    f = f_rigid
    if gravity_compensation:
        g = ca.substitute(robot.bias_forces(), robot.v, ca.SX.zeros(robot.nv))
        f = f + ca.mtimes(G_rigid, g)
    u = ca.SX.sym("u", robot.nv)
    drives = f"_a{armature:g}_d{damping:g}" if (armature or damping) else ""
    scaled = ns.ControlAffineSystem(
        x=system.x,
        u=u,
        f=f,
        G=ca.mtimes(G_rigid, ca.SX(L0)),
        q=system.q,
        name=f"{system.name}_{metric}{'_gc' if gravity_compensation else ''}{drives}".replace(".", "p"),
        params=system.params,
        groups=system.groups,
    )
    scaled.robot, scaled.control, scaled.input_matrix = robot, control, L0
    scaled.gravity_compensation = gravity_compensation
    scaled.drives = {"armature": armature, "damping": damping}
    return scaled


def build(values: dict, controller: str) -> Setup:
    control = values["control"]
    robot = panda(values["gravity"])
    start = np.asarray(values["start"], dtype=float)
    if start.size != robot.nq:
        raise ConfigError(f"panda-reach: start has {start.size} values; give {robot.nq} joint positions (rad)")
    system = robot_system(
        robot,
        control,
        values["input_metric"],
        start,
        values["gravity_compensation"],
        armature=values["model.armature"],
        damping=values["model.damping"],
    )
    outside = [
        n for n, lo, hi, s in zip(robot.joint_names, robot.lower_limits, robot.upper_limits, start) if not lo < s < hi
    ]
    if outside:
        raise ConfigError(f"panda-reach: start is outside the joint limits at {outside}; see `nspi show panda-reach`")
    if any(e <= 0 for e in values["wall_half_extents"]):
        raise ConfigError(f"panda-reach: wall_half_extents={values['wall_half_extents']} must be > 0 (m)")
    pd = lambda kp, kd: ns.PD(kp, kd if control != "velocity" else 0.0)  # noqa: E731
    # the joint margins (rad) are their own metric (Setup.margins), not a clearance (m)
    limits = dataclasses.replace(tasks.joint_limits(system, margin=values["limit_margin"]), clearance=None)
    collision = tasks.collision_distance(
        system,
        links=PROTECTED,
        spheres=SPHERES,
        obstacle="box",
        centre=values["wall_centre"],
        half_extents=values["wall_half_extents"],
        safe_distance=values["safe_distance"],
        threshold=values["threshold"],
        name="collision",
    )
    ee = tasks.frame_position(system, link=END_EFFECTOR, target=values["target"], name="end_effector")
    posture = tasks.posture(system, target=start, name="posture")
    error = ee.h - ee.params["end_effector.target"].symbol
    speed = ca.mtimes(ca.jacobian(ee.h, robot.q), robot.v) if control != "velocity" else ca.SX.zeros(3, 1)
    w = ns.parameter("cost.weight", values["cost.weight"])
    w_T = ns.parameter("cost.terminal_weight", values["cost.terminal_weight"])
    w_v = ns.parameter("cost.velocity_weight", values["cost.velocity_weight"])
    w_Tv = ns.parameter("cost.terminal_velocity_weight", values["cost.terminal_velocity_weight"])
    w_c = ns.parameter("cost.clearance_weight", values["cost.clearance_weight"])
    intrusion = ca.fmax(0, collision.params["collision.threshold"].symbol - collision.h)
    ee_ctrl = sc.level_controller(
        controller,
        pd(values["goal_kp"], values["goal_kd"]),
        values,
        running_cost=w.symbol * ca.sumsqr(error) + w_v.symbol * ca.sumsqr(speed) + w_c.symbol * ca.sumsqr(intrusion),
        terminal_cost=w_T.symbol * ca.sumsqr(error) + w_Tv.symbol * ca.sumsqr(speed),
        cost_params=[w, w_T, w_v, w_Tv, w_c],
    )
    if controller == "ilqr":
        # the same costs as ½‖r‖², so that iLQR takes their Gauss–Newton Hessian (r_xᵀ r_x)
        root = lambda par: ca.sqrt(2 * par.symbol)  # noqa: E731
        ee_ctrl = ee_ctrl.replace(
            running_cost=None,
            terminal_cost=None,
            running_residual=ca.vertcat(root(w) * error, root(w_v) * speed, root(w_c) * intrusion),
            terminal_residual=ca.vertcat(root(w_T) * error, root(w_Tv) * speed),
        )
    hierarchy = ns.Hierarchy(
        system,
        [
            (limits, pd(values["limit_kp"], values["limit_kd"])),
            (collision, pd(values["collision_kp"], values["collision_kd"])),
            (ee, ee_ctrl),
            (posture, pd(values["posture_kp"], values["posture_kd"])),
        ],
        projector=values["projector"],
        damping=values["damping"],
        derivatives=values["derivatives"],
        name=f"panda_reach_{control}",
    )
    q = robot.q
    points = ca.horzcat(*(robot.frame_position(link) for link in CHAIN_LINKS))
    chain = ca.Function("panda_chain", [system.x], [points], ["x"], ["points"])
    margin = ca.fmin(q - robot.lower_limits, robot.upper_limits - q)
    margins = {JOINT_MARGIN_METRIC: ca.Function("panda_joint_margin", [system.x], [margin], ["x"], ["margin"])}
    x0 = start if control == "velocity" else np.concatenate([start, np.zeros(robot.nv)])
    centre, half = np.asarray(values["wall_centre"]), np.asarray(values["wall_half_extents"])
    return Setup(
        hierarchy=hierarchy,
        x0=x0,
        T=values["T"],
        dt=values["dt"],
        tolerance=values["tolerance"],
        goal_level="end_effector",
        goal=tuple(values["target"]),
        chain=chain,
        boxes=[(tuple(centre), tuple(half))],
        margins=margins,
        joint_limits=(robot.lower_limits, robot.upper_limits, robot.joint_names),
    )


# The presets are data, nspi_sym/scenarios/presets/panda-reach/*.json. recommended: found by
# 4–10-trial explorations with --set on seeds 0–2 (docs/panda-reach.md, "Finding a setting that
# settles"): the posture level only damps the null space (K_p = 0; pulling back to the start
# pose drags the forearm onto the wall), the path-integral level holds its weights' ESS at 0.1·M,
# charges entering the wall's zone and the end effector's speed, acts in the whole input space and
# samples with ŝ² = 0.02 (with 0.09 the averaged noise makes the hand wander near the target).
# A longer T does not help: the end effector drifts off again (results/panda-reach-T5/).
PRESETS = load_presets("panda-reach")
RECOMMENDED = PRESETS["recommended"].values  # for benchmarks/bench_mujoco_plant.py


def mujoco_plant(setup: Setup):
    """The MuJoCo Panda of ``setup`` (:func:`nspi_sym.plants.panda_plant`) with the wall, the
    collision spheres and the model error its ``plant.*`` values ask for."""
    from nspi_sym.plants import panda_plant

    v = setup.values
    return panda_plant(
        setup.hierarchy.system,
        v,
        joint_properties=v["plant.joint_properties"],
        spheres=SPHERES,
        physics_dt=v["plant.physics_dt"],
        armature=v["plant.armature"],
        damping=v["plant.damping"],
        frictionloss=v["plant.friction"],
        mass_scale=v["plant.mass_scale"],
        payload=v["plant.payload"],
    )


SCENARIO = Scenario(
    name="panda-reach",
    description="Franka Panda (torque level): joint limits > collision spheres vs a wall (PD) > end effector to a "
    "target behind the wall (PD, PI or iLQR) > posture (PD)",
    parameters=PARAMETERS,
    build_fn=build,
    presets=PRESETS,
    noise_groups=sc.JOINT_NOISE,
    plants={"mujoco": mujoco_plant},
)
