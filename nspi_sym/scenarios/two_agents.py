"""The paper's two-agent example: two unicycles, obstacle, centroid to a goal, spacing kept.

Level 1: per-agent obstacle distance, PD (K_p = 3, K_d = 0), block-diagonal over agents.
Level 2: centroid to p_g = (40, −5), PD or path integral (ŝ² = 0.1, α = 10,
L = 0.04‖σ₂ − p_g‖², M = 10⁴, shrinking horizon). Level 3: σ₃ = ½‖p⁽¹⁾ − p⁽²⁾‖² to l²/2,
l = 4 m, PD (K_p = 1, K_d = 1). T = 10 s, Δt = 0.1 s. Starts (0, −7) and (0, −3), s = 1, θ = 0.
The centroid's PD gains are the single-agent goal gains (K_p = 0.04, K_d = 0.05); the
reference gives none for this case.
"""

from __future__ import annotations

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.campaigns import scenario_blocks as sc
from nspi_sym.campaigns.presets import load_presets
from nspi_sym.campaigns.sampling_options import mppi_parameters
from nspi_sym.campaigns.scenario import Scenario, ScenarioParam, Setup

PARAMETERS = {
    "start": ScenarioParam(
        [0.0, -7.0, 1.0, 0.0, 0.0, -3.0, 1.0, 0.0],
        "initial state [x⁽¹⁾; x⁽²⁾], each [p_x, p_y, s, θ]",
        "m, m, m/s, rad",
    ),
    "goal": ScenarioParam([40.0, -5.0], "goal of the centroid p_g", "m"),
    **sc.obstacle_parameters(),
    **sc.hierarchy_parameters(),
    **sc.cost_parameters(0.04, "σ₂ − p_g"),
    "goal_kp": ScenarioParam(0.04, "centroid task K_p (PD)", "1/s²", minimum=0.0),
    "goal_kd": ScenarioParam(0.05, "centroid task K_d (PD)", "1/s", minimum=0.0),
    "spacing": ScenarioParam(4.0, "desired distance l between the agents", "m", positive=True),
    "spacing_kp": ScenarioParam(1.0, "spacing task K_p", "1/s²", minimum=0.0),
    "spacing_kd": ScenarioParam(1.0, "spacing task K_d", "1/s", minimum=0.0),
    "T": ScenarioParam(10.0, "duration", "s", positive=True),
    "dt": ScenarioParam(0.1, "time step Δt (explicit Euler)", "s", positive=True),
    "tolerance": ScenarioParam(5.0, "success: centroid distance to goal at T within this", "m", positive=True),
    **sc.sampling_parameters(),
    **mppi_parameters(goal_weight=0.04, terminal_weight=1.0, horizon=30),
}


def build(values: dict, controller: str) -> Setup:
    system = ns.compose([ns.models.unicycle(), ns.models.unicycle()], names=["agent1", "agent2"])
    obstacle = sc.obstacle_task(system, values)
    centroid = tasks.centroid(system, target=values["goal"])
    spacing = tasks.half_squared_distance(system, target=values["spacing"])
    error = centroid.h - centroid.params["centroid.goal"].symbol
    pd = sc.pd_controller(values, values["goal_kp"], values["goal_kd"])
    hierarchy = ns.Hierarchy(
        system,
        [
            (obstacle, sc.pd_controller(values, values["obstacle_kp"], values["obstacle_kd"])),
            (centroid, sc.goal_controller(controller, values, pd, error, obstacle)),
            (spacing, sc.pd_controller(values, values["spacing_kp"], values["spacing_kd"])),
        ],
        projector=values["projector"],
        damping=values["damping"],
        name="two_agents",
    )
    return Setup.of(
        hierarchy,
        values,
        "centroid",
        obstacles=[(tuple(values["obstacle_centre"]), values["obstacle_radius"])],
        goal=tuple(values["goal"]),
        agent_positions=[system.group_index("position", a) for a in ("agent1", "agent2")],
        spacing_pairs=[(0, 1)],
    )


# The presets are data, nspi_sym/scenarios/presets/two-agents/*.json: their values, notes and the
# result files that back them. recommended: importance sampling, terminal and clearance weights,
# the velocity-based activation test and the task-space PI input, with damped inverses (the exact
# inverse of a nearly singular Λ₁ near a tangential standstill commands hundreds of m/s²).
# realtime: nspi tune's best point for ms per step (benchmarks/results/tuned/two-agents-ms.json).
PRESETS = load_presets("two-agents")

SCENARIO = Scenario(
    name="two-agents",
    description="Paper §V-B: two unicycles, obstacle avoidance (PD) above centroid-to-goal (PD, PI or iLQR) above spacing (PD)",
    parameters=PARAMETERS,
    build_fn=build,
    presets=PRESETS,
    noise_groups=sc.UNICYCLE_NOISE,
)
