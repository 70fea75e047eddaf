"""nspi_sym's iLQR against crocoddyl's FDDP on a Franka Panda end-effector reaching problem.

The problem (torque level, fingers locked at 0, gravity (0, 0, −9.81) m/s²): x = (q, v) ∈ R¹⁴,
u = τ ∈ R⁷, Δt = 0.01 s, H = 50 steps, from the ready pose at rest to the target
p* = (0.5, 0.2, 0.5) m of the ``panda_hand_tcp`` frame. Both sides integrate with crocoddyl's
``IntegratedActionModelEuler`` scheme, the explicit Euler step of (q, v) with the new velocity
in the position update (a = q̈(x, u)):

    v⁺ = v + Δt a,   q⁺ = q + Δt v⁺,

and both use the costs

    l(x, u) = Δt · ½ (w_p ‖p(q) − p*‖² + w_v ‖v‖² + w_u ‖u‖²),   φ(x) = ½ (w_P ‖p(q) − p*‖² + w_V ‖v‖²),

(w_p, w_v, w_u, w_P, w_V) = (10, 0.1, 1e-3, 1e4, 10). crocoddyl's side is its
``DifferentialActionModelFreeFwdDynamics`` (Pinocchio's ABA with its analytical derivatives)
with frame-translation, state (velocity-weighted) and control residuals; ours is an
:class:`OptimalControlProblem` whose dynamics are :meth:`nspi_sym.robots.Robot.forward_dynamics`
(symbolic CRBA/RNEA and an LᵀDL solve, derivatives by CasADi) solved by :class:`ILQRSolver`.
The script first checks that both give the same next states and costs at random points, then
solves both from the gravity-compensating torques g(q₀) at every step and compares the optimal costs and the time per iteration
(median of ``--repeat`` solves each, in the same run).

Optional dependencies: ``pip install crocoddyl example-robot-data``; without them the script
says so and exits with status 0.

    python benchmarks/bench_panda_ilqr.py [--repeat 20] [--out benchmarks/results/panda_ilqr.json]
"""

from __future__ import annotations

import argparse
import sys
import time

import casadi as ca
import numpy as np
from results_io import RESULTS, write_results

from nspi_sym.controllers.ilqr import ILQRSolver, OptimalControlProblem

H = 50
DT = 0.01
TARGET = np.array([0.5, 0.2, 0.5])
WEIGHTS = {"position": 10.0, "velocity": 0.1, "torque": 1e-3, "terminal_position": 1e4, "terminal_velocity": 10.0}
FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
EE = "panda_hand_tcp"


def nspi_problem(robot) -> OptimalControlProblem:
    n = robot.nq
    x = ca.vertcat(robot.q, robot.v)
    u = ca.SX.sym("tau", n)
    a = robot.forward_dynamics(u)
    v_next = robot.v + DT * a
    x_next = ca.vertcat(robot.q + DT * v_next, v_next)
    e = robot.frame_position(EE) - TARGET
    w = WEIGHTS
    running = (
        DT * 0.5 * (w["position"] * ca.sumsqr(e) + w["velocity"] * ca.sumsqr(robot.v) + w["torque"] * ca.sumsqr(u))
    )
    terminal = 0.5 * (w["terminal_position"] * ca.sumsqr(e) + w["terminal_velocity"] * ca.sumsqr(robot.v))
    return OptimalControlProblem(x, u, x_next, running, terminal, name="panda_reach_ocp")


def crocoddyl_problem(crocoddyl, model, x0):
    """crocoddyl's shooting problem and its running and terminal models.

    Every binding object and array is kept in ``held`` (returned): the models keep references
    that do not own them, and a model whose parts were collected gives garbage or crashes.
    """
    held = [model]
    keep = held.append

    def k(obj):
        keep(obj)
        return obj

    state = k(crocoddyl.StateMultibody(model))
    actuation = k(crocoddyl.ActuationModelFull(state))
    nv = model.nv
    fid = model.getFrameId(EE)
    target, weights, x_ref = k(TARGET.copy()), k(np.concatenate([np.zeros(nv), np.ones(nv)])), k(np.zeros(2 * nv))

    def node(position_w, velocity_w, torque_w, dt):
        # CostModelResidual with a quadratic activation is ½‖r‖²; the weight multiplies it
        cm = k(crocoddyl.CostModelSum(state, nv))
        ee = k(crocoddyl.ResidualModelFrameTranslation(state, fid, target, nv))
        cm.addCost("ee", k(crocoddyl.CostModelResidual(state, ee)), position_w)
        act = k(crocoddyl.ActivationModelWeightedQuad(weights))
        vel = k(crocoddyl.ResidualModelState(state, x_ref, nv))
        cm.addCost("v", k(crocoddyl.CostModelResidual(state, act, vel)), velocity_w)
        if torque_w:
            cm.addCost(
                "u", k(crocoddyl.CostModelResidual(state, k(crocoddyl.ResidualModelControl(state, nv)))), torque_w
            )
        dam = k(crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, cm))
        return k(crocoddyl.IntegratedActionModelEuler(dam, dt))

    w = WEIGHTS
    running = node(w["position"], w["velocity"], w["torque"], DT)
    terminal = node(w["terminal_position"], w["terminal_velocity"], 0.0, 0.0)
    shooting = k(crocoddyl.ShootingProblem(x0, [running] * H, terminal))
    return shooting, running, terminal, held


def check_same_model(problem, running, terminal, nq) -> float:
    """Largest difference between crocoddyl's and our next state / node cost at random points."""
    rng = np.random.default_rng(0)
    F = problem.dynamics_function()
    l, phi = problem.cost_functions()
    rd, td = running.createData(), terminal.createData()
    worst = 0.0
    for _ in range(20):
        x = np.concatenate(
            [rng.uniform(-1.5, 1.5, nq) * [1, 1, 1, 0, 1, 0, 1] + [0, 0, 0, -1.5, 0, 1.5, 0], rng.uniform(-1, 1, nq)]
        )
        u = rng.uniform(-5, 5, nq)
        running.calc(rd, x, u)
        ours = np.asarray(F(x, u, [])).ravel()
        worst = max(worst, float(np.max(np.abs(ours - rd.xnext)) / max(1.0, np.max(np.abs(rd.xnext)))))
        worst = max(worst, abs(float(l(x, u, [])) - rd.cost) / max(1.0, abs(rd.cost)))
        terminal.calc(td, x)
        worst = max(worst, abs(float(phi(x, [])) - td.cost) / max(1.0, abs(td.cost)))
    return worst


def time_crocoddyl(crocoddyl, shooting, U0, repeat: int) -> dict:
    solver = crocoddyl.SolverFDDP(shooting)
    per_iter = []
    for r in range(repeat + 1):
        us = [u.copy() for u in U0]
        xs = list(shooting.rollout(us))  # the same (feasible) initial guess as ours
        t0 = time.perf_counter()
        solver.solve(xs, us, 200, False)
        elapsed = time.perf_counter() - t0
        if r:
            per_iter.append(elapsed / max(1, solver.iter))
    return {
        "cost": float(solver.cost),
        "iterations": int(solver.iter),
        "ms_per_iteration": float(np.median(per_iter) * 1e3),
        "ms_per_solve": float(np.median(per_iter) * solver.iter * 1e3),
    }


def time_nspi(solver: ILQRSolver, x0, U0, repeat: int) -> dict:
    per_iter, res = [], None
    for r in range(repeat + 1):
        res = solver.solve(x0, U0)
        if r:
            per_iter.append(res.time_s / max(1, res.iterations))
    return {
        "cost": float(res.cost),
        "iterations": int(res.iterations),
        "reason": res.reason,
        "ms_per_iteration": float(np.median(per_iter) * 1e3),
        "ms_per_solve": float(np.median(per_iter) * res.iterations * 1e3),
        "X": res.X,
        "U": res.U,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=20, help="timed solves per solver")
    ap.add_argument("--out", default=str(RESULTS / "panda_ilqr.json"))
    args = ap.parse_args(argv)
    try:
        import crocoddyl
        import pinocchio as pin
    except ImportError:
        print("bench_panda_ilqr: crocoddyl / pinocchio are not installed (pip install crocoddyl); skipping")
        return 0
    from nspi_sym.scenarios.panda_reach import READY, URDF, panda, robots_directory

    robot = panda()
    full = pin.buildModelFromUrdf(str(robots_directory() / URDF))
    locked = [full.getJointId(j) for j in FINGERS]
    model = pin.buildReducedModel(full, locked, pin.neutral(full))
    assert [model.names[i] for i in range(1, model.njoints)] == robot.joint_names
    x0 = np.concatenate([READY, np.zeros(robot.nv)])
    problem = nspi_problem(robot)
    shooting, running, terminal, _held = crocoddyl_problem(crocoddyl, model, x0)
    model_diff = check_same_model(problem, running, terminal, robot.nq)
    if model_diff > 1e-9:
        print(
            f"bench_panda_ilqr: the two problems differ by {model_diff:g} (relative); not comparable", file=sys.stderr
        )
        return 1
    # both start from the torques that hold the start pose against gravity, g(q0), at every step
    g0 = pin.rnea(model, model.createData(), x0[: robot.nq], np.zeros(robot.nv), np.zeros(robot.nv))
    U0 = np.tile(g0, (H, 1))
    fddp = time_crocoddyl(crocoddyl, shooting, list(U0), args.repeat)
    solver = ILQRSolver(problem, H, max_iterations=500, cost_tolerance=1e-12, gradient_tolerance=1e-9)
    ours = time_nspi(solver, x0, U0, args.repeat)
    shooting.calc(list(ours["X"]), list(ours["U"]))
    croc_eval = float(sum(d.cost for d in shooting.runningDatas) + shooting.terminalData.cost)
    rel = abs(ours["cost"] - fddp["cost"]) / abs(fddp["cost"])
    ratio = ours["ms_per_iteration"] / fddp["ms_per_iteration"]
    result = {
        "problem": {
            "robot": "panda (example-robot-data), fingers locked at 0",
            "frame": EE,
            "target": TARGET.tolist(),
            "weights": WEIGHTS,
            "dt": DT,
            "horizon": H,
            "integrator": "v+ = v + dt a, q+ = q + dt v+ (crocoddyl IntegratedActionModelEuler)",
            "x0": x0.tolist(),
            "model_max_relative_difference": model_diff,
        },
        "crocoddyl_version": crocoddyl.__version__,
        "pinocchio_version": pin.__version__,
        "repeat": args.repeat,
        "crocoddyl_fddp": fddp,
        "initial_guess": "u_t = g(q0) (gravity torques of the start pose), states rolled out",
        "nspi_ilqr": {k: v for k, v in ours.items() if k not in ("U", "X")},
        "nspi_cost_evaluated_by_crocoddyl": croc_eval,
        "relative_cost_difference_vs_fddp": rel,
        "time_ratio_vs_fddp": ratio,
        "targets": {"relative_cost_difference_max": 1e-6, "time_ratio_max": 2.0},
        "pass": bool(rel <= 1e-6 and ratio <= 2.0),
    }
    write_results(args.out, result)
    print(f"crocoddyl FDDP: cost {fddp['cost']:.10g}, {fddp['iterations']} it, {fddp['ms_per_iteration']:.3f} ms/it")
    print(
        f"nspi iLQR:      cost {ours['cost']:.10g}, {ours['iterations']} it, {ours['ms_per_iteration']:.3f} ms/it ({ours['reason']})"
    )
    print(f"relative cost difference {rel:.2e} (<= 1e-6), time ratio {ratio:.2f} (<= 2)")
    return 0 if result["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
