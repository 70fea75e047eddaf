"""Is the ``panda-reach`` target reachable with the arm clear of the wall?

Solves, with CasADi's IPOPT from the start pose and 11 seeded random poses,

    max_q t   s.t.  σ_i(q) ≥ t for the 12 collision spheres,  ‖p(q) − p*‖∞ ≤ 1e-4 m,
                    q within its limits less the scenario's joint-limit margin (10 % of each range),

where σ_i is the collision level's clearance (m) and p the tool centre point, both the
scenario's own expressions. The best t is the largest smallest clearance with which the hand
can be at the target (docs/panda-reach.md cites it). Writes
benchmarks/results/panda_target_clearance.json.

    python benchmarks/panda_target_clearance.py
"""

from __future__ import annotations

import os

import casadi as ca
import numpy as np
from results_io import RESULTS, write_results


def main() -> None:
    os.environ["NSPI_SYM_NO_COMPILE"] = "1"  # a few evaluations: no compiled code needed
    from nspi_sym import scenarios

    setup = scenarios.get("panda-reach").build("pd", {})
    h = setup.hierarchy
    levels = {lv.task.name: lv for lv in h.levels}
    p = h.params.vector(setup.params)
    q, t = ca.SX.sym("q", 7), ca.SX.sym("t")
    x = ca.vertcat(q, ca.SX.zeros(7))
    clearance = ca.substitute(levels["collision"].sigma, h.system.x, x)
    error = ca.substitute(levels["end_effector"].error, h.system.x, x)
    clearance, error = (ca.substitute(e, h.p, ca.DM(p)) for e in (clearance, error))
    n = clearance.numel()
    solver = ca.nlpsol(
        "clear",
        "ipopt",
        {"x": ca.vertcat(q, t), "f": -t, "g": ca.vertcat(clearance - t, error)},
        {"ipopt.print_level": 0, "print_time": False},
    )
    lo, hi, _ = setup.joint_limits
    margin = 0.1 * (hi - lo)
    rng = np.random.default_rng(0)
    starts = [setup.x0[:7]] + [rng.uniform(lo + margin, hi - margin) for _ in range(11)]
    best = None
    for q0 in starts:
        r = solver(
            x0=np.r_[q0, 0.0],
            lbx=np.r_[lo + margin, -1.0],
            ubx=np.r_[hi - margin, 1.0],
            lbg=np.r_[np.zeros(n), -1e-4 * np.ones(3)],
            ubg=np.r_[np.full(n, np.inf), 1e-4 * np.ones(3)],
        )
        if solver.stats()["success"] and (best is None or float(r["x"][-1]) > best[0]):
            best = (float(r["x"][-1]), np.asarray(r["x"][:7]).ravel())
    if best is None:
        raise SystemExit("no start converged")
    q_best = best[1]
    check = ca.Function("check", [q], [clearance, error])
    c, e = (np.asarray(v).ravel() for v in check(q_best))
    result = {
        "scenario": "panda-reach",
        "target": list(setup.goal),
        "starts": len(starts),
        "max_min_clearance_m": best[0],
        "pose": q_best.tolist(),
        "clearances_at_pose_m": c.tolist(),
        "target_error_at_pose_m": float(np.max(np.abs(e))),
        "joint_limit_margin": "10 % of each joint's range",
    }
    write_results(RESULTS / "panda_target_clearance.json", result)
    print(
        f"the hand at the target with every sphere at least {best[0]:.4f} m from the wall (pose {np.round(q_best, 3)})"
    )


if __name__ == "__main__":
    main()
