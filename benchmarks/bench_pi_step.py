"""One path-integral control step of the single-agent hierarchy (M = 10⁴, H = 100).

Compares, on one machine in one run, timed in interleaved rounds (each round times every
configuration in turn, in alternating order, so that a slow spell of the shared machine hits all):
  * the compiled sampler (nspi_sym.controllers.path_integral): noise, rollouts, weights, input,
    with NumPy's noise (the default), Philox4x64 or Philox4x32 noise drawn in the kernel
    (``Sampler(rng="philox4x32")``: the fastest float64 configuration), float32 rollouts;
  * the hand-vectorised NumPy rollout of the identical hierarchy (benchmarks/numpy_reference.py)
    plus the same noise generation and weights, after checking both give the same costs;
  * the same step in Numba (benchmarks/numba_reference.py, ``parallel=True`` on all cores; with
    Numba's own normals, and with NumPy's normals and Numba's rollouts), after checking its costs
    and input against NumPy's (it fails loudly otherwise); skipped without numba;
  * a direct CasADi ``map`` of the closed-loop step fed NumPy arrays (the conversion path).
Writes benchmarks/results/pi_step.json. Usage: python benchmarks/bench_pi_step.py [--repeat R]
(R rounds; each configuration runs one untimed and three timed calls back to back per round)
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from numpy_reference import SINGLE_AGENT, rollout_costs  # noqa: E402
from results_io import RESULTS, Run, host, requires, timings_ms, write_results  # noqa: E402

from nspi_sym import scenarios  # noqa: E402
from nspi_sym.controllers.path_integral import Sampler, normalised_weights  # noqa: E402

X_START = np.array([0.0, 0.0, 1.0, 0.0])
X_ACTIVE = np.array([11.0, 1.0, 1.5, 0.1])  # obstacle task active: the projector is rank deficient
FAST_LANES = Sampler(rng="philox4x32").lanes


# CasADi SX operations by what they cost on a vector unit
_OP_CLASSES = {
    "memory": ("OP_INPUT", "OP_OUTPUT", "OP_CONST"),
    "divide": ("OP_DIV",),
    "sqrt": ("OP_SQRT",),
    "transcendental": (
        "OP_SIN",
        "OP_COS",
        "OP_TAN",
        "OP_EXP",
        "OP_LOG",
        "OP_POW",
        "OP_CONSTPOW",
        "OP_ATAN",
        "OP_ATAN2",
        "OP_TANH",
        "OP_SINH",
        "OP_COSH",
        "OP_ASIN",
        "OP_ACOS",
        "OP_ERF",
    ),
    "select": (
        "OP_IF_ELSE_ZERO",
        "OP_LT",
        "OP_LE",
        "OP_EQ",
        "OP_NE",
        "OP_NOT",
        "OP_AND",
        "OP_OR",
        "OP_FMIN",
        "OP_FMAX",
        "OP_SIGN",
        "OP_FABS",
        "OP_FLOOR",
        "OP_CEIL",
        "OP_COPYSIGN",
        "OP_FMOD",
    ),
}
# Box–Muller per pair of normals (the lane kernel's transform): log, sqrt, sin, cos and ~4 arithmetic ops
BOX_MULLER_PER_PAIR = {"transcendental": 3, "sqrt": 1, "arithmetic": 4}
# rng="philox4x32", per pair of normals (half a generator call), counted in the emitted C
# (nspi_sym/codegen/philox.py): Philox4x32-10, 10 rounds of 2 masks, 2 multiplies, 2 shifts, 4 xors
# and 2 masks = 120 integer operations a call; two uniforms (convert, add, scale); the polynomial
# log (one division) and sqrt; the polynomial sin and cos with their quarter-turn selection
PHILOX4X32_PER_PAIR = {"integer": 60, "uniforms": 6, "log": 34, "divide": 1, "sqrt": 1, "sin_cos": 47, "scale": 4}


def instruction_profile(*functions: ca.Function) -> dict:
    """SX instructions of ``functions`` by class (arithmetic = every operation not in another
    class: add, sub, mul, neg, sq, twice, fma ...); the lane kernel runs each instruction as one
    vector operation over its lanes."""
    names = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}
    counts = dict.fromkeys([*_OP_CLASSES, "arithmetic"], 0)
    for fn in functions:
        for k in range(fn.n_instructions()):
            name = names.get(fn.instruction_id(k), "?")
            cls = next((c for c, ops in _OP_CLASSES.items() if name in ops), "arithmetic")
            counts[cls] += 1
    counts["total"] = sum(counts.values())
    return counts


def vector_peak(threads: int, lanes: int = 8, ports: int = 2) -> dict:
    """The machine's vector peak as lane operations per second: ``threads`` cores × clock (MHz
    from /proc/cpuinfo, as the virtual machine reports it) × ``lanes`` doubles × ``ports`` vector
    units issuing one operation a cycle each (two 512-bit FMA ports on AVX-512 Xeons)."""
    mhz = None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("cpu MHz"):
                mhz = float(line.split(":")[1])
                break
    except OSError:
        pass
    if mhz is None:
        return {"lane_ops_per_s": None, "note": "no clock in /proc/cpuinfo"}
    return {
        "lane_ops_per_s": threads * mhz * 1e6 * lanes * ports,
        "mhz": mhz,
        "lanes": lanes,
        "ports": ports,
        "threads": threads,
    }


def timings_rounds(calls: dict, rounds: int, burst: int = 3) -> tuple[dict, dict]:
    """Wall times and CPU times (ms; the process's, all threads) of every call in ``calls`` over
    ``rounds`` rounds. Each round runs every call in turn, in reversed order every other round, as a
    burst: one untimed call, then ``burst`` timed ones, back to back as a control loop calls its
    step (caches warm), while a slow spell of the shared machine still hits every call. On a machine
    shared with other work the CPU time is the steadier measure of a call's own work; on an idle
    one, wall ≈ CPU time / threads."""
    wall, cpu = {label: [] for label in calls}, {label: [] for label in calls}
    order = list(calls)
    for r in range(rounds):
        for label in order if r % 2 == 0 else order[::-1]:
            calls[label]()
            for _ in range(burst):
                c0, t0 = time.process_time(), time.perf_counter()
                calls[label]()
                wall[label].append((time.perf_counter() - t0) * 1e3)
                cpu[label].append((time.process_time() - c0) * 1e3)
    return wall, cpu


def timed_rollouts(policy, rounds: int, burst: int = 3) -> np.ndarray:
    """The rollout times (ms) the policy recorded in the timed calls of :func:`timings_rounds`."""
    return np.array(policy.stats["rollout_ms"][-rounds * (burst + 1) :]).reshape(rounds, burst + 1)[:, 1:].ravel()


def _median_ms(fn, repeat):
    times = timings_ms(fn, repeat)
    return float(np.median(times)), float(np.percentile(times, 95))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--horizon", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=7, help="interleaved rounds (3 timed calls each)")
    args = ap.parse_args()
    M, H = args.samples, args.horizon
    overrides = {"pi.samples": M, "pi.horizon": H}
    setup = scenarios.get("single-agent").build("pi", overrides)
    h = setup.hierarchy
    level = h.external_levels[0]
    pi = level.controller
    p = h.parameter_vector()
    results = {"samples": M, "horizon": H}

    # 1. the compiled sampler, all cores and one thread, from the start and from an active state;
    # kernel-drawn noise (philox, philox4x32); float32 rollouts, also with two vectors per lane loop.
    # Each configuration has its own hierarchy: a bound policy reads its controller's options.
    configs = {
        "compiled": (None, X_START, "numpy", "float64", 8),
        "compiled_1thread": (1, X_START, "numpy", "float64", 8),
        "compiled_active": (None, X_ACTIVE, "numpy", "float64", 8),
        "compiled_philox": (None, X_START, "philox", "float64", 8),  # normals drawn in the kernel (other numbers)
        # Sampler(rng="philox4x32") as a user gets it (its default lanes), and with 8 lanes
        "compiled_philox4x32": (None, X_START, "philox4x32", "float64", FAST_LANES),
        "compiled_philox4x32_1thread": (1, X_START, "philox4x32", "float64", FAST_LANES),
        "compiled_philox4x32_active": (None, X_ACTIVE, "philox4x32", "float64", FAST_LANES),
        "compiled_philox4x32_lanes8": (None, X_START, "philox4x32", "float64", 8),
        "compiled_float32": (None, X_START, "numpy", "float32", 8),
        "compiled_float32_1thread": (1, X_START, "numpy", "float32", 8),
        "compiled_float32_lanes16": (None, X_START, "numpy", "float32", 16),
        "compiled_float32_lanes16_1thread": (1, X_START, "numpy", "float32", 16),
    }
    calls, policies = {}, {}
    for label, (threads, x0, rng, precision, lanes) in configs.items():
        own = scenarios.get("single-agent").build("pi", overrides)
        ctrl = own.hierarchy.external_levels[0].controller
        ctrl.threads, ctrl.rng, ctrl.precision, ctrl.lanes = threads, rng, precision, lanes
        policy = ctrl.bind(own.hierarchy, level.index)
        mem = own.hierarchy.initial_memory(x0, p)
        policy.reset(x0=x0, mem=mem, t0=0.0, T=setup.T, dt=setup.dt, p=p, rng=np.random.default_rng(0))
        calls[label] = lambda policy=policy, x0=x0, mem=mem: policy.command(0, 0.0, x0, mem)
        policies[label] = policy

    # the NumPy reference and the Numba step, full steps: noise, rollouts, weights, input
    rng = np.random.default_rng(0)
    scale = pi.noise / math.sqrt(setup.dt)
    kw = dict(dt=setup.dt, s_hat=pi.noise, **SINGLE_AGENT)

    def numpy_step():
        eps = rng.standard_normal((M, H, 2))
        S = rollout_costs(X_START, eps, **kw)
        w = normalised_weights(S, pi.lam)
        return scale * (w @ eps[:, 0])

    calls["numpy_reference"] = numpy_step
    have_numba = requires("bench_pi_step (numba peer)", "numba", hint="pip install -e .[bench]")
    if have_numba:
        import numba
        import numba_reference

        numba.set_num_threads(os.cpu_count() or 1)
        numba_reference.seed(0)
        check_noise = np.random.default_rng(2).standard_normal((2000, H, 2))
        results["numba_costs_max_rel_diff"] = numba_reference.check_against_numpy(X_ACTIVE, check_noise, pi.lam, **kw)
        numba_noise = np.empty((M, H, 2))
        calls["numba_reference"] = lambda: numba_reference.pi_step_numba(X_START, numba_noise, pi.lam, **kw)

        def numba_numpy_noise():  # the same step with NumPy's normals (one thread) and Numba's rollouts
            eps = rng.standard_normal((M, H, 2))
            w = normalised_weights(numba_reference.rollout_costs_numba(X_START, eps, **kw), pi.lam)
            return scale * (w @ eps[:, 0])

        calls["numba_numpy_noise"] = numba_numpy_noise

    # what the default's noise costs NumPy: the float32 uniforms of one step, M·H·2 of them, one thread
    uniforms = np.empty(M * H * 2, dtype=np.float32)
    calls["numpy_uniforms"] = lambda: rng.random(out=uniforms, dtype=np.float32)

    run = Run()
    times, cpu_times = timings_rounds(calls, args.repeat)
    for label, (_, _, rng_name, precision, lanes) in configs.items():
        med, p95 = float(np.median(times[label])), float(np.percentile(times[label], 95))
        results[label] = {
            "median_ms": med,
            "p95_ms": p95,
            "sample_steps_per_s": M * H / (med / 1e3),
            "cpu_ms_median": float(np.median(cpu_times[label])),
            # the step's parts: the threads' rollouts (noise included) and the serial rest
            # (weights, input, projector; Python between the calls)
            "rollout_ms_median": float(np.median(timed_rollouts(policies[label], args.repeat))),
            "serial_ms_median": float(np.median(np.array(times[label]) - timed_rollouts(policies[label], args.repeat))),
            "threads": policies[label].threads,
            "rng": rng_name,
            "precision": precision,
            "lanes": lanes,
        }
        print(
            f"{label:32s} median {med:8.2f} ms  p95 {p95:8.2f} ms  CPU {results[label]['cpu_ms_median']:8.2f} ms"
            f"  ({policies[label].threads} threads)"
        )
    for label in ("numpy_reference", "numba_reference", "numba_numpy_noise", "numpy_uniforms"):
        if label in times:
            med, p95 = float(np.median(times[label])), float(np.percentile(times[label], 95))
            results[label] = {"median_ms": med, "p95_ms": p95, "cpu_ms_median": float(np.median(cpu_times[label]))}
            print(f"{label:32s} median {med:8.2f} ms  p95 {p95:8.2f} ms")
    if have_numba:
        results["numba_reference"]["threads"] = results["numba_numpy_noise"]["threads"] = numba.get_num_threads()

    # 2. same costs: compiled vs NumPy on the same noise (float64 and float32 rollouts, and float64
    # on the kernel-drawn Philox4x32 noise)
    pi.threads, pi.keep_noise, pi.lanes = None, True, 8
    costs = {}
    for precision, rng_name in (("float64", "numpy"), ("float32", "numpy"), ("philox4x32", "philox4x32")):
        pi.precision, pi.rng = "float32" if precision == "float32" else "float64", rng_name
        policy = pi.bind(h, level.index)
        mem = h.initial_memory(X_ACTIVE, p)
        policy.reset(x0=X_ACTIVE, mem=mem, t0=0.0, T=setup.T, dt=setup.dt, p=p, rng=np.random.default_rng(1))
        policy.command(0, 0.0, X_ACTIVE, mem)
        costs[precision] = policy.noise[:, :H].astype(np.float64), policy.S[:M].copy()  # float32 draws
    pi.keep_noise, pi.precision, pi.rng = False, "float64", "numpy"
    for precision, (noise, S) in costs.items():
        S_np = rollout_costs(X_ACTIVE, noise, **kw)
        rels = np.abs(S_np - S) / np.maximum(1.0, np.abs(S_np))
        rel = float(np.max(rels))
        results["costs_max_rel_diff" if precision == "float64" else f"{precision}_costs_max_rel_diff"] = rel
        # a rollout whose rounding flips an activation (set-based obstacle task) takes another path
        results[f"{precision}_costs_rel_diff"] = {
            "median": float(np.median(rels)),
            "p99.9": float(np.quantile(rels, 0.999)),
            "max": rel,
            "rollouts_above_1e-4": int(np.sum(rels > 1e-4)),
        }
        print(
            f"compiled ({precision}) vs NumPy costs: relative difference median {np.median(rels):.1e}, "
            f"p99.9 {np.quantile(rels, 0.999):.1e}, max {rel:.2e} ({int(np.sum(rels > 1e-4))} rollouts above 1e-4)"
        )

    # 3. a direct CasADi map of the closed-loop Euler step, fed NumPy arrays every step
    x, mem_s, v, ps = h.inputs
    xn = x + setup.dt * h.xdot
    step = ca.Function("step", [x, v, ps], [xn]).map(M)
    X = np.tile(X_START[:, None], (1, M))

    def casadi_map_step():
        Xc = X
        eps = rng.standard_normal((H, 2, M))
        for t in range(min(H, 10)):
            Xc = np.asarray(step(Xc, scale * eps[t], np.tile(p[:, None], (1, M))))
        return Xc

    med10, _ = _median_ms(casadi_map_step, 3)
    results["casadi_map_numpy"] = {"median_ms": med10 * H / min(H, 10), "note": "10 steps timed, scaled to H"}
    print(f"{'casadi_map_numpy':18s} median {med10 * H / min(H, 10):8.2f} ms (10 steps timed, scaled)")

    # 4. work per sample-step and the fraction of the vector peak it reaches
    step_fn, final_fn = pi.bind(h, level.index).rollout_functions()
    profile = instruction_profile(step_fn)
    pairs = -(-h.system.nu // 2)
    for cls, n in BOX_MULLER_PER_PAIR.items():
        profile[f"noise_{cls}"] = pairs * n
    per_step_ops = profile["total"] + pairs * sum(BOX_MULLER_PER_PAIR.values())
    philox4x32_ops = profile["total"] + pairs * sum(PHILOX4X32_PER_PAIR.values())
    results["work_per_sample_step"] = {
        **profile,
        "lane_operations": per_step_ops,
        "philox4x32_noise_per_pair": PHILOX4X32_PER_PAIR,
        "philox4x32_lane_operations": philox4x32_ops,
        "note": "SX instructions of the closed-loop rollout step (each one vector operation over the lanes) "
        "plus the Box–Muller transform of its noise (rng=philox4x32: plus the generator and its polynomial "
        "transform, counted in the emitted C); the terminal cost runs once per rollout",
    }
    for label in (
        "compiled",
        "compiled_1thread",
        "compiled_philox4x32",
        "compiled_philox4x32_1thread",
        "compiled_philox4x32_lanes8",
        "compiled_float32_lanes16",
        "compiled_float32_lanes16_1thread",
    ):
        ops = philox4x32_ops if results[label]["rng"] == "philox4x32" else per_step_ops
        peak = vector_peak(results[label]["threads"], lanes=8 if results[label]["precision"] == "float64" else 16)
        achieved = results[label]["sample_steps_per_s"] * ops
        results[label]["lane_ops_per_s"] = achieved
        results[label]["fraction_of_vector_peak"] = (
            achieved / peak["lane_ops_per_s"] if peak["lane_ops_per_s"] else None
        )
        results[label]["vector_peak"] = peak
        print(
            f"{label:32s} {achieved / 1e9:.1f} G lane-ops/s = {results[label]['fraction_of_vector_peak']:.1%} of peak"
        )
    record = run.record()
    record["nice"] = os.nice(0)  # the process's scheduling priority (negative: ahead of other work)
    record["machine"].update(host(versions=True), **({"numba": numba.__version__} if have_numba else {}))
    results.update(record)

    c, fast = results["compiled"]["median_ms"], results["compiled_philox4x32"]["median_ms"]
    results["ratio_numpy_over_compiled"] = results["numpy_reference"]["median_ms"] / c
    results["ratio_numpy_over_philox4x32"] = results["numpy_reference"]["median_ms"] / fast
    results["ratio_casadi_map_over_compiled"] = results["casadi_map_numpy"]["median_ms"] / c
    results["ratio_compiled_over_philox4x32"] = c / fast
    if have_numba:
        results["ratio_numba_over_compiled"] = results["numba_reference"]["median_ms"] / c
        results["ratio_numba_over_philox4x32"] = results["numba_reference"]["median_ms"] / fast
    results["targets"] = {
        "median_ms<=25": c <= 25.0,
        "median_ms<=10": c <= 10.0,
        "float64_philox4x32_median_ms<=10": fast <= 10.0,
        "float64_philox4x32_lanes8_median_ms<=10": results["compiled_philox4x32_lanes8"]["median_ms"] <= 10.0,
        "numpy_ratio>=4": results["ratio_numpy_over_compiled"] >= 4,
        "float32_median_ms<=10": min(
            results["compiled_float32"]["median_ms"], results["compiled_float32_lanes16"]["median_ms"]
        )
        <= 10.0,
    }
    print(
        f"ratios: NumPy/compiled {results['ratio_numpy_over_compiled']:.1f}x, NumPy/philox4x32 "
        f"{results['ratio_numpy_over_philox4x32']:.1f}x, CasADi-map/compiled {results['ratio_casadi_map_over_compiled']:.1f}x"
        + (f", Numba/philox4x32 {results['ratio_numba_over_philox4x32']:.1f}x" if have_numba else "")
    )
    print(run.load_line())
    write_results(RESULTS / "pi_step.json", results)


if __name__ == "__main__":
    main()
