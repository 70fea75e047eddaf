"""A small coordinate sweep of the MPPI baseline's settings per paper scenario.

For each scenario, start from its ``mppi.*`` defaults, then for each parameter in turn
(noise variance ŝ², control cost weight α of the temperature λ = α ŝ², horizon H, collision
penalty weight and margin, terminal weight) try each value of its ladder with the best values found so far for the others, and
keep the value with the most successes (ties: the smaller mean final error). Every setting
runs the same seeded trials (``trial_seed(seed, i)``), so settings are compared on the same
noise draws. Writes benchmarks/results/mppi_sweep.json: every setting tried with its success
count, collisions, final errors, minimum clearance, input rate and ms per step, and the best
setting per scenario.

Usage: python benchmarks/bench_mppi_sweep.py [--scenarios single-agent,two-agents]
       [--trials N] [--seed S] [--workers W] [--quick]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time

import numpy as np
from results_io import RESULTS, write_results

# parameter -> values tried, per scenario (the scenario default is always included); every
# scenario tries the same noise variances and control cost weights
SAMPLING = {"mppi.noise_variance": [0.25, 1.0, 4.0], "mppi.alpha": [0.1, 1.0, 10.0]}
LADDERS = {
    "single-agent": {
        **SAMPLING,
        "mppi.horizon": [100, 300],
        "mppi.obstacle_weight": [10.0, 100.0, 1000.0],
        "mppi.margin": [1.0, 2.0, 4.0],
        "mppi.terminal_weight": [0.07, 1.0, 10.0],
    },
    "two-agents": {
        **SAMPLING,
        "mppi.horizon": [10, 30, 60],
        "mppi.obstacle_weight": [10.0, 100.0, 1000.0],
        "mppi.margin": [1.0, 2.0, 4.0],
        "mppi.terminal_weight": [0.04, 1.0, 10.0],
    },
    "planar-arm": {
        **SAMPLING,
        "mppi.horizon": [50, 100, 200],
        "mppi.obstacle_weight": [100.0, 1000.0, 10000.0],
        "mppi.margin": [0.1, 0.2, 0.35],
        "mppi.terminal_weight": [10.0, 100.0, 1000.0],
    },
    "platoon": dict(SAMPLING),
}


def _trial(job):
    scenario, values, seed = job
    from nspi_sym.campaigns.summary import input_smoothness, trial_metrics
    from nspi_sym.campaigns.trial import build_setup, simulate_setup, trial_arrays

    setup = build_setup(scenario, "mppi", {**values, "sampler.threads": 1})
    try:
        arrays = trial_arrays(setup, simulate_setup(setup, "mppi", seed))
    except FloatingPointError:
        return {"success": False, "collided": False, "final_error": None, "min_clearance": None, "diverged": True}
    m = trial_metrics(arrays)
    m["ms_median"] = float(np.median(arrays["controller_ms"]))
    m["rate_mean"] = input_smoothness([arrays])["mean"]
    return m


def evaluate(pool, scenario, values, seeds) -> dict:
    t0 = time.perf_counter()
    ms = pool.map(_trial, [(scenario, values, s) for s in seeds])
    errs = [m["final_error"] for m in ms if m["final_error"] is not None]
    clear = [m["min_clearance"] for m in ms if m["min_clearance"] is not None]
    return {
        "values": dict(values),
        "trials": len(seeds),
        "successes": int(sum(m["success"] for m in ms)),
        "collisions": int(sum(m["collided"] for m in ms)),
        "diverged": int(sum(m.get("diverged", False) for m in ms)),
        "final_error_mean": float(np.mean(errs)) if errs else None,
        "final_errors": [m["final_error"] for m in ms],
        "min_clearance": float(np.min(clear)) if clear else None,
        "input_rate_mean": float(np.mean([m["rate_mean"] for m in ms if m.get("rate_mean") is not None] or [np.nan])),
        "ms_per_step_median": float(np.median([m["ms_median"] for m in ms if "ms_median" in m] or [np.nan])),
        "seconds": time.perf_counter() - t0,
    }


def run(pool, scenario, values, seeds, cache, rows) -> dict:
    """``evaluate`` once per distinct setting (the sweep revisits its current best)."""
    key = tuple(sorted(values.items()))
    if key not in cache:
        cache[key] = r = evaluate(pool, scenario, values, seeds)
        rows.append(r)
        print(
            f"{scenario} {values}: {r['successes']}/{r['trials']}, collisions {r['collisions']}, "
            f"final error {r['final_error_mean']}, {r['ms_per_step_median']:.1f} ms/step",
            flush=True,
        )
    return cache[key]


def score(row) -> tuple:
    err = row["final_error_mean"]
    return (row["successes"], -(err if err is not None else np.inf))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", default="single-agent,two-agents")
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="only the first two parameters of each ladder (ŝ², α)")
    ap.add_argument(
        "--try",
        dest="extra",
        action="append",
        default=[],
        metavar="JSON",
        help="also evaluate this setting (on top of the scenario defaults), e.g. '{\"mppi.margin\": 0.35}'; "
        "recorded under 'extra'",
    )
    ap.add_argument("--no-sweep", action="store_true", help="evaluate only the --try settings (keep the stored sweep)")
    args = ap.parse_args()
    from nspi_sym import scenarios
    from nspi_sym.campaigns.spec import trial_seed

    seeds = [trial_seed(args.seed, i) for i in range(args.trials)]
    path = RESULTS / "mppi_sweep.json"
    out = json.loads(path.read_text()) if path.exists() else {"scenarios": {}}
    out["method"] = __doc__.split("\n\n")[1]
    ctx = mp.get_context("spawn")
    with ctx.Pool(args.workers) as pool:
        for scenario in args.scenarios.split(","):
            defaults = scenarios.get(scenario).values()
            best = {k: defaults[k] for k in LADDERS[scenario]}
            rows, cache = [], {}
            extra = [run(pool, scenario, json.loads(text), seeds, cache, []) for text in args.extra]
            if args.no_sweep:
                out["scenarios"].setdefault(scenario, {})["extra"] = extra
                write_results(path, out)
                continue
            ladder = list(LADDERS[scenario].items())[: 2 if args.quick else None]
            for name, ladder_values in ladder:
                tried = sorted({*ladder_values, best[name]})
                results = [(v, run(pool, scenario, {**best, name: v}, seeds, cache, rows)) for v in tried]
                best[name] = max(results, key=lambda vr: score(vr[1]))[0]
            final = run(pool, scenario, best, seeds, cache, rows)
            out["scenarios"][scenario] = {
                "trials": args.trials,
                "seed": args.seed,
                "swept": [name for name, _ in ladder],
                "best": best,
                "best_result": final,
                "rows": rows,
                "extra": extra,
            }
            print(f"{scenario}: best {best}: {final['successes']}/{final['trials']}", flush=True)
            write_results(path, out)  # after each scenario: a later run of other scenarios keeps this one


if __name__ == "__main__":
    main()
