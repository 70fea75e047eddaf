"""The paper's single-agent example with PD on both tasks: the robot gets stuck in front of the obstacle.

Tasks (highest priority first):
  1. tasks.obstacle_distance  σ₁ = ‖p − c‖ → 12 m, active within 10 m while heading toward c; PD K_p = 3, K_d = 0
  2. tasks.position           σ₂ = p → p_g = (40, 0) m; PD K_p = 0.04, K_d = 0.05

Run:  python examples/single_agent_pd.py [--set NAME=VALUE ...] [--plot out.png]
e.g.  python examples/single_agent_pd.py --set goal_kp=0.1 --set activation=smooth
"""

from __future__ import annotations

import argparse

import numpy as np

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.campaigns.scenario import parse_assignment


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a scenario parameter")
    ap.add_argument("--plot", metavar="PNG", help="save the path and the goal distance to this file")
    args = ap.parse_args(argv)

    scenario = scenarios.get("single-agent")
    setup = scenario.build("pd", dict(parse_assignment(a) for a in args.set))
    print(setup.hierarchy.describe())
    result = ns.simulate(setup.hierarchy, setup.x0, setup.T, setup.dt, method=setup.method, params=setup.params)

    k = result.level_names.index(setup.goal_level)
    final = result.final_errors[k]
    print(
        f"final distance to goal: {final:.2f} m (tolerance {setup.tolerance} m) -> "
        f"{'reached' if final <= setup.tolerance else 'NOT reached (stuck)'}"
    )
    print(f"closest approach to the obstacle surface: {result.min_clearance:.2f} m")
    print(
        f"furthest x reached: {result.x[:, 0].max():.2f} m; obstacle task active "
        f"{100 * result.activation[:, 0].mean():.0f}% of the time"
    )
    print(f"controller time per step: median {np.median(result.controller_ms) * 1e3:.1f} µs")

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
        (cx, cy), r = setup.obstacles[0]
        ax1.add_patch(plt.Circle((cx, cy), r, color="grey", alpha=0.5))
        ax1.plot(result.x[:, 0], result.x[:, 1], label="robot")
        ax1.plot(*setup.goal, "g*", markersize=12, label="goal")
        ax1.set_aspect("equal")
        ax1.set_xlabel("x (m)")
        ax1.set_ylabel("y (m)")
        ax1.legend()
        ax2.plot(result.t, result.errors[:, k])
        ax2.set_xlabel("t (s)")
        ax2.set_ylabel("distance to goal (m)")
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")
    return result


if __name__ == "__main__":
    main()
