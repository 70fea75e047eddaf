"""Can Talos's right hand reach the ``humanoid-reach`` target with the arm clear of the wall?

On the arm as the scenario's PI level sees it (the right arm's 7 joints, the rest of the body at
its start pose: the chain of ``pi.rollout="upper_body"``, wall and target in its root frame),
with the scenario's own expressions (σ_i the collision level's clearances, m; p the hand
frame's position), CasADi's IPOPT from the start pose and 11 seeded random poses solves

    max_q t   s.t.  σ_i(q) ≥ t for the 6 spheres,  ‖p(q) − p*‖∞ ≤ 1e-4 m            (clearance at the target)
    min_q ‖p(q) − p*‖   s.t.  σ_i(q) ≥ d for the 6 spheres, for d in ``--distances``   (closest reach)

with q within its limits less the joint-limit level's margin (``limit_margin`` of each range).
The collision level pushes a sphere back to ``safe_distance`` once it is within ``threshold``
and approaching: a hand at rest must keep every sphere about that clear, so the closest reach at
d = safe_distance is what the hand level can hold at best. Writes
benchmarks/results/humanoid_target_clearance.json.

    python benchmarks/bench_humanoid_target_clearance.py [--distances 0.06,0.05,0.04]
"""

from __future__ import annotations

import argparse
import os
import sys

import casadi as ca
import numpy as np
from results_io import RESULTS, Run, requires, write_results

STARTS = 12


def chain_expressions():
    """The arm chain's q, the clearances σ(q) and the hand error p(q) − p* (parameters at their
    values), its joint bounds, the scenario's values and the start pose."""
    from nspi_sym.campaigns.trial import build_setup

    setup = build_setup("humanoid-reach", "pi", {"pi.samples": 16, "pi.horizon": 2, "pi.rollout_frame": "start"})
    rollout = setup.hierarchy.level("hand").controller.rollout
    h = rollout.hierarchy
    system, robot = h.system, h.system.robot
    q = ca.SX.sym("q", robot.nq)
    x = ca.vertcat(q, ca.SX.zeros(robot.nv))
    p = ca.DM(h.parameter_vector())
    hand = h.level("hand").sigma - h.params["hand.target"].symbol
    clearance, error = (
        ca.substitute(ca.substitute(e, system.x, x), h.p, p) for e in (h.level("collision").sigma, hand)
    )
    margin = setup.values["limit_margin"] * (robot.upper_limits - robot.lower_limits)
    bounds = (robot.lower_limits + margin, robot.upper_limits - margin)
    q0 = np.asarray(rollout.state_map(setup.x0)).ravel()[: robot.nq]
    return q, clearance, error, bounds, setup.values, q0


def best_of(solver, starts, extra, lbx, ubx, lbg, ubg, score):
    """The best successful IPOPT solution over ``starts`` (each with ``extra`` appended) by ``score``."""
    best = None
    for q0 in starts:
        r = solver(x0=np.r_[q0, extra], lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        if solver.stats()["success"]:
            sol = np.asarray(r["x"]).ravel()
            if best is None or score(sol) > score(best):
                best = sol
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--distances", default="0.06,0.05,0.04", help="clearances d (m) of the closest-reach problem")
    ap.add_argument("--out", default=str(RESULTS / "humanoid_target_clearance.json"))
    args = ap.parse_args(argv)
    if not requires("bench_humanoid_target_clearance", "cmeel", hint="pip install example-robot-data"):
        return 0
    os.environ["NSPI_SYM_NO_COMPILE"] = "1"  # a few evaluations: no compiled code needed
    run = Run()
    q, clearance, error, (lo, hi), values, q_start = chain_expressions()
    n, nq = clearance.numel(), q.numel()
    rng = np.random.default_rng(0)
    starts = [q_start] + [rng.uniform(lo, hi) for _ in range(STARTS - 1)]
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 500}
    t = ca.SX.sym("t")
    at_target = ca.nlpsol("at", "ipopt", {"x": ca.vertcat(q, t), "f": -t, "g": ca.vertcat(clearance - t, error)}, opts)
    sol = best_of(
        at_target,
        starts,
        [0.0],
        np.r_[lo, -1.0],
        np.r_[hi, 1.0],
        np.r_[np.zeros(n), -1e-4 * np.ones(3)],
        np.r_[np.full(n, np.inf), 1e-4 * np.ones(3)],
        score=lambda s: s[-1],
    )
    closest = []
    reach = ca.nlpsol("reach", "ipopt", {"x": q, "f": ca.sumsqr(error), "g": clearance}, opts)
    err_fn = ca.Function("e", [q], [ca.norm_2(error), clearance])
    for d in (float(v) for v in args.distances.split(",") if v):
        best = best_of(
            reach, starts, [], lo, hi, np.full(n, d), np.full(n, np.inf), score=lambda s: -float(err_fn(s)[0])
        )
        row = {"distance_m": d, "hand_error_m": None, "pose": None, "clearances_m": None}
        if best is not None:
            e, c = err_fn(best)
            row.update(hand_error_m=float(e), pose=best.tolist(), clearances_m=np.asarray(c).ravel().tolist())
        closest.append(row)
        print(
            f"every sphere at least {d:g} m from the wall: the hand comes within {row['hand_error_m']} m of the target"
        )
    result = {
        "what": "humanoid-reach: the largest smallest clearance of the arm's spheres with the hand at the target, and the "
        "closest the hand comes to the target with every sphere at least d from the wall (the arm chain, the rest of the "
        "body at its start pose, joints within their ranges less the joint-limit margin)",
        "target": values["target"],
        "safe_distance": values["safe_distance"],
        "threshold": values["threshold"],
        "tolerance": values["tolerance"],
        "starts": len(starts),
        "max_min_clearance_at_target_m": None if sol is None else float(sol[-1]),
        "pose_at_target": None if sol is None else sol[:nq].tolist(),
        "closest_reach": closest,
        **run.record(),
    }
    write_results(args.out, result)
    if sol is not None:
        print(f"the hand at the target with every sphere at least {sol[-1]:.4f} m from the wall")
    return 0


if __name__ == "__main__":
    sys.exit(main())
