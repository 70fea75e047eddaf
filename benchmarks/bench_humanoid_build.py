"""Building ``humanoid-reach`` (Talos): from an empty cache and from a warm one.

One build is what a trial needs before its first control step: the scenario's set-up (the
symbolic whole-body model, the hierarchy, for PI the upper-body chain and its compiled input
map), the compiled control function of the hierarchy, and for PI the compiled sampler (its lane
kernel). ``--cold``: every compile into an empty cache (``NSPI_SYM_CACHE`` a fresh folder), then
the same build from that cache (warm). Without it only the warm builds are timed (the cache as
it is, after one untimed build). A warm build runs in a fresh Python process (nothing loaded in
memory, every library on disk; the package imported before the clock starts, ``import_s``),
``--warm-runs`` times: the median by total is reported, every run is kept. Per controller (pd,
pi): seconds for the set-up, the control function, the sampler and in all.
Targets: from an empty cache ≤ 180 s, warm ≤ 2 s. Writes benchmarks/results/humanoid_build.json.

    python benchmarks/bench_humanoid_build.py [--cold] [--warm-runs 3]
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results_io import RESULTS, Run, requires, write_results

TARGET_COLD_S = 180.0
TARGET_WARM_S = 2.0


def build(controller: str) -> dict:
    from nspi_sym.campaigns.trial import build_setup
    from nspi_sym.codegen.compile import compile_function

    t0 = time.perf_counter()
    setup = build_setup("humanoid-reach", controller, {})
    t_setup = time.perf_counter() - t0
    h = setup.hierarchy
    t0 = time.perf_counter()
    compile_function(h.control_function())
    t_control = time.perf_counter() - t0
    t_sampler = 0.0
    for level in h.external_levels:
        t0 = time.perf_counter()
        level.controller.bind(h, level.index).close()
        t_sampler += time.perf_counter() - t0
    total = t_setup + t_control + t_sampler
    return {"setup_s": t_setup, "control_function_s": t_control, "sampler_s": t_sampler, "total_s": total}


CHILD = """
import json, sys, time
t0 = time.perf_counter()
from nspi_sym import scenarios
from bench_humanoid_build import build
scenarios.get("humanoid-reach")  # its module imported
t_import = time.perf_counter() - t0
print(json.dumps({**build(sys.argv[1]), "import_s": t_import}))
"""


def build_fresh(controller: str) -> dict:
    """:func:`build` in a new Python process (the cache as ``NSPI_SYM_CACHE`` says)."""
    out = subprocess.run(
        [sys.executable, "-c", CHILD, controller],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).resolve().parent,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def warm_builds(controller: str, runs: int) -> tuple[dict, list[dict]]:
    """(the median run by total, every run) of ``runs`` warm builds in fresh processes."""
    done = sorted((build_fresh(controller) for _ in range(runs)), key=lambda r: r["total_s"])
    return done[(len(done) - 1) // 2], done


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cold", action="store_true", help="compile into an empty cache first")
    ap.add_argument("--controllers", default="pd,pi")
    ap.add_argument("--warm-runs", type=int, default=3, help="warm builds per controller, each in a fresh process")
    ap.add_argument("--out", default=str(RESULTS / "humanoid_build.json"))
    args = ap.parse_args(argv)
    if not requires("bench_humanoid_build", "cmeel", hint="pip install example-robot-data"):
        return 0
    run = Run()
    if args.cold:  # an empty cache, removed at exit (its libraries are only this run's)
        empty = tempfile.TemporaryDirectory(prefix="nspi-humanoid-build-")
        atexit.register(empty.cleanup)
        os.environ["NSPI_SYM_CACHE"] = empty.name
    out = {}
    for controller in args.controllers.split(","):
        row = {}
        if args.cold:
            row["cold"] = build(controller)
        else:
            build(controller)  # untimed: fills the cache
        row["warm"], row["warm_runs"] = warm_builds(controller, args.warm_runs)
        out[controller] = row
        print(
            f"{controller}: "
            + (f"empty cache {row['cold']['total_s']:.0f} s, " if args.cold else "")
            + f"warm {row['warm']['total_s']:.2f} s",
            flush=True,
        )
    worst_warm = max(r["warm"]["total_s"] for r in out.values())
    worst_cold = max(r["cold"]["total_s"] for r in out.values()) if args.cold else None
    result = {
        "what": "building humanoid-reach: set-up, compiled control function and sampler, per controller (warm: in fresh "
        "processes, the median of warm_runs)",
        "builds": out,
        "warm_s_max": worst_warm,
        "cold_s_max": worst_cold,
        "targets": {"cold_s_max": TARGET_COLD_S, "warm_s_max": TARGET_WARM_S},
        "pass_warm": bool(worst_warm <= TARGET_WARM_S),
        "pass_cold": None if worst_cold is None else bool(worst_cold <= TARGET_COLD_S),
        **run.record(),
    }
    write_results(args.out, result)
    print(run.load_line())
    return 0


if __name__ == "__main__":
    sys.exit(main())
