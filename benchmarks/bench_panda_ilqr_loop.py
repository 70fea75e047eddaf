"""The Panda reach's iLQR level inside the control loop: wall time per control step.

The scenario is ``panda-reach`` built for ``controller="ilqr"``: the end-effector level is the
scenario's own :class:`nspi_sym.controllers.ilqr.ILQR`, its costs given as residuals (so the
solver takes their Gauss–Newton Hessian), over a receding horizon of ``ilqr.horizon`` steps of
the hierarchy's closed loop (joint limits, collision and posture levels PD), warm-started from
the previous step's solution shifted by one. :func:`nspi_sym.simulate` runs it from the scenario's
start for ``--T`` seconds, once per configuration of iterations per control step, and this
script reports the per-step wall time of computing u (``SimulationResult.controller_ms``:
median, p95, max, with and without the first, cold step), the iterations and stop reasons per
step, and the end-effector error at the end, against the target of ≤ 100 ms per step at p95.

The first configuration is the scenario's default (``ilqr.max_iterations``); the others cap the
iterations per step, the real-time-iteration use of a warm-started solver: each control step
refines the shifted previous plan by a few iterations instead of solving to convergence.

    python benchmarks/bench_panda_ilqr_loop.py [--T 1.0] [--iterations 20,3,1] [--out benchmarks/results/panda_ilqr_loop.json]

The first run compiles the level's passes (minutes; cached on disk after that); the compile
time is reported apart and is not in the per-step times.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from results_io import RESULTS, write_results

TARGET_P95_MS = 100.0


def run(values: dict, seed: int) -> dict:
    import nspi_sym as ns
    from nspi_sym import scenarios
    from nspi_sym.controllers.ilqr import STOP_REASONS

    setup = scenarios.get("panda-reach").build("ilqr", values)
    names = [level.task.name for level in setup.hierarchy.levels]
    ilqr_levels = [i for i, level in enumerate(setup.hierarchy.levels) if type(level.controller).__name__ == "ILQR"]
    level = names[ilqr_levels[0]]
    ctrl = setup.hierarchy.levels[ilqr_levels[0]].controller
    res = ns.simulate(setup.hierarchy, setup.x0, setup.T, setup.dt, seed=seed)
    ms = np.asarray(res.controller_ms)
    warm = ms[1:] if ms.size > 1 else ms
    iterations = np.asarray(res.stats[f"{level}.iterations"])
    stops = [STOP_REASONS[int(s)] for s in res.stats[f"{level}.stop"]]
    return {
        "values": values,
        "costs": "residuals (Gauss–Newton Hessian)" if ctrl.running_residual.numel() else "scalar (exact Hessian)",
        "dt_ms": setup.dt * 1e3,
        "steps": int(ms.size),
        "level": level,
        "step_ms": {
            "median": float(np.median(ms)),
            "p95": float(np.percentile(ms, 95)),
            "max": float(np.max(ms)),
            "first": float(ms[0]),
        },
        "step_ms_after_first": {
            "median": float(np.median(warm)),
            "p95": float(np.percentile(warm, 95)),
            "max": float(np.max(warm)),
        },
        "iterations": {"mean": float(np.mean(iterations)), "max": int(np.max(iterations)), "first": int(iterations[0])},
        "ms_per_iteration_median": float(np.median(ms / np.maximum(iterations, 1))),
        "stops": {reason: stops.count(reason) for reason in sorted(set(stops))},
        "final_errors": dict(zip(names, (float(e) for e in res.final_errors))),
        "min_clearance": res.min_clearance,
        "p95_within_target": bool(np.percentile(ms, 95) <= TARGET_P95_MS),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--T", type=float, default=1.0, help="simulated time per configuration (s)")
    ap.add_argument("--iterations", default="20,3,1", help="iLQR iterations per control step, one run each")
    ap.add_argument("--horizon", type=int, default=None, help="ilqr.horizon (default: the scenario's)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(RESULTS / "panda_ilqr_loop.json"))
    args = ap.parse_args(argv)
    try:
        from nspi_sym.scenarios.panda_reach import robots_directory

        robots_directory()
    except Exception as exc:  # the URDF comes with example-robot-data, a dev dependency
        print(f"bench_panda_ilqr_loop: {exc}; skipping")
        return 0
    from nspi_sym.campaigns import provenance

    started = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())
    counts = [int(n) for n in args.iterations.split(",")]
    base = {"T": args.T}
    if args.horizon is not None:
        base["ilqr.horizon"] = args.horizon
    # compile (and load) the level's passes once, outside the timed runs
    t0 = time.perf_counter()
    run({**base, "T": 0.02, "ilqr.max_iterations": 1}, args.seed)
    compile_s = time.perf_counter() - t0
    load_before = os.getloadavg()
    rows = {}
    for n in counts:
        name = f"max_iterations_{n}"
        rows[name] = run({**base, "ilqr.max_iterations": n}, args.seed)
        row = rows[name]
        ms = row["step_ms"]
        print(
            f"max_iterations {n:3d}: step {ms['median']:.1f} ms median, {ms['p95']:.1f} p95, {ms['max']:.1f} max "
            f"(first {ms['first']:.1f}); {row['iterations']['mean']:.1f} iterations per step; "
            f"final {row['level']} error {row['final_errors'][row['level']]:.4f}",
            flush=True,
        )
    result = {
        "scenario": "panda-reach",
        "controller": "ilqr",
        "started": started,
        "machine": provenance.machine(),
        "versions": provenance.versions(),
        "load_average": {"before": list(load_before), "after": list(os.getloadavg())},
        "compile_and_first_run_s": compile_s,
        "costs": next(iter(rows.values()))["costs"] if rows else None,
        "seed": args.seed,
        "target_p95_ms": TARGET_P95_MS,
        "runs": rows,
        "pass": any(r["p95_within_target"] for r in rows.values()),
    }
    write_results(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
