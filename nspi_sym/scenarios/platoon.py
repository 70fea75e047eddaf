"""A platoon of N unicycles (N a parameter, default 8) steered around an obstacle.

The paper's introduction and conclusion name large multi-robot platoons as the target of the
method; this scenario is the two-agent example grown to N agents:

* Level 1, obstacle avoidance per agent (PD, K_p = 3, K_d = 1): σ₁⁽ⁱ⁾ = ‖p⁽ⁱ⁾ − c‖ → 12 m,
  active within 11 m of the centre while the agent moves toward the obstacle.
* Level 2, the platoon's centroid to the goal: PD (K_p = 0.04, K_d = 0.3), path integral or
  iLQR with L = w‖σ₂ − p_g‖² and φ = w_T‖σ₂ − p_g‖² (:func:`nspi_sym.campaigns.scenario_blocks.goal_costs`).
* Level 3, formation (PD, K_p = 0.5, K_d = 1), for N ≥ 2: every agent keeps its start offset
  from its predecessor, σ₃ = [p⁽ⁱ⁺¹⁾ − p⁽ⁱ⁾]_{i<N} (2(N−1) rows, ``formation="chain"``,
  :func:`nspi_sym.tasks.neighbour_offsets`), which keeps the spacing l between neighbours. Each
  row couples two neighbours, so Λ₃Λ₃ᵀ is block tridiagonal and a control step costs O(N)
  (``benchmarks/bench_pi_scaling.py``). ``formation="reference"`` keeps the offsets from agent 1
  instead, σ₃ = [p⁽ⁱ⁾ − p⁽¹⁾]_{i≥2} (:func:`nspi_sym.tasks.formation_offsets`): every row shares
  agent 1, Λ₃Λ₃ᵀ is dense and its solve costs O(N³).

Start: a zig-zag strip of N agents heading east (+x) at 1 m/s, neighbours l = 3 m apart
(an equilateral strip: agent i at x = −i·l/2, y = ±(√3/4)·l), centred on the line through the
obstacle's centre and the goal. That symmetry is what traps PD: the centroid's PD pushes
straight into the obstacle, the obstacle task pushes back, and the platoon stalls in front of
it (measured: centroid about 30 m from the goal at T = 30 s with the defaults, minimum clearance
1.2–1.5 m; with the obstacle moved away the same PD ends 0.9 m from the goal).

Path integral: M = 2000 samples, ŝ² = 1 (the paper's 0.1 hardly moves the centroid of 8
agents: independent noise on each agent averages out in it), α = 10 (λ = 10), the paper's
shrinking horizon, a terminal weight w_T = 1 ≫ w = 0.04, so the rollouts aim at being at
the goal *at T*, and the task-space input (``task_space=True``: the PI level moves only the
centroid, u₂ = Λ₂⁺Λ₂ v, and leaves the formation to level 3). Measured (``nspi compare platoon
--controllers pd,pi --trials 20``, summary in ``results/platoon``): PI 20/20, final error
1.17 ± 0.21 m, first within 5 m at 19.1 s (median), minimum clearance 2.13 m, 42 ms per
control step (p95 82 ms), about 13 s per trial; PD 0/20, stuck 30.5 m away.

Without the task-space input (``--set pi.task_space=False``, the paper's ũ, which also pushes
the agents relative to each other) the same 20 trials gave 6/20: all went around, but late
(within 5 m at 27.9 s of 30 s, median, in 11 of them) and several coasted on past the goal.
Importance sampling made it worse, with or without the task-space input (6 trials: 0/6,
final errors 23–37 m, three collisions). Earlier measurements, with the formation kept
from agent 1 (whose desired offsets were then 1.3 m off in y for every second agent): 2/4,
about 2 s per step; receding horizons of 50 or 100 steps got around but coasted through the
goal and ended 8–34 m away.

Two choices differ from the paper's two-agent numbers, both measured necessary for N = 8:

* "moving toward the obstacle" is tested with the agent's velocity ṗ = s (cos θ, sin θ)
  (``approach="velocity"``, :func:`nspi_sym.tasks.obstacle_distance`'s default) rather than its
  heading. They agree while s > 0, but in a platoon agents back up (s < 0) and the heading test
  then leaves a reversing agent unprotected: with ``approach="heading"`` agents drive backwards
  into the obstacle (clearance −7.8 m in the PD run).
* the pseudo-inverses are damped (``damping = 0.1``): with 16 inputs and 14 formation rows
  the exact inverse of a nearly singular Λ gave inputs of 10³ and, through the Euler step,
  collisions (clearance −1.5 m at K_d = 0); damped, the largest input is about 35.

Compiling this hierarchy takes a few seconds per new N (cached afterwards).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.campaigns import scenario_blocks as sc
from nspi_sym.campaigns.presets import load_presets
from nspi_sym.campaigns.sampling_options import mppi_parameters
from nspi_sym.campaigns.scenario import Scenario, ScenarioParam, Setup
from nspi_sym.errors import ConfigError
from nspi_sym.simulate import ResourceUsageWarning

# Building the hierarchy symbolically took 0.32 s for 8 agents, 2.7 s for 32 and 159 s for 128
# (PD, this machine, 2026-12): about 159 s · (N/128)³.
MAX_AGENTS = 2_000  # ≈ 8 days of symbolic build
WARN_AGENTS = 100  # above this, build() warns with its time estimate

PARAMETERS = {
    "agents": ScenarioParam(
        8, "number of unicycles N (>= 2); the symbolic build takes ≈ 159 s·(N/128)³", minimum=1, maximum=MAX_AGENTS
    ),
    "spacing": ScenarioParam(
        3.0, "distance l between neighbours in the start formation (kept by level 3)", "m", positive=True
    ),
    "start_front": ScenarioParam([0.0, 0.0], "position of agent 1 (the front of the strip); the others trail it", "m"),
    "start_speed": ScenarioParam(1.0, "initial speed s of every agent (heading east, θ = 0)", "m/s"),
    "goal": ScenarioParam([40.0, 0.0], "goal of the centroid p_g", "m"),
    **sc.obstacle_parameters(threshold=11.0, approach="velocity", kd=1.0),
    "sharpness": ScenarioParam(5.0, "smooth activation: sigmoid sharpness", "1/m", positive=True),
    "goal_kp": ScenarioParam(0.04, "centroid task K_p (PD)", "1/s²", minimum=0.0),
    "goal_kd": ScenarioParam(0.3, "centroid task K_d (PD)", "1/s", minimum=0.0),
    "formation": ScenarioParam(
        "chain",
        "level 3 keeps each agent's start offset from its predecessor (chain, "
        "O(N) per step) or from agent 1 (reference, O(N³))",
        choices=("chain", "reference"),
    ),
    "formation_kp": ScenarioParam(0.5, "formation task K_p", "1/s²", minimum=0.0),
    "formation_kd": ScenarioParam(1.0, "formation task K_d", "1/s", minimum=0.0),
    **sc.hierarchy_parameters(damping=0.1, fd_kick=False),
    **sc.cost_parameters(0.04, "σ₂ − p_g", terminal=1.0),
    "T": ScenarioParam(30.0, "duration", "s", positive=True),
    "dt": ScenarioParam(0.1, "time step Δt (explicit Euler)", "s", positive=True),
    "tolerance": ScenarioParam(5.0, "success: centroid distance to goal at T within this", "m", positive=True),
    **sc.sampling_parameters(samples=2000, noise_variance=1.0, horizon=0, task_space=True),
    **mppi_parameters(samples=2000, goal_weight=0.04, terminal_weight=1.0, horizon=50),
}


def start_offsets(n: int, spacing: float) -> list[tuple[float, float]]:
    """Positions of the N agents relative to the front point ``start_front`` (agent 1 sits at
    (0, −√3/4·l) from it): an equilateral zig-zag strip trailing it."""
    half_gap = spacing * math.sqrt(3) / 4
    return [(-spacing / 2 * i, -half_gap if i % 2 == 0 else half_gap) for i in range(n)]


def build(values: dict, controller: str) -> Setup:
    n = values["agents"]
    if n < 1:
        raise ConfigError(f"platoon: agents={n} must be >= 1")
    if n > WARN_AGENTS:
        warnings.warn(
            f"platoon: building the hierarchy of {n} agents symbolically takes about "
            f"{159 * (n / 128) ** 3 / 60:.3g} min (≈ N³ growth) before any step is simulated",
            ResourceUsageWarning,
            stacklevel=2,
        )
    if values["spacing"] <= 0:
        raise ConfigError(f"platoon: spacing={values['spacing']} must be > 0 (m)")
    names = [f"agent{i + 1}" for i in range(n)]
    system = ns.compose([ns.models.unicycle() for _ in range(n)], names=names, name=f"platoon{n}")
    obstacle = sc.obstacle_task(system, values)
    centroid = tasks.centroid(system, target=values["goal"])
    offsets = start_offsets(n, values["spacing"])
    error = centroid.h - centroid.params["centroid.goal"].symbol
    pd = sc.pd_controller(values, values["goal_kp"], values["goal_kd"])
    centroid_ctrl = sc.goal_controller(controller, values, pd, error, obstacle)
    levels = [
        (obstacle, sc.pd_controller(values, values["obstacle_kp"], values["obstacle_kd"])),
        (centroid, centroid_ctrl),
    ]
    if n >= 2:
        if values["formation"] == "chain":
            steps = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(offsets[:-1], offsets[1:])]
            formation = tasks.neighbour_offsets(system, steps)
        else:
            x1, y1 = offsets[0]
            formation = tasks.formation_offsets(system, [(x - x1, y - y1) for x, y in offsets[1:]], reference=names[0])
        levels.append((formation, sc.pd_controller(values, values["formation_kp"], values["formation_kd"])))
    hierarchy = ns.Hierarchy(
        system, levels, projector=values["projector"], damping=values["damping"], name=f"platoon{n}"
    )
    fx, fy = values["start_front"]
    x0 = np.concatenate([[fx + ox, fy + oy, values["start_speed"], 0.0] for ox, oy in offsets])
    return Setup(
        hierarchy=hierarchy,
        x0=x0,
        T=values["T"],
        dt=values["dt"],
        tolerance=values["tolerance"],
        goal_level="centroid",
        obstacles=[(tuple(values["obstacle_centre"]), values["obstacle_radius"])],
        goal=tuple(values["goal"]),
        agent_positions=[system.group_index("position", a) for a in names],
        spacing_pairs=[(i, i + 1) for i in range(n - 1)],
    )


# The presets are data, nspi_sym/scenarios/presets/platoon/*.json: their values, notes and the
# result files that back them. The scenario defaults are already the tested configuration
# (task-space PI input, damping 0.1, velocity-based activation test); realtime is nspi tune's best
# point for ms per step (benchmarks/results/tuned/platoon-ms.json): a receding horizon and the
# weights' ESS held at a fraction of M (adaptive temperature) rather than λ = αŝ².
PRESETS = load_presets("platoon")

SCENARIO = Scenario(
    name="platoon",
    description="N unicycles (default 8): per-agent obstacle avoidance (PD) above centroid-to-goal (PD, PI or iLQR) "
    "above formation keeping (PD)",
    parameters=PARAMETERS,
    build_fn=build,
    presets=PRESETS,
    noise_groups=sc.UNICYCLE_NOISE,
)
