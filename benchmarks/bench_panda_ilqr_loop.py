"""The Panda reach's iLQR level inside the control loop: wall time per control step.

The scenario is ``panda-reach`` built for ``controller="ilqr"``: the end-effector level is an
:class:`nspi_sym.controllers.ilqr.ILQR` over a receding horizon of ``ilqr_horizon`` steps of the
hierarchy's closed loop (joint limits, collision and posture levels PD), warm-started from the
previous step's solution shifted by one. :func:`nspi_sym.simulate` runs it from the scenario's
start for ``--T`` seconds, once per configuration of iterations per control step, and this
script reports the per-step wall time of computing u (``SimulationResult.controller_ms``:
median, p95, max, with and without the first, cold step), the iterations and stop reasons per
step, and the end-effector error at the end, against the target of ≤ 100 ms per step at p95.

The first configuration is the scenario's default (``ilqr_max_iterations``); the others cap the
iterations per step, the real-time-iteration use of a warm-started solver: each control step
refines the shifted previous plan by a few iterations instead of solving to convergence.

    python benchmarks/bench_panda_ilqr_loop.py [--T 1.0] [--iterations 20,3,1] [--out benchmarks/results/panda_ilqr_loop.json]

The first run compiles the level's passes (minutes; cached on disk after that); the compile
time is reported apart and is not in the per-step times.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np
from results_io import RESULTS, write_results

TARGET_P95_MS = 100.0


def with_residual_costs(setup):
    """The setup's hierarchy with its iLQR level's costs given as residuals (the same costs).

    panda-reach's L = w‖e‖² + w_v‖ṗ‖² + w_c‖max(0, d_on − d)‖² and φ = w_T‖e‖² + w_Tv‖ṗ‖²
    (e the end-effector error, ṗ = J(q)v its velocity, d the collision task's distances) are
    ½‖r‖² with r = √2 (√w e, √w_v ṗ, √w_c max(0, d_on − d)) and ½‖r_H‖² likewise, so the iLQR
    level takes their Gauss–Newton Hessian. Checked against the scenario's costs at random states.
    """
    import casadi as ca

    from nspi_sym.controllers.ilqr import ILQR

    h = setup.hierarchy
    levels = h.levels
    k = next(i for i, lv in enumerate(levels) if isinstance(lv.controller, ILQR))
    old = levels[k].controller
    ee, collision = levels[k].task, next(lv.task for lv in levels if lv.task.name == "collision")
    x = h.system.x
    nq = x.numel() // 2
    q, v = x[:nq], x[nq:]
    error = ee.h - ee.params[f"{ee.name}.target"].symbol
    speed = ca.mtimes(ca.jacobian(ee.h, q), v)
    intrusion = ca.fmax(0, collision.params["collision.threshold"].symbol - collision.h)
    names = ("weight", "velocity_weight", "clearance_weight", "terminal_weight", "terminal_velocity_weight")
    w = {name: ca.sqrt(2 * old.params[f"cost.{name}"].symbol) for name in names}
    r = ca.vertcat(w["weight"] * error, w["velocity_weight"] * speed, w["clearance_weight"] * intrusion)
    r_H = ca.vertcat(w["terminal_weight"] * error, w["terminal_velocity_weight"] * speed)
    new = old.replace(running_cost=None, terminal_cost=None, running_residual=r, terminal_residual=r_H)
    check = ca.Function(
        "check",
        [x, h.p],
        [new.running_cost - old.running_cost, new.terminal_cost - old.terminal_cost, old.running_cost],
    )
    rng = np.random.default_rng(0)
    for _ in range(20):
        xs = setup.x0 + np.concatenate([0.3 * rng.standard_normal(nq), rng.standard_normal(nq)])
        dl, dphi, l = (float(z) for z in check(xs, h.params.vector()))
        assert abs(dl) <= 1e-9 * max(1.0, abs(l)) and abs(dphi) <= 1e-9 * max(1.0, abs(l)), (dl, dphi, l)
    return h.with_controllers({k: new})


def run(values: dict, seed: int, residual: bool = False) -> dict:
    import nspi_sym as ns
    from nspi_sym import scenarios
    from nspi_sym.controllers.ilqr import STOP_REASONS

    setup = scenarios.get("panda-reach").build("ilqr", values)
    if residual:
        setup = dataclasses.replace(setup, hierarchy=with_residual_costs(setup))
    names = [level.task.name for level in setup.hierarchy.levels]
    ilqr_levels = [i for i, level in enumerate(setup.hierarchy.levels) if type(level.controller).__name__ == "ILQR"]
    level = names[ilqr_levels[0]]
    res = ns.simulate(setup.hierarchy, setup.x0, setup.T, setup.dt, seed=seed)
    ms = np.asarray(res.controller_ms)
    warm = ms[1:] if ms.size > 1 else ms
    iterations = np.asarray(res.stats[f"{level}.iterations"])
    stops = [STOP_REASONS[int(s)] for s in res.stats[f"{level}.stop"]]
    return {
        "values": values,
        "costs": "residuals (Gauss–Newton Hessian)" if residual else "scalar (exact Hessian)",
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
    ap.add_argument("--horizon", type=int, default=None, help="ilqr_horizon (default: the scenario's)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--costs",
        default="scalar,residual",
        help="cost forms to run: scalar (the scenario's), residual (the same as residuals)",
    )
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
        base["ilqr_horizon"] = args.horizon
    forms = args.costs.split(",")
    # compile (and load) the level's passes once per cost form, outside the timed runs
    compile_s = {}
    for form in forms:
        t0 = time.perf_counter()
        run({**base, "T": 0.02, "ilqr_max_iterations": 1}, args.seed, form == "residual")
        compile_s[form] = time.perf_counter() - t0
    load_before = os.getloadavg()
    rows = {}
    for form in forms:
        for n in counts:
            name = f"{form}_max_iterations_{n}"
            rows[name] = run({**base, "ilqr_max_iterations": n}, args.seed, form == "residual")
            row = rows[name]
            ms = row["step_ms"]
            print(
                f"{form:8s} max_iterations {n:3d}: step {ms['median']:.1f} ms median, {ms['p95']:.1f} p95, {ms['max']:.1f} max "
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
        "seed": args.seed,
        "target_p95_ms": TARGET_P95_MS,
        "runs": rows,
        "pass": any(r["p95_within_target"] for r in rows.values()),
    }
    write_results(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
