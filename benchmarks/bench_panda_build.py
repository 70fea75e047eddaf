"""Time to build and compile the ``panda-reach`` hierarchy for PD, PI and iLQR: from an empty cache, and cached.

"Build and compile" is everything before the first control step of a trial: parse the URDF,
derive the four levels (J, J̇, Λ, δ of every task), build the hierarchy, and generate and
compile its C (closed-loop step, diagnostics, and the controller's own code: the path
integral's rollout kernel, iLQR's backward and forward passes), i.e.
``build_setup("panda-reach", controller)`` followed by a one-step ``simulate``. Each
measurement runs in a fresh Python process (so nothing is loaded in memory) with
``NSPI_SYM_CACHE`` set to a new temporary directory: the first run compiles everything, the
next ``--cached`` runs find the libraries on disk. Medians of the cached runs.

Where the time goes: every library built from the empty cache is listed with the size of its
C, the time CasADi took to write it (``codegen_s``) and the time to compile it (``build_s``,
wall, from ``start_s`` to ``end_s`` after the build began; for a library compiled in pieces,
:mod:`nspi_sym.codegen.units`, each unit's time in ``units_s``). The libraries of a run build
side by side (:func:`nspi_sym.codegen.background.compile_later`), every compiler process taking
one of the CPUs' slots (costliest waiting unit first), so a library's ``build_s`` includes its
waits for a slot; ``compiler_cpu_s`` is the CPU time of all compiler processes. iLQR's passes
are found by their recipe (:mod:`nspi_sym.codegen.derived`) in the cached runs, before they are
derived.

Targets: PD and PI ≤ 20 s, iLQR ≤ 60 s from an empty cache (everything up to and including the
first control step); ≤ 0.5 s cached, for the build alone (``ready_s``: until the controller can
take its first step). The first control step's own time is reported beside it
(``first_step_s``): with the libraries loaded it is control, not build (iLQR's first step solves
its problem from a cold start, 20 iterations; later steps are warm-started).

    python benchmarks/bench_panda_build.py [--controllers pd,pi,ilqr] [--cached 3] [--out benchmarks/results/panda_build.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
from results_io import RESULTS, write_results

TARGETS_S = {"pd": 20.0, "pi": 20.0, "ilqr": 60.0}
CACHED_TARGET_S = 0.5
OVERRIDES = {"pi": {"pi.samples": 1000, "pi.horizon": 50, "sampler.threads": 2}}

CHILD = r"""
import json, os, resource, subprocess, sys, time
t0 = time.perf_counter()
import casadi as ca
from nspi_sym import simulate
from nspi_sym.campaigns.trial import build_setup
from nspi_sym.codegen import units
t_import = time.perf_counter()
libraries, compiler_calls, codegen = [], [], []
run, generate, build_library = subprocess.run, ca.CodeGenerator.generate, units.build_library

def timed_run(cmd, *args, **kwargs):
    t = time.perf_counter()
    out = run(cmd, *args, **kwargs)
    sources = [c for c in cmd if isinstance(c, str) and c.endswith(".c")]
    if sources:  # libraries build side by side: a call belongs to the build folder of its source
        compiler_calls.append({"dir": os.path.dirname(sources[0]), "bytes": os.path.getsize(sources[0]),
                               "flags": [c for c in cmd if c.startswith("-O")], "s": time.perf_counter() - t})
    return out

def timed_generate(self, *args, **kwargs):
    t = time.perf_counter()
    out = generate(self, *args, **kwargs)
    codegen.append(time.perf_counter() - t)
    return out

def timed_build(src, out, compiler, flags, what, *args, **kwargs):
    t = time.perf_counter()
    build_library(src, out, compiler, flags, what, *args, **kwargs)
    end = time.perf_counter()
    calls = [c for c in compiler_calls if c["dir"] == os.path.dirname(str(src))]
    lane = what.startswith("nspi_fold_")  # lane code is written by nspi_sym, not by CasADi's generator
    libraries.append({"function": "path-integral rollout kernel (lane code)" if lane else what,
                      "c_mb": os.path.getsize(src) / 1e6, "codegen_s": None if lane or not codegen else codegen[-1],
                      "flags": " ".join(calls[0]["flags"]), "units": len(calls), "build_s": end - t,
                      "start_s": t - t_build, "end_s": end - t_build,
                      "units_s": [c["s"] for c in calls] if len(calls) > 1 else None})

from nspi_sym.controller import Controller
controller_step, steps = Controller.step, []

def timed_step(self, *args, **kwargs):  # the first control step's own time (iLQR: its first solve)
    t = time.perf_counter()
    out = controller_step(self, *args, **kwargs)
    steps.append(time.perf_counter() - t)
    return out

subprocess.run, ca.CodeGenerator.generate, units.build_library = timed_run, timed_generate, timed_build
Controller.step = timed_step
controller, overrides = sys.argv[1], json.loads(sys.argv[2])
setup = build_setup("panda-reach", controller, overrides)
t_build = time.perf_counter()
simulate(setup.hierarchy, setup.x0, setup.dt, setup.dt, seed=0)
t_done = time.perf_counter()
cpu = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"import_s": t_import - t0, "build_s": t_build - t_import, "compile_and_first_step_s": t_done - t_build,
                  "total_s": t_done - t_import, "first_step_s": steps[0], "ready_s": t_done - t_import - steps[0],
                  "compiler_cpu_s": cpu.ru_utime + cpu.ru_stime,
                  "libraries": sorted(libraries, key=lambda lib: lib["start_s"])}))
"""


def run_child(cache: str, controller: str) -> dict:
    env = dict(os.environ, NSPI_SYM_CACHE=cache)
    env.pop("NSPI_SYM_NO_COMPILE", None)
    overrides = json.dumps(OVERRIDES.get(controller, {}))
    out = subprocess.run(
        [sys.executable, "-c", CHILD, controller, overrides], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(controller: str, cached_runs: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="nspi-panda-cache-") as cache:
        load = os.getloadavg()
        empty = run_child(cache, controller)
        n_libs = len([f for f in os.listdir(cache) if f.endswith(".so")])
        cached = [run_child(cache, controller) for _ in range(cached_runs)]
    for run in cached:
        run.pop("libraries")
    cached_total = float(np.median([c["total_s"] for c in cached]))
    cached_ready = float(np.median([c["ready_s"] for c in cached]))
    return {
        "overrides": OVERRIDES.get(controller, {}),
        "empty_cache": empty,
        "compiled_libraries": n_libs,
        "cached_runs": cached,
        "cached_total_s_median": cached_total,
        "cached_ready_s_median": cached_ready,
        "cached_first_step_s_median": float(np.median([c["first_step_s"] for c in cached])),
        "target_empty_cache_s": TARGETS_S[controller],
        "pass": bool(empty["total_s"] <= TARGETS_S[controller] and cached_ready <= CACHED_TARGET_S),
        "load_before": list(load),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--controllers", default="pd,pi,ilqr")
    ap.add_argument("--cached", type=int, default=3, help="cached runs (fresh processes)")
    ap.add_argument("--out", default=str(RESULTS / "panda_build.json"))
    args = ap.parse_args(argv)
    from nspi_sym.campaigns import provenance

    controllers = args.controllers.split(",")
    unknown = sorted(set(controllers) - set(TARGETS_S))
    if unknown:
        ap.error(f"--controllers: {unknown} are not among {sorted(TARGETS_S)}")
    runs = {}
    for controller in controllers:
        runs[controller] = row = measure(controller, args.cached)
        print(
            f"panda-reach {controller}: empty cache {row['empty_cache']['total_s']:.1f} s "
            f"({row['compiled_libraries']} libraries), cached {row['cached_ready_s_median']:.2f} s "
            f"+ first step {row['cached_first_step_s_median']:.2f} s; "
            f"target {TARGETS_S[controller]:.0f} s / {CACHED_TARGET_S} s",
            flush=True,
        )
        for lib in row["empty_cache"]["libraries"]:
            print(
                f"    {lib['function']}: {lib['c_mb']:.2f} MB of C, {lib['build_s']:.1f} s, {lib['flags']}, {lib['units']} unit(s)"
            )
    result = {
        "scenario": "panda-reach",
        "what": "build_setup + one-step simulate (derive, build, generate and compile C, first control step)",
        "machine": provenance.machine(),
        "versions": provenance.versions(),
        "runs": runs,
        "targets": {"empty_cache_s": TARGETS_S, "cached_s": CACHED_TARGET_S},
        "pass": all(row["pass"] for row in runs.values()),
        "load": os.getloadavg(),
    }
    write_results(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
