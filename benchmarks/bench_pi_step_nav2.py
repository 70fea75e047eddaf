"""One path-integral control step at Nav2's benchmark size (M = 2048, H = 100), single agent,
at 1 and 2 sampler threads (``nspi bench pi-step``), with float64 and float32 rollouts
(``PathIntegral(precision=...)``), next to Nav2's published figure.

Context, not a same-machine claim: MPPI-Generic's published comparison times Nav2's CPU MPPI
controller at 2048 samples × 100 steps in 6.74 ms on an i9-13900K (9.50 ms on a Ryzen 5 5600X),
for a differential-drive robot with a costmap; our step rolls out the whole hierarchy
(obstacle PD, projector, goal cost) of the paper's unicycle. The machine's 1-minute load
average is recorded before and after: other programs share the cores, and their load
inflates these times. Writes benchmarks/results/pi_step_nav2.json.

Usage: python benchmarks/bench_pi_step_nav2.py [--repeat R] [--rounds N]
"""

from __future__ import annotations

import argparse
import os

import numpy as np
from results_io import RESULTS, host, write_results

from nspi_sym.commands.bench import bench_pi_step

NAV2 = {
    "median_ms": 6.74,
    "samples": 2048,
    "horizon": 100,
    "cpu": "Intel i9-13900K",
    "also": "9.50 ms on a Ryzen 5 5600X",
    "source": "MPPI-Generic's published CPU/GPU comparison (Nav2's CPU MPPI controller)",
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=50, help="timed steps per round")
    ap.add_argument("--rounds", type=int, default=3, help="rounds per thread count, interleaved")
    args = ap.parse_args()
    load_before = os.getloadavg()[0]
    configs = [(threads, precision) for precision in ("float64", "float32") for threads in (1, 2)]
    rounds: dict[tuple[int, str], list[dict]] = {c: [] for c in configs}
    for _ in range(args.rounds):  # interleaved, so a load change affects every configuration alike
        for threads, precision in configs:
            r = bench_pi_step(
                "single-agent",
                samples=2048,
                horizon=100,
                repeat=args.repeat,
                threads=threads,
                overrides={"sampler.precision": precision},
            )
            rounds[threads, precision].append(r)
            print(f"{precision} threads {threads}: median {r['median_ms']:.2f} ms, p95 {r['p95_ms']:.2f} ms")
    results = {
        "scenario": "single-agent",
        "samples": 2048,
        "horizon": 100,
        "repeat": args.repeat,
        "rounds": args.rounds,
        "machine": host(),
        "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},
        "note": "the machine was shared with other jobs (see load_average_1min); times are upper bounds",
        "nav2_published": NAV2,
    }
    for (threads, precision), rs in rounds.items():
        med = float(np.median([r["median_ms"] for r in rs]))
        results[f"threads_{threads}" if precision == "float64" else f"float32_threads_{threads}"] = {
            "median_ms": med,  # median over rounds of each round's median
            "best_round_median_ms": float(min(r["median_ms"] for r in rs)),
            "p95_ms": float(np.median([r["p95_ms"] for r in rs])),
            "sample_steps_per_s": 2048 * 100 / (med / 1e3),
            "backend": rs[0]["backend"],
            "ratio_to_nav2_published": med / NAV2["median_ms"],
        }
    write_results(RESULTS / "pi_step_nav2.json", results)


if __name__ == "__main__":
    main()
