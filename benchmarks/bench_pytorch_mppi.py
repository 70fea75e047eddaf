"""pytorch_mppi against nspi_sym's ``mppi`` on the single-agent problem, in one run.

The problem (the single-agent scenario at its ``recommended`` preset, the settings
``nspi run single-agent --controller mppi`` runs): the unicycle x = [p_x, p_y, s, θ] (m, m,
m/s, rad), u = [a, ω] (m/s², rad/s), explicit Euler with Δt = 0.01 s over T = 10 s,

    x_{t+1} = x_t + Δt (s cos θ, s sin θ, a, ω),   no input limits (MPPI trials run unclipped),

running cost L(x) = w_g‖p − p_g‖² + w_o max(0, m − (‖p − c‖ − r))² (1/s), terminal cost
φ(x) = w_T‖p − p_g‖², with w_g = 0.07, w_T = 1, w_o = 100, m = 2 m, p_g = (40, 0) m, obstacle
c = (20, 0) m, r = 8 m; M = 1000 samples, horizon H = 300 steps (3 s), noise ŝ² = 0.25 and
temperature λ = 0.1. Our ``mppi`` (nspi_sym/controllers/mppi.py) charges sample j

    S_j = Σ_{t<H} [L(x_t) Δt + λ ū_tᵀΣ⁻¹δu_{j,t} + (λ/2) ū_tᵀΣ⁻¹ū_t] + φ(x_H),

with the per-step input perturbation δu_{j,t} = ŝ ε_{j,t}/√Δt ~ N(0, Σ), Σ = (ŝ²/Δt) I
(25 I in (m/s²)², (rad/s)²), weights w_j ∝ exp(−(S_j − min S)/λ), ū ← ū + Σ_j w_j δu_j, applies
ū_0 and shifts ū by one step (last entry 0), starting from ū = 0.

Mapping to pytorch_mppi's ``MPPI`` (read from its 0.9.1 source):

* ``noise_sigma`` is the covariance of the per-step perturbation: Σ = (ŝ²/Δt) I, not ŝ² I;
  ``lambda_`` = λ, ``horizon`` = H, ``num_samples`` = M, float64 tensors, ``u_min``/``u_max``
  None (its clamp to ±inf);
* ``U_init`` = zeros (its default is a noise draw; ours starts at 0); ``u_init`` = 0 is what the
  shift appends; pytorch_mppi shifts at the start of ``command`` (ours after it: the same
  sequence, since the first shift of zeros is zeros); ``u_per_command`` = 1;
* its perturbation cost is λ Σ_t ū_tᵀΣ⁻¹δu_t, without the (λ/2) ū_tᵀΣ⁻¹ū_t term: that term is
  the same for every sample, so the weights are unchanged;
* it charges ``running_cost`` on the state *after* each step, x_{t+1} for t < H, while ours
  charges x_t for t < H. With ``step_dependent_dynamics=True`` the callbacks receive t, and the
  running cost returns L(x_{t+1}) Δt for t < H − 1 and 0 at t = H − 1, so it charges x_1 … x_{H−1};
  ours also charges x_0, the current state, the same for every sample. So pytorch_mppi's
  S_j = ours − L(x_0) Δt − (λ/2) Σ_t ū_tᵀΣ⁻¹ū_t, a sample-independent shift: equal weights,
  equal update. The script checks this on one step before it runs (``check``).

What differs and cannot be matched: the random draws (pytorch_mppi: ``torch.randn`` in float64,
seeded per trial with ``torch.manual_seed``; ours: float32 uniforms from NumPy PCG64 streams
turned into normals by Box–Muller in the lane kernel), so the same trial seed gives different
noise, and trials compare in distribution, not one by one; and how rollouts run (pytorch_mppi:
H sequential tensor operations over the samples; ours: compiled C over blocks of steps).

Both controllers run through the same closed loop, :func:`nspi_sym.simulate` (pytorch_mppi as
the external controller of the same one-level hierarchy on the plant), with the same
diagnostics and campaign metrics (:func:`nspi_sym.campaigns.summary.trial_metrics`: success
when the goal error at T is within the 5 m tolerance and no clearance is negative). Trial i
uses seed ``trial_seed(seed, i)`` for both, and the two alternate trial by trial, so a slow
spell of the shared machine hits both. ms per step is the time of command + plant step
(``SimulationResult.controller_ms``), median and 95th percentile over every step of every
trial; timings on a loaded machine are noisy: compare within a run. Threads: our sampler's
``threads`` and ``torch.set_num_threads`` get the same number.

Optional dependencies (not needed by the package or its tests): install PyTorch first as the
CPU build ``pip install torch==2.13.0`` (any other version may pull a multi-GB CUDA build),
then ``pip install -e ".[peers]"`` (pytorch-mppi==0.9.1). Without them the script says so and
exits with status 0.

    python benchmarks/bench_pytorch_mppi.py [--trials 10] [--seed 0] [--threads 1]
        [--out benchmarks/results/pytorch_mppi.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from importlib import metadata

import numpy as np
from results_io import RESULTS, write_results

from nspi_sym.campaigns.presets import apply_preset
from nspi_sym.controllers.base import ExternalController, Policy
from nspi_sym.errors import ConfigError

SCENARIO, PRESET = "single-agent", "recommended"
PEER_ARGUMENTS = {
    "noise_sigma": "(ŝ²/Δt) I, float64",
    "num_samples": "M",
    "horizon": "H",
    "lambda_": "λ",
    "u_min": None,
    "u_max": None,
    "u_init": "0",
    "U_init": "zeros (H, 2)",
    "u_per_command": 1,
    "step_dependent_dynamics": True,
    "terminal_state_cost": "φ(x_H)",
    "running_cost": "L(x_{t+1}) Δt for t < H − 1, 0 at t = H − 1",
    "rollout_samples": 1,
    "sample_null_action": False,
    "noise_abs_cost": False,
    "device": "cpu",
}
DIFFERENCES = [
    "pytorch_mppi's perturbation cost lacks (λ/2) Σ_t ū_tᵀΣ⁻¹ū_t and its running cost starts at x_1, not x_0: "
    "its costs are ours minus L(x_0)Δt + (λ/2) Σ_t ū_tᵀΣ⁻¹ū_t, the same for every sample, so weights and "
    "updates are equal (same_step_check)",
    "random draws: torch.randn float64 seeded by torch.manual_seed per trial against NumPy PCG64 float32 "
    "uniforms turned into normals (Box–Muller) in our lane kernel; the same trial seed gives different noise, "
    "so trials compare in distribution, not one by one",
    "pytorch_mppi shifts its nominal at the start of command(), ours after it: the same sequence of nominals "
    "(the first shift is of zeros)",
    "rollouts: pytorch_mppi runs H sequential batched tensor operations over the M samples in Python; ours runs "
    "compiled C (lane kernel) over blocks of steps",
]
TIMING_NOTE = (
    "ms per step = command + plant step (SimulationResult.controller_ms) pooled over every step of every trial; "
    "measured on a shared 2-core machine that other jobs were using, so absolute times are noisy; the two "
    "controllers alternate trial by trial in one process at the same thread count: compare them within this run"
)


@dataclasses.dataclass(frozen=True)
class Problem:
    """The single-agent MPPI problem, written for arrays of a namespace ``xp`` (NumPy or torch).

    States have shape (..., 4) = [p_x, p_y, s, θ], inputs (..., 2) = [a, ω]. Units: m, s, rad.
    """

    dt: float  # s
    T: float  # s
    x0: tuple
    goal: tuple  # p_g (m)
    centre: tuple  # obstacle centre c (m)
    radius: float  # r (m)
    tolerance: float  # success: ‖p − p_g‖ at T within this (m)
    samples: int  # M
    noise_variance: float  # ŝ²: the perturbation per step is ŝ ε/√Δt
    lam: float  # λ
    horizon: int  # H (steps)
    goal_weight: float  # w_g (1/(m² s))
    terminal_weight: float  # w_T (1/m²)
    obstacle_weight: float  # w_o (1/(m² s))
    margin: float  # m (m)

    @property
    def noise_covariance(self) -> float:
        """Σ/I = ŝ²/Δt: the variance of each input's per-step perturbation δu = ŝ ε/√Δt."""
        return self.noise_variance / self.dt

    def step(self, x, u, xp):
        """Explicit Euler x + Δt (f(x) + G u) of the unicycle ẋ = (s cos θ, s sin θ, a, ω)."""
        s, th = x[..., 2], x[..., 3]
        xdot = xp.stack([s * xp.cos(th), s * xp.sin(th), u[..., 0], u[..., 1]], -1)
        return x + self.dt * xdot

    def running_cost(self, x, xp):
        """L(x) = w_g‖p − p_g‖² + w_o max(0, m − (‖p − c‖ − r))² (1/s)."""
        gx, gy = x[..., 0] - self.goal[0], x[..., 1] - self.goal[1]
        cx, cy = x[..., 0] - self.centre[0], x[..., 1] - self.centre[1]
        clearance = xp.sqrt(cx * cx + cy * cy) - self.radius
        short = (self.margin - clearance).clip(min=0.0)
        return self.goal_weight * (gx * gx + gy * gy) + self.obstacle_weight * (short * short)

    def terminal_cost(self, x, xp):
        """φ(x) = w_T‖p − p_g‖²."""
        gx, gy = x[..., 0] - self.goal[0], x[..., 1] - self.goal[1]
        return self.terminal_weight * (gx * gx + gy * gy)


def problem_from_setup(setup) -> Problem:
    """The :class:`Problem` of an ``mppi`` set-up of the single-agent scenario (its values)."""
    from nspi_sym.campaigns.sampling_options import mppi_options

    v, o = setup.values, mppi_options(setup)
    if o["smoothing"] is not None:
        raise ConfigError(f"smoothing={v['smoothing']!r}: pytorch_mppi's MPPI has no smoothing; use 'none'")
    return Problem(
        dt=float(setup.dt),
        T=float(setup.T),
        x0=tuple(float(a) for a in setup.x0),
        goal=tuple(float(a) for a in v["goal"]),
        centre=tuple(float(a) for a in v["obstacle_centre"]),
        radius=float(v["obstacle_radius"]),
        tolerance=float(setup.tolerance),
        samples=int(o["samples"]),
        noise_variance=float(o["noise_variance"]),
        lam=float(o["lam"]),
        horizon=int(o["horizon"]),
        goal_weight=float(o["goal_weight"]),
        terminal_weight=float(o["terminal_weight"]),
        obstacle_weight=float(o["obstacle_weight"]),
        margin=float(o["margin"]),
    )


class Callbacks:
    """pytorch_mppi's callbacks for ``problem`` on arrays of namespace ``xp`` (step-dependent form)."""

    def __init__(self, problem: Problem, xp):
        self.problem, self.xp = problem, xp

    def dynamics(self, x, u, t):
        return self.problem.step(x, u, self.xp)

    def running_cost(self, x, u, t):
        """L(x_{t+1}) Δt for t < H − 1, 0 at t = H − 1 (x_H pays φ only): ours charges x_t, t < H."""
        if t >= self.problem.horizon - 1:
            return 0.0 * x[..., 0]
        return self.problem.running_cost(x, self.xp) * self.problem.dt

    def terminal_cost(self, states, actions):
        """φ(x_H); ``states`` has shape (..., H, 4) (pytorch_mppi passes (1, K, H, 4))."""
        return self.problem.terminal_cost(states[..., -1, :], self.xp)


def peer_costs(problem: Problem, x0, nominal, perturbation, xp=np):
    """The costs pytorch_mppi's MPPI assigns with :class:`Callbacks`, written out in ``xp``:
    Σ_{t<H} running_cost(x_{t+1}, t) + φ(x_H) + λ Σ_t ū_tᵀΣ⁻¹δu_t (``perturbation`` = δu, (M, H, 2))."""
    cb = Callbacks(problem, xp)
    x = x0 + 0.0 * perturbation[:, 0, :1]  # (M, 4)
    S = 0.0 * perturbation[:, 0, 0]
    states = []
    for t in range(perturbation.shape[1]):
        u = nominal[t] + perturbation[:, t]
        x = cb.dynamics(x, u, t)
        S = S + cb.running_cost(x, u, t)
        states.append(x)
    S = S + cb.terminal_cost(xp.stack(states, -2), None)
    return S + problem.lam / problem.noise_covariance * (perturbation * nominal).sum((1, 2))


def cost_shift(problem: Problem, x0, nominal) -> float:
    """ours − pytorch_mppi's cost of every sample: L(x_0) Δt + (λ/2) Σ_t ū_tᵀΣ⁻¹ū_t."""
    x0 = np.asarray(x0, dtype=float)
    return float(
        problem.running_cost(x0, np) * problem.dt + 0.5 * problem.lam / problem.noise_covariance * np.sum(nominal**2)
    )


def make_mppi(problem: Problem, torch, mppi_class):
    """pytorch_mppi's ``MPPI`` at ``problem``'s settings (module docstring), in float64."""
    cb = Callbacks(problem, torch)
    f64 = torch.float64
    return mppi_class(
        cb.dynamics,
        cb.running_cost,
        4,
        problem.noise_covariance * torch.eye(2, dtype=f64),
        num_samples=problem.samples,
        horizon=problem.horizon,
        device="cpu",
        terminal_state_cost=cb.terminal_cost,
        lambda_=problem.lam,
        u_min=None,
        u_max=None,
        u_init=torch.zeros(2, dtype=f64),
        U_init=torch.zeros(problem.horizon, 2, dtype=f64),
        u_per_command=1,
        step_dependent_dynamics=True,
    )


class PytorchMPPI(ExternalController):
    """pytorch_mppi's ``MPPI`` as the external controller of the one-level plant hierarchy."""

    def __init__(self, problem: Problem, torch, mppi_class):
        self.problem, self.torch, self.mppi_class = problem, torch, mppi_class

    def bind(self, hierarchy, level_index: int) -> Policy:
        return _PytorchMPPIPolicy(self)


class _PytorchMPPIPolicy(Policy):
    def __init__(self, ctrl: PytorchMPPI):
        self.ctrl, self.stats, self.mppi = ctrl, {}, None

    def reset(self, *, x0, mem, t0, T, dt, p, rng, method="euler", input_limits=None) -> None:
        pr = self.ctrl.problem
        if method != "euler" or not math.isclose(dt, pr.dt):
            raise ConfigError(f"method={method!r}, dt={dt}: the pytorch_mppi problem is explicit Euler at Δt = {pr.dt}")
        if input_limits is not None and np.any(np.isfinite(np.asarray(input_limits, dtype=float))):
            raise ConfigError(f"input_limits={input_limits!r}: the compared problem has none")
        self.ctrl.torch.manual_seed(int(rng.integers(2**63)))
        self.mppi = make_mppi(pr, self.ctrl.torch, self.ctrl.mppi_class)

    def command(self, step: int, t: float, x, mem) -> np.ndarray:
        u = self.mppi.command(self.ctrl.torch.as_tensor(np.asarray(x, dtype=float)))
        return u.numpy().astype(float)


def same_step_ours(setup, problem: Problem, seed: int = 0) -> dict:
    """One step of our ``mppi`` sampler at ``problem``'s settings from a seeded random state and
    nominal ū: its costs S, its noise as δu = ŝ ε/√Δt, the applied input and the updated
    nominal before the shift, and the expected shift ours − pytorch_mppi's (:func:`cost_shift`)."""
    from nspi_sym.controllers.mppi import mppi_hierarchy

    rng = np.random.default_rng(seed)
    pr = problem
    h, ctrl = mppi_hierarchy(
        setup,
        samples=pr.samples,
        noise_variance=pr.noise_variance,
        lam=pr.lam,
        horizon=pr.horizon,
        keep_noise=True,
        goal_weight=pr.goal_weight,
        terminal_weight=pr.terminal_weight,
        obstacle_weight=pr.obstacle_weight,
        margin=pr.margin,
        task_weight=1.0,  # no other task on the single agent
    )
    policy = ctrl.bind(h, h.external_levels[0].index)
    # a state near the obstacle, so the collision penalty is active on some rollouts
    x0 = np.array([rng.uniform(9, 12.5), rng.uniform(-3, 3), rng.uniform(0.5, 3), rng.uniform(-0.5, 0.5)])
    policy.reset(x0=x0, mem=np.zeros(0), t0=0.0, T=pr.T, dt=pr.dt, p=h.parameter_vector(), rng=rng)
    nominal = rng.normal(scale=2.0, size=(pr.horizon, 2))
    policy.nominal[: pr.horizon] = nominal
    try:
        u = policy.command(0, 0.0, x0, np.zeros(0))
    finally:
        policy.close()
    noise = np.asarray(policy.noise[:, : pr.horizon], dtype=float)
    return {
        "x0": x0,
        "nominal": nominal,
        "perturbation": math.sqrt(pr.noise_covariance) * noise,
        "S": policy.S[: pr.samples].copy(),
        "u": u,
        "updated": np.concatenate([[u], policy.nominal[: pr.horizon - 1]]),
        "shift": cost_shift(pr, x0, nominal),
    }


def check(setup, problem: Problem, torch, mppi_class, samples: int = 64, horizon: int = 30) -> dict:
    """One MPPI step of pytorch_mppi on our sampler's noise (its sampler patched to return it),
    from the same state and nominal: how far its costs are from ours minus :func:`cost_shift`,
    and its applied input and updated nominal from ours."""
    pr = dataclasses.replace(problem, samples=samples, horizon=horizon)
    ours = same_step_ours(setup, pr)
    peer = make_mppi(pr, torch, mppi_class)
    peer.U = torch.as_tensor(ours["nominal"].copy())
    peer._sample_noise = lambda shape: torch.as_tensor(ours["perturbation"].copy())
    u_peer = peer._command(torch.as_tensor(ours["x0"])).numpy()  # no shift: ū as given
    S_peer = peer.cost_total.numpy()
    return {
        "samples": samples,
        "horizon": horizon,
        "cost_shift": ours["shift"],
        "cost_shift_max_deviation": float(np.max(np.abs(ours["S"] - S_peer - ours["shift"]))),
        "applied_input_max_difference": float(np.max(np.abs(u_peer - ours["u"]))),
        "nominal_max_difference": float(np.max(np.abs(peer.U.numpy() - ours["updated"]))),
    }


def run_trial(setup, problem: Problem, controller: str, seed: int, torch=None, mppi_class=None) -> dict:
    """One closed-loop trial of ``controller`` ("mppi": ours, "pytorch_mppi") and its metrics."""
    from nspi_sym import Hierarchy, simulate
    from nspi_sym.campaigns.summary import trial_metrics
    from nspi_sym.campaigns.trial import simulate_setup, trial_arrays
    from nspi_sym.controllers.mppi import scenario_result

    t0 = time.perf_counter()
    try:
        if controller == "mppi":
            result = simulate_setup(setup, "mppi", seed)
        else:
            goal = setup.hierarchy.level(setup.goal_level)
            h = Hierarchy(setup.hierarchy.system, [(goal.task, PytorchMPPI(problem, torch, mppi_class))])
            values = {k: v for k, v in (setup.params or {}).items() if k in h.params}
            plant = simulate(h, setup.x0, setup.T, setup.dt, method=setup.method, params=values, seed=seed)
            result = scenario_result(setup, plant, prefix="pytorch_mppi")
    except FloatingPointError as exc:
        return {"success": False, "collided": False, "final_error": None, "diverged": True, "error": str(exc)}
    m = trial_metrics(trial_arrays(setup, result))
    ms = np.asarray(result.controller_ms, dtype=float)
    return {
        **{k: m[k] for k in ("success", "collided", "final_error", "min_clearance", "diverged")},
        "ms_per_step_median": float(np.median(ms)),
        "ms_per_step_p95": float(np.percentile(ms, 95)),
        "wall_s": time.perf_counter() - t0,
        "_ms": ms,
    }


def summarise(rows: list[dict]) -> dict:
    """Success, collisions, final errors, clearance and ms per step (pooled over every step) of trials."""
    ms = np.concatenate([r["_ms"] for r in rows if "_ms" in r] or [np.zeros(0)])
    errs = [r["final_error"] for r in rows if r["final_error"] is not None]
    clear = [r["min_clearance"] for r in rows if r.get("min_clearance") is not None]
    return {
        "trials": len(rows),
        "successes": int(sum(r["success"] for r in rows)),
        "collisions": int(sum(r["collided"] for r in rows)),
        "diverged": int(sum(r["diverged"] for r in rows)),
        "final_error_mean": float(np.mean(errs)) if errs else None,
        "final_error_median": float(np.median(errs)) if errs else None,
        "min_clearance": float(np.min(clear)) if clear else None,
        "ms_per_step_median": float(np.median(ms)) if ms.size else None,
        "ms_per_step_p95": float(np.percentile(ms, 95)) if ms.size else None,
        "wall_s_per_trial_median": float(np.median([r["wall_s"] for r in rows])),
        "per_trial": [{k: v for k, v in r.items() if k != "_ms"} for r in rows],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=10, help="closed-loop trials per controller")
    ap.add_argument("--seed", type=int, default=0, help="campaign seed: trial i uses trial_seed(seed, i)")
    ap.add_argument("--threads", type=int, default=1, help="our sampler's threads = torch.set_num_threads")
    ap.add_argument("--out", default=str(RESULTS / "pytorch_mppi.json"))
    args = ap.parse_args(argv)
    for name in ("trials", "threads"):
        if getattr(args, name) < 1:
            ap.error(f"--{name}={getattr(args, name)} must be an integer >= 1")
    try:
        import torch
        from pytorch_mppi import MPPI
    except ImportError as exc:
        print(
            f"bench_pytorch_mppi: {exc.name} is not installed (pip install torch==2.13.0, the CPU build, "
            f'then pip install -e ".[peers]"); skipping'
        )
        return 0
    from nspi_sym import scenarios
    from nspi_sym.campaigns import provenance
    from nspi_sym.campaigns.spec import trial_seed
    from nspi_sym.campaigns.trial import build_setup

    torch.set_num_threads(args.threads)
    values, _ = apply_preset(scenarios.get(SCENARIO), PRESET, {"sampler.threads": args.threads})
    setup = build_setup(SCENARIO, "mppi", values)
    problem = problem_from_setup(setup)
    same = check(setup, problem, torch, MPPI)
    print(f"same step on the same noise: {same}", flush=True)
    scale = max(1.0, abs(same["cost_shift"]))
    if same["cost_shift_max_deviation"] > 1e-9 * scale or same["nominal_max_difference"] > 1e-9:
        print("bench_pytorch_mppi: the two MPPI steps differ on the same noise; not comparable", file=sys.stderr)
        return 1
    seeds = [trial_seed(args.seed, i) for i in range(args.trials)]
    rows: dict[str, list] = {"mppi": [], "pytorch_mppi": []}
    for i, seed in enumerate(seeds):
        for name in rows:  # alternating, so a slow spell of the machine hits both
            r = run_trial(setup, problem, name, seed, torch, MPPI)
            rows[name].append({"index": i, "trial_seed": seed, **r})
            print(f"trial {i} {name}: {_line(r)}", flush=True)
    out = {
        "scenario": SCENARIO,
        "preset": PRESET,
        "command": "python benchmarks/bench_pytorch_mppi.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "settings": {
            **dataclasses.asdict(problem),
            "noise_covariance_per_step": problem.noise_covariance,
            "input_limits": None,
            "integration": "explicit Euler x + Δt (f(x) + G u)",
            "cost_timing": "ours L(x_t), t < H; pytorch_mppi L(x_{t+1}), t < H − 1 (a sample-independent shift)",
        },
        "pytorch_mppi_arguments": PEER_ARGUMENTS,
        "differences": DIFFERENCES,
        "same_step_check": same,
        "trials": args.trials,
        "seed": args.seed,
        "threads": {
            "ours_sampler_threads": args.threads,
            "torch_num_threads": torch.get_num_threads(),
            "torch_interop_threads": torch.get_num_interop_threads(),
        },
        "versions": {
            "torch": torch.__version__,
            "pytorch_mppi": metadata.version("pytorch-mppi"),
            "numpy": np.__version__,
            "casadi": metadata.version("casadi"),
            "python": sys.version.split()[0],
        },
        "machine": provenance.machine(),
        "timing_note": TIMING_NOTE,
        "mppi": summarise(rows["mppi"]),
        "pytorch_mppi": summarise(rows["pytorch_mppi"]),
    }
    write_results(args.out, out)
    for name in rows:
        print(f"{name}: {_line(out[name])}")
    return 0


def _line(r: dict) -> str:
    if "successes" in r:
        return (
            f"{r['successes']}/{r['trials']} success, {r['collisions']} collisions, final error mean "
            f"{r['final_error_mean']}, min clearance {r['min_clearance']}, "
            f"{r['ms_per_step_median']:.2f} ms/step median, p95 {r['ms_per_step_p95']:.2f}"
        )
    if r.get("diverged"):
        return f"diverged: {r.get('error')}"
    return (
        f"success {r['success']}, collided {r['collided']}, final error {r['final_error']:.3f} m, "
        f"min clearance {r['min_clearance']:.3f} m, {r['ms_per_step_median']:.2f} ms/step, {r['wall_s']:.1f} s"
    )


if __name__ == "__main__":
    sys.exit(main())
