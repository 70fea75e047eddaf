"""The exported panda-reach PI controller driving the MuJoCo Panda through ctypes: a robot's loop.

1. ``nspi export panda-reach --controller pi`` at the ``recommended`` preset (the path-integral
   level with ESS held at 0.1·M, M = 1000, H = 50; ``--samples`` for a smaller M), into ``--out``;
2. ``make -C OUT libnspi_controller.so`` (``--threads N``: ``NSPI_THREADS=1`` and N sampler
   threads; ``--fast``: ``FAST=1``, this machine's instruction set and libmvec, the flags
   nspi_sym's own sampler is compiled with; the portable default is several times slower);
3. the library loaded with ctypes, and the loop a robot runs every Δt = 20 ms: measure
   x = (q, v) on the MuJoCo Panda of :func:`nspi_sym.plants.panda_plant` (MuJoCo Menagerie's
   joint properties, the wall and the collision spheres), ``nspi_controller_step(c, t, x, u)``,
   apply u over Δt. Python is only the glue here: the controller is the C library.

Prints the end effector's distance to the target at the end, the steps that touched the wall
and the controller's step time.

    .venv/bin/python examples/export_mujoco_ctypes.py [--steps 200] [--samples 1000] [--threads 2]
        [--fast] [--joint-properties menagerie|design] [--out out/panda-pi] [--reuse]
"""

from __future__ import annotations

import argparse
import ctypes
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

from nspi_sym.deploy.binding import Options, Stats, load_controller, ptr


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=None, help="control steps (default: the whole T = 4 s, 200)")
    ap.add_argument("--samples", type=int, default=None, help="PI samples M (default: the preset's, 1000)")
    ap.add_argument("--horizon", type=int, default=None, help="PI horizon H in steps (default: the preset's, 50)")
    ap.add_argument("--threads", type=int, default=1, help="sampler threads (> 1 builds with NSPI_THREADS=1)")
    ap.add_argument("--fast", action="store_true", help="build with FAST=1 (-march=native, libmvec)")
    ap.add_argument("--joint-properties", default="menagerie", choices=("menagerie", "design"))
    ap.add_argument("--out", default="out/panda-pi", help="the exported project's folder")
    ap.add_argument("--reuse", action="store_true", help="use the library already built in --out")
    args = ap.parse_args(argv)
    try:
        import mujoco  # noqa: F401
    except ImportError:
        print("export_mujoco_ctypes: needs mujoco (pip install 'nspi_sym[mujoco]')", file=sys.stderr)
        return 2
    from nspi_sym import scenarios, tasks
    from nspi_sym.commands.export import export_scenario
    from nspi_sym.plants import panda_plant
    from nspi_sym.scenarios import panda_reach

    overrides = dict(scenarios.get("panda-reach").presets["recommended"].values)
    for name in ("samples", "horizon"):
        if getattr(args, name) is not None:
            overrides[f"pi.{name}"] = getattr(args, name)
    out = Path(args.out)
    lib_path = out / "libnspi_controller.so"
    if not (args.reuse and lib_path.exists()):
        t0 = time.perf_counter()
        export_scenario("panda-reach", "pi", out, overrides)
        t1 = time.perf_counter()
        make = ["make", "-C", str(out), "libnspi_controller.so"]
        if args.threads > 1:
            make.append("NSPI_THREADS=1")
        if args.fast:
            make.append("FAST=1")
        subprocess.run(make, check=True, stdout=subprocess.DEVNULL)
        print(f"exported in {t1 - t0:.1f} s, built in {time.perf_counter() - t1:.1f} s: {lib_path}")

    setup = scenarios.get("panda-reach").build("pi", overrides)
    system = setup.hierarchy.system
    ee = tasks.frame_position(system, link=panda_reach.END_EFFECTOR, target=setup.values["target"], name="ee")
    ee_position = ca.Function("ee_position", [system.x], [ee.h])
    target = np.asarray(setup.values["target"], dtype=float)
    plant = panda_plant(system, setup.values, joint_properties=args.joint_properties, spheres=panda_reach.SPHERES)

    lib = load_controller(lib_path)
    opt = Options()
    lib.nspi_options_default(ctypes.byref(opt))
    opt.threads = args.threads
    c = lib.nspi_controller_new(ctypes.byref(opt))
    if not c:
        print("nspi_controller_new failed (options or memory)", file=sys.stderr)
        return 1
    dt = opt.dt
    steps = round((opt.T - opt.t0) / dt) if args.steps is None else args.steps
    x = plant.reset(setup.x0)
    u = np.zeros(system.nu)
    stats = Stats()
    step_ms, touching, status = [], 0, 0
    try:
        for i in range(steps):
            x = np.ascontiguousarray(x, dtype=float)
            status = lib.nspi_controller_step(c, opt.t0 + i * dt, ptr(x), ptr(u))
            if status != 0:
                print(f"step {i}: {lib.nspi_status_string(status).decode()}", file=sys.stderr)
                break
            lib.nspi_controller_stats(c, ctypes.byref(stats))
            step_ms.append(stats.step_ms)
            x = plant.step(u, dt)
            touching += plant.info["contacts"] > 0
    finally:
        lib.nspi_controller_free(c)
    distance = float(np.linalg.norm(np.asarray(ee_position(x)).ravel() - target))
    ms = np.array(step_ms) if step_ms else np.zeros(1)
    print(
        f"{len(step_ms)} steps of {dt * 1e3:g} ms on the MuJoCo Panda ({args.joint_properties}): end-effector "
        f"distance {distance:.4f} m (tolerance {setup.tolerance:g} m), {touching} steps touching the wall; "
        f"controller step {np.median(ms):.2f} ms median, {ms.max():.2f} ms max (M = {setup.values['pi.samples']}, "
        f"{args.threads} thread{'s' if args.threads > 1 else ''})"
    )
    print(f"final end-effector distance: {distance:.6f} m")
    return 0 if status == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
