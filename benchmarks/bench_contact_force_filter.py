"""The contact-force filter's cost per control step, and what it does in a closed loop.

:class:`nspi_sym.controllers.contact_forces.ContactForceFilter` (a min-change QP on CasADi's
qpOASES keeping the contact forces in their linearised cones, margin 1 N) on

* Solo12 on its four point feet (12 joint torques, 4 × (4 faces + 1 normal) = 20 rows) and
* Talos on its two flat soles (28 joint torques, 2 × (16 wrench-cone rows + 1 normal) = 34 rows;
  soles 0.2 m × 0.13 m), the standing robots of docs/contacts.md,

each stepped along ``--steps`` control steps of a slowly moving state (the standing one with a
joint motion and rates of 0.1 to 0.5 rad/s) and a composed input that leaves the cones (a fixed
random torque of ±4 N·m on Solo12, ±20 N·m on Talos, plus a slow ramp), so that the QP is solved
at every step, hot-started from the step before, as in a control loop. Measured per step (µs):
``terms_us``, the compiled evaluation of the rows C(x), d(x) (the robot's contact forces'
terms); ``qp_us``, the QP solve (the filter's own timing: qpOASES through CasADi, from Python);
``solver_us``, qpOASES's own wall time in it; ``step_us``, the whole filter call; median and p95; the solver's iterations (median and largest),
the active rows (largest), the smallest row (N, ≥ margin) and the largest difference from a
brute-force reference (the least-distance programme by NNLS, every 10th step).

``closed_loop``: Solo12 standing, asked to move its CoM 5 cm forward with K_p = 400 1/s²,
K_d = 40 1/s under an upright base (the case of docs/contacts.md), μ = 0.3, 0.3 s on the design
model (RK4, 1 ms): the steps whose model forces leave the friction cone without the filter and
with it (``hierarchy=``: the change in priority order), the smallest friction margin (N) and the base's largest tilt
error, and the filter's active steps; ``closed_loop.mujoco``, the same for 0.5 s on MuJoCo
(``legged.floor_plant``, floor friction μ, when mujoco is installed): whether the loop diverged,
the feet's largest slip (m) and MuJoCo's measured friction margin (N).

Writes benchmarks/results/contact_force_filter.json.

    python benchmarks/bench_contact_force_filter.py [--steps 400]
"""

from __future__ import annotations

import argparse
import re
import sys
import time

import numpy as np
from results_io import RESULTS, Run, requires, write_results

MARGIN = 1.0
MU = 0.7
SOLE = (0.1, 0.1, 0.065)  # Talos's sole rectangle (forward, back, half width), m


def reference(C, d, u_h):
    """argmin ½‖u − u_h‖² s.t. C u ≥ d: the least-distance programme by NNLS (Lawson and Hanson)."""
    from scipy.optimize import nnls

    n = len(u_h)
    G, h = C, d - C @ u_h
    E = np.vstack([G.T, h[None, :]])
    e = np.zeros(n + 1)
    e[-1] = 1.0
    y, _ = nnls(E, e, maxiter=50 * E.shape[1])
    r = E @ y - e
    return u_h - r[:n] / r[-1]


def robots():
    from bench_wholebody_step import SOLES
    from bench_wholebody_step import build as talos_build

    from nspi_sym.robots import ContactDynamics
    from nspi_sym.scenarios.solo12 import FEET, solo12, standing

    robot = solo12()
    q0 = standing(robot)
    solo = ContactDynamics(robot, FEET, q0=q0, baumgarte=(400.0, 40.0), name="solo12_standing")
    talos, _, x_talos = talos_build()
    return {
        "solo12": (solo, np.concatenate([q0, np.zeros(robot.nv)]), {}, 4.0),
        "talos": (talos, x_talos, {"soles": {s: SOLE for s, _ in SOLES}}, 20.0),
    }


def per_step(name, dyn, x0, options, scale, steps) -> dict:
    from nspi_sym.controllers.contact_forces import ContactForceFilter

    t0 = time.perf_counter()
    filt = ContactForceFilter(dyn, MU, margin=MARGIN, **options)
    filt.terms(x0)  # waits for the compiled rows
    build_s = time.perf_counter() - t0
    robot, nu = dyn.robot, dyn.system.nu
    rng = np.random.default_rng(0)
    u_a, u_b = rng.uniform(-scale, scale, nu), rng.uniform(-scale, scale, nu)
    rates = rng.uniform(0.1, 0.5, nu) * rng.choice([-1.0, 1.0], nu)
    terms_us, step_us, worst_ref, min_row = [], [], 0.0, np.inf
    for k in range(steps):
        t = 1e-3 * k
        x = x0.copy()
        x[7 : robot.nq] += 0.05 * np.sin(rates * t * 10)
        x[robot.nq + 6 :] = rates
        u_h = u_a + (k / steps) * u_b
        start = time.perf_counter()
        C, d, _ = filt.terms(x)
        terms_us.append((time.perf_counter() - start) * 1e6)
        start = time.perf_counter()
        u = filt.filter(x, u_h)
        step_us.append((time.perf_counter() - start) * 1e6)
        min_row = min(min_row, float(np.min(C @ u - d)))
        if k % 10 == 0:
            worst_ref = max(worst_ref, float(np.abs(u - reference(C, d, u_h)).max()))
    active = np.asarray(filt.stats["active"], dtype=bool)
    qp_us = 1e3 * np.asarray(filt.stats["solve_ms"])[active]
    solver_us = 1e3 * np.asarray(filt.stats["solver_ms"])[active]
    iterations = np.asarray(filt.stats["iterations"])[active]
    out = {
        "nu": nu,
        "rows": filt.n_rows,
        "contacts": [c.frame for c in dyn.contacts],
        "build_and_compile_s": build_s,
        "steps": steps,
        "active_steps": int(active.sum()),
        "terms_us": {"median": float(np.median(terms_us)), "p95": float(np.percentile(terms_us, 95))},
        "qp_us": {"median": float(np.median(qp_us)), "p95": float(np.percentile(qp_us, 95))},
        "solver_us": {"median": float(np.median(solver_us)), "p95": float(np.percentile(solver_us, 95))},
        "step_us": {"median": float(np.median(step_us)), "p95": float(np.percentile(step_us, 95))},
        "iterations": {"median": float(np.median(iterations)), "max": int(iterations.max())},
        "active_rows_max": int(max(filt.stats["active_rows"])),
        "min_row_N": min_row - MARGIN,
        "max_difference_vs_reference": worst_ref,
    }
    print(
        f"{name}: {out['rows']} rows, n_u = {nu}: terms {out['terms_us']['median']:.0f} µs, QP "
        f"{out['qp_us']['median']:.0f} µs (p95 {out['qp_us']['p95']:.0f}; qpOASES {out['solver_us']['median']:.0f}), step {out['step_us']['median']:.0f} µs, "
        f"iterations median {out['iterations']['median']:.0f}, reference difference {worst_ref:.1e}"
    )
    return out


def closed_loop() -> dict:
    import nspi_sym as ns
    from nspi_sym.controllers.contact_forces import ContactForceFilter
    from nspi_sym.scenarios.solo12 import com_shift

    dyn, h, x0 = com_shift()
    mu, out = 0.3, {"mu": 0.3, "T_s": 0.3, "dt_s": 1e-3}
    for label, filt in (("without", None), ("with", ContactForceFilter(dyn, mu, margin=0.5, hierarchy=h))):
        r = ns.simulate(h, x0, T=0.3, dt=1e-3, method="rk4", input_filter=filt)
        m = dyn.metrics(r.x[:-1], r.u, mu=mu)
        row = {
            "friction_violations": m["friction_violations"],
            "unilateral_violations": m["unilateral_violations"],
            "min_friction_margin_N": m["min_friction_margin"],
            "base_orientation_error_max": float(np.abs(r.errors[:, 0]).max()),
            "com_error_start_m": float(r.errors[0, 1]),
            "com_error_end_m": float(r.errors[-1, 1]),
        }
        if filt is not None:
            active = r.stats["input_filter.active"].astype(bool)
            row["active_steps"] = int(active.sum())
            row["qp_us_median"] = float(np.median(1e3 * r.stats["input_filter.solve_ms"][active]))
        out[label] = row
        print(f"closed loop {label} the filter: {row}")
    out["steps"] = len(r.u)
    if requires("bench_contact_force_filter (MuJoCo)", "mujoco", hint="pip install mujoco"):
        out["mujoco"] = mujoco_loop(dyn, h, x0, mu)
    return out


def mujoco_loop(dyn, h, x0, mu) -> dict:
    """The closed loop on MuJoCo (legged.floor_plant: 1.6 cm foot spheres, floor friction μ, elliptic
    cone, 0.5 ms physics steps), 0.5 s, without and with the filter."""
    import casadi as ca

    import nspi_sym as ns
    from nspi_sym.campaigns import legged
    from nspi_sym.controllers.contact_forces import ContactForceFilter
    from nspi_sym.scenarios.solo12 import FEET, FOOT_RADIUS, urdf_path

    robot = dyn.robot
    feet = ca.Function("feet", [robot.q], [ca.horzcat(*(robot.frame_position(f) for f in FEET))])
    out = {"T_s": 0.5, "physics_dt_s": 5e-4, "friction": mu}
    for label, filt in (("without", None), ("with", ContactForceFilter(dyn, mu, margin=0.5, hierarchy=h))):
        plant = legged.floor_plant(h.system, urdf_path(), FEET, FOOT_RADIUS, friction=mu, physics_dt=5e-4)
        try:
            r = ns.simulate(h, x0, T=0.5, dt=1e-3, method="rk4", plant=plant, input_filter=filt)
        except FloatingPointError as exc:  # MuJoCo's state went non-finite
            at = re.search(r"ending at t = ([0-9.e+-]+) s", str(exc))
            out[label] = {"diverged": True, "diverged_at_s": float(at.group(1)) if at else None}
            print(f"MuJoCo {label} the filter: diverged")
            continue
        p0 = np.asarray(feet(r.x[0, : robot.nq]))
        slip = max(float(np.abs(np.asarray(feet(x[: robot.nq])) - p0)[:2].max()) for x in r.x)
        margin = np.asarray(r.stats["plant.foot_friction_margin"])
        m = dyn.metrics(r.x[:-1], r.u, mu=mu)
        out[label] = {
            "diverged": False,
            "model_friction_violations": m["friction_violations"],
            "mujoco_min_friction_margin_N": float(margin.min()),
            "mujoco_steps_outside_cone": int((margin.min(axis=1) < 0).sum()),
            "foot_slip_max_m": slip,
            "base_orientation_error_max": float(np.abs(r.errors[:, 0]).max()),
            "com_error_end_m": float(r.errors[-1, 1]),
        }
        print(f"MuJoCo {label} the filter: {out[label]}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--out", default=str(RESULTS / "contact_force_filter.json"))
    args = ap.parse_args(argv)
    if not requires("bench_contact_force_filter", "cmeel", "scipy", hint="pip install example-robot-data scipy"):
        return 0
    run = Run()
    rows = {name: per_step(name, *spec, args.steps) for name, spec in robots().items()}
    result = {
        "what": "ContactForceFilter per control step (compiled rows, qpOASES hot-started) on Solo12 (point feet) "
        "and Talos (flat soles), and a Solo12 closed loop with and without it",
        "margin_N": MARGIN,
        "mu": MU,
        "robots": rows,
        "closed_loop": closed_loop(),
        **run.record(),
    }
    write_results(args.out, result)
    print(run.load_line())
    return 0


if __name__ == "__main__":
    sys.exit(main())
