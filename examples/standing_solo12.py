"""Solo12 standing on its four feet: the contact-consistent dynamics under a whole-body hierarchy.

The robot (example-robot-data's solo12.urdf on a free-flyer base) is held by its four point feet
(:class:`nspi_sym.robots.ContactDynamics`, Baumgarte gains K_p = 400 1/s², K_d = 40 1/s against the
integration's drift), so x = (q, v) and u = the 12 joint torques. With four feet held, 18 − 12 = 6
directions of motion remain: the base's pose. Levels, highest priority first:

  1. tasks.base_orientation   the base upright; PD K_p = 25, K_d = 10
  2. tasks.support_center     the CoM's ground projection 3 cm ahead of the feet's centre, stacked with
     tasks.center_of_mass     the CoM's height 2 cm below the start; PD K_p = 25, K_d = 10

Simulated on the design model for one second (RK4, 1 ms); prints the contact forces at the start
and the end (N, world axes), their sum against the weight, and the contact metrics: the smallest
normal force, the friction-cone margin for μ = 0.7 and the CoM's margin inside the support polygon.

Run:  python examples/standing_solo12.py [--seconds 1.0]
(the first run compiles the closed loop, about a minute on two busy cores; later runs load it from
the compile cache; NSPI_SYM_NO_COMPILE=1 runs it uncompiled, in a few seconds)
"""

from __future__ import annotations

import argparse
import os

import casadi as ca
import numpy as np

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.robots import ContactDynamics, Robot

FEET = ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]
MU = 0.7


def solo12_path() -> str:
    import cmeel  # example-robot-data installs its URDFs under the cmeel prefix

    prefix = os.path.join(os.path.dirname(cmeel.__file__), "..", "cmeel.prefix", "share", "example-robot-data")
    return os.path.join(prefix, "robots", "solo_description", "robots", "solo12.urdf")


def standing(robot) -> np.ndarray:
    """q with the knees bent and the feet on the ground (z = 0) under an upright base."""
    q = robot.neutral()
    q[7:] = [0.0, 0.8, -1.6] * 4
    feet_z = ca.Function("z", [robot.q], [ca.horzcat(*(robot.frame_position(f)[2] for f in FEET))])(q)
    q[2] = -float(np.mean(np.asarray(feet_z)))
    return q


def build(composition: str = "projected"):
    robot = Robot.from_urdf(solo12_path(), floating_base=True)
    q0 = standing(robot)
    dyn = ContactDynamics(robot, FEET, q0=q0, baumgarte=(400.0, 40.0), name="solo12_standing")
    s = dyn.system
    c0 = np.asarray(ca.Function("c", [robot.q], [robot.center_of_mass()])(q0), float).ravel()
    com = [
        tasks.support_center(s, FEET, target=(0.03, 0.0)),
        tasks.center_of_mass(s, axes="z", target=[c0[2] - 0.02], name="com_height"),
    ]
    levels = [
        (tasks.base_orientation(s), ns.PD(25.0, 10.0)),
        ns.Level(com, ns.PD(25.0, 10.0)),
    ]
    h = ns.Hierarchy(
        s, levels, projector="augmented", derivatives="directional", composition=composition, name="solo12_standing"
    )
    return dyn, h, np.concatenate([q0, np.zeros(robot.nv)])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument(
        "--composition",
        default="projected",
        choices=("projected", "compensated"),
        help="the paper's u = Σ N_k u_k, or each level correcting what the levels above do to its task",
    )
    args = ap.parse_args(argv)

    dyn, h, x0 = build(args.composition)
    result = ns.simulate(h, x0, T=args.seconds, dt=0.001, method="rk4")
    robot, x, u = dyn.robot, result.x, result.u
    mass = sum(link.inertial.mass for link in robot.description.links.values() if link.inertial is not None)
    for label, k in (("start", 0), ("end", len(u) - 1)):
        forces = dyn.forces_at(x[k], u[k]).reshape(len(FEET), 3)
        print(f"contact forces at the {label} (t = {result.t[k]:.3f} s), N, world axes:")
        for foot, f in zip(FEET, forces):
            print(f"  {foot}: ({f[0]:7.3f}, {f[1]:7.3f}, {f[2]:7.3f})")
        print(f"  sum f_z = {forces[:, 2].sum():.3f} N; weight m g = {mass * 9.81:.3f} N")
    m = dyn.metrics(x[:-1], u, mu=MU)
    print(
        f"over {args.seconds:g} s: min normal force {m['min_normal_force']:.3f} N, min friction margin "
        f"(μ = {MU}) {m['min_friction_margin']:.3f} N, min CoM support margin {1e3 * m['min_support_margin']:.1f} mm, "
        f"steps pulling a foot {m['unilateral_violations']}, outside the cone {m['friction_violations']}"
    )
    feet = ca.Function("feet", [robot.q], [ca.horzcat(*(robot.frame_position(f) for f in FEET))])
    drift = np.abs(np.asarray(feet(x[-1, : robot.nq])) - np.asarray(feet(x[0, : robot.nq]))).max()
    print(f"feet moved at most {1e3 * drift:.3f} mm")
    for k, name in enumerate(result.level_names):
        print(f"level {k + 1} {name:16s} error: start {result.errors[0, k]:.4f}, end {result.errors[-1, k]:.4f}")
    return result


if __name__ == "__main__":
    main()
