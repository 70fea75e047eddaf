"""The lane kernel's compiler flags: -O1 without multiply-add contraction (the flags used) against -O3.

On ``panda-reach``'s path-integral level (M = 1000 rollouts of H = 50 steps, 2 threads), its
rollout kernel (:mod:`nspi_sym.codegen.lane_source`, cut into units by
:func:`nspi_sym.codegen.units.split_segments`) is compiled twice:

* each unit on its own, one compiler at a time, timed (CPU seconds of the compiler), and its
  object's fused multiply-adds counted (``objdump``; -O3 contracts products forwarded between the
  instruction loops, the flags used contract none);
* whole, as the sampler loads it (a separate cache key for each set of flags); then the PI step
  (``policy.command``) is timed in interleaved rounds, both kernels in turn, alternating order,
  and the two kernels' inputs are compared (the same noise: they differ only by rounding).

Writes ``benchmarks/results/lane_flags.json``.

    python benchmarks/bench_lane_flags.py [--rounds 9]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from results_io import RESULTS, Run, write_results

O3_FLAGS_NOTE = "-O3 in place of -O1 -ffp-contract=off, every other flag the same"
OVERRIDES = {"pi.samples": 1000, "pi.horizon": 50, "sampler.threads": 2}


def o3_flags(flags: tuple[str, ...]) -> tuple[str, ...]:
    return ("-O3", *(f for f in flags if f not in ("-O1", "-ffp-contract=off")))


def unit_costs(source: str, flags: tuple[str, ...], compiler: str) -> dict:
    """Compile every unit of ``source`` alone with ``flags``: compiler CPU seconds and FMAs."""
    from nspi_sym.codegen import units

    main, parts = units.split_segments(source)
    cpu, fmas = [], 0
    objdump = shutil.which("objdump")
    with tempfile.TemporaryDirectory(prefix="nspi-lane-flags-") as tmp:
        for k, text in enumerate([main, *parts]):
            src = Path(tmp) / f"u{k}.c"
            src.write_text(text)
            obj = src.with_suffix(".o")
            before = os.times()
            cmd = [compiler, *flags, "-fPIC", "-c", *(units.unit_defines("k", k, True) if k else []), str(src)]
            subprocess.run([*cmd, "-o", str(obj)], check=True, capture_output=True)
            after = os.times()
            cpu.append(after.children_user + after.children_system - before.children_user - before.children_system)
            if objdump:
                asm = subprocess.run([objdump, "-d", "--no-show-raw-insn", str(obj)], capture_output=True, text=True)
                fmas += len(re.findall(r"\bvfn?m(?:add|sub)", asm.stdout))
    return {
        "units": len(cpu),
        "compiler_cpu_s": sum(cpu),
        "unit_cpu_s": cpu,
        "fma_instructions": fmas if objdump else None,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=9, help="interleaved timing rounds (3 calls each)")
    ap.add_argument("--out", default=str(RESULTS / "lane_flags.json"))
    args = ap.parse_args(argv)
    run = Run()
    from nspi_sym import scenarios
    from nspi_sym.codegen import lanes
    from nspi_sym.codegen.compile import find_compiler
    from nspi_sym.codegen.lane_source import emit_fold_c
    from nspi_sym.controllers.pi_sampler import PathIntegralPolicy

    compiler = find_compiler()
    if compiler is None:
        print("bench_lane_flags: no C compiler", file=sys.stderr)
        return 1
    used = tuple(lanes.LANE_FLAGS)
    variants = {"used": used, "O3": o3_flags(used)}
    setup = scenarios.get("panda-reach").build("pi", OVERRIDES)
    level = setup.hierarchy.external_levels[0]
    ctrl = level.controller
    step, final = PathIntegralPolicy.symbolic(ctrl, setup.hierarchy, level.index).rollout_functions()
    source = emit_fold_c(step, final, ctrl.lanes, "nspi_fold_bench", True, False, precision=ctrl.precision)
    rows = {name: {"flags": " ".join(flags), **unit_costs(source, flags, compiler)} for name, flags in variants.items()}
    for name, row in rows.items():
        print(
            f"{name}: {row['units']} units, {row['compiler_cpu_s']:.1f} s of compiler CPU, {row['fma_instructions']} FMAs"
        )

    calls, outs = {}, {}
    with tempfile.TemporaryDirectory(prefix="nspi-lane-flags-cache-") as cache:
        os.environ["NSPI_SYM_CACHE"] = cache
        for name, flags in variants.items():
            lanes.LANE_FLAGS = flags
            own = scenarios.get("panda-reach").build("pi", OVERRIDES)
            h = own.hierarchy
            lv = h.external_levels[0]
            p = h.parameter_vector()
            t = time.perf_counter()
            policy = lv.controller.bind(h, lv.index)
            rows[name]["kernel_build_s"] = time.perf_counter() - t
            rows[name]["backend"] = policy.backend
            x0 = np.asarray(own.x0, float)
            mem = h.initial_memory(x0, p)
            policy.reset(x0=x0, mem=mem, t0=0.0, T=own.T, dt=own.dt, p=p, rng=np.random.default_rng(0))
            outs[name] = np.array(policy.command(0, 0.0, x0, mem), float)
            calls[name] = (policy, x0, mem)
        lanes.LANE_FLAGS = used
        times = {name: [] for name in calls}
        for r in range(args.rounds):
            for name in list(calls) if r % 2 == 0 else list(calls)[::-1]:
                policy, x0, mem = calls[name]
                for _ in range(3):
                    t = time.perf_counter()
                    policy.command(1, own.dt, x0, mem)
                    times[name].append(1e3 * (time.perf_counter() - t))
        for policy, _, _ in calls.values():
            policy.close()
    for name, ts in times.items():
        rows[name]["step_ms_median"] = float(np.median(ts))
        rows[name]["step_ms_p95"] = float(np.percentile(ts, 95))
    diff = float(np.max(np.abs(outs["used"] - outs["O3"])) / max(np.max(np.abs(outs["O3"])), 1e-300))
    result = {
        "scenario": "panda-reach",
        "overrides": OVERRIDES,
        "rollout_step_instructions": int(step.n_instructions()),
        "variants": rows,
        "o3_variant": O3_FLAGS_NOTE,
        "compile_ratio_o3_over_used": rows["O3"]["compiler_cpu_s"] / rows["used"]["compiler_cpu_s"],
        "step_ratio_used_over_o3": rows["used"]["step_ms_median"] / rows["O3"]["step_ms_median"],
        "first_input_max_relative_difference": diff,
        "rounds": args.rounds,
        **run.record(),
    }
    print(
        f"compile {result['compile_ratio_o3_over_used']:.2f}x faster, step {rows['used']['step_ms_median']:.1f} vs "
        f"{rows['O3']['step_ms_median']:.1f} ms (O3), inputs differ by {diff:.1e}; {run.load_line()}"
    )
    write_results(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
