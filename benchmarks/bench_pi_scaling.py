"""Time per path-integral control step for platoons of 1, 4, 16 and 32 unicycles.

Hierarchy per platoon: obstacle avoidance per agent (PD), centroid to the goal (PI),
spacing/formation (PD, for N ≥ 2). One PI step, M = 10⁴, H = 100, from the start.
Target: time grows at most linearly with the number of agents. Writes
benchmarks/results/pi_scaling.json. Usage: python benchmarks/bench_pi_scaling.py [--repeat R]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
from pathlib import Path


from nspi_sym.path_integral import bench_pi_step


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--agents", default="1,2,4,8,16")
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--horizon", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rows = []
    for n in [int(v) for v in args.agents.split(",")]:
        scenario, overrides = ("single-agent", {}) if n == 1 else ("platoon", {"agents": n})
        r = bench_pi_step(scenario, samples=args.samples, horizon=args.horizon, repeat=args.repeat, overrides=overrides)
        r["agents"] = n
        from nspi_sym import scenarios

        setup = scenarios.get(scenario).build("pi", {**overrides, "samples": 16})
        level = setup.hierarchy.external_levels[0]
        r["backend"] = level.controller.bind(setup.hierarchy, level.index).backend
        r["step_instructions"] = setup.hierarchy.function("u", [setup.hierarchy.u]).n_instructions()
        rows.append(r)
        print(f"{n:3d} agents: median {r['median_ms']:9.1f} ms  ({r['median_ms'] / n:7.1f} ms per agent), "
              f"{r['step_instructions']} instructions in u, {r['backend']} backend", flush=True)
    per_agent = [r["median_ms"] / r["agents"] for r in rows]
    result = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "rows": rows,
        "ms_per_agent": per_agent,
        "at_most_linear": bool(per_agent[-1] <= per_agent[1] * 1.1) if len(rows) > 2 else None,
        "note": "at_most_linear compares ms per agent at the largest platoon with that at the second size (10% slack)",
    }
    out = Path(__file__).parent / "results" / "pi_scaling.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
