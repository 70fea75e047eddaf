"""``nspi bench KIND ...``: time one control step of a controller and print JSON.

Kinds: ``pi-step`` (one full path-integral control step: noise, rollouts, weights, input) and
``ilqr-iter`` (one iLQR iteration of the receding-horizon problem).
"""

from __future__ import annotations

import json
import time

import numpy as np

from nspi_sym import checks, scenarios
from nspi_sym.controllers.ilqr import ILQR, ILQRPolicy
from nspi_sym.errors import ConfigError

from ._common import add_plant_option, add_preset_option, add_set_option, preset_overrides


def register(sub) -> None:
    p = sub.add_parser("bench", help="time one controller step (JSON)")
    p.add_argument("kind", choices=["pi-step", "ilqr-iter"])
    p.add_argument("--scenario", default="single-agent", help=f"one of {scenarios.names()}")
    p.add_argument("--samples", type=int, default=None, help="path integral: samples M")
    p.add_argument("--horizon", type=int, default=100, help="rollout / iLQR horizon H (steps)")
    p.add_argument("--repeat", type=int, default=20, help="timed repetitions")
    p.add_argument("--state", default=None, help="comma-separated state to start from (default: the scenario's start)")
    p.add_argument("--threads", type=int, default=0, help="sampler threads (0 = all cores)")
    p.add_argument("--json", action="store_true", help="print JSON only")
    add_preset_option(p)
    add_set_option(p)
    add_plant_option(p)
    p.set_defaults(func=main)


def main(args) -> int:
    state = None if args.state is None else [float(v) for v in args.state.split(",")]
    if args.kind == "pi-step":
        result = bench_pi_step(
            args.scenario,
            samples=args.samples,
            horizon=args.horizon,
            repeat=args.repeat,
            state=state,
            threads=args.threads or None,
            overrides=preset_overrides(args.scenario, args),
        )
    else:
        result = bench_ilqr_iter(
            args.scenario,
            horizon=args.horizon,
            repeat=args.repeat,
            state=state,
            overrides=preset_overrides(args.scenario, args),
        )
    print(json.dumps(result, indent=None if args.json else 2))
    return 0


# ----------------------------------------------------------------------------- path integral
def prepare_pi_step(scenario: str, samples=None, horizon: int = 100, state=None, threads=None, overrides=None):
    """A bound PI policy of ``scenario`` at ``state`` (default its start), compiled and warmed up.

    Returns ``(step, info)``: ``step()`` runs one full PI control step (noise, rollouts,
    weights, input) from that state; ``info`` holds samples, horizon, threads and scenario.
    """
    values = dict(overrides or {})
    if samples is not None:
        values["pi.samples"] = samples
    values["pi.horizon"] = horizon
    if threads:
        values["sampler.threads"] = threads
    setup = scenarios.get(scenario).build("pi", values)
    h = setup.hierarchy
    level = h.external_levels[0]
    policy = level.controller.bind(h, level.index)
    x0 = setup.x0 if state is None else h.system.check_state(state, "state")
    p = h.parameter_vector(setup.params)
    mem = h.initial_memory(x0, p)
    policy.reset(x0=x0, mem=mem, t0=0.0, T=setup.T, dt=setup.dt, p=p, rng=np.random.default_rng(0))
    policy.command(0, 0.0, x0, mem)  # warm-up

    def step() -> None:
        policy.command(0, 0.0, x0, mem)

    info = {
        "samples": level.controller.samples,
        "horizon": horizon,
        "threads": policy.threads,
        "scenario": scenario,
        "backend": policy.backend,
    }
    return step, info


def timing_summary(times_ms, info: dict) -> dict:
    """Median, 95th percentile and sample-steps per second of one PI step's times (ms)."""
    med = float(np.median(times_ms))
    return {
        "median_ms": med,
        "p95_ms": float(np.percentile(times_ms, 95)),
        "sample_steps_per_s": info["samples"] * info["horizon"] / (med / 1e3),
        **info,
    }


def bench_pi_step(
    scenario: str, samples=None, horizon: int = 100, repeat: int = 20, state=None, threads=None, overrides=None
) -> dict:
    """Time one full PI control step (noise, rollouts, weights, input) of ``scenario``."""
    if repeat < 1:
        raise ConfigError(f"repeat={repeat} must be >= 1")
    step, info = prepare_pi_step(scenario, samples, horizon, state, threads, overrides)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        step()
        times.append((time.perf_counter() - t0) * 1e3)
    return timing_summary(times, info)


# ----------------------------------------------------------------------------- iLQR
def _ilqr_level(hierarchy) -> int:
    for e in hierarchy.levels:
        if isinstance(e.controller, ILQR):
            return e.index
    raise ConfigError(f"hierarchy {hierarchy.name!r} has no ILQR level")


def bind_setup(setup, state=None, method: str | None = None) -> tuple[ILQRPolicy, np.ndarray]:
    """Bind and reset the ILQR level of a scenario ``Setup`` at its start (or ``state``).

    Returns the policy and the start state. Parameter values are the setup's, with PD
    finite-difference steps set to the setup's Δt as in :func:`nspi_sym.simulate`.
    """
    h = setup.hierarchy
    index = _ilqr_level(h)
    x0 = h.system.check_state(setup.x0 if state is None else state, "state")
    values = dict(setup.params or {})
    for e in h.levels:
        name = f"{e.task.name}.fd_dt"
        if name in h.params and name not in values:
            values[name] = setup.dt
    p = h.parameter_vector(values)
    mem = h.initial_memory(x0, p)
    policy = h.levels[index].controller.bind(h, index)
    policy.reset(
        x0=x0,
        mem=mem,
        t0=0.0,
        T=setup.T,
        dt=setup.dt,
        p=p,
        rng=np.random.default_rng(0),
        method=method or setup.method,
        input_limits=None,
    )
    return policy, x0


def bench_ilqr_iter(scenario: str, horizon: int = 100, repeat: int = 20, state=None, overrides=None) -> dict:
    """Time one iLQR iteration (backward pass + forward pass with line search) of the
    receding-horizon problem at the start of ``scenario``.

    Every timed iteration starts from the same trajectory (zero inputs rolled out from the
    start state), so the numbers are comparable. Returns ``median_ms`` (of ``repeat``
    iterations), ``iterations`` and ``final_cost`` of a full solve from the same start
    (up to the scenario's ``ilqr_max_iterations``), and a few details.
    """
    horizon = checks.integer(horizon, "horizon")
    repeat = checks.integer(repeat, "repeat")
    sc = scenarios.get(scenario)
    values = dict(overrides or {})
    if "ilqr.horizon" in sc.parameters:
        values["ilqr.horizon"] = horizon
    setup = sc.build("ilqr", values)
    policy, x0 = bind_setup(setup, state)
    solver = policy.solver
    P = policy.P
    U0 = np.zeros((horizon, policy.nu))
    solver.start(x0, U0, P)
    solver.iterate()  # warm-up: first call pays page faults and lazy loading
    times = []
    for _ in range(repeat):
        solver.start(x0, U0, P)
        t0 = time.perf_counter()
        solver.iterate()
        times.append((time.perf_counter() - t0) * 1e3)
    res = solver.solve(x0, U0, P)
    return {
        "median_ms": float(np.median(times)),
        "iterations": int(res.iterations),
        "final_cost": float(res.cost),
        "min_ms": float(np.min(times)),
        "solve_ms": res.time_s * 1e3,
        "reason": res.reason,
        "scenario": scenario,
        "horizon": horizon,
        "repeat": repeat,
    }
