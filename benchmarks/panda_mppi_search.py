"""The small search behind panda-reach's MPPI defaults: plain MPPI on the Panda past the wall.

MPPI samples the whole arm's input (no hierarchy) with the tasks as costs
(:mod:`nspi_sym.controllers.mppi`): the end effector's goal error (running weight w_g, terminal
w_T), the collision spheres' clearance penalty w_o Σ max(0, m − c_i)² (margin m = the collision
task's activation threshold) and, with w_t, the joint-limit margins (charged where the limit
rows are active) and the posture error. Budget as panda-reach's realtime preset: M = 384 float32
rollouts of H = 50 steps, the weights' ESS held at 0.1·M. Grid: ŝ² x α x w_T x w_t, two trials
each (seeds 0, 1) on the design model, which MuJoCo with the design joint properties follows to
1e-13 rad. Recorded per point: the final distance to the target (m), the smallest clearance of
the protected spheres (m), the smallest joint-limit margin (rad). Writes
``benchmarks/results/panda_mppi_search.json``; the point with the most trials within the
tolerance and clear of the wall, then the smallest mean final distance, is panda-reach's MPPI
default.

    python benchmarks/panda_mppi_search.py [--seeds 0 1]
"""

from __future__ import annotations

import argparse
import itertools
import os
import time
import warnings

import numpy as np
from results_io import RESULTS, write_results

GRID = {
    "goal_weight": [1000.0, 3000.0, 10000.0],
    "terminal_weight": [1e4, 1e5],
    "horizon": [25, 50],
}
# found first by a few single trials (seed 0): ŝ² = 0.1 and α = 10 stall 6–9 cm short, an
# obstacle weight of 10⁴ lets the hand into the wall (−1.5 cm), 10⁵ keeps it out
FIXED = {"samples": 384, "noise_variance": 0.02, "alpha": 1.0, "obstacle_weight": 1e5, "margin": 0.05,
         "task_weight": 0.0, "ess_target": 0.1, "precision": "float32"}  # fmt: skip
TOLERANCE = 0.02  # m, panda-reach's


def run(point: dict, seed: int) -> dict:
    from nspi_sym import scenarios
    from nspi_sym.campaigns.presets import apply_preset
    from nspi_sym.controllers.mppi import simulate_mppi
    from nspi_sym.scenarios.panda_reach import JOINT_MARGIN_METRIC

    scenario = scenarios.get("panda-reach")
    values, _ = apply_preset(scenario, "realtime", {})
    setup = scenario.build("pd", values)
    options = {**FIXED, **point}
    lam = options.pop("alpha") * options["noise_variance"]
    start = time.perf_counter()
    try:
        r = simulate_mppi(setup, seed=seed, lam=lam, **options)
    except FloatingPointError as exc:
        return {"seed": seed, "diverged": str(exc)[:200]}
    goal = r.level_names.index(setup.goal_level)
    margin = np.asarray(setup.margins[JOINT_MARGIN_METRIC].map(len(r.x))(r.x.T))
    return {
        "seed": seed,
        "final_distance_m": float(r.errors[-1, goal]),
        "min_clearance_m": r.min_clearance,
        "min_joint_margin_rad": float(margin.min()),
        "wall_s": time.perf_counter() - start,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="*", default=[0, 1])
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from nspi_sym.campaigns.provenance import machine, versions

    load_before = os.getloadavg()
    rows = []
    for combo in itertools.product(*GRID.values()):
        point = dict(zip(GRID, combo))
        trials = [run(point, seed) for seed in args.seeds]
        distances = [t.get("final_distance_m", np.inf) for t in trials]
        good = sum(t.get("final_distance_m", np.inf) <= TOLERANCE and t["min_clearance_m"] > 0 for t in trials)
        rows.append({**point, "trials": trials, "mean_final_distance_m": float(np.mean(distances)),
                     "successes": int(good)})  # fmt: skip
        print(point, [round(d, 4) for d in distances], good, flush=True)
    best = min(rows, key=lambda r: (-r["successes"], r["mean_final_distance_m"]))
    write_results(
        RESULTS / "panda_mppi_search.json",
        {"what": "panda-reach plain MPPI, grid search on the design model (realtime budget)", "fixed": FIXED, "tolerance_m": TOLERANCE,
         "grid": GRID, "seeds": args.seeds, "rows": rows, "best": {k: best[k] for k in GRID},
         "machine": machine(), "versions": versions(), "load": {"before": load_before, "after": os.getloadavg()}},
    )  # fmt: skip


if __name__ == "__main__":
    main()
