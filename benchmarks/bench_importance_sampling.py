"""Samples needed for the same success rate: plain path integral vs importance sampling.

Two-agent scenario, shrinking horizon, for M in a ladder of sample counts: the success rate
of N seeded trials with and without importance sampling (everything else equal: the cost
options given with --set). Reports, per variant, the smallest M whose success rate reaches
--target. Writes benchmarks/results/importance_sampling.json.

Usage: python benchmarks/bench_importance_sampling.py [--trials N] [--samples 250,1000,...]
       [--target 0.9] [--set NAME=VALUE ...]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time

import numpy as np
from results_io import RESULTS, write_results

DEFAULT_SET = ["terminal_weight=1.0", "clearance_weight=10.0"]  # the options of docs/results.md


def _trial(args):
    overrides, seed = args
    import nspi_sym as ns
    from nspi_sym import scenarios

    setup = scenarios.get("two-agents").build("pi", overrides)
    res = ns.simulate(setup.hierarchy, setup.x0, setup.T, setup.dt, params=setup.params, seed=seed)
    err = float(res.errors[-1, res.level_names.index(setup.goal_level)])
    return bool(err <= setup.tolerance and res.min_clearance >= 0 and np.all(np.isfinite(res.x)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--samples", default="250,500,1000,2500,5000,10000")
    ap.add_argument("--target", type=float, default=0.9)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--set", dest="overrides", action="append", default=None, metavar="NAME=VALUE")
    args = ap.parse_args()
    from nspi_sym.campaigns.scenario import parse_assignment

    base = dict(parse_assignment(t) for t in (args.overrides if args.overrides is not None else DEFAULT_SET))
    base["sampler.threads"] = 1  # one trial per worker process
    ladder = [int(v) for v in args.samples.split(",")]
    rows = []
    ctx = mp.get_context("spawn")
    with ctx.Pool(args.workers) as pool:
        for variant, is_on in (("plain", False), ("importance_sampling", True)):
            for M in ladder:
                t0 = time.perf_counter()
                jobs = [
                    ({**base, "pi.samples": M, "pi.importance_sampling": is_on}, seed) for seed in range(args.trials)
                ]
                ok = pool.map(_trial, jobs)
                rate = float(np.mean(ok))
                rows.append(
                    {"variant": variant, "samples": M, "success_rate": rate, "seconds": time.perf_counter() - t0}
                )
                print(f"{variant:20s} M = {M:6d}: success {rate:.0%} ({args.trials} trials)")
    needed = {}
    for variant in ("plain", "importance_sampling"):
        hits = [r["samples"] for r in rows if r["variant"] == variant and r["success_rate"] >= args.target]
        needed[variant] = min(hits) if hits else None
    result = {
        "scenario": "two-agents",
        "overrides": base,
        "trials": args.trials,
        "target": args.target,
        "rows": rows,
        "samples_needed": needed,
    }
    print(f"samples needed for {args.target:.0%}: {needed}")
    write_results(RESULTS / "importance_sampling.json", result)


if __name__ == "__main__":
    main()
