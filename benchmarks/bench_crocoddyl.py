"""nspi_sym's iLQR against crocoddyl on crocoddyl's own unicycle problem.

crocoddyl's ``ActionModelUnicycle``: x = (p_x, p_y, θ), u = (v, ω),
x_{t+1} = x_t + Δt (v cos θ, v sin θ, ω), node cost ½‖r‖² with r = [w_x x; w_u u],
terminal cost ½‖w_x x‖², weights (w_x, w_u) = (10, 1), Δt = 0.1, H = 100, x0 = (−1, −1, 1).
The same problem is written as an :class:`nspi_sym.controllers.ilqr.OptimalControlProblem`; the script
first checks that both models give the same next states and costs on random points, then
solves both from zero inputs and compares the optimal costs and the time per iteration
(solve time / iterations, median of ``--repeat`` solves; crocoddyl's FDDP and DDP, measured
in the same run).

Optional dependency: ``pip install crocoddyl`` (the ``bench`` extra). Without it the script
says so and exits with status 0.

    python benchmarks/bench_crocoddyl.py [--repeat 200] [--out benchmarks/results/crocoddyl.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import casadi as ca
import numpy as np

from nspi_sym.controllers.ilqr import ILQRSolver, OptimalControlProblem

HERE = os.path.dirname(os.path.abspath(__file__))
X0 = np.array([-1.0, -1.0, 1.0])
H = 100


def nspi_problem(dt: float, w_x: float, w_u: float) -> OptimalControlProblem:
    x = ca.SX.sym("x", 3)
    u = ca.SX.sym("u", 2)
    x_next = x + dt * ca.vertcat(u[0] * ca.cos(x[2]), u[0] * ca.sin(x[2]), u[1])
    running = 0.5 * (w_x**2 * ca.sumsqr(x) + w_u**2 * ca.sumsqr(u))
    terminal = 0.5 * w_x**2 * ca.sumsqr(x)
    return OptimalControlProblem(x, u, x_next, running, terminal, name="crocoddyl_unicycle")


def check_same_model(crocoddyl, model, problem) -> float:
    """Largest difference between crocoddyl's and our next state / node cost on random points."""
    rng = np.random.default_rng(0)
    data = model.createData()
    F = problem.dynamics_function()
    l, phi = problem.cost_functions()
    worst = 0.0
    for _ in range(50):
        x, u = rng.standard_normal(3), rng.standard_normal(2)
        model.calc(data, x, u)
        worst = max(
            worst,
            float(np.max(np.abs(np.asarray(F(x, u, [])).ravel() - data.xnext))),
            abs(float(l(x, u, [])) - data.cost),
        )
        model.calc(data, x)  # terminal node
        worst = max(worst, abs(float(phi(x, [])) - data.cost))
    return worst


def time_crocoddyl(crocoddyl, problem, solver_cls, repeat: int) -> dict:
    solver = solver_cls(problem)
    per_iter, iters, cost = [], None, None
    for r in range(repeat + 1):
        xs = [X0.copy() for _ in range(H + 1)]
        us = [np.zeros(2) for _ in range(H)]
        t0 = time.perf_counter()
        solver.solve(xs, us, 100, False)
        elapsed = time.perf_counter() - t0
        if r == 0:
            continue  # warm-up
        iters, cost = solver.iter, solver.cost
        per_iter.append(elapsed / max(1, solver.iter))
    return {
        "cost": float(cost),
        "iterations": int(iters),
        "ms_per_iteration": float(np.median(per_iter) * 1e3),
        "ms_per_solve": float(np.median(per_iter) * iters * 1e3),
    }


def time_nspi(solver: ILQRSolver, repeat: int) -> dict:
    per_iter, res = [], None
    for r in range(repeat + 1):
        res = solver.solve(X0)
        if r == 0:
            continue
        per_iter.append(res.time_s / max(1, res.iterations))
    return {
        "cost": float(res.cost),
        "iterations": int(res.iterations),
        "reason": res.reason,
        "ms_per_iteration": float(np.median(per_iter) * 1e3),
        "ms_per_solve": float(np.median(per_iter) * res.iterations * 1e3),
        "U": res.U,
        "X": res.X,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=200, help="timed solves per solver")
    ap.add_argument("--out", default=os.path.join(HERE, "results", "crocoddyl.json"))
    args = ap.parse_args(argv)
    try:
        import crocoddyl
    except ImportError:
        print("bench_crocoddyl: crocoddyl is not installed (pip install crocoddyl, or the 'bench' extra); skipping")
        return 0
    model = crocoddyl.ActionModelUnicycle()
    w_x, w_u = (float(w) for w in model.costWeights)
    dt = float(model.dt)
    problem = nspi_problem(dt, w_x, w_u)
    model_diff = check_same_model(crocoddyl, model, problem)
    if model_diff > 1e-12:
        print(f"bench_crocoddyl: the two unicycle models differ by {model_diff:g}; not comparable", file=sys.stderr)
        return 1
    shooting = crocoddyl.ShootingProblem(X0, [model] * H, model)
    fddp = time_crocoddyl(crocoddyl, shooting, crocoddyl.SolverFDDP, args.repeat)
    ddp = time_crocoddyl(crocoddyl, shooting, crocoddyl.SolverDDP, args.repeat)
    # iLQR run to convergence; tolerances tight enough to reach crocoddyl's optimum to 1e-9
    solver = ILQRSolver(problem, H, cost_tolerance=1e-12, gradient_tolerance=1e-9)
    ours = time_nspi(solver, args.repeat)
    # crocoddyl's own evaluation of our trajectory: the same number by its definition of the cost
    shooting.calc([x for x in ours["X"]], [u for u in ours["U"]])
    croc_eval = float(sum(d.cost for d in shooting.runningDatas) + shooting.terminalData.cost)
    rel = abs(ours["cost"] - fddp["cost"]) / abs(fddp["cost"])
    ratio = ours["ms_per_iteration"] / fddp["ms_per_iteration"]
    result = {
        "problem": {
            "model": "crocoddyl.ActionModelUnicycle",
            "cost_weights": [w_x, w_u],
            "dt": dt,
            "horizon": H,
            "x0": X0.tolist(),
            "model_max_difference": model_diff,
        },
        "crocoddyl_version": crocoddyl.__version__,
        "repeat": args.repeat,
        "crocoddyl_fddp": fddp,
        "crocoddyl_ddp": ddp,
        "nspi_ilqr": {k: v for k, v in ours.items() if k not in ("U", "X")},
        "nspi_cost_evaluated_by_crocoddyl": croc_eval,
        "relative_cost_difference_vs_fddp": rel,
        "time_ratio_vs_fddp": ratio,
        "targets": {"relative_cost_difference_max": 1e-6, "time_ratio_max": 3.0},
        "pass": bool(rel <= 1e-6 and ratio <= 3.0),
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(result, fh, indent=2)
    print(
        f"crocoddyl {crocoddyl.__version__} FDDP: cost {fddp['cost']:.10f}, {fddp['iterations']} iterations, "
        f"{fddp['ms_per_iteration']:.4f} ms/iteration (DDP {ddp['ms_per_iteration']:.4f})"
    )
    print(
        f"nspi_sym iLQR:        cost {ours['cost']:.10f}, {ours['iterations']} iterations, "
        f"{ours['ms_per_iteration']:.4f} ms/iteration ({ours['reason']})"
    )
    print(f"relative cost difference {rel:.2e} (target <= 1e-6), time ratio iLQR/FDDP {ratio:.2f} (target <= 3)")
    print(f"wrote {args.out}")
    return 0 if result["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
