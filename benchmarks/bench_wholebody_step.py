"""A PD whole-body hierarchy step on Talos standing on both feet: build, compile and step time.

Talos (example-robot-data's talos_reduced.urdf on a free flyer, head and grippers locked: 28
joints, n_v = 34) is held by its two soles as flat contacts (the contact-consistent dynamics,
``nspi_sym.robots.ContactDynamics``, Baumgarte K_p = 400 1/s², K_d = 40 1/s). The hierarchy, four
levels, PD on each, ``composition="compensated"`` with the augmented projector:

  1. base orientation upright (3 rows)
  2. the CoM over the feet's centre at its start height (3 rows)
  3. the right gripper's frame 10 cm forward of its start (3 rows)
  4. posture: the start configuration (28 rows; rank threshold 1e-6, see ``build``)

Measured: the symbolic build (s), the compile of the hierarchy's control function from an empty
cache (s), the compiled control step at the standing state (median and p95 over ``--repeat``
calls, µs, one thread), and the hierarchy's instruction count. The target for a PD-only
whole-body step is 1 ms, the figure OpenSoT publishes for a 35-DoF humanoid with four levels.
Writes benchmarks/results/wholebody_step.json.

Run:  python benchmarks/bench_wholebody_step.py [--repeat 2000]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np
from results_io import RESULTS, Run, requires, timings_ms, write_results

TALOS = "talos_data/robots/talos_reduced.urdf"
SOLES = [("left_sole_link", "flat"), ("right_sole_link", "flat")]
LOCKED = {"head_1_joint": 0.0, "head_2_joint": 0.0, "gripper_left_joint": 0.0, "gripper_right_joint": 0.0}
HALF_SITTING = {  # knees bent, the arms by the body (rad)
    "leg_left_3_joint": -0.4,
    "leg_left_4_joint": 0.8,
    "leg_left_5_joint": -0.4,
    "leg_right_3_joint": -0.4,
    "leg_right_4_joint": 0.8,
    "leg_right_5_joint": -0.4,
    "arm_left_2_joint": 0.2,
    "arm_left_4_joint": -0.4,
    "arm_right_2_joint": -0.2,
    "arm_right_4_joint": -0.4,
}
TARGET_MS = 1.0


def build(composition: str = "compensated"):
    import casadi as ca

    import nspi_sym as ns
    from nspi_sym import tasks
    from nspi_sym.robots import ContactDynamics, Robot
    from nspi_sym.scenarios.panda_reach import robots_directory

    robot = Robot.from_urdf(str(robots_directory() / TALOS), floating_base=True, locked_joints=LOCKED)
    q0 = robot.neutral()
    for name, value in HALF_SITTING.items():
        q0[7 + robot.joint_names.index(name)] = value
    soles = ca.Function("z", [robot.q], [ca.horzcat(*(robot.frame_position(f)[2] for f, _ in SOLES))])
    q0[2] = -float(np.mean(np.asarray(soles(q0))))  # soles on the ground
    dyn = ContactDynamics(robot, SOLES, q0=q0, baumgarte=(400.0, 40.0), name="talos_standing")
    s = dyn.system
    at_q0 = ca.Function("start", [robot.q], [robot.center_of_mass(), robot.frame_position("gripper_right_base_link")])
    com0, hand0 = (np.asarray(v, dtype=float).ravel() for v in at_q0(q0))
    levels = [
        (tasks.base_orientation(s), ns.PD(25.0, 10.0)),
        (tasks.center_of_mass(s, target=com0), ns.PD(25.0, 10.0)),
        (
            tasks.frame_position(s, link="gripper_right_base_link", target=hand0 + [0.1, 0.0, 0.0], name="hand"),
            ns.PD(25.0, 10.0),
        ),
        (tasks.posture(s, target=q0[7:]), ns.PD(4.0, 4.0)),
    ]
    # rank_tol 1e-6: the posture's 28 rows have 13 free directions left, and at the default 1e-9
    # rounding-level pivots of the dependent rows pass as independent (the loop diverges in 8 ms)
    h = ns.Hierarchy(
        s,
        levels,
        projector="augmented",
        derivatives="directional",
        composition=composition,
        rank_tol=1e-6,
        name="talos_standing",
    )
    return dyn, h, np.concatenate([q0, np.zeros(robot.nv)])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2000)
    ap.add_argument("--out", default=str(RESULTS / "wholebody_step.json"))
    args = ap.parse_args(argv)
    if not requires("bench_wholebody_step", "cmeel", "pinocchio", hint="pip install example-robot-data"):
        return 0
    from nspi_sym.codegen.compile import compile_function

    run = Run()
    os.environ["NSPI_SYM_CACHE"] = tempfile.mkdtemp(prefix="nspi-wholebody-")  # an empty cache: the compile is timed
    t0 = time.perf_counter()
    dyn, h, x0 = build()
    build_s = time.perf_counter() - t0
    fn = h.control_function()
    t0 = time.perf_counter()
    compiled = compile_function(fn)
    compile_s = time.perf_counter() - t0
    p, mem = h.parameter_vector(), h.initial_memory(x0, h.parameter_vector())
    v = np.zeros(h.n_v)
    u_interpreted = np.asarray(fn(x0, mem, v, p)[0], dtype=float).ravel()
    u_compiled = np.asarray(compiled(x0, mem, v, p)[0], dtype=float).ravel()
    ms = timings_ms(lambda: compiled(x0, mem, v, p), args.repeat)
    median = float(np.median(ms))
    result = {
        "what": "Talos standing on two flat soles: a four-level PD whole-body hierarchy (orientation > CoM > "
        "right hand > posture, compensated, augmented) on the contact-consistent dynamics",
        "robot": TALOS,
        "locked": sorted(LOCKED),
        "nv": int(dyn.robot.nv),
        "joints": int(dyn.robot.n_joints),
        "levels": [e.task.name for e in h.levels],
        "rows": [int(e.task.dim) for e in h.levels],
        "instructions": int(fn.n_instructions()),
        "build_s": build_s,
        "compile_s": compile_s,
        "step_ms": {"median": median, "p95": float(np.percentile(ms, 95)), "repeat": args.repeat},
        "compiled_equals_interpreted": float(np.max(np.abs(u_compiled - u_interpreted))),
        "target": {"step_ms_max": TARGET_MS},
        "pass": bool(median <= TARGET_MS),
        **run.record(),
    }
    write_results(args.out, result)
    print(
        f"Talos PD whole-body step: {median * 1e3:.0f} µs median ({result['instructions']} instructions); "
        f"build {build_s:.1f} s, compile {compile_s:.0f} s; {run.load_line()}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
