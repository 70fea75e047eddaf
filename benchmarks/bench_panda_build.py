"""Time to build and compile the ``panda-reach`` hierarchy: from an empty cache, and cached.

"Build and compile" is everything before the first control step of a path-integral trial:
parse the URDF, derive the four levels (J, J̇, Λ, δ of every task), build the hierarchy, and
generate and compile its C (closed-loop step, diagnostics, the path integral's rollout
kernels), i.e. ``build_setup("panda-reach", "pi")`` followed by a one-step ``simulate``.
Each measurement runs in a fresh Python process (so nothing is loaded in memory) with
``NSPI_SYM_CACHE`` set to a new temporary directory: the first run compiles everything, the
next ``--cached`` runs find the libraries on disk. Medians of the cached runs; targets
≤ 60 s from an empty cache and ≤ 2 s cached.

    python benchmarks/bench_panda_build.py [--cached 3] [--out benchmarks/results/panda_build.json]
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

CHILD = r"""
import json, time
t0 = time.perf_counter()
from nspi_sym import simulate
from nspi_sym.campaigns.trial import build_setup
t_import = time.perf_counter()
setup = build_setup("panda-reach", "pi", {"samples": 1000, "horizon": 50, "threads": 2})
t_build = time.perf_counter()
simulate(setup.hierarchy, setup.x0, setup.dt, setup.dt, seed=0)
t_done = time.perf_counter()
print(json.dumps({"import_s": t_import - t0, "build_s": t_build - t_import, "compile_and_first_step_s": t_done - t_build,
                  "total_s": t_done - t_import}))
"""


def run_child(cache: str) -> dict:
    env = dict(os.environ, NSPI_SYM_CACHE=cache)
    env.pop("NSPI_SYM_NO_COMPILE", None)
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cached", type=int, default=3, help="cached runs (fresh processes)")
    ap.add_argument("--out", default=str(RESULTS / "panda_build.json"))
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="nspi-panda-cache-") as cache:
        empty = run_child(cache)
        n_libs = len([f for f in os.listdir(cache) if f.endswith(".so")])
        cached = [run_child(cache) for _ in range(args.cached)]
    cached_total = float(np.median([c["total_s"] for c in cached]))
    result = {
        "scenario": "panda-reach",
        "controller": "pi (M = 1000, H = 50, 2 threads)",
        "what": "build_setup + one-step simulate (derive, build, generate and compile C, first control step)",
        "empty_cache": empty,
        "compiled_libraries": n_libs,
        "cached_runs": cached,
        "cached_total_s_median": cached_total,
        "targets": {"empty_cache_s_max": 60.0, "cached_s_max": 2.0},
        "pass": bool(empty["total_s"] <= 60.0 and cached_total <= 2.0),
        "load": os.getloadavg(),
    }
    write_results(args.out, result)
    print(
        f"panda-reach build: empty cache {empty['total_s']:.1f} s ({n_libs} libraries), "
        f"cached {cached_total:.2f} s (median of {args.cached}); targets 60 s / 2 s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
