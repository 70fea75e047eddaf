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
import json
import os
import platform
import time
from pathlib import Path


from nspi_sym import scenarios
from nspi_sym.path_integral import bench_pi_step


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--agents", default="1,4,16,32")
    ap.add_argument("--formation", default="chain", choices=("chain", "reference"))
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--horizon", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rows = []
    for n in [int(v) for v in args.agents.split(",")]:
        overrides = {"agents": n, "formation": args.formation}
        setup = scenarios.get("platoon").build("pi", {**overrides, "samples": 16})
        level = setup.hierarchy.external_levels[0]
        start = time.perf_counter()
        bound = level.controller.bind(setup.hierarchy, level.index)  # compiles (or loads) the kernel
        bind_s = time.perf_counter() - start
        r = bench_pi_step("platoon", samples=args.samples, horizon=args.horizon, repeat=args.repeat, overrides=overrides)
        r.update(agents=n, backend=bound.backend, bind_s=round(bind_s, 2),
                 input_instructions=setup.hierarchy.function("u", [setup.hierarchy.u]).n_instructions())
        rows.append(r)
        print(f"{n:3d} agents: median {r['median_ms']:9.1f} ms  ({r['median_ms'] / n:7.1f} ms per agent), "
              f"{r['input_instructions']} instructions in u, {r['backend']} backend, bind {bind_s:.1f} s", flush=True)
    per_agent = [r["median_ms"] / r["agents"] for r in rows]
    result = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "settings": {"samples": args.samples, "horizon": args.horizon, "repeat": args.repeat, "formation": args.formation},
        "rows": rows,
        "ms_per_agent": per_agent,
        "time_ratio_largest_to_second": rows[-1]["median_ms"] / rows[1]["median_ms"] if len(rows) > 2 else None,
        "agent_ratio_largest_to_second": rows[-1]["agents"] / rows[1]["agents"] if len(rows) > 2 else None,
        "at_most_linear": bool(per_agent[-1] <= per_agent[1] * 1.1) if len(rows) > 2 else None,
        "note": "at_most_linear compares ms per agent at the largest platoon with that at the second size (10% slack); "
                "the first size mostly measures the fixed cost of a step (noise, weights, Python)",
    }
    suffix = "" if args.formation == "chain" else f"_{args.formation}"
    out = Path(__file__).parent / "results" / f"pi_scaling{suffix}.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
