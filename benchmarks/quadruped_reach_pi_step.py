"""quadruped-reach: the path-integral control step of Solo12's swing-foot level, and its size.

Builds the scenario's PI setup at its defaults (or ``--set NAME=VALUE``), steps
``nspi_sym.Controller`` in closed loop with the design model (explicit Euler, Δt of the scenario)
for ``--steps`` control steps from the start, and times every step (ms, wall time, the sampler's
threads as the scenario sets them). Records M, H, the rollout model (``pi.rollout``: the swing leg's
chain or the whole body), the rollout step's instruction count (the rollout hierarchy's u and
dynamics, what every sample evaluates at every rollout step) and the whole body's for comparison,
the sampler's backend (the SIMD lanes kernel or, for a step over its size, CasADi's generated
code), and the median and 95th percentile of the step time; the first step (which loads the
compiled rollouts) is left out. Writes benchmarks/results/quadruped_reach_pi_step.json.

Run:  python benchmarks/quadruped_reach_pi_step.py [--steps 40] [--set pi.rollout=whole_body --set pi.samples=32]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from results_io import RESULTS, Run, requires, write_results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--out", default=str(RESULTS / "quadruped_reach_pi_step.json"))
    args = ap.parse_args(argv)
    if not requires("quadruped_reach_pi_step", "cmeel", hint="pip install example-robot-data"):
        return 0
    import casadi as ca

    import nspi_sym as ns
    from nspi_sym.campaigns.scenario import parse_assignment
    from nspi_sym.campaigns.trial import build_setup
    from nspi_sym.codegen.lanes import MAX_INSTRUCTIONS

    run = Run()
    overrides = dict(parse_assignment(a) for a in args.set)
    t0 = time.perf_counter()
    setup = build_setup("quadruped-reach", "pi", overrides)
    build_s = time.perf_counter() - t0
    h, v = setup.hierarchy, setup.values

    def step_instructions(hierarchy) -> int:
        x, mem, vin, p = hierarchy.inputs
        s = hierarchy.system
        return int(ca.Function("rollout_step", [x, mem, vin, p], [s.f + ca.mtimes(s.G, hierarchy.u)]).n_instructions())

    rollout = h.level(setup.goal_level).controller.rollout
    rollout_instructions = step_instructions(h if rollout is None else rollout.hierarchy)
    plant = ns.DesignPlant(h.system, setup.method)
    ms = []
    with ns.Controller(h, dt=setup.dt, seed=0) as ctrl:
        state = plant.reset(setup.x0)
        t0 = time.perf_counter()
        ctrl.reset(state, 0.0, setup.T)
        load_s = time.perf_counter() - t0
        for k in range(args.steps):
            t0 = time.perf_counter()
            u = ctrl.step(k * setup.dt, state)
            ms.append((time.perf_counter() - t0) * 1e3)
            state = plant.step(u, setup.dt)
    timed = np.asarray(ms[1:], dtype=float)
    result = {
        "what": "quadruped-reach: the PI control step of Solo12's swing-foot level (six-level compensated hierarchy "
        "on the three-feet contact-consistent dynamics, rollouts on the model pi.rollout), closed loop on the "
        "design model from the start",
        "samples": v["pi.samples"],
        "horizon": v["pi.horizon"],
        "dt": setup.dt,
        "precision": v["sampler.precision"],
        "threads": v["sampler.threads"],
        # the SIMD lanes kernel takes rollout steps up to MAX_INSTRUCTIONS; larger ones run CasADi's generated code
        "rollout": v["pi.rollout"],
        "backend": "lanes" if rollout_instructions <= MAX_INSTRUCTIONS else "casadi",
        "rollout_step_instructions": rollout_instructions,
        "whole_body_step_instructions": step_instructions(h),
        "rollout_steps_per_control_step": int(v["pi.samples"] * v["pi.horizon"]),
        "build_s": build_s,
        "first_reset_s": load_s,
        "steps": args.steps,
        "step_ms": {"median": float(np.median(timed)), "p95": float(np.percentile(timed, 95)), "first": ms[0]},
        "overrides": overrides,
        **run.record(),
    }
    write_results(args.out, result)
    print(
        f"PI step (M = {result['samples']}, H = {result['horizon']}): median {result['step_ms']['median']:.0f} ms, "
        f"p95 {result['step_ms']['p95']:.0f} ms; {result['rollout_step_instructions']} instructions per rollout step"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
