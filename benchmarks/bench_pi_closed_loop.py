"""Closed-loop path-integral trials at the paper's settings: seconds per trial and peak memory.

Single agent: M = 10⁴, Δt = 0.01 s, shrinking horizon (1000 rollout steps at the start).
Two agents: M = 10⁴, Δt = 0.1 s, shrinking horizon. Each trial runs in a fresh process so
its peak resident memory (ru_maxrss) is its own. Writes benchmarks/results/pi_closed_loop.json.

Usage: python benchmarks/bench_pi_closed_loop.py [--single N] [--two N] [--set NAME=VALUE ...]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import time

import numpy as np
from results_io import RESULTS, host, write_results


def _trial(args):
    scenario, seed, overrides = args
    import nspi_sym as ns
    from nspi_sym import scenarios

    setup = scenarios.get(scenario).build("pi", overrides)
    t0 = time.perf_counter()
    res = ns.simulate(setup.hierarchy, setup.x0, setup.T, setup.dt, params=setup.params, seed=seed)
    seconds = time.perf_counter() - t0
    goal = res.level_names.index(setup.goal_level)
    final = float(res.errors[-1, goal])
    return {
        "seed": seed,
        "seconds": seconds,
        "final_error": final,
        "min_clearance": res.min_clearance,
        "success": bool(final <= setup.tolerance and res.min_clearance >= 0),
        "finite": bool(np.all(np.isfinite(res.x))),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "median_step_ms": float(np.median(res.controller_ms)),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--single", type=int, default=1, help="single-agent trials")
    ap.add_argument("--two", type=int, default=5, help="two-agent trials")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="NAME=VALUE")
    args = ap.parse_args()
    from nspi_sym.campaigns.scenario import parse_assignment

    overrides = dict(parse_assignment(t) for t in args.overrides)
    ctx = mp.get_context("spawn")
    results = {"machine": host(), "overrides": overrides}
    for scenario, n in (("two-agents", args.two), ("single-agent", args.single)):
        rows = []
        for seed in range(n):
            with ctx.Pool(1) as pool:  # one fresh process per trial: its own peak memory
                row = pool.map(_trial, [(scenario, seed, {"pi.samples": 10_000, **overrides})])[0]
            rows.append(row)
            print(
                f"{scenario} seed {seed}: {row['seconds']:.1f} s, final error {row['final_error']:.2f} m, "
                f"clearance {row['min_clearance']:.2f} m, peak {row['peak_rss_mb']:.0f} MB"
            )
        if rows:
            results[scenario] = {
                "trials": rows,
                "median_seconds": float(np.median([r["seconds"] for r in rows])),
                "max_peak_rss_mb": float(max(r["peak_rss_mb"] for r in rows)),
                "success_rate": float(np.mean([r["success"] for r in rows])),
            }
    write_results(RESULTS / "pi_closed_loop.json", results)


if __name__ == "__main__":
    main()
