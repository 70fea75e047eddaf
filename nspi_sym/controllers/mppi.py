"""Plain MPPI on the whole system: the tasks as cost terms, no hierarchy, no projection.

The baseline a robotics user reaches for first (pytorch_mppi, Nav2's MPPI controller,
MPPI-Generic): sample M input sequences of the plant ẋ = f(x) + G(x)u around a nominal
sequence ū, weight them by their costs and move the nominal toward the good ones. From a
scenario :class:`~nspi_sym.campaigns.scenario.Setup`, with named weights:

* the goal task (``setup.goal_level``):   w_g ‖σ_d − σ‖² in L and w_T ‖σ_d − σ‖² in φ;
* every task with a clearance (obstacle avoidance, the set σ ≥ d): a collision penalty with a
  margin m, w_o Σ_i max(0, m − c_i)², c_i the signed distance to obstacle surface i (m);
* every other set-based task (an activation a, no clearance: joint limits, σ ≥ σ_d): the same
  weight on its margin, w_o ‖a ⊙ (σ_d − σ)‖², charged only where the hierarchy would act on it
  (within the margin of a limit, approaching it);
* every other task (spacing, formation, joint centering, posture): w_t ‖σ_d − σ‖².

    S_j = Σ_{t<H} [L(x_t) + λ ū_tᵀΣ⁻¹(ŝ ε_{j,t}/√Δt) + (λ/2) ū_tᵀΣ⁻¹ū_t] Δt + φ(x_H),  Σ = ŝ²I,
    ū_t ← ū_t + (ŝ/√Δt) Σ_j w_j ε_{j,t},  w_j ∝ exp(−(S_j − min S)/λ),

with x_{t+1} = x_t + Δt (f + G clip(ū_t + ŝ ε_{j,t}/√Δt)) (the plant's clipping when
``input_limits`` are given). This is the path-integral estimator with importance sampling
(Williams et al.'s MPPI update; α = λ/ŝ²), so it runs on the same compiled sampler: a
one-level :class:`~nspi_sym.Hierarchy` whose only level is the goal task with a
:class:`~nspi_sym.controllers.path_integral.PathIntegral` controller has N = I and u = v, and
its rollouts are rollouts of the plain plant. Receding horizon H, the nominal warm-started
by shifting one step.

Adaptive temperature (``ess_target=q`` in (0, 1], default None = off): the weights use, at
each step, the λ_t at which their effective sample size is q·M
(:func:`~nspi_sym.controllers.pi_sampler.temperature_for_ess`), w_j ∝ exp(−(S_j − min S)/λ_t);
the control-cost terms of S_j keep the configured λ (α = λ/ŝ²), so λ_t only tempers the
softmax (see :mod:`~nspi_sym.controllers.path_integral`). :func:`simulate_mppi` runs it in closed loop and returns a
:class:`~nspi_sym.SimulationResult` whose errors, activations and clearances are the
scenario hierarchy's diagnostics, so campaigns compare it with every other controller.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .. import checks
from ..errors import ConfigError
from ..hierarchy import Hierarchy
from ..params import parameter
from ..simulate import SimulationResult, simulate
from .path_integral import PathIntegral, Sampler

WEIGHTS = ("goal_weight", "terminal_weight", "obstacle_weight", "margin", "task_weight")


def mppi_costs(
    setup,
    *,
    goal_weight: float,
    terminal_weight: float,
    obstacle_weight: float,
    margin: float,
    task_weight: float,
):
    """(L(x), φ(x), parameters) of the MPPI cost of ``setup`` (see the module docstring).

    The weights are parameters ``mppi.goal_weight``, ... (their defaults the values given),
    so a sweep changes them without recompiling.
    """
    h = setup.hierarchy
    goal = h.level(setup.goal_level)
    given = {
        "goal_weight": goal_weight,
        "terminal_weight": terminal_weight,
        "obstacle_weight": obstacle_weight,
        "margin": margin,
        "task_weight": task_weight,
    }
    weights = {k: parameter(f"mppi.{k}", checks.non_negative(v, k, owner="MPPI: ")) for k, v in given.items()}
    w = {k: par.symbol for k, par in weights.items()}
    L = w["goal_weight"] * ca.sumsqr(goal.error)
    phi = w["terminal_weight"] * ca.sumsqr(goal.error)
    for e in h.levels:
        if e is goal:
            continue
        if e.task.clearance is not None:
            L = L + w["obstacle_weight"] * ca.sumsqr(ca.fmax(0, w["margin"] - e.task.clearance))
        elif e.task.activation is not None:
            L = L + w["obstacle_weight"] * ca.sumsqr(e.activation * e.error)
        else:
            L = L + w["task_weight"] * ca.sumsqr(e.error)
    used = {s.element_hash() for s in ca.symvar(ca.vertcat(L, phi))}
    task_params = [par for par in h.params if any(par.symbol[i].element_hash() in used for i in range(par.size))]
    return L, phi, [*task_params, *weights.values()]


def mppi_hierarchy(
    setup,
    *,
    samples: int,
    noise_variance: float,
    lam: float,
    horizon: int,
    threads: int | None = None,
    smoothing=None,
    keep_noise: bool = False,
    ess_target: float | None = None,
    precision: str = "float64",
    **weights,
) -> tuple[Hierarchy, PathIntegral]:
    """The one-level hierarchy on ``setup``'s plant whose rollouts MPPI samples, and its controller.

    ``weights``: the five of :data:`WEIGHTS` (see :func:`mppi_costs`). ``smoothing``: a
    :class:`~nspi_sym.controllers.smoothing.Smoothing` of the applied sequence, or None.
    ``ess_target``: None (λ fixed) or the adaptive temperature's ESS as a fraction of M in (0, 1].
    ``precision``: the rollouts' arithmetic, "float64" or "float32" (see
    :class:`~nspi_sym.controllers.path_integral.PathIntegral`).
    """
    missing = sorted(set(WEIGHTS) - set(weights))
    unknown = sorted(set(weights) - set(WEIGHTS))
    if missing or unknown:
        raise ConfigError(f"MPPI weights: missing {missing}, unknown {unknown}; give exactly {list(WEIGHTS)}")
    checks.integer(horizon, "horizon", owner="MPPI: ", hint=" (steps; MPPI's horizon is receding)")
    checks.positive(noise_variance, "noise_variance", owner="MPPI: ")
    checks.positive(lam, "lam", owner="MPPI: ")
    L, phi, params = mppi_costs(setup, **weights)
    goal = setup.hierarchy.level(setup.goal_level)
    controller = PathIntegral(
        samples=samples,
        noise_variance=noise_variance,
        lam=lam,
        running_cost=L,
        terminal_cost=phi,
        horizon=int(horizon),
        importance_sampling=True,
        params=params,
        smoothing=smoothing,
        ess_target=ess_target,
        sampler=Sampler(threads=threads, keep_noise=keep_noise, precision=precision),
    )
    h = Hierarchy(setup.hierarchy.system, [(goal.task, controller)], name=f"{setup.hierarchy.name}_mppi")
    return h, controller


def simulate_mppi(
    setup,
    seed: int | None = 0,
    *,
    samples: int = 1000,
    noise_variance: float = 1.0,
    lam: float = 1.0,
    horizon: int = 100,
    goal_weight: float,
    terminal_weight: float,
    obstacle_weight: float,
    margin: float,
    task_weight: float,
    smoothing=None,
    input_limits=None,
    threads: int | None = None,
    T: float | None = None,
    ess_target: float | None = None,
    precision: str = "float64",
    plant=None,
) -> SimulationResult:
    """Closed-loop MPPI on ``setup`` (see the module docstring); ``T`` overrides the setup's duration (s);
    ``plant`` is what its input drives (None: the design model; see :func:`~nspi_sym.simulate`).

    ``stats`` holds the sampler's per-step statistics as ``mppi.ess``, ``mppi.lam`` (the
    temperature used: λ, or λ_t with ``ess_target``), ``mppi.rollout_ms``, ...
    """
    h, _ = mppi_hierarchy(
        setup,
        samples=samples,
        noise_variance=noise_variance,
        lam=lam,
        horizon=horizon,
        threads=threads,
        smoothing=smoothing,
        ess_target=ess_target,
        precision=precision,
        goal_weight=goal_weight,
        terminal_weight=terminal_weight,
        obstacle_weight=obstacle_weight,
        margin=margin,
        task_weight=task_weight,
    )
    values = {k: v for k, v in (setup.params or {}).items() if k in h.params}
    result = simulate(
        h,
        setup.x0,
        setup.T if T is None else T,
        setup.dt,
        method=setup.method,
        params=values,
        seed=seed,
        input_limits=input_limits,
        plant=plant,
    )
    return scenario_result(setup, result)


def scenario_result(setup, result: SimulationResult, prefix: str = "mppi") -> SimulationResult:
    """``result``, a run of a one-level hierarchy on ``setup``'s plant (as MPPI's), with the
    errors, activations and clearances of ``setup``'s own hierarchy along its states.

    So a controller of the whole plant (this MPPI, or another MPPI implementation driven
    through :func:`~nspi_sym.simulate`) is judged by the same diagnostics as every hierarchy
    controller. ``stats`` keys ``{goal}.{name}`` become ``{prefix}.{name}``.
    """
    full = setup.hierarchy
    p_full = full.parameter_vector(
        {
            **{f"{e.task.name}.fd_dt": setup.dt for e in full.levels if f"{e.task.name}.fd_dt" in full.params},
            **(setup.params or {}),
        }
    )
    diag = full.diagnostics_function()
    mem = full.initial_memory(result.x[0], p_full)
    v = np.zeros(full.n_v)
    rows = [diag(x, mem, v, p_full) for x in result.x]
    errors = np.array([r[0].full().ravel() for r in rows])
    activation = np.array([r[1].full().ravel() for r in rows])
    clearance = np.array([r[2].full().ravel() for r in rows]).reshape(len(rows), -1)
    goal_name = setup.goal_level
    stats = {
        f"{prefix}.{k.split('.', 1)[1] if k.startswith(goal_name + '.') else k}": v for k, v in result.stats.items()
    }
    return SimulationResult(
        t=result.t,
        x=result.x,
        u=result.u,
        errors=errors,
        activation=activation,
        clearance=clearance,
        controller_ms=result.controller_ms,
        level_names=[e.task.name for e in full.levels],
        params={**full.params.unpack(p_full), **result.params},
        stats=stats,
    )
