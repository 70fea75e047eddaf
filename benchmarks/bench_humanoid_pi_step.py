"""One path-integral control step on ``humanoid-reach`` (Talos): which rollout model reaches 100 ms.

The scenario's PI level (hand to the target behind the wall), M = ``--samples`` rollouts of
H = ``--horizon`` steps, ``--threads`` sampler threads, importance sampling, bound and reset at
the start state; the median over ``--steps`` consecutive calls of ``policy.command`` (rollouts,
weights, update, and with a rollout model its state and input maps) after one warm-up call.
Configurations (``--configs``):

* ``upper_body_float64``, ``upper_body_float32``: rollouts on the reduced model, the right arm
  as a fixed-base chain (``pi.rollout="upper_body"``, the scenario's default), float64
  or float32 lanes;
* ``whole_body_float32``: rollouts of the whole-body hierarchy itself (contact dynamics of the
  27-rate robot and all five levels); over the lane backend's instruction limit, so CasADi's
  generated code, which takes many minutes to compile (not in the default ``--configs``; its
  rollout step's instruction count is recorded symbolically either way).

Also recorded: the instructions of one rollout step (the step function's SX), the compile time
of each sampler (from the cache as it was: ``--empty-cache`` times a cold build), and the
control step of the PD-only whole-body hierarchy (compiled, one thread, median of 2000 calls).
Targets: a PI step ≤ 100 ms on 2 cores at M = 500, H = 25; the PD step ≤ 1 ms.
Writes benchmarks/results/humanoid_pi_step.json.

    python benchmarks/bench_humanoid_pi_step.py [--samples 500 --horizon 25 --threads 2 --steps 10]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np
from results_io import RESULTS, Run, requires, timings_ms, write_results

TARGET_PI_MS = 100.0
TARGET_PD_MS = 1.0
CONFIGS = {
    "upper_body_float64": {"pi.rollout": "upper_body", "sampler.precision": "float64"},
    "upper_body_float32": {"pi.rollout": "upper_body", "sampler.precision": "float32"},
    "whole_body_float32": {"pi.rollout": "whole_body", "sampler.precision": "float32"},
}


def pi_step(overrides: dict, steps: int) -> dict:
    from nspi_sym.campaigns.trial import build_setup

    t0 = time.perf_counter()
    setup = build_setup("humanoid-reach", "pi", overrides)
    build_s = time.perf_counter() - t0
    h = setup.hierarchy
    level = next(e for e in h.levels if e.external_slice is not None)
    ctrl = level.controller
    t0 = time.perf_counter()
    policy = ctrl.bind(h, level.index)
    compile_s = time.perf_counter() - t0
    step_fn, _ = policy.rollout_functions()
    p = h.params.vector(setup.params)
    mem0 = h.initial_memory(setup.x0, p)
    policy.reset(x0=setup.x0, mem=mem0, t0=0.0, T=setup.T, dt=setup.dt, p=p, rng=np.random.default_rng(0))
    times = []
    for k in range(steps + 1):
        t0 = time.perf_counter()
        u = policy.command(k, k * setup.dt, setup.x0, mem0)
        times.append((time.perf_counter() - t0) * 1e3)
    policy.close()
    return {
        "rollout_model": policy.h.name,
        "rollout_nx": int(policy.nx),
        "rollout_nu": int(policy.nu),
        "rollout_step_instructions": int(step_fn.n_instructions()),
        "backend": policy.backend,
        "build_s": build_s,
        "sampler_compile_s": compile_s,
        "ms_median": float(np.median(times[1:])),
        "ms_p95": float(np.percentile(times[1:], 95)),
        "ms_all": times,
        "rollout_ms_median": float(np.median(policy.stats["rollout_ms"][1:])),
        "input_finite": bool(np.all(np.isfinite(u))),
    }


def whole_body_instructions(overrides: dict) -> int:
    """Instructions of one rollout step of the whole-body hierarchy (symbolic; nothing compiled)."""
    from nspi_sym.campaigns.trial import build_setup
    from nspi_sym.controllers.pi_sampler import PathIntegralPolicy

    setup = build_setup("humanoid-reach", "pi", {**overrides, "pi.rollout": "whole_body"})
    h = setup.hierarchy
    level = next(e for e in h.levels if e.external_slice is not None)
    step, _ = PathIntegralPolicy.symbolic(level.controller, h, level.index).rollout_functions()
    return int(step.n_instructions())


def pd_step(repeat: int) -> dict:
    from nspi_sym.campaigns.trial import build_setup
    from nspi_sym.codegen.compile import compile_function

    setup = build_setup("humanoid-reach", "pd", {})
    h = setup.hierarchy
    fn = h.control_function()
    t0 = time.perf_counter()
    compiled = compile_function(fn)
    compile_s = time.perf_counter() - t0
    p = h.params.vector(setup.params)
    mem, v = h.initial_memory(setup.x0, p), np.zeros(h.n_v)
    ms = timings_ms(lambda: compiled(setup.x0, mem, v, p), repeat)
    return {
        "levels": [e.task.name for e in h.levels],
        "rows": [int(e.task.dim) for e in h.levels],
        "instructions": int(fn.n_instructions()),
        "compile_s": compile_s,
        "ms_median": float(np.median(ms)),
        "ms_p95": float(np.percentile(ms, 95)),
        "repeat": repeat,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=500)
    ap.add_argument("--horizon", type=int, default=25)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=10, help="timed control steps (after one warm-up)")
    ap.add_argument(
        "--configs", default="upper_body_float64,upper_body_float32", help=f"comma-separated, of {list(CONFIGS)}"
    )
    ap.add_argument("--pd-repeat", type=int, default=2000)
    ap.add_argument("--empty-cache", action="store_true", help="compile into an empty cache (cold build times)")
    ap.add_argument("--out", default=str(RESULTS / "humanoid_pi_step.json"))
    args = ap.parse_args(argv)
    if not requires("bench_humanoid_pi_step", "cmeel", hint="pip install example-robot-data"):
        return 0
    names = [c for c in args.configs.split(",") if c]
    unknown = sorted(set(names) - set(CONFIGS))
    if unknown:
        ap.error(f"--configs {unknown} unknown; choose from {list(CONFIGS)}")
    if args.empty_cache:
        os.environ["NSPI_SYM_CACHE"] = tempfile.mkdtemp(prefix="nspi-humanoid-")
    run = Run()
    base = {"pi.samples": args.samples, "pi.horizon": args.horizon, "sampler.threads": args.threads}
    configs = {}
    for name in names:
        configs[name] = pi_step({**base, **CONFIGS[name]}, args.steps)
        c = configs[name]
        print(
            f"{name}: {c['ms_median']:.1f} ms median, p95 {c['ms_p95']:.1f} ms ({c['rollout_step_instructions']} "
            f"instructions per rollout step; sampler compile {c['sampler_compile_s']:.0f} s)",
            flush=True,
        )
    whole = whole_body_instructions(base)
    print(f"whole-body rollout step: {whole} instructions", flush=True)
    pd = pd_step(args.pd_repeat)
    best = min(configs, key=lambda k: configs[k]["ms_median"]) if configs else None
    result = {
        "what": "one PI control step of humanoid-reach (Talos, right hand to a target behind a wall) by rollout model "
        "and precision; and the PD-only whole-body hierarchy step",
        "samples": args.samples,
        "horizon": args.horizon,
        "threads": args.threads,
        "configs": configs,
        "fastest": best,
        "whole_body_rollout_step_instructions": whole,
        "pd_step": pd,
        "targets": {"pi_step_ms_max": TARGET_PI_MS, "pd_step_ms_max": TARGET_PD_MS},
        "pass": bool(
            best is not None and configs[best]["ms_median"] <= TARGET_PI_MS and pd["ms_median"] <= TARGET_PD_MS
        ),
        "empty_cache": bool(args.empty_cache),
        **run.record(),
    }
    write_results(args.out, result)
    print(
        f"PD whole-body step {pd['ms_median'] * 1e3:.0f} µs median ({pd['instructions']} instructions); {run.load_line()}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
