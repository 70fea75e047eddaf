"""Solo12 standing under the contact-consistent hierarchy, on the design model and in MuJoCo.

The controller is examples/standing_solo12.py's: four point feet held by the contact-consistent
dynamics (Baumgarte K_p = 400 1/s², K_d = 40 1/s), base orientation above the CoM level (its
ground projection 3 cm ahead of the feet's centre, its height 2 cm down), PD on both, stepped by
``nspi_sym.Controller`` every Δt = 1 ms for T = 2 s, with the paper's composition of the levels
(``projected``) and with each level correcting what the one above does to it (``compensated``,
see :mod:`nspi_sym.hierarchy`). The plants:

* ``design``: the controller's own model, RK4 with two substeps of 0.5 ms;
* ``mujoco``: MuJoCo (the example-robot-data URDF on a free joint, a 1.6 cm sphere at each foot
  frame, a floor 1.6 cm below the feet's start so the spheres rest on it, sliding friction μ,
  0.5 ms physics steps), with MuJoCo's default pyramidal friction cone, then with the elliptic
  cone and ``impratio`` 10, the setting MuJoCo's documentation gives against soft-contact creep.

Per plant: the feet's largest horizontal slip from their start (m), the base's height change and
its largest tilt (rad), how far the CoM moved (m), MuJoCo's contact forces (smallest normal
force, largest tangential-to-normal ratio) next to the model's λ(x, τ), whether it fell (base
below 0.1 m or tilted beyond 0.5 rad) and the median ms of a control step (controller and plant).
Writes benchmarks/results/solo_stand_mujoco.json.

Run:  python benchmarks/solo_stand_mujoco.py [--seconds 2.0]
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np
from results_io import RESULTS, Run, requires, write_results

ROOT = Path(__file__).resolve().parents[1]
FOOT_RADIUS = 0.016  # m, Solo12's foot
DT, PHYSICS_DT = 0.001, 0.0005  # s
FALL_HEIGHT, FALL_TILT = 0.1, 0.5  # m, rad


def example():
    spec = importlib.util.spec_from_file_location("standing_solo12", ROOT / "examples" / "standing_solo12.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def mujoco_plant(ex, dyn, friction: float, elliptic: bool):
    import mujoco

    from nspi_sym.plants import MujocoPlant, add_floor, add_spheres, load_spec

    spec = load_spec(ex.solo12_path())
    add_floor(spec, friction=friction, height=-FOOT_RADIUS)  # the design model's feet are at z = 0
    add_spheres(spec, {foot: [((0.0, 0.0, 0.0), FOOT_RADIUS)] for foot in ex.FEET})
    if elliptic:
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = 10.0
    return MujocoPlant(dyn.system, spec, physics_dt=PHYSICS_DT, description="solo12.urdf on a floor")


def contact_forces(plant) -> np.ndarray:
    """(normal, tangential) force of every MuJoCo contact now (N)."""
    import mujoco

    out = []
    for i in range(plant.data.ncon):
        f = np.zeros(6)
        mujoco.mj_contactForce(plant.model, plant.data, i, f)
        out.append((f[0], np.linalg.norm(f[1:3])))
    return np.array(out).reshape(-1, 2)


def tilt(xi) -> float:
    """The angle (rad) between the base's z axis and the world's, from the quaternion (x, y, z, w)."""
    x, y, _, _ = xi / np.linalg.norm(xi)
    return float(np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)))


def stand(ex, dyn, h, x0, plant, seconds: float) -> dict:
    import casadi as ca

    import nspi_sym as ns

    robot = dyn.robot
    feet = ca.Function("feet", [robot.q], [ca.horzcat(*(robot.frame_position(f) for f in ex.FEET))])
    com = ca.Function("com", [robot.q], [robot.center_of_mass()])
    steps = round(seconds / DT)
    slip, lowest, worst_tilt, normal, ratio, ms = 0.0, np.inf, 0.0, np.inf, 0.0, []
    model_normal, model_ratio = np.inf, 0.0
    with ns.Controller(h, dt=DT) as ctrl:
        x = plant.reset(x0)
        ctrl.reset(x, 0.0, seconds)
        start = np.asarray(feet(x[: robot.nq]))
        for k in range(steps):
            t0 = time.perf_counter()
            u = ctrl.step(k * DT, x)
            lam = dyn.forces_at(x, u).reshape(len(ex.FEET), 3)
            x = plant.step(u, DT)
            ms.append((time.perf_counter() - t0) * 1e3)
            slip = max(slip, float(np.abs(np.asarray(feet(x[: robot.nq]))[:2] - start[:2]).max()))
            lowest, worst_tilt = min(lowest, float(x[2])), max(worst_tilt, tilt(x[3:7]))
            model_normal = min(model_normal, float(lam[:, 2].min()))
            model_ratio = max(model_ratio, float((np.linalg.norm(lam[:, :2], axis=1) / lam[:, 2]).max()))
            if hasattr(plant, "data"):
                f = contact_forces(plant)
                normal = min(normal, float(f[:, 0].min()) if len(f) else 0.0)
                ratio = max(ratio, float((f[:, 1] / np.maximum(f[:, 0], 1e-12)).max()) if len(f) else 0.0)
            if x[2] < FALL_HEIGHT or tilt(x[3:7]) > FALL_TILT:
                break
    moved = np.asarray(com(x[: robot.nq]), float).ravel() - np.asarray(com(x0[: robot.nq]), float).ravel()
    out = {
        "seconds": (k + 1) * DT,
        "fell": bool(x[2] < FALL_HEIGHT or tilt(x[3:7]) > FALL_TILT),
        "foot_slip_max_m": slip,
        "base_height_change_m": float(x[2] - x0[2]),
        "base_height_lowest_m": lowest,
        "base_tilt_max_rad": worst_tilt,
        "com_moved_m": moved.tolist(),  # asked: 3 cm forward of the feet's centre, 2 cm down
        "model_normal_force_min_N": model_normal,
        "model_tangential_ratio_max": model_ratio,
        "step_ms_median": float(np.median(ms)),
    }
    if hasattr(plant, "data"):
        out.update(
            {
                "mujoco_normal_force_min_N": normal,
                "mujoco_tangential_ratio_max": ratio,
                "ground_contacts": plant.info["ground_contacts"],
                "collisions": plant.info["contacts"],
            }
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--friction", type=float, default=1.0, help="the floor's sliding friction μ")
    ap.add_argument("--out", default=str(RESULTS / "solo_stand_mujoco.json"))
    args = ap.parse_args(argv)
    if not requires("solo_stand_mujoco", "mujoco", "cmeel", hint="pip install 'nspi_sym[mujoco]' example-robot-data"):
        return 0
    from nspi_sym.plant import DesignPlant

    run = Run()
    ex = example()
    t0 = time.perf_counter()
    dyn, h, x0 = ex.build()
    build_s = time.perf_counter() - t0
    hierarchies = {"projected": h, "compensated": ex.build("compensated")[1]}
    plants = {
        "design": lambda: DesignPlant(dyn.system, "rk4", substeps=round(DT / PHYSICS_DT)),
        "mujoco_pyramidal": lambda: mujoco_plant(ex, dyn, args.friction, elliptic=False),
        "mujoco_elliptic_impratio10": lambda: mujoco_plant(ex, dyn, args.friction, elliptic=True),
    }
    rows = {}
    for composition, hierarchy in hierarchies.items():
        for plant_name, make in plants.items():
            name = f"{plant_name}_{composition}"
            rows[name] = stand(ex, dyn, hierarchy, x0, make(), args.seconds)
            r = rows[name]
            print(
                f"{name:40s} slip {1e3 * r['foot_slip_max_m']:7.2f} mm, height {1e3 * r['base_height_change_m']:+7.2f} mm, "
                f"tilt {r['base_tilt_max_rad']:.4f} rad, fell {r['fell']}, {r['step_ms_median']:.2f} ms/step"
            )
    write_results(
        args.out,
        {
            "what": "Solo12 standing on four point feet under the contact-consistent PD hierarchy "
            "(examples/standing_solo12.py), the design model against MuJoCo with a floor",
            "seconds": args.seconds,
            "dt": DT,
            "physics_dt": PHYSICS_DT,
            "friction": args.friction,
            "foot_radius_m": FOOT_RADIUS,
            "build_s": build_s,
            "plants": rows,
            **run.record(),
        },
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
