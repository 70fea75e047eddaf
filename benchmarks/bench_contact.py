"""Build and evaluation time of the contact-consistent terms (:class:`nspi_sym.robots.ContactDynamics`).

For Solo12 on its four point feet (12 rows) and Talos on its two flat soles (12 rows):

* ``build_s``: ``ContactDynamics(robot, contacts)`` from a parsed robot (the symbolic M, b, J_c,
  J̇_c v, the Delassus factorisation, f_c, G_c and λ), median of ``--repeat`` builds, beside
  ``free_build_s``, the unconstrained ``robot.system("torque")``, as a peer;
* ``instructions``: of the Function (x, τ) → (v̇, λ), and of the free (x, τ) → v̇;
* ``compile_s``: generating and compiling its C code (a fresh compile cache, ``-O3``);
* ``eval_us``: one compiled evaluation of (v̇, λ) (zero-copy call), median of ``--calls``, beside
  ``free_eval_us`` (the free torque system's v̇, compiled the same way) and ``pinocchio_us``
  (Pinocchio's ``forwardDynamics`` with its contact Jacobian and drift computed first, as a
  controller would, from Python) and ``pinocchio_aba_us`` (``aba``, no contacts);
* ``ratio_vs_free`` and ``ratio_vs_pinocchio``: eval_us over the peers, one run;
* ``vdot_relative_difference_vs_pinocchio``, ``forces_relative_difference_vs_pinocchio``: the
  compiled v̇ and λ against Pinocchio's at the timed state, ‖ours − pin‖_∞ / max(‖pin‖_∞, 1).

    python benchmarks/bench_contact.py [--repeat 3] [--calls 2000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

import casadi as ca
import numpy as np
from results_io import RESULTS, Run, requires, timings_ms, write_results

from nspi_sym.codegen.compile import BufferedCall, compile_function
from nspi_sym.robots import ContactDynamics, Robot

ROBOTS = {
    "solo12": ("solo_description/robots/solo12.urdf", ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]),
    "talos": ("talos_data/robots/talos_reduced.urdf", [("left_sole_link", "flat"), ("right_sole_link", "flat")]),
}


def robots_dir() -> str:
    import cmeel

    return os.path.join(os.path.dirname(cmeel.__file__), "..", "cmeel.prefix", "share", "example-robot-data", "robots")


def per_call_us(fn, calls: int) -> float:
    """Median over 5 rounds of the mean time of ``calls`` calls (µs)."""
    rounds = timings_ms(lambda: [fn() for _ in range(calls)], 5)
    return statistics.median(rounds) * 1e3 / calls


def bench(name: str, repeat: int, calls: int) -> dict:
    import pinocchio as pin

    rel, contacts = ROBOTS[name]
    path = os.path.join(robots_dir(), rel)
    builds, free_builds = [], []
    for _ in range(repeat):
        robot = Robot.from_urdf(path, floating_base=True)
        t = time.perf_counter()
        dyn = ContactDynamics(robot, contacts)
        builds.append(time.perf_counter() - t)
        fresh = Robot.from_urdf(path, floating_base=True)
        t = time.perf_counter()
        free = fresh.system("torque")
        free_builds.append(time.perf_counter() - t)
    s, nq = dyn.system, robot.nq
    fn = ca.Function(f"{name}_contact", [s.x, s.u], [dyn.vdot, dyn.forces])
    free_fn = ca.Function(f"{name}_free", [free.x, free.u], [free.f[nq:] + ca.mtimes(free.G[nq:, :], free.u)])
    with tempfile.TemporaryDirectory() as cache:
        previous = os.environ.get("NSPI_SYM_CACHE")
        os.environ["NSPI_SYM_CACHE"] = cache
        try:
            t = time.perf_counter()
            compiled = BufferedCall(compile_function(fn))
            compile_s = time.perf_counter() - t
            free_compiled = BufferedCall(compile_function(free_fn))
        finally:
            if previous is None:
                os.environ.pop("NSPI_SYM_CACHE")
            else:
                os.environ["NSPI_SYM_CACHE"] = previous
        rng = np.random.default_rng(0)
        q = robot.neutral()
        q[7:] += rng.uniform(-0.2, 0.2, robot.n_joints)
        v, tau = rng.uniform(-1, 1, robot.nv), rng.uniform(-5, 5, robot.n_joints)
        x = np.concatenate([q, v])
        eval_us = per_call_us(lambda: compiled(x, tau), calls)
        free_us = per_call_us(lambda: free_compiled(x, tau), calls)

    model = pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())
    data = model.createData()
    joints = [model.joints[model.getJointId(n)] for n in robot.joint_names]
    qp, vp, tp = pin.neutral(model), np.zeros(model.nv), np.zeros(model.nv)
    qp[list(range(7)) + [j.idx_q for j in joints]] = q
    vp[list(range(6)) + [j.idx_v for j in joints]] = v
    tp[[j.idx_v for j in joints]] = tau
    frames = [(model.getFrameId(c.frame, pin.FrameType.BODY), c.rows) for c in dyn.contacts]
    zero = np.zeros(model.nv)

    def pinocchio_constrained():
        pin.forwardKinematics(model, data, qp, vp, zero)
        pin.computeJointJacobians(model, data, qp)
        J = np.vstack([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[:r] for f, r in frames])
        a = np.concatenate(
            [pin.getFrameClassicalAcceleration(model, data, f, pin.LOCAL_WORLD_ALIGNED).vector[:r] for f, r in frames]
        )
        return pin.forwardDynamics(model, data, qp, vp, tp, J, a)

    ddq, lam = np.array(pinocchio_constrained()), np.array(data.lambda_c)
    vdot_ours, lam_ours = (np.array(o) for o in compiled(x, tau))
    iv = list(range(6)) + [j.idx_v for j in joints]
    pin_us = per_call_us(pinocchio_constrained, calls // 4)
    aba_us = per_call_us(lambda: pin.aba(model, data, qp, vp, tp), calls)
    row = {
        "contacts": [[c.frame, c.kind] for c in dyn.contacts],
        "rows": dyn.rows,
        "nv": robot.nv,
        "build_s": statistics.median(builds),
        "free_build_s": statistics.median(free_builds),
        "instructions": int(fn.n_instructions()),
        "free_instructions": int(free_fn.n_instructions()),
        "compile_s": compile_s,
        "eval_us": eval_us,
        "free_eval_us": free_us,
        "pinocchio_us": pin_us,
        "pinocchio_aba_us": aba_us,
        "ratio_vs_free": eval_us / free_us,
        "ratio_vs_pinocchio": eval_us / pin_us,
        "vdot_relative_difference_vs_pinocchio": float(np.abs(vdot_ours - ddq[iv]).max() / max(1.0, np.abs(ddq).max())),
        "forces_relative_difference_vs_pinocchio": float(np.abs(lam_ours - lam).max() / max(1.0, np.abs(lam).max())),
    }
    print(
        f"  {name}: build {row['build_s']:.2f} s (free {row['free_build_s']:.2f} s), {row['instructions']} instructions, "
        f"compile {compile_s:.1f} s, eval {eval_us:.1f} µs (free {free_us:.1f}, Pinocchio {pin_us:.1f}, aba {aba_us:.1f})"
    )
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--robots", default=",".join(ROBOTS))
    ap.add_argument("--out", default=str(RESULTS / "contact.json"))
    args = ap.parse_args(argv)
    if not requires("bench_contact", "pinocchio", "cmeel", hint="pip install pin example-robot-data"):
        return 0
    run = Run()
    rows = {name: bench(name, args.repeat, args.calls) for name in args.robots.split(",")}
    print(run.load_line())
    write_results(
        args.out,
        {
            "what": "ContactDynamics: symbolic build, C compile and compiled evaluation of (v̇, λ); peers: the free "
            "torque system and Pinocchio's constrained forwardDynamics (from Python)",
            "repeat": args.repeat,
            "calls": args.calls,
            "robots": rows,
            "python": sys.version.split()[0],
            **run.record(),
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
