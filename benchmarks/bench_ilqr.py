"""iLQR benchmarks: time per iteration, solution quality against L-BFGS-B, closed-loop comparison.

1. ``iteration``: one iLQR iteration (backward pass + forward pass with line search) of the
   receding-horizon problem of the goal level, H = 100, median of ``--repeat`` iterations
   from the same trajectory (:func:`nspi_sym.controllers.ilqr.bench_ilqr_iter`): the single agent at its
   start and near the obstacle, the two agents at their start. Target: single agent ≤ 2 ms.
2. ``lbfgsb``: the single agent with the obstacle moved far away (no activation switch),
   goal by iLQR, H = 100, from several start states: iLQR's final cost against scipy's
   L-BFGS-B on the same discretised problem (objective and gradient by CasADi's reverse-mode
   AD through the rollout, independent of the iLQR backward pass). Target: within 1 %.
3. ``closed_loop``: both paper scenarios, full duration, PD / PI / iLQR in the hierarchy /
   whole-problem iLQR through :mod:`nspi_sym.campaigns.trial` (the campaign's own metrics: success,
   final error, minimum clearance, ms per control step). PI at the paper's settings costs
   about 1.3 s per single-agent step (≈ 11 min per trial) on the 2-core machine, so the
   single-agent PI row uses ``--pi-samples`` samples and a ``--pi-horizon`` step receding
   horizon (both stated in the row); the two-agent PI row uses the paper's settings.

Timings are medians of one run on a shared 2-core machine; compare ratios within a run.

    python benchmarks/bench_ilqr.py [--repeat 200] [--trials 5] [--pi-trials 3] [--skip closed_loop]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
from scipy.optimize import minimize

from nspi_sym import scenarios
from nspi_sym.campaigns import json_output, provenance, summary, trial
from nspi_sym.campaigns.spec import trial_seed
from nspi_sym.codegen.compile import BufferedCall, compile_function
from nspi_sym.commands.bench import bench_ilqr_iter, bind_setup
from nspi_sym.controllers.ilqr import objective_function

HERE = os.path.dirname(os.path.abspath(__file__))
SECTIONS = ("iteration", "lbfgsb", "closed_loop")


def iteration_section(repeat: int) -> dict:
    cases = [
        ("single-agent", None, "start (0, 0, 1, 0)"),
        ("single-agent", [12.0, 0.5, 1.0, 0.0], "obstacle task active"),
        ("single-agent", [14.0, 3.0, 1.5, 0.3], "beside the obstacle"),
        ("two-agents", None, "start"),
    ]
    out = []
    for scenario, state, label in cases:
        r = bench_ilqr_iter(scenario, horizon=100, repeat=repeat, state=state)
        r["state"] = state
        r["label"] = label
        out.append(r)
        print(
            f"  {scenario:13s} {label:22s} H=100: {r['median_ms']:.4f} ms/iteration "
            f"(full solve {r['iterations']} iterations, {r['solve_ms']:.3f} ms, {r['reason']})"
        )
    single = [r["median_ms"] for r in out if r["scenario"] == "single-agent"]
    return {"cases": out, "target_ms": 2.0, "pass": bool(max(single) <= 2.0)}


def lbfgsb_section() -> dict:
    states = [[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 1.0, 2.5], [5.0, -3.0, 2.0, -2.0], [-10.0, 8.0, 0.0, 1.0]]
    setup = scenarios.get("single-agent").build(
        "ilqr", {"obstacle_centre": [1000.0, 1000.0], "ilqr.horizon": 100, "ilqr.max_iterations": 200}
    )
    out = []
    for state in states:
        policy, x0 = bind_setup(setup, state=state)
        solver = policy.solver
        solver.solve(x0, None, policy.P)  # warm-up
        res = solver.solve(x0, None, policy.P)
        call = BufferedCall(compile_function(objective_function(solver.problem, solver.horizon)))
        n_calls = [0]

        def fun(z, x0=x0, P=policy.P, call=call, n_calls=n_calls):
            n_calls[0] += 1
            J, dJ = call(x0, z, P)
            return float(J[0]), dJ.copy()

        t0 = time.perf_counter()
        ref = minimize(
            fun,
            np.zeros(solver.horizon * 2),
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": 50000, "maxfun": 100000, "ftol": 1e-15, "gtol": 1e-10},
        )
        t_ref = time.perf_counter() - t0
        rel = (res.cost - ref.fun) / abs(ref.fun)
        row = {
            "state": state,
            "ilqr_cost": res.cost,
            "ilqr_iterations": res.iterations,
            "ilqr_reason": res.reason,
            "ilqr_ms": res.time_s * 1e3,
            "lbfgsb_cost": float(ref.fun),
            "lbfgsb_iterations": int(ref.nit),
            "lbfgsb_evaluations": n_calls[0],
            "lbfgsb_ms": t_ref * 1e3,
            "relative_difference": rel,
        }
        out.append(row)
        print(
            f"  from {state}: iLQR {res.cost:.8f} ({res.iterations} it, {res.time_s * 1e3:.2f} ms), "
            f"L-BFGS-B {ref.fun:.8f} ({ref.nit} it, {t_ref * 1e3:.1f} ms): (iLQR − L-BFGS-B)/L-BFGS-B = {rel:.2e}"
        )
    return {
        "horizon": 100,
        "cases": out,
        "target_relative": 0.01,
        "pass": bool(all(r["relative_difference"] <= 0.01 for r in out)),
    }


def closed_loop_rows(trials: int, pi_trials: int, pi_samples: int, pi_horizon: int) -> list[tuple]:
    """(scenario, controller, overrides, trials, label) of the comparison."""
    rows = []
    for sc in ("single-agent", "two-agents"):
        rows += [
            (sc, "pd", {}, 1, "PD (deterministic)"),
            (sc, "ilqr", {}, 1, "iLQR in hierarchy, H=100, zero initial guess (deterministic)"),
            (sc, "ilqr", {"ilqr.initial_noise": 0.1}, trials, "iLQR in hierarchy, H=100, initial noise 0.1"),
            (
                sc,
                "ilqr",
                {"ilqr.initial_noise": 0.1, "activation": "smooth"},
                trials,
                "iLQR in hierarchy, H=100, initial noise 0.1, smooth activation",
            ),
            (sc, "ilqr-whole", {}, 1, "whole-problem iLQR, H=100 (deterministic)"),
            (sc, "ilqr-whole", {"ilqr.initial_noise": 0.1}, trials, "whole-problem iLQR, H=100, initial noise 0.1"),
        ]
        if sc == "single-agent":
            rows += [
                (
                    sc,
                    "ilqr",
                    {"ilqr.initial_noise": 0.1, "ilqr.horizon": 300},
                    trials,
                    "iLQR in hierarchy, H=300, initial noise 0.1",
                ),
                (
                    sc,
                    "ilqr-whole",
                    {"ilqr.initial_noise": 0.1, "ilqr.horizon": 300},
                    trials,
                    "whole-problem iLQR, H=300, initial noise 0.1",
                ),
            ]
            if pi_trials:
                rows.append(
                    (
                        sc,
                        "pi",
                        {"pi.samples": pi_samples, "pi.horizon": pi_horizon},
                        pi_trials,
                        f"PI, M={pi_samples}, receding H={pi_horizon} (reduced from the paper's 10^4, shrinking)",
                    )
                )
        elif pi_trials:
            rows.append((sc, "pi", {}, pi_trials, "PI, paper's settings (M=10^4, shrinking horizon)"))
    return rows


def closed_loop_section(trials: int, pi_trials: int, pi_samples: int, pi_horizon: int, seed: int = 0) -> dict:
    out = []
    for scenario, controller, overrides, n, label in closed_loop_rows(trials, pi_trials, pi_samples, pi_horizon):
        ok, why = trial.controller_available(controller)
        if not ok:
            print(f"  {scenario} {label}: skipped ({why})")
            continue
        metrics, ms = [], []
        t0 = time.perf_counter()
        for i in range(n):
            task = {
                "scenario": scenario,
                "controller": controller,
                "overrides": overrides,
                "index": i,
                "trial_seed": trial_seed(seed, i),
            }
            arrays = trial.run_trial(task)["arrays"]
            metrics.append(summary.trial_metrics(arrays))
            ms.append(np.asarray(arrays["controller_ms"], dtype=float))
            iters = arrays.get(
                "stats_goal.iterations", arrays.get("stats_centroid.iterations", arrays.get("stats_whole.iterations"))
            )
        wall = time.perf_counter() - t0
        ms = np.concatenate(ms)
        clear = [m["min_clearance"] for m in metrics]
        row = {
            "scenario": scenario,
            "controller": controller,
            "overrides": overrides,
            "label": label,
            "trials": n,
            "success_rate": float(np.mean([m["success"] for m in metrics])),
            "final_error_mean": float(np.mean([m["final_error"] for m in metrics])),
            "final_error_max": float(np.max([m["final_error"] for m in metrics])),
            "min_clearance": float(np.min(clear)),
            "collisions": int(sum(m["collided"] for m in metrics)),
            "ms_per_step_median": float(np.median(ms)),
            "ms_per_step_p95": float(np.percentile(ms, 95)),
            "iterations_mean": None if iters is None else float(np.mean(iters)),
            "wall_s": wall,
        }
        out.append(row)
        print(
            f"  {scenario:13s} {label:70s} success {row['success_rate']:.0%} final error "
            f"{row['final_error_mean']:.2f} m, min clearance {row['min_clearance']:.2f} m, "
            f"{row['ms_per_step_median']:.3f} ms/step"
        )
    return {"seed": seed, "rows": out}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=200, help="timed iterations per case")
    ap.add_argument("--trials", type=int, default=5, help="seeds per stochastic (initial-noise) controller")
    ap.add_argument("--pi-trials", type=int, default=3, help="seeds per PI row (0 = no PI rows)")
    ap.add_argument("--pi-samples", type=int, default=1000, help="single-agent PI samples (reduced)")
    ap.add_argument("--pi-horizon", type=int, default=300, help="single-agent PI receding horizon (steps)")
    ap.add_argument("--skip", action="append", default=[], choices=SECTIONS, help="skip a section (repeatable)")
    ap.add_argument("--out", default=os.path.join(HERE, "results", "ilqr.json"))
    args = ap.parse_args(argv)
    result = {
        "machine": provenance.machine(),
        "versions": provenance.versions(),
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    ok = True
    if "iteration" not in args.skip:
        print("iteration time (backward + forward with line search), H = 100:")
        result["iteration"] = iteration_section(args.repeat)
        ok &= result["iteration"]["pass"]
    if "lbfgsb" not in args.skip:
        print("solution quality against L-BFGS-B (single agent, obstacle far away):")
        result["lbfgsb"] = lbfgsb_section()
        ok &= result["lbfgsb"]["pass"]
    if "closed_loop" not in args.skip:
        print("closed loop, both paper scenarios:")
        result["closed_loop"] = closed_loop_section(args.trials, args.pi_trials, args.pi_samples, args.pi_horizon)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    previous = {}
    if args.skip and os.path.exists(args.out):
        with open(args.out) as fh:
            previous = json.load(fh)  # keep sections not rerun
    previous.update(result)
    with open(args.out, "w") as fh:
        json.dump(json_output.clean_json(previous), fh, indent=2)
    print(f"wrote {args.out}; targets {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
