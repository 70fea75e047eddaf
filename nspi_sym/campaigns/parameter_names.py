"""Scenario parameter names: one scheme, and the deprecated spellings they replace.

A parameter that belongs to a component carries its name as a prefix: ``pi.`` (the
path-integral level), ``ilqr.``, ``mppi.`` (the whole-problem baseline), ``sampler.`` (how PI and
MPPI rollouts execute: threads, precision), ``smoothing.``, ``cost.`` (the optimal control
problem the optimised level solves: its weights and the control cost weight α), ``plant.``; the
scenario's own values (goal, obstacle, gains, T, Δt) are bare. PI and MPPI share one
temperature parameterisation: noise variance ŝ² and control cost weight α, with λ = α ŝ².

Every old name is accepted for one release with a :class:`FutureWarning` naming the new one
(:func:`canonical`); the one old value that needs converting is ``mppi_lambda`` (λ), read as
``mppi.alpha`` = λ / ŝ². Campaign keys are hashed over the old names (:func:`legacy`), so a
campaign stored before the rename keeps its key and resumes.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping

from ..errors import ConfigError

RENAMED = {
    "samples": "pi.samples",
    "noise_variance": "pi.noise_variance",
    "horizon": "pi.horizon",
    "importance_sampling": "pi.importance_sampling",
    "ess_target": "pi.ess_target",
    "cost_timing": "pi.cost_timing",
    "task_space": "pi.task_space",
    "alpha": "cost.alpha",
    "cost_weight": "cost.weight",
    "terminal_weight": "cost.terminal_weight",
    "clearance_weight": "cost.clearance_weight",
    "velocity_weight": "cost.velocity_weight",
    "terminal_velocity_weight": "cost.terminal_velocity_weight",
    "threads": "sampler.threads",
    "precision": "sampler.precision",
    "smoothing_window": "smoothing.window",
    "smoothing_order": "smoothing.order",
    "smoothing_beta": "smoothing.beta",
    "ilqr_horizon": "ilqr.horizon",
    "ilqr_max_iterations": "ilqr.max_iterations",
    "ilqr_initial_noise": "ilqr.initial_noise",
    "mppi_samples": "mppi.samples",
    "mppi_noise_variance": "mppi.noise_variance",
    "mppi_horizon": "mppi.horizon",
    "mppi_goal_weight": "mppi.goal_weight",
    "mppi_terminal_weight": "mppi.terminal_weight",
    "mppi_obstacle_weight": "mppi.obstacle_weight",
    "mppi_margin": "mppi.margin",
    "mppi_task_weight": "mppi.task_weight",
    "mppi_ess_target": "mppi.ess_target",
}
# old name -> (new name, the noise variance it is divided by): MPPI's temperature λ becomes α = λ/ŝ²
CONVERTED = {"mppi_lambda": ("mppi.alpha", "mppi.noise_variance")}
OLD_NAMES = {new: old for old, new in RENAMED.items()}


def canonical(
    values: Mapping[str, object] | None,
    defaults: Mapping[str, object] | None = None,
    *,
    warn: bool = True,
    what: str = "parameter",
) -> dict:
    """``values`` with every deprecated name replaced by its current one.

    ``defaults`` supplies the noise variance ŝ² that converts ``mppi_lambda`` when ``values``
    does not give it (None: ``mppi_lambda`` is left for a later call that knows the defaults). ``warn``: a :class:`FutureWarning` per old name (off for stored campaign
    records, which are read, not written by the user). A name given in both spellings is a
    :class:`ConfigError`.
    """
    values = dict(values or {})
    old = [k for k in values if k in RENAMED or k in CONVERTED]
    if not old:
        return values
    out = {k: v for k, v in values.items() if k not in RENAMED and k not in CONVERTED}
    for name in sorted(old, key=lambda n: n in CONVERTED):  # renames first: a conversion reads their values
        new = RENAMED[name] if name in RENAMED else CONVERTED[name][0]
        if new in values:
            raise ConfigError(f"{what} {name!r} and {new!r} name the same parameter; give only {new!r}")
        if warn:
            warnings.warn(
                f"{what} {name!r} is deprecated; it is now {new!r}"
                + (" = λ/ŝ² (λ = α ŝ², as the path-integral level)" if name in CONVERTED else ""),
                FutureWarning,
                stacklevel=3,
            )
        if name in RENAMED:
            out[new] = values[name]
            continue
        variance_name = CONVERTED[name][1]
        if variance_name not in out and defaults is None:
            out[name] = values[name]  # converted later, where the scenario's ŝ² is known
            continue
        variance = out.get(variance_name, (defaults or {}).get(variance_name))
        lam = values[name]
        if not isinstance(variance, (int, float)) or not isinstance(lam, (int, float)) or variance <= 0:
            raise ConfigError(
                f"{what} {name}={lam!r} (deprecated) needs a positive {variance_name!r} to become {new!r} = λ/ŝ²; "
                f"give {new!r} instead"
            )
        out[new] = lam / variance
    return out


def legacy(values: Mapping[str, object]) -> dict:
    """``values`` under the names they had before the rename (``mppi.alpha`` as ``mppi_lambda``
    = α ŝ²): what a campaign's key is hashed over, so stored campaigns keep their keys."""
    out = {OLD_NAMES.get(k, k): v for k, v in values.items() if k != "mppi.alpha"}
    if "mppi.alpha" in values:
        out["mppi_lambda"] = values["mppi.alpha"] * values["mppi.noise_variance"]
    return out


def with_old_names(values: Mapping[str, object]) -> dict:
    """``values`` and, for one release, each renamed one again under its old name (``mppi_lambda``
    as α ŝ²): what summary.json's ``parameters`` hold, so scripts reading the old names still work."""
    return {**values, **{k: v for k, v in legacy(values).items() if k not in values}}
