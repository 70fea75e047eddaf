"""A 3-link planar arm reaching a target behind an obstacle (joint-acceleration inputs).

The paper's conclusion names manipulators as the next application; this scenario has the
same structure as its unicycle examples, on :func:`nspi_sym.models.planar_arm`
(x = [q; q̇], u = q̈, links of 1 m, base at the origin):

* Level 1, obstacle avoidance (PD, K_p = 10, K_d = 5): the distance of the wrist (end of
  link 2) and of the end effector (end of link 3) to each of two discs (radius 0.15 m, centres
  0.4 m apart, overlapping: one wall across the way), desired 0.5 m, each row active within
  0.45 m of its disc's centre while that point moves toward it (4 rows).
* Level 2, end effector to the target behind the wall: PD (K_p = 1, K_d = 2, critically
  damped), path integral or iLQR with L = w‖p_ee − p_target‖² and φ = w_T‖p_ee − p_target‖².
* Level 3, joint centering (PD, K_p = 1, K_d = 2): q → 0, in what freedom is left.

The wall lies across the straight line from the start end-effector position (2.71, 0.55) to
the target (0.5, 2.2), centred on it. With PD the end effector moves straight at the wall and
stops in the dent between the two discs, where both push back: a stable local minimum
(measured: 1.68 m from the target at T = 10 s, clearance 0.19 m; with the wall removed the
same PD is within 0.05 m of the target after 6 s). Going around the wall (either end, both
within reach) is what an optimising level has to find.

Path integral: M = 1000 samples, the paper's ŝ² = 0.1 and α = 10 on the joint accelerations,
the shrinking horizon (Δt = 0.02 s: 500 steps) and a terminal weight w_T = 100 ≫ w = 10 (be
at the target at T). Measured (``nspi compare planar-arm --controllers pd,pi --trials 8``,
summary in ``results/planar-arm``): PI 8/8 around one end of the wall or the other,
0.021 ± 0.010 m from the target at T, minimum clearance 0.006 m (the closest of 8 trials),
about 60 ms per control step; PD 0/8, 1.68 m away. With a receding horizon of 100 steps, or
with the activation band only 0.15 m wide (threshold 0.3 m, desired 0.35 m), the sampled
motion was fast enough to carry the end effector into a disc (clearance −0.10 m) before the
obstacle task could stop it.

Clearance is measured at the protected points (wrist and end effector), not along the links.
The pseudo-inverses are lightly damped (μ = 0.01): two nearly parallel active rows (one point
against both discs) made the exact inverse blow up when K_d = 0.
"""

from __future__ import annotations

import casadi as ca

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.campaigns import scenario_blocks as sc
from nspi_sym.campaigns.presets import load_presets
from nspi_sym.campaigns.sampling_options import mppi_parameters
from nspi_sym.campaigns.scenario import Scenario, ScenarioParam, Setup
from nspi_sym.errors import ConfigError
from nspi_sym.tasks.arm import link_point

PARAMETERS = {
    "lengths": ScenarioParam([1.0, 1.0, 1.0], "link lengths", "m"),
    "start": ScenarioParam([-0.3, 0.5, 0.5, 0.0, 0.0, 0.0], "initial state [q1, q2, q3, q̇1, q̇2, q̇3]", "rad, rad/s"),
    "target": ScenarioParam([0.5, 2.2], "end-effector target", "m"),
    "obstacle_a": ScenarioParam([1.72, 1.535], "centre of the first disc of the wall", "m"),
    "obstacle_b": ScenarioParam([1.48, 1.215], "centre of the second disc of the wall", "m"),
    "obstacle_radius": ScenarioParam(0.15, "radius of each disc", "m", positive=True),
    "safe_distance": ScenarioParam(
        0.5, "desired distance of a protected point from a disc's centre", "m", positive=True
    ),
    "threshold": ScenarioParam(
        0.45, "a row is active within this distance (and moving toward the disc)", "m", positive=True
    ),
    "activation": ScenarioParam("hard", "obstacle task activation", choices=("hard", "smooth")),
    "sharpness": ScenarioParam(50.0, "smooth activation: sigmoid sharpness", "1/m", positive=True),
    **sc.gain_parameters("obstacle", 10.0, 5.0, "obstacle task"),
    **sc.gain_parameters("goal", 1.0, 2.0, "end-effector task (PD)"),
    "centering": ScenarioParam([0.0, 0.0, 0.0], "joint centering target", "rad"),
    **sc.gain_parameters("centering", 1.0, 2.0, "joint centering"),
    **sc.hierarchy_parameters(damping=0.01, fd_kick=False),
    **sc.cost_parameters(10.0, "p_ee − p_target", terminal=100.0, zone="an obstacle zone"),
    "T": ScenarioParam(10.0, "duration", "s", positive=True),
    "dt": ScenarioParam(0.02, "time step Δt (explicit Euler)", "s", positive=True),
    "tolerance": ScenarioParam(
        0.1, "success: end-effector distance to the target at T within this", "m", positive=True
    ),
    **sc.sampling_parameters(samples=1000, horizon=0),
    **mppi_parameters(goal_weight=10.0, terminal_weight=100.0, horizon=100, margin=0.2),
}

PROTECTED = {"wrist": 2, "hand": 3}  # point name -> link whose end it is


def build(values: dict, controller: str) -> Setup:
    lengths = values["lengths"]
    if any(v <= 0 for v in lengths):
        raise ConfigError(f"planar-arm: lengths={lengths} must be positive (m)")
    system = ns.models.planar_arm(3, lengths=lengths)
    rows = []
    for point, link in PROTECTED.items():
        for disc in ("a", "b"):
            rows.append(
                tasks.link_point_obstacle(
                    system,
                    link=link,
                    centre=values[f"obstacle_{disc}"],
                    radius=values["obstacle_radius"],
                    safe_distance=values["safe_distance"],
                    threshold=values["threshold"],
                    activation=values["activation"],
                    sharpness=values["sharpness"],
                    name=f"{point}_obstacle_{disc}",
                )
            )
    obstacle = ns.stack(rows, name="obstacle")
    ee = tasks.frame_position(system, target=values["target"], name="end_effector")
    centering = tasks.posture(system, target=values["centering"], name="joint_centering")
    # L = w‖e‖² + w_c Σ_rows max(0, threshold − d)², φ = w_T‖e‖², as scenario_blocks.goal_costs but over
    # the stacked rows, each with its own threshold parameter.
    error = ee.h - ee.params["end_effector.target"].symbol
    w = ns.parameter("cost.weight", values["cost.weight"])
    w_T = ns.parameter("cost.terminal_weight", values["cost.terminal_weight"])
    w_c = ns.parameter("cost.clearance_weight", values["cost.clearance_weight"])
    thresholds = ca.vertcat(*(obstacle.params[f"{t.name}.threshold"].symbol for t in rows))
    intrusion = ca.fmax(0, thresholds - obstacle.h)
    running = w.symbol * ca.sumsqr(error) + w_c.symbol * ca.sumsqr(intrusion)
    ee_ctrl = sc.level_controller(
        controller,
        sc.pd_controller(values, values["goal_kp"], values["goal_kd"]),
        values,
        running_cost=running,
        terminal_cost=w_T.symbol * ca.sumsqr(error),
        cost_params=[w, w_T, w_c],
    )
    hierarchy = ns.Hierarchy(
        system,
        [
            (obstacle, sc.pd_controller(values, values["obstacle_kp"], values["obstacle_kd"])),
            (ee, ee_ctrl),
            (centering, sc.pd_controller(values, values["centering_kp"], values["centering_kd"])),
        ],
        projector=values["projector"],
        damping=values["damping"],
        name="planar_arm",
    )
    points = ca.horzcat(ca.SX.zeros(2, 1), *(link_point(system, k) for k in (1, 2, 3)))
    chain = ca.Function("planar_arm_chain", [system.x], [points], ["x"], ["points"])
    return Setup.of(
        hierarchy,
        values,
        "end_effector",
        obstacles=[
            (tuple(values["obstacle_a"]), values["obstacle_radius"]),
            (tuple(values["obstacle_b"]), values["obstacle_radius"]),
        ],
        goal=tuple(values["target"]),
        chain=chain,
    )


# The presets are data, nspi_sym/scenarios/presets/planar-arm/*.json: the scenario defaults are the
# tested configuration (see the module docstring); recommended adds MPPI's collision penalty.
PRESETS = load_presets("planar-arm")

SCENARIO = Scenario(
    name="planar-arm",
    description="3-link planar arm: wrist and end-effector obstacle avoidance (PD) above end effector to a target "
    "behind a wall (PD, PI or iLQR) above joint centering (PD)",
    parameters=PARAMETERS,
    build_fn=build,
    presets=PRESETS,
    noise_groups=sc.JOINT_NOISE,
)
