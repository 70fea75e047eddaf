"""Single trials that show what the MuJoCo Menagerie Panda needs of panda-reach's PI level.

Each variant is the recommended preset with a few ``--set`` values, run for one trial (seed 0)
on the MuJoCo Panda with Menagerie's joint properties (``plant: menagerie``) or on the
controller's own design model (``plant: design``), through :class:`nspi_sym.Controller`.
Recorded per variant: the end effector's final distance to the target (m), the largest
commanded torque per joint beyond gravity (N·m) and the wall contacts MuJoCo counted. Writes
``benchmarks/results/panda_mujoco_explore.json``.

    python benchmarks/panda_mujoco_explore.py [--only NAME ...]
"""

from __future__ import annotations

import argparse
import os
import warnings

import numpy as np
from results_io import RESULTS, write_results

DRIVES = {"model.armature": 0.1, "model.damping": 1.0}
VARIANTS = {
    "recommended": ("menagerie", {}),
    "drives": ("menagerie", DRIVES),
    "drives, own model": ("design", DRIVES),
    "drives, alpha 1, own model": ("design", {**DRIVES, "cost.alpha": 1.0}),
    "drives, alpha 1": ("menagerie", {**DRIVES, "cost.alpha": 1.0}),
    "alpha 1": ("menagerie", {"cost.alpha": 1.0}),
    "drives, alpha 1, terminal 5000": ("menagerie", {**DRIVES, "cost.alpha": 1.0, "cost.terminal_weight": 5000.0}),
    "alpha 1, terminal 5000": ("menagerie", {"cost.alpha": 1.0, "cost.terminal_weight": 5000.0}),
}


def run(plant_kind: str, overrides: dict, seed: int = 0) -> dict:
    import casadi as ca

    import nspi_sym as ns
    from nspi_sym import scenarios
    from nspi_sym.campaigns.presets import apply_preset
    from nspi_sym.plants import panda_plant
    from nspi_sym.scenarios import panda_reach

    scenario = scenarios.get("panda-reach")
    values, _ = apply_preset(scenario, "recommended", overrides)
    setup = scenario.build("pi", values)
    h = setup.hierarchy
    if plant_kind == "design":
        plant = ns.DesignPlant(h.system)
    else:
        plant = panda_plant(h.system, setup.values, joint_properties="menagerie", spheres=panda_reach.SPHERES)
    ee = ca.Function("ee", [h.system.x], [h.system.robot.frame_position(panda_reach.END_EFFECTOR)])
    target = np.asarray(setup.values["target"])
    n = int(round(setup.T / setup.dt))
    x = plant.reset(setup.x0)
    torques, contacts = [], 0
    with ns.Controller(h, dt=setup.dt, params=setup.params, seed=seed) as ctrl:
        ctrl.reset(x, T=setup.T)
        for i in range(n):
            u = ctrl.step(i * setup.dt, x)
            torques.append(h.system.input_matrix @ u)
            x = plant.step(u, setup.dt)
            contacts += int(plant.info.get("contacts", 0))
    state = getattr(plant, "state", x)
    return {
        "plant": plant_kind,
        "overrides": overrides,
        "seed": seed,
        "final_distance_m": float(np.linalg.norm(np.asarray(ee(state)).ravel() - target)),
        "max_torque_beyond_gravity_Nm": np.abs(np.array(torques)).max(axis=0).round(2).tolist(),
        "wall_contacts": contacts,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None, help=f"from {list(VARIANTS)}")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from nspi_sym.campaigns.provenance import machine, versions

    rows = []
    for name in args.only or list(VARIANTS):
        plant_kind, overrides = VARIANTS[name]
        row = {"variant": name, **run(plant_kind, overrides)}
        rows.append(row)
        print(f"{name}: {row['final_distance_m']:.4f} m ({plant_kind})", flush=True)
    write_results(
        RESULTS / "panda_mujoco_explore.json",
        {"what": "panda-reach PI, one trial per variant (seed 0)", "rows": rows, "machine": machine(),
         "versions": versions(), "load": os.getloadavg()},
    )  # fmt: skip


if __name__ == "__main__":
    main()
