"""The MuJoCo plant's cost per control step on ``panda-reach``, against the path-integral step.

The Panda of :func:`nspi_sym.plants.panda_plant` with MuJoCo Menagerie's joint properties
(implicitfast, 2 ms physics steps: 10 per Δt = 20 ms control step, the wall and the 12
collision spheres) closes the loop of the scenario's ``recommended`` preset (PI level, M = 1000,
H = 50, float64 rollouts, ``--threads`` sampler threads). Timed, per control step over
``--steps`` steps from the start state: ``plant.step(u, Δt)`` (the substep loop, contacts
included) and the PI step (``policy.command`` and the hierarchy's input). A second loop
(PD levels only, ``--contact-steps`` steps) puts the plant's wall 5.7 cm nearer than the
controller believes, so the hand rests on it, and times the plant step with contacts.

Target: the substep loop costs ≤ 10 % of a PI step. ``--pi-steps 0`` skips the PI loop and
compares with benchmarks/results/panda_pi_step.json.

    python benchmarks/bench_mujoco_plant.py [--steps 20 --contact-steps 100 --threads 2]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
from results_io import RESULTS, requires, write_results

TARGET_FRACTION = 0.10


def closed_loop(setup, plant, steps: int, seed: int = 0):
    """``steps`` control steps of ``setup``'s hierarchy on ``plant``; (plant ms, PI ms, contact steps)."""
    h = setup.hierarchy
    p = h.params.vector(setup.params)
    control = h.control_function()
    x = plant.reset(setup.x0)
    mem = h.initial_memory(x, p)
    v = np.zeros(h.n_v)
    policies = []
    rng = np.random.default_rng(seed)
    for e in h.external_levels:
        pol = e.controller.bind(h, e.index)
        pol.reset(x0=x, mem=mem, t0=0.0, T=setup.T, dt=setup.dt, p=p, rng=rng)
        policies.append((e, pol))
    plant_ms, control_ms, touching = [], [], 0
    try:
        for i in range(steps):
            t0 = time.perf_counter()
            for e, pol in policies:
                v[e.external_slice] = pol.command(i, i * setup.dt, x, mem)
            u, mem_next = control(x, mem, v, p)
            t1 = time.perf_counter()
            x = plant.step(np.asarray(u, dtype=float).ravel(), setup.dt)
            t2 = time.perf_counter()
            mem = np.asarray(mem_next, dtype=float).ravel()
            control_ms.append((t1 - t0) * 1e3)
            plant_ms.append((t2 - t1) * 1e3)
            touching += plant.info["contacts"] > 0
    finally:
        for _, pol in policies:
            if hasattr(pol, "close"):
                pol.close()
    return np.array(plant_ms), np.array(control_ms), touching


def stats(ms: np.ndarray) -> dict:
    return {"median": float(np.median(ms)), "p95": float(np.percentile(ms, 95)), "max": float(ms.max())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20, help="control steps of the PI closed loop (0: skip it)")
    ap.add_argument("--contact-steps", type=int, default=100, help="control steps of the PD loop against the wall")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=str(RESULTS / "mujoco_plant.json"))
    args = ap.parse_args(argv)
    if not requires("bench_mujoco_plant", "mujoco", hint="pip install 'nspi_sym[mujoco]'"):
        return 0
    import mujoco

    from nspi_sym.campaigns.provenance import machine
    from nspi_sym.campaigns.trial import build_setup
    from nspi_sym.plants import panda_plant
    from nspi_sym.scenarios import panda_reach

    result = {"scenario": "panda-reach", "joint_properties": "menagerie", "mujoco": mujoco.__version__}
    pd = build_setup("panda-reach", "pd", {})
    nearer = {**pd.values, "wall_centre": [0.40, 0.0, 0.45]}
    plant = panda_plant(pd.hierarchy.system, nearer, spheres=panda_reach.SPHERES)
    substeps = plant.substeps(pd.dt)
    ms, _, touching = closed_loop(pd, plant, args.contact_steps)
    result["plant"] = plant.identity()
    result["substeps_per_control_step"] = substeps
    result["contact_loop"] = {
        "controller": "pd (the plant's wall at x = 0.40 m, the controller's at 0.457 m)",
        "steps": args.contact_steps,
        "steps_with_contact": int(touching),
        "plant_step_ms": stats(ms),
        "ms_per_physics_step_median": float(np.median(ms)) / substeps,
    }
    if args.steps > 0:
        overrides = {**panda_reach.RECOMMENDED, "sampler.threads": args.threads}
        pi = build_setup("panda-reach", "pi", overrides)
        plant = panda_plant(pi.hierarchy.system, pi.values, spheres=panda_reach.SPHERES)
        plant_ms, pi_ms, touching = closed_loop(pi, plant, args.steps + 1)
        plant_ms, pi_ms = plant_ms[1:], pi_ms[1:]  # the first step warms up
        result["pi_loop"] = {
            "preset": "recommended",
            "pi.samples": pi.values["pi.samples"],
            "pi.horizon": pi.values["pi.horizon"],
            "threads": args.threads,
            "steps": args.steps,
            "steps_with_contact": int(touching),
            "plant_step_ms": stats(plant_ms),
            "pi_step_ms": stats(pi_ms),
        }
        plant_median, pi_median, pi_source = float(np.median(plant_ms)), float(np.median(pi_ms)), "measured"
    else:
        stored = json.loads((RESULTS / "panda_pi_step.json").read_text())
        plant_median = result["contact_loop"]["plant_step_ms"]["median"]
        pi_median, pi_source = float(stored["ms_per_step_median"]), "benchmarks/results/panda_pi_step.json"
    fraction = plant_median / pi_median
    result.update(
        {
            "plant_step_ms_median": plant_median,
            "pi_step_ms_median": pi_median,
            "pi_step_source": pi_source,
            "fraction_of_pi_step": fraction,
            "target": {"fraction_of_pi_step_max": TARGET_FRACTION},
            "pass": bool(fraction <= TARGET_FRACTION),
            "machine": machine(),
            "load": os.getloadavg(),
        }
    )
    write_results(args.out, result)
    print(
        f"MuJoCo plant (menagerie, {substeps} physics steps per control step): {plant_median:.3f} ms per control "
        f"step, {fraction * 100:.2f} % of the PI step ({pi_median:.1f} ms, {pi_source}); with contact "
        f"{result['contact_loop']['plant_step_ms']['median']:.3f} ms"
    )
    return 0 if fraction <= TARGET_FRACTION else 1


if __name__ == "__main__":
    sys.exit(main())
