"""The building blocks scenarios share: their common parameter sets and the levels built from them.

Parameter sets (:func:`obstacle_parameters`, :func:`hierarchy_parameters`,
:func:`cost_parameters`, :func:`sampling_parameters`, :func:`ess_target_parameter`) and the
state groups that take measurement noise; from a scenario's values, the obstacle task
(:func:`obstacle_task`), PD levels (:func:`pd_controller`), the goal level's costs
(:func:`goal_costs`) and its controller for a level kind (:func:`level_controller`,
:func:`goal_controller`).
"""

from __future__ import annotations

import casadi as ca

from .. import tasks
from ..codegen.lanes import PRECISIONS
from ..controllers.ilqr import ILQR
from ..controllers.path_integral import PathIntegral, Sampler
from ..controllers.pd import PD
from ..controllers.smoothing import Smoothing
from ..errors import ConfigError
from ..params import parameter
from .scenario import LEVEL_KINDS, ScenarioParam

MAX_WEIGHT = 1e12  # cost weights above this overflow the rollouts' costs (‖e‖² ~ 1e3, summed over 1e5 steps)
MAX_SAMPLES = 10**9  # 10⁹ rollouts need ≥ 12 GB for their costs and first-step noise alone
MAX_STEPS = 10**7  # rollout horizons, in steps

UNICYCLE_NOISE = {"position": "m", "speed": "m/s", "heading": "rad"}  # noise groups of unicycle agents
JOINT_NOISE = {"joints": "rad", "joint_rates": "rad/s"}  # noise groups of a robot arm (q, v)


def level_controller(kind: str, pd: PD, values: dict, running_cost: ca.SX, terminal_cost: ca.SX | None, cost_params=()):
    """The controller of a scenario's optimised level for ``kind``.

    ``pd`` is its PD controller; the path-integral and iLQR controllers minimise the scenario's
    running cost L(x) and terminal cost φ(x) with the scenario's sampling/solver values
    (``pi.*``, ``ilqr.*``, ``sampler.*``, ``smoothing.*`` and the control cost weight ``cost.alpha``).
    """
    if kind == "pd":
        return pd
    if kind == "pi":
        return PathIntegral(
            samples=values["pi.samples"],
            noise_variance=values["pi.noise_variance"],
            alpha=values["cost.alpha"],
            running_cost=running_cost,
            terminal_cost=terminal_cost,
            horizon=None if values["pi.horizon"] == 0 else values["pi.horizon"],
            importance_sampling=values["pi.importance_sampling"],
            task_space=values.get("pi.task_space", False),
            smoothing=smoothing_from(values),
            cost_timing=values.get("pi.cost_timing", "start"),
            params=cost_params,
            ess_target=ess_target_from(values, "pi.ess_target"),
            sampler=Sampler(
                threads=values.get("sampler.threads") or None, precision=values.get("sampler.precision", "float64")
            ),
        )
    if kind == "ilqr":
        return ILQR(
            horizon=values["ilqr.horizon"],
            alpha=values["cost.alpha"],
            running_cost=running_cost,
            terminal_cost=terminal_cost,
            max_iterations=values["ilqr.max_iterations"],
            params=cost_params,
            initial_noise=values.get("ilqr.initial_noise", 0.0),
        )
    raise ConfigError(f"controller {kind!r} is not one of {list(LEVEL_KINDS)}")


def pd_controller(values: dict, kp, kd) -> PD:
    """A PD level with the scenario's ``derivative`` and (reference code) ``fd_kick`` values."""
    start = "zero" if values.get("fd_kick") else "current"
    if start == "zero" and values["derivative"] != "finite_difference":
        raise ConfigError("fd_kick=True needs derivative='finite_difference' (the kick is the first finite difference)")
    return PD(kp, kd, values["derivative"], start)


def goal_costs(error: ca.SX, obstacle, values: dict):
    """Running and terminal costs of a goal level and their parameters.

    L = w ‖e‖² + w_c Σ_i max(0, d_on − d_i)², φ = w_T ‖e‖², with w = ``cost.weight``,
    w_T = ``cost.terminal_weight`` (the paper's φ = L(x_T) when w_T = w and w_c = 0) and
    w_c = ``cost.clearance_weight`` penalising rollouts that enter the obstacle task's activation
    zone (d_i < d_on, the obstacle task's threshold). Returns (L, φ, [parameters]).
    """

    w = parameter("cost.weight", values["cost.weight"])
    w_T = parameter("cost.terminal_weight", values["cost.terminal_weight"])
    w_c = parameter("cost.clearance_weight", values["cost.clearance_weight"])
    d_on = obstacle.params[f"{obstacle.name}.threshold"].symbol
    intrusion = ca.fmax(0, d_on - obstacle.h)
    running = w.symbol * ca.sumsqr(error) + w_c.symbol * ca.sumsqr(intrusion)
    terminal = w_T.symbol * ca.sumsqr(error)
    return running, terminal, [w, w_T, w_c]


def goal_controller(kind: str, values: dict, pd: PD, error: ca.SX, obstacle):
    """The goal level's controller for ``kind`` (:func:`level_controller`) minimising the costs of
    :func:`goal_costs` on the goal error ``error``."""
    running, terminal, cost_params = goal_costs(error, obstacle, values)
    return level_controller(kind, pd, values, running_cost=running, terminal_cost=terminal, cost_params=cost_params)


def obstacle_task(system, values: dict):
    """The obstacle-distance task of :func:`obstacle_parameters`' values (``sharpness`` where the
    scenario has it)."""
    extra = {"sharpness": values["sharpness"]} if "sharpness" in values else {}
    return tasks.obstacle_distance(
        system,
        centre=values["obstacle_centre"],
        radius=values["obstacle_radius"],
        safe_distance=values["safe_distance"],
        threshold=values["threshold"],
        activation=values["activation"],
        approach=values["approach"],
        **extra,
    )


def obstacle_parameters(
    centre=(20.0, 0.0),
    radius: float = 8.0,
    safe_distance: float = 12.0,
    threshold: float = 10.0,
    approach: str = "heading",
    kp: float = 3.0,
    kd: float = 0.0,
) -> dict[str, ScenarioParam]:
    """The obstacle task's parameters (defaults: the paper's scenarios)."""
    return {
        "obstacle_centre": ScenarioParam(list(centre), "obstacle centre c", "m"),
        "obstacle_radius": ScenarioParam(radius, "obstacle radius r", "m", positive=True),
        "safe_distance": ScenarioParam(safe_distance, "desired distance σ₁,d from the centre", "m", positive=True),
        "threshold": ScenarioParam(
            threshold, "obstacle task active within this distance (and moving toward it)", "m", positive=True
        ),
        "activation": ScenarioParam("hard", "obstacle task activation", choices=("hard", "smooth")),
        "approach": ScenarioParam(
            approach,
            "'moving toward the obstacle' tested on the heading (reference code) or the velocity (safe when reversing)",
            choices=("heading", "velocity"),
        ),
        **gain_parameters("obstacle", kp, kd, "obstacle task"),
    }


def gain_parameters(level: str, kp: float, kd: float, task: str) -> dict[str, ScenarioParam]:
    """``<level>_kp`` and ``<level>_kd``: the PD gains K_p (1/s²) and K_d (1/s) of ``task``'s level."""
    return {
        f"{level}_kp": ScenarioParam(kp, f"{task} K_p", "1/s²", minimum=0.0),
        f"{level}_kd": ScenarioParam(kd, f"{task} K_d", "1/s", minimum=0.0),
    }


def hierarchy_parameters(damping: float = 0.0, fd_kick: bool = True) -> dict[str, ScenarioParam]:
    """How the hierarchy is built: PD error rate, pseudo-inverse damping, projector; ``fd_kick``:
    also the reference code's first-step finite-difference kick (the paper's scenarios)."""
    kick = {
        "fd_kick": ScenarioParam(
            False,
            "finite-difference rate starts from a previous error of 0, a first-step kick K_d·e₀/Δt "
            "(the authors' reference code; needs derivative=finite_difference)",
        )
    }
    return {
        "derivative": ScenarioParam("analytic", "PD error rate", choices=("analytic", "finite_difference")),
        **(kick if fd_kick else {}),
        "damping": ScenarioParam(
            damping, "pseudo-inverse damping μ (0 = exact rank-revealing, the paper's)", minimum=0.0, maximum=1e6
        ),
        "projector": ScenarioParam("successive", "null-space projector", choices=("successive", "augmented")),
    }


def cost_parameters(
    weight: float, error: str = "e", terminal: float | None = None, zone: str = "the obstacle zone"
) -> dict[str, ScenarioParam]:
    """The goal level's cost weights used by :func:`goal_costs`: w, w_T (default w, the paper's
    φ = L(x_T)) and the clearance weight w_c of rollouts entering ``zone``."""
    paper = " (w_T = cost.weight: the paper's φ = L(x_T))" if terminal is None else ""
    return {
        "cost.weight": ScenarioParam(
            weight, f"running cost L = w‖{error}‖²", "1/(m² s)", minimum=0.0, maximum=MAX_WEIGHT
        ),
        "cost.terminal_weight": ScenarioParam(
            weight if terminal is None else terminal,
            f"terminal cost φ = w_T‖{error}‖²{paper}",
            "1/m²",
            minimum=0.0,
            maximum=MAX_WEIGHT,
        ),
        "cost.clearance_weight": ScenarioParam(
            0.0,
            f"running cost + w_c Σ max(0, threshold − d_i)²: rollouts entering {zone}",
            "1/(m² s)",
            minimum=0.0,
            maximum=MAX_WEIGHT,
        ),
    }


def sampling_parameters(
    samples: int = 10_000, noise_variance: float = 0.1, alpha: float = 10.0, horizon: int = 0, task_space: bool = False
) -> dict[str, ScenarioParam]:
    """The parameters every scenario with a path-integral / iLQR level shares."""
    return {
        "pi.samples": ScenarioParam(
            samples, "path integral: Monte Carlo samples M per control step", minimum=1, maximum=MAX_SAMPLES
        ),
        "pi.noise_variance": ScenarioParam(
            noise_variance, "path integral: noise variance ŝ² (ŝ = diffusion coefficient)", positive=True, maximum=1e6
        ),
        "cost.alpha": ScenarioParam(
            alpha,
            "PI and iLQR: control cost weight α of (α/2)‖ũ‖²; PI's temperature λ = α ŝ²",
            positive=True,
            maximum=MAX_WEIGHT,
        ),
        "pi.horizon": ScenarioParam(
            horizon,
            "path integral: rollout steps H; 0 or None = shrinking horizon to T (the paper's)",
            "steps",
            minimum=0,
            maximum=MAX_STEPS,
            none=True,
        ),
        "pi.importance_sampling": ScenarioParam(False, "path integral: sample around the warm-started nominal input"),
        "pi.ess_target": ess_target_parameter(0.0, "path integral"),
        "pi.cost_timing": ScenarioParam(
            "start",
            "path integral: which states the running cost charges, 'start' L(x_t) for t < H (as iLQR and MPPI) or "
            "'end' L(x_{t+1}) (the paper's Σ_{i=1}^τ L(x_i))",
            choices=("start", "end"),
        ),
        "pi.task_space": ScenarioParam(
            task_space,
            "path integral: act only in the row space of the level's task "
            "(u_k = Λ⁺Λ v), leaving the rest to the levels below",
        ),
        "sampler.threads": ScenarioParam(
            0, "path integral: sampler threads (0 or None = all cores)", minimum=0, maximum=4096, none=True
        ),
        "sampler.precision": ScenarioParam(
            "float64",
            "PI and MPPI: arithmetic of the compiled rollouts; 'float32' costs about half, its numbers differ "
            "from float64's by rounding",
            choices=PRECISIONS,
        ),
        "ilqr.horizon": ScenarioParam(100, "iLQR: receding horizon H", "steps", minimum=1, maximum=MAX_STEPS),
        "ilqr.max_iterations": ScenarioParam(20, "iLQR: iterations per control step", minimum=1, maximum=100_000),
        "ilqr.initial_noise": ScenarioParam(
            0.0, "iLQR: std of the noise in the first initial guess (0 = zeros)", minimum=0.0, maximum=1e6
        ),
        "smoothing": ScenarioParam(
            "none",
            "PI and MPPI: smooth the sampled level input before projection (Savitzky–Golay or first-order low-pass)",
            choices=("none", "savgol", "lowpass"),
        ),
        "smoothing.window": ScenarioParam(
            9, "Savitzky–Golay window (odd, >= 3)", "steps", minimum=3, maximum=MAX_STEPS
        ),
        "smoothing.order": ScenarioParam(2, "Savitzky–Golay polynomial order (< window)", minimum=0),
        "smoothing.beta": ScenarioParam(0.8, "low-pass y_t = β y_{t−1} + (1 − β) s_t, β in [0, 1)", minimum=0.0),
    }


def ess_target_parameter(default: float, who: str) -> ScenarioParam:
    """A sampler's adaptive temperature: the ESS held, as a fraction of M (0 = off, λ fixed)."""
    return ScenarioParam(
        default,
        f"{who}: adaptive temperature, λ_t chosen each step so that the weights' effective sample size is "
        f"this fraction of M, in (0, 1]; 0 or None = off (λ fixed; a departure from λ = αŝ² when on)",
        minimum=0.0,
        maximum=1.0,
        none=True,
    )


def ess_target_from(values: dict, name: str) -> float | None:
    """The ``ess_target`` of a sampler from the scenario value ``name`` (0 or absent: None, off)."""
    return values.get(name) or None


def smoothing_from(values: dict) -> Smoothing | None:
    """The :class:`~nspi_sym.controllers.smoothing.Smoothing` the values ask for (None: "none")."""
    kind = values.get("smoothing", "none")
    if kind == "none":
        return None
    return Smoothing(kind, values["smoothing.window"], values["smoothing.order"], values["smoothing.beta"])
