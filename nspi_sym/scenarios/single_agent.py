"""The paper's single-agent example: a unicycle, an obstacle in the way, a goal behind it.

Level 1: distance to the obstacle, PD (K_p = 3, K_d = 0), active within 10 m while heading
toward it, desired distance 12 m. Level 2: position to the goal, PD (K_p = 0.04, K_d = 0.05)
or path integral (ŝ² = 0.1, α = 10, L = 0.07‖p − p_g‖², φ = L, M = 10⁴, shrinking horizon).
T = 10 s, Δt = 0.01 s, explicit Euler. Numbers from the paper's simulation section (Patil et al., arXiv:2503.22574).
"""

from __future__ import annotations

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.campaigns import scenario_blocks as sc
from nspi_sym.campaigns.presets import load_presets
from nspi_sym.campaigns.sampling_options import mppi_parameters
from nspi_sym.campaigns.scenario import Scenario, ScenarioParam, Setup

PARAMETERS = {
    "start": ScenarioParam([0.0, 0.0, 1.0, 0.0], "initial state [p_x, p_y, s, θ]", "m, m, m/s, rad"),
    "goal": ScenarioParam([40.0, 0.0], "goal position p_g", "m"),
    **sc.obstacle_parameters(),
    **sc.hierarchy_parameters(),
    **sc.cost_parameters(0.07, "p − p_g"),
    "goal_kp": ScenarioParam(0.04, "goal task K_p (PD)", "1/s²", minimum=0.0),
    "goal_kd": ScenarioParam(0.05, "goal task K_d (PD)", "1/s", minimum=0.0),
    "T": ScenarioParam(10.0, "duration", "s", positive=True),
    "dt": ScenarioParam(0.01, "time step Δt (explicit Euler)", "s", positive=True),
    "tolerance": ScenarioParam(5.0, "success: distance to goal at T within this", "m", positive=True),
    **sc.sampling_parameters(),
    **mppi_parameters(goal_weight=0.07, terminal_weight=1.0, horizon=300),
}


def build(values: dict, controller: str) -> Setup:
    system = ns.models.unicycle()
    obstacle = sc.obstacle_task(system, values)
    goal = tasks.position(system, target=values["goal"])
    error = system.select("position") - goal.params["goal.goal"].symbol
    pd = sc.pd_controller(values, values["goal_kp"], values["goal_kd"])
    hierarchy = ns.Hierarchy(
        system,
        [
            (obstacle, sc.pd_controller(values, values["obstacle_kp"], values["obstacle_kd"])),
            (goal, sc.goal_controller(controller, values, pd, error, obstacle)),
        ],
        projector=values["projector"],
        damping=values["damping"],
        name="single_agent",
    )
    return Setup.of(
        hierarchy,
        values,
        "goal",
        obstacles=[(tuple(values["obstacle_centre"]), values["obstacle_radius"])],
        goal=tuple(values["goal"]),
        agent_positions=[system.group_index("position")],
    )


# The presets are data, nspi_sym/scenarios/presets/single-agent/*.json: their values, notes and the
# result files that back them. recommended: the project's options for the path-integral level with
# damped inverses (near a standstill with a tangential heading Λ₁ = [n·h, s (n × h)] is nearly
# singular and the exact inverse can command 10⁹ m/s²; damped, ‖Λ⁺‖ ≤ 1/(2μ)). realtime: nspi
# tune's best point for ms per step at full success (benchmarks/results/tuned/single-agent-ms.json),
# the weights' ESS held at a fraction of M (adaptive temperature) rather than λ = αŝ².
PRESETS = load_presets("single-agent")

SCENARIO = Scenario(
    name="single-agent",
    description="Paper §V-A: one unicycle, obstacle avoidance (PD) above move-to-goal (PD, PI or iLQR)",
    parameters=PARAMETERS,
    build_fn=build,
    presets=PRESETS,
    noise_groups=sc.UNICYCLE_NOISE,
)
