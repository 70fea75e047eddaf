"""Cost of verifying a cached library before loading it (nspi_sym.codegen.cache.check).

Every process checks each library's size and SHA-256 against its checksum file once, before
its first load. This measures that check for the libraries of a fresh cache holding what one
single-agent path-integral trial compiles (its CasADi functions and its lane kernel), and
for the largest library of the user's cache (``$NSPI_SYM_CACHE``) if it has a checksum file.
Writes benchmarks/results/cache_verify.json. Usage: python benchmarks/bench_cache_verify.py [--repeat R]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from results_io import RESULTS, timings_ms, write_results  # noqa: E402


def _median_ms(fn, repeat: int) -> float:
    return float(np.median(timings_ms(fn, repeat)))


def _measure(libs: list[Path], repeat: int) -> list[dict]:
    from nspi_sym.codegen import cache

    out = []
    for lib in libs:
        assert cache.check(lib) is None, f"{lib} is not a verified library"
        out.append(
            {
                "library": lib.name,
                "bytes": lib.stat().st_size,
                "check_ms_median": _median_ms(lambda lib=lib: cache.check(lib), repeat),
            }
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=21)
    args = ap.parse_args()
    user_cache = Path(os.environ.get("NSPI_SYM_CACHE") or Path.home() / ".cache" / "nspi_sym")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["NSPI_SYM_CACHE"] = tmp
        from nspi_sym.campaigns.spec import trial_seed
        from nspi_sym.campaigns.trial import run_trial

        t0 = time.perf_counter()
        run_trial(
            {
                "scenario": "single-agent",
                "controller": "pi",
                "overrides": {"pi.samples": 32, "pi.horizon": 5, "T": 1.0},
                "index": 0,
                "trial_seed": trial_seed(0, 0),
            }
        )
        first_trial_s = time.perf_counter() - t0
        fresh = _measure(sorted(Path(tmp).glob("*.so")), args.repeat)
    from nspi_sym.codegen import cache

    verified = [p for p in user_cache.glob("*.so") if cache.checksum_path(p).exists() and cache.check(p) is None]
    largest = _measure([max(verified, key=lambda p: p.stat().st_size)], args.repeat) if verified else []
    total_ms = sum(r["check_ms_median"] for r in fresh)
    results = {
        "what": "cache.check (size + SHA-256 against the checksum file) per library, median ms",
        "repeat": args.repeat,
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count()},
        "single_agent_pi_trial": {
            "libraries": fresh,
            "total_check_ms": total_ms,
            "first_trial_s_including_compilation": first_trial_s,
        },
        "largest_in_user_cache": largest,
    }
    for r in fresh + largest:
        print(f"{r['library']}: {r['bytes'] / 1e6:.2f} MB, check {r['check_ms_median']:.2f} ms")
    print(f"single-agent PI trial: {len(fresh)} libraries, {total_ms:.2f} ms of checks per process")
    write_results(RESULTS / "cache_verify.json", results)


if __name__ == "__main__":
    main()
