"""Single trials that show where humanoid-reach's PI level parts from its design model.

Each variant is the recommended preset with a few ``--set`` values, run for one trial (seed 0)
on the design model or on the MuJoCo plant (``plant.joint_friction`` / ``plant.joint_damping``:
None keeps the URDF's joint losses, 1 N·m and 1 N·m·s/rad on the torso and arm joints, which the
design model does not have). Recorded per variant: the hand's final distance to the target (m),
the hand's closest approach (m), the smallest base-height, tilt and foot-slip margins (m, rad, m;
negative = fallen or slipped), the arm spheres' smallest clearance from the wall (m), and, for a
trial that stopped, the error that stopped it. Writes
``benchmarks/results/humanoid_mujoco_explore.json``.

    python benchmarks/humanoid_mujoco_explore.py [--only NAME ...]
"""

from __future__ import annotations

import argparse
import sys
import warnings

import numpy as np
from results_io import RESULTS, Run, requires, write_results

NO_FRICTION = {"plant.joint_friction": 0.0}
NO_LOSSES = {"plant.joint_friction": 0.0, "plant.joint_damping": 0.0}
UPRIGHT = {"balance_hold": "upright"}
VARIANTS = {
    "PD, design model": ("pd", "design", {}),
    "PD, MuJoCo": ("pd", "mujoco", {}),
    "PI, design model": ("pi", "design", {}),
    "PI, MuJoCo": ("pi", "mujoco", {}),
    "PI, MuJoCo, no joint friction": ("pi", "mujoco", NO_FRICTION),
    "PI, MuJoCo, no joint losses": ("pi", "mujoco", NO_LOSSES),
    "PI, design model, upright": ("pi", "design", UPRIGHT),
    "PI, MuJoCo, upright": ("pi", "mujoco", UPRIGHT),
    "PI, MuJoCo, no joint losses, upright": ("pi", "mujoco", {**NO_LOSSES, **UPRIGHT}),
}


def run(controller: str, plant: str, overrides: dict, seed: int = 0) -> dict:
    from nspi_sym import scenarios
    from nspi_sym.campaigns import trial
    from nspi_sym.campaigns.presets import apply_preset

    scenario = scenarios.get("humanoid-reach")
    values, _ = apply_preset(scenario, "recommended", {**overrides, "plant": plant})
    setup = trial.build_setup("humanoid-reach", controller, values)
    keys = ("final_distance_m", "closest_distance_m", "min_base_height_m", "min_base_tilt_rad", "min_foot_slip_m")
    row = {"controller": controller, "plant": plant, "overrides": overrides, "seed": seed, "stopped": None}
    row.update(dict.fromkeys((*keys, "min_clearance_m")))  # None (rendered "–") for a trial that stopped
    try:
        result = trial.simulate_setup(setup, controller, seed)
    except FloatingPointError as exc:
        return {**row, "stopped": str(exc).split("; ")[0][:200]}
    arrays = trial.trial_arrays(setup, result)
    hand = np.asarray(arrays["errors"])[:, int(arrays["goal_index"])]

    def smallest(name):
        return float(np.min(arrays[f"margin_{name}"]))

    return {
        **row,
        "final_distance_m": float(hand[-1]),
        "closest_distance_m": float(hand.min()),
        "min_base_height_m": smallest("base_height"),
        "min_base_tilt_rad": smallest("base_tilt"),
        "min_foot_slip_m": smallest("foot_slip"),
        "min_clearance_m": float(np.min(arrays["clearance"])),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None, help=f"from {list(VARIANTS)}")
    args = parser.parse_args(argv)
    if not requires(
        "humanoid_mujoco_explore", "mujoco", "cmeel", hint="pip install 'nspi_sym[mujoco]' example-robot-data"
    ):
        return 0
    warnings.simplefilter("ignore")
    started = Run()
    rows = []
    for name in args.only or list(VARIANTS):
        controller, plant, overrides = VARIANTS[name]
        row = {"variant": name, **run(controller, plant, overrides)}
        rows.append(row)
        print(f"{name}: {row.get('final_distance_m')} m, stopped: {row['stopped']}", flush=True)
    write_results(
        RESULTS / "humanoid_mujoco_explore.json",
        {
            "what": "humanoid-reach, recommended preset, one trial per variant (seed 0)",
            "rows": rows,
            **started.record(),
        },
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
