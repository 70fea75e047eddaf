"""Time per path-integral control step for platoons of 1, 4, 16 and 32 unicycles.

Hierarchy per platoon (the ``platoon`` scenario): obstacle avoidance per agent (PD), centroid
to the goal (PI), formation between neighbours (PD, for N ≥ 2; ``--formation reference`` keeps
offsets from agent 1 instead, whose solve is O(N³)). One PI step, M = 10⁴, H = 100, from the
start. Target: time grows at most linearly with the number of agents. Also records each
size's instruction count and the compile time of its rollout kernel. Writes
benchmarks/results/pi_scaling.json. Usage: python benchmarks/bench_pi_scaling.py [--repeat R]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from results_io import RESULTS, host, write_results

from nspi_sym import scenarios
from nspi_sym.commands.bench import prepare_pi_step, timing_summary


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--agents", default="1,4,16,32")
    ap.add_argument("--formation", default="chain", choices=("chain", "reference"))
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--horizon", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    sizes = [int(v) for v in args.agents.split(",")]
    prepared = []
    for n in sizes:
        overrides = {"agents": n, "formation": args.formation}
        setup = scenarios.get("platoon").build("pi", {**overrides, "pi.samples": 16})
        start = time.perf_counter()
        step, info = prepare_pi_step("platoon", samples=args.samples, horizon=args.horizon, overrides=overrides)
        prepared.append(
            (
                n,
                step,
                info,
                time.perf_counter() - start,
                setup.hierarchy.function("u", [setup.hierarchy.u]).n_instructions(),
            )
        )
        print(f"{n:3d} agents: compiled and warmed up in {prepared[-1][3]:.1f} s", flush=True)
    # sizes interleaved in every round, so a slow spell of the shared machine hits all of them
    times = {n: [] for n in sizes}
    for _ in range(args.repeat):
        for n, step, *_ in prepared:
            t0 = time.perf_counter()
            step()
            times[n].append((time.perf_counter() - t0) * 1e3)
    rows = []
    for n, _, info, prepare_s, instructions in prepared:
        r = timing_summary(times[n], info)
        r.update(agents=n, prepare_s=round(prepare_s, 2), input_instructions=instructions, times_ms=times[n])
        rows.append(r)
        print(
            f"{n:3d} agents: median {r['median_ms']:9.1f} ms  ({r['median_ms'] / n:7.1f} ms per agent), "
            f"{instructions} instructions in u, {r['backend']} backend",
            flush=True,
        )
    per_agent = [r["median_ms"] / r["agents"] for r in rows]
    # growth exponent b of time ∝ N^b, least squares in log-log over the sizes N ≥ n_min: over
    # N ≥ 4 (N = 1 is mostly the fixed cost of a step: noise set-up, weights, Python) and over
    # N ≥ 8, where the fixed cost no longer flattens the fit

    def growth(n_min: int) -> float | None:
        big = [r for r in rows if r["agents"] >= n_min]
        if len(big) < 2:
            return None
        return float(np.polyfit(np.log([r["agents"] for r in big]), np.log([r["median_ms"] for r in big]), 1)[0])

    exponent, exponent_8 = growth(4), growth(8)
    result = {
        "machine": host(),
        "settings": {
            "samples": args.samples,
            "horizon": args.horizon,
            "repeat": args.repeat,
            "formation": args.formation,
        },
        "rows": rows,
        "ms_per_agent": per_agent,
        "growth_exponent": exponent,
        "growth_exponent_from_8": exponent_8,
        "at_most_linear": bool(max(e for e in (exponent, exponent_8) if e is not None) <= 1.1)
        if exponent is not None
        else None,
        "note": "growth_exponent(_from_8): b of a least-squares fit median_ms ∝ N^b over N >= 4 (>= 8); "
        "at_most_linear: both b <= 1.1 (medians of one run on a shared machine)",
    }
    suffix = "" if args.formation == "chain" else f"_{args.formation}"
    print(
        f"growth exponent {exponent:.2f} (time ∝ N^b over N >= 4)"
        if exponent is not None
        else "growth exponent needs two sizes >= 4"
    )
    write_results(RESULTS / f"pi_scaling{suffix}.json", result)


if __name__ == "__main__":
    main()
