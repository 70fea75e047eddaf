"""Scenario parameters of the sampling controllers' options: input smoothing and the MPPI baseline.

* smoothing (``smoothing``, its window, order and β; :func:`~.scenario_blocks.sampling_parameters`,
  :func:`~.scenario_blocks.smoothing_from`): the same for the path-integral level and for MPPI.
* :func:`mppi_parameters` / :func:`simulate_mppi_setup`: plain MPPI on the whole system
  (:mod:`nspi_sym.controllers.mppi`) with the scenario's ``mppi.*`` values: samples, noise
  variance ŝ², temperature λ (or the adaptive temperature's ``mppi_ess_target``), horizon H and
  the cost weights.
"""

from __future__ import annotations

from ..controllers.mppi import mppi_hierarchy, simulate_mppi
from ..errors import ConfigError
from .scenario import ScenarioParam
from .scenario_blocks import MAX_SAMPLES, MAX_STEPS, MAX_WEIGHT, ess_target_from, ess_target_parameter, smoothing_from


def mppi_parameters(
    *,
    samples: int = 1000,
    noise_variance: float = 1.0,
    alpha: float = 1.0,
    horizon: int = 100,
    goal_weight: float,
    terminal_weight: float,
    obstacle_weight: float = 100.0,
    margin: float = 2.0,
    task_weight: float = 1.0,
    ess_target: float = 0.0,
) -> dict[str, ScenarioParam]:
    """The ``mppi.*`` parameters of a scenario (the MPPI baseline, no hierarchy).

    MPPI is parameterised as the path-integral level is: noise variance ŝ² and control cost
    weight α, its temperature λ = α ŝ².
    """
    return {
        "mppi.samples": ScenarioParam(samples, "MPPI: samples M per control step", minimum=1, maximum=MAX_SAMPLES),
        "mppi.noise_variance": ScenarioParam(
            noise_variance, "MPPI: noise variance ŝ² of every plant input", positive=True
        ),
        "mppi.alpha": ScenarioParam(
            alpha, "MPPI: control cost weight α of (α/2)‖ũ‖²; temperature λ = α ŝ²", positive=True, maximum=MAX_WEIGHT
        ),
        "mppi.horizon": ScenarioParam(horizon, "MPPI: receding horizon H", "steps", minimum=1, maximum=MAX_STEPS),
        "mppi.goal_weight": ScenarioParam(
            goal_weight, "MPPI: running cost w_g‖σ_d − σ‖² of the goal task", minimum=0.0, maximum=MAX_WEIGHT
        ),
        "mppi.terminal_weight": ScenarioParam(
            terminal_weight, "MPPI: terminal cost w_T‖σ_d − σ‖² of the goal task", minimum=0.0, maximum=MAX_WEIGHT
        ),
        "mppi.obstacle_weight": ScenarioParam(
            obstacle_weight,
            "MPPI: collision penalty w_o Σ max(0, margin − clearance)²",
            minimum=0.0,
            maximum=MAX_WEIGHT,
        ),
        "mppi.margin": ScenarioParam(
            margin, "MPPI: the collision penalty starts this far from an obstacle surface", "m", minimum=0.0
        ),
        "mppi.task_weight": ScenarioParam(
            task_weight,
            "MPPI: w_t‖σ_d − σ‖² of every other task (spacing, formation)",
            minimum=0.0,
            maximum=MAX_WEIGHT,
        ),
        "mppi.ess_target": ess_target_parameter(ess_target, "MPPI"),
    }


def mppi_options(setup) -> dict:
    """The keyword options of :func:`~nspi_sym.controllers.mppi.simulate_mppi` from the ``mppi.*``
    and smoothing values ``setup`` was built from."""
    values = getattr(setup, "values", None) or {}
    missing = [k for k in ("mppi.samples", "mppi.noise_variance", "mppi.alpha", "mppi.horizon") if k not in values]
    if missing:
        raise ConfigError(f"scenario has no MPPI parameters {missing}; add **mppi_parameters(...) to its PARAMETERS")
    return {
        "samples": values["mppi.samples"],
        "noise_variance": values["mppi.noise_variance"],
        "lam": values["mppi.alpha"] * values["mppi.noise_variance"],
        "horizon": values["mppi.horizon"],
        "goal_weight": values["mppi.goal_weight"],
        "terminal_weight": values["mppi.terminal_weight"],
        "obstacle_weight": values["mppi.obstacle_weight"],
        "margin": values["mppi.margin"],
        "task_weight": values["mppi.task_weight"],
        "smoothing": smoothing_from(values),
        "threads": values.get("sampler.threads") or None,
        "ess_target": ess_target_from(values, "mppi.ess_target"),
        "precision": values.get("sampler.precision", "float64"),
    }


def simulate_mppi_setup(setup, seed: int, plant=None):
    """Closed-loop MPPI on ``setup`` with the ``mppi.*`` and smoothing values it was built from,
    on ``plant`` (None: the design model)."""
    return simulate_mppi(setup, seed=seed, plant=plant, **mppi_options(setup))


def mppi_setup_hierarchy(setup):
    """The one-level hierarchy whose path-integral sampler an MPPI trial of ``setup`` runs."""
    h, _ = mppi_hierarchy(setup, **mppi_options(setup))
    return h
