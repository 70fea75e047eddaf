"""The runs behind docs/results.md's "Off the design model": MuJoCo compares and robustness sweeps.

Each entry is an ``nspi`` command line whose output folder goes under ``results/``; after it
runs, the folder keeps what the docs read (summary.json, campaign.json, sweep.json, sweep.md,
the figures) and loses the per-trial files (``--keep-trials`` keeps them).

    python benchmarks/robustness.py --list
    python benchmarks/robustness.py [--only NAME ...] [--trials 20] [--workers 2]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MENAGERIE = ["--plant", "mujoco"]  # plant.joint_properties=menagerie is panda-reach's default
# the sweeps run each scenario's realtime preset (its PI and MPPI settings for a real control
# period: a fraction of the recommended preset's cost, so 20 trials per point stay affordable)
MUJOCO_DESIGN = ["--preset", "realtime", "--plant", "mujoco", "--set", "plant.joint_properties=design"]
REALTIME = ["--preset", "realtime"]
COMPENSATED = ["--set", "controller.delay_compensation=True"]  # the controller predicts over plant.delay


def sweep(scenario: str, preset: list[str], parameter: str, values: str, controllers: str = "pd,pi") -> list[str]:
    """``nspi sweep`` of ``scenario`` over ``parameter`` at ``values``, one campaign per value."""
    return ["sweep", scenario, *preset, "--parameter", parameter, "--values", values, "--controllers", controllers]


RUNS = {
    "panda-reach-mujoco": ["compare", "panda-reach", *MENAGERIE, "--controllers", "pd,pi"],
    "panda-reach-mujoco-drives": [
        "compare", "panda-reach", *MENAGERIE, "--controllers", "pd,pi",
        "--set", "model.armature=0.1", "--set", "model.damping=1.0", "--set", "cost.alpha=1.0", "--set", "cost.terminal_weight=5000.0",
    ],
    "panda-reach-mujoco-menagerie": [
        "compare", "panda-reach", *MENAGERIE, "--controllers", "pd,pi",
        "--set", "model.armature=0.1", "--set", "model.damping=1.0", "--set", "cost.alpha=1.0", "--set", "cost.terminal_weight=10000.0",
    ],
    "panda-reach-mujoco-menagerie-ilqr": ["compare", "panda-reach", "--preset", "menagerie", "--controllers", "pd,ilqr", "--set", "ilqr.max_iterations=3"],
    "sweep-panda-damping": sweep("panda-reach", MUJOCO_DESIGN, "plant.damping", "0.0,0.2,1.0"),
    "sweep-panda-mass": sweep("panda-reach", MUJOCO_DESIGN, "plant.mass_scale", "0.8,1.0,1.2", "pd,pi,mppi"),
    "sweep-panda-delay": sweep("panda-reach", MUJOCO_DESIGN, "plant.delay", "0,1,2,3", "pd,pi,mppi"),
    "sweep-panda-noise": sweep("panda-reach", MUJOCO_DESIGN, "plant.noise.joint_rates", "0.0,0.02,0.1", "pd,pi,mppi"),
    "sweep-two-agents-delay": sweep("two-agents", REALTIME, "plant.delay", "0,1,2,3", "pd,pi,mppi"),
    "sweep-two-agents-noise": sweep("two-agents", REALTIME, "plant.noise.position", "0.0,0.1,0.3,1.0", "pd,pi,mppi"),
    "sweep-two-agents-delay-compensated": sweep(
        "two-agents", [*REALTIME, *COMPENSATED], "plant.delay", "0,1,2,3", "pd,pi,mppi"
    ),
    # the sweep-panda-delay plant and preset with compensation (its delay 0 is sweep-panda-delay's)
    "sweep-panda-delay-design-compensated": sweep(
        "panda-reach", [*MUJOCO_DESIGN, *COMPENSATED], "plant.delay", "1,2,3"
    ),
    # delay 0 with compensation is the menagerie preset itself: panda-reach-mujoco-menagerie
    "sweep-panda-delay-compensated": sweep(
        "panda-reach", ["--preset", "menagerie", *COMPENSATED], "plant.delay", "1,2,3"
    ),
}  # fmt: skip


def prune(folder: Path) -> None:
    """Keep what the docs read; drop per-trial files, reports and run litter."""
    for path in sorted(folder.rglob("*"), reverse=True):
        if path.is_dir() and path.name == "trials":
            shutil.rmtree(path)
        elif path.is_file() and path.name in ("report.md", "report.html", "nspi-files.txt", ".nspi-lock"):
            path.unlink()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None, help=f"from {list(RUNS)}")
    parser.add_argument("--list", action="store_true")
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--keep-trials", action="store_true")
    args = parser.parse_args()
    if args.list:
        for name, argv in RUNS.items():
            print(f"{name}: nspi {' '.join(argv)}")
        return 0
    for name in args.only or list(RUNS):
        out = ROOT / "results" / name
        argv = [*RUNS[name], "--trials", str(args.trials), "--seed", str(args.seed), "--out", str(out)]
        argv += ["--workers", str(args.workers), "--quiet", "--no-report"] + (["--resume"] if out.exists() else [])
        start = time.perf_counter()
        print(f"{name}: nspi {' '.join(argv)}", flush=True)
        code = subprocess.call([sys.executable, "-m", "nspi_sym", *argv], cwd=ROOT)
        print(f"{name}: exit {code} after {time.perf_counter() - start:.0f} s", flush=True)
        if code != 0:
            return code
        if not args.keep_trials:
            prune(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
