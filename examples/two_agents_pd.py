"""The paper's two-agent example with PD on all three tasks: the centroid does not reach its goal.

Tasks (highest priority first):
  1. tasks.obstacle_distance     per agent, σ₁⁽ⁱ⁾ = ‖p⁽ⁱ⁾ − c‖ → 12 m, active within 10 m while heading toward c
  2. tasks.centroid              σ₂ = (p⁽¹⁾ + p⁽²⁾)/2 → p_g = (40, −5) m
  3. tasks.half_squared_distance σ₃ = ½‖p⁽¹⁾ − p⁽²⁾‖² → l²/2, l = 4 m

u = u₁ + N₂(u₂ + N₃u₃) with the paper's successive projectors. Pass --projector augmented to
use the stacked projector, which also protects the centroid from the spacing task
(docs/hierarchy.md).

Run:  python examples/two_agents_pd.py [--projector successive|augmented] [--set NAME=VALUE ...] [--plot out.png]
"""

from __future__ import annotations

import argparse

import numpy as np

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.campaigns.scenario import parse_assignment


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--projector", choices=("successive", "augmented"), default="successive")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a scenario parameter")
    ap.add_argument("--plot", metavar="PNG", help="save the paths to this file")
    args = ap.parse_args(argv)

    setup = scenarios.get("two-agents").build("pd", dict(parse_assignment(a) for a in args.set))
    h = setup.hierarchy
    if args.projector != h.projector:  # same tasks and controllers, other projector
        h = ns.Hierarchy(
            h.system,
            [ns.Level(e.task, e.controller) for e in h.levels],
            projector=args.projector,
            damping=h.damping,
            name=f"{h.name}_{args.projector}",
        )
    print(h.describe())
    result = ns.simulate(h, setup.x0, setup.T, setup.dt, method=setup.method, params=setup.params)

    k = result.level_names.index(setup.goal_level)
    x = result.x
    centroid = (x[:, 0:2] + x[:, 4:6]) / 2
    spacing = np.linalg.norm(x[:, 0:2] - x[:, 4:6], axis=1)
    final = result.final_errors[k]
    print(
        f"final centroid distance to goal: {final:.2f} m (tolerance {setup.tolerance} m) -> "
        f"{'reached' if final <= setup.tolerance else 'NOT reached'}; closest ever {result.errors[:, k].min():.2f} m"
    )
    print(f"final centroid: ({centroid[-1, 0]:.1f}, {centroid[-1, 1]:.1f}) m, goal {setup.goal}")
    print(f"closest approach to the obstacle surface: {result.min_clearance:.2f} m")
    print(
        f"agent spacing: {spacing.min():.2f}..{spacing.max():.2f} m (desired {setup.hierarchy.params['spacing.distance'].default[0]:g} m)"
    )

    if args.plot:  # the agents' paths, their centroid, the obstacles and the goal, as nspi run draws them
        from nspi_sym.campaigns import plots

        print(f"wrote {plots.paths(setup, {'pd': [{'x': x}]}, args.plot, title=f'projector {h.projector}')}")
    return result


if __name__ == "__main__":
    main()
