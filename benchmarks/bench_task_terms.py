"""Benchmark: the unicycle obstacle task's terms at N = 10⁴ states, three ways.

One CasADi function ``terms(x, p) -> (h, J, Jdot, Lambda, delta)`` of σ1 = ‖p − c‖ on the
paper's unicycle (x ∈ R⁴, p = the task's 5 parameters, shared by all states), evaluated for N
states:

(a) ``compiled``: :class:`nspi_sym.BatchEvaluator`, the function mapped over chunks, compiled
    to C with the flags of :mod:`nspi_sym.codegen.compile`, called with zero copies on NumPy arrays
    (states as an (N, 4) C-ordered array, outputs written into preallocated (N, k) arrays);
(b) ``casadi_map``: ``terms.map(N)`` (CasADi's SX virtual machine) called with NumPy arrays,
    so inputs and outputs go through DM conversion;
(c) ``numpy``: the closed forms (docs/derivations.md), hand-vectorised over the N states:
    r = p − c, d = ‖r‖, e = (cos θ, sin θ), v = s e, r×e = r_y cos θ − r_x sin θ,
    h = d, J = [r/d, 0], J̇ = [(d² v − r (r·v))/d³, 0], Λ = [r·e/d, s (r×e)/d], δ = s²(r×e)²/d³.

All three are checked equal (relative 1e-12) before timing. Each variant is timed ``repeat``
times (after a warm-up); the medians and the ratios (b)/(a), (c)/(a) are printed and written
to ``benchmarks/results/task_terms.json``. Targets: (a) ≥ 5× faster than (b) and not slower
than (c). The compiled variant is also timed with threads = 1 and, as a diagnostic, with a
few chunk sizes.

Run: ``.venv/bin/python benchmarks/bench_task_terms.py [--n 10000] [--repeat 50]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

import casadi as ca
import numpy as np
from results_io import RESULTS, write_results

import nspi_sym
from nspi_sym import BatchEvaluator, derive, models, tasks
from nspi_sym.codegen.compile import DEFAULT_FLAGS, find_compiler

OUTPUTS = ("h", "J", "Jdot", "Lambda", "delta")


def terms_function():
    """The obstacle task's terms as one casadi.Function of (x, p), and the task's parameters."""
    system = models.unicycle()
    task = tasks.obstacle_distance(system)
    terms = derive(system, task.h, task.params, name="obstacle")
    e = terms.expr
    fn = ca.Function(
        "obstacle_terms", [system.x, terms.params.symbol], [e[k] for k in OUTPUTS], ["x", "p"], list(OUTPUTS)
    )
    return fn, terms.params


def numpy_terms(X: np.ndarray, p: np.ndarray, out=None):
    """Hand-vectorised closed forms; X is (N, 4) = [p_x, p_y, s, θ], p = [c_x, c_y, r, d_safe, d_on].

    Outputs in the layout of (a): (N, 1), (N, 3), (N, 3), (N, 2), (N, 1).
    """
    n = X.shape[0]
    if out is None:
        out = [np.empty((n, k)) for k in (1, 3, 3, 2, 1)]
    h, J, Jdot, Lam, delta = out
    rx = X[:, 0] - p[0]
    ry = X[:, 1] - p[1]
    s = X[:, 2]
    c = np.cos(X[:, 3])
    sn = np.sin(X[:, 3])
    d2 = rx * rx + ry * ry
    d = np.sqrt(d2)
    inv_d = 1.0 / d
    inv_d3 = inv_d * inv_d * inv_d
    vx = s * c
    vy = s * sn
    rv = rx * vx + ry * vy
    cross = ry * c - rx * sn
    h[:, 0] = d
    J[:, 0] = rx * inv_d
    J[:, 1] = ry * inv_d
    J[:, 2] = 0.0
    Jdot[:, 0] = (d2 * vx - rx * rv) * inv_d3
    Jdot[:, 1] = (d2 * vy - ry * rv) * inv_d3
    Jdot[:, 2] = 0.0
    Lam[:, 0] = (rx * c + ry * sn) * inv_d
    Lam[:, 1] = s * cross * inv_d
    delta[:, 0] = s * s * cross * cross * inv_d3
    return out


def _time(call, repeat: int) -> list[float]:
    call()  # warm-up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    return times


def _check(name, got, ref):
    for k, g, r in zip(OUTPUTS, got, ref):
        g, r = np.asarray(g), np.asarray(r)
        err = np.max(np.abs(g - r)) / max(np.max(np.abs(r)), 1e-300)
        if not err <= 1e-12:
            raise AssertionError(f"{name}: output {k} differs from the compiled result (relative {err:.1e})")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000, help="number of states N")
    ap.add_argument("--repeat", type=int, default=50, help="timed repetitions per variant")
    ap.add_argument("--threads", type=int, default=None, help="threads of (a) (default: all cores)")
    ap.add_argument("--out", default=str(RESULTS / "task_terms.json"))
    args = ap.parse_args(argv)

    n = args.n
    fn, params = terms_function()
    rng = np.random.default_rng(0)
    # states around the paper's obstacle c = (20, 0): positions within 15 m, speeds, headings
    X = np.column_stack(
        [rng.uniform(5, 35, n), rng.uniform(-15, 15, n), rng.uniform(0, 2, n), rng.uniform(0, 2 * np.pi, n)]
    )
    p = params.vector()

    # (a) compiled, batched, zero copy
    batch = BatchEvaluator(fn, n, mapped_inputs=[0], threads=args.threads)
    out_a = [np.empty((n, fn.nnz_out(i))) for i in range(fn.n_out())]
    batch(X, p, out=out_a)
    # (b) CasADi map with NumPy conversion: states as an (4 × N) array, outputs as DM → NumPy
    fmap = fn.map(n)
    XT = np.ascontiguousarray(X.T)

    def casadi_map():
        return [np.asarray(o) for o in fmap(XT, p)]

    res_b = casadi_map()
    res_b = [
        r.reshape(fn.size_out(i)[0], n, fn.size_out(i)[1]).transpose(1, 0, 2).reshape(n, -1)
        for i, r in enumerate(res_b)
    ]
    # (c) NumPy closed forms
    out_c = [np.empty((n, fn.nnz_out(i))) for i in range(fn.n_out())]
    numpy_terms(X, p, out_c)
    _check("casadi_map", res_b, out_a)
    _check("numpy", out_c, out_a)

    t_a = _time(lambda: batch(X, p, out=out_a), args.repeat)
    t_b = _time(casadi_map, max(5, args.repeat // 5))
    t_c = _time(lambda: numpy_terms(X, p, out_c), args.repeat)
    batch1 = BatchEvaluator(fn, n, mapped_inputs=[0], threads=1)
    t_a1 = _time(lambda: batch1(X, p, out=out_a), args.repeat)
    chunks = {}
    for chunk in (128, 512, 2048, n):
        be = BatchEvaluator(fn, n, mapped_inputs=[0], threads=1, chunk=chunk)
        chunks[str(chunk)] = statistics.median(_time(lambda be=be: be(X, p, out=out_a), max(10, args.repeat // 2)))
        be.close()

    med = {
        k: statistics.median(v)
        for k, v in (("compiled", t_a), ("casadi_map", t_b), ("numpy", t_c), ("compiled_1thread", t_a1))
    }
    result = {
        "benchmark": "unicycle obstacle task terms (h, J, Jdot, Lambda, delta)",
        "n_states": n,
        "repeat": args.repeat,
        "median_s": med,
        "per_state_ns": {k: v / n * 1e9 for k, v in med.items()},
        "ratio_casadi_map_over_compiled": med["casadi_map"] / med["compiled"],
        "ratio_numpy_over_compiled": med["numpy"] / med["compiled"],
        "ratio_numpy_over_compiled_1thread": med["numpy"] / med["compiled_1thread"],
        "targets": {
            "compiled >= 5x faster than casadi_map": med["casadi_map"] / med["compiled"] >= 5,
            "compiled not slower than numpy": med["compiled"] <= med["numpy"],
        },
        "compiled_threads": batch.threads,
        "compiled_chunk": batch.chunk,
        "chunk_sweep_1thread_median_s": chunks,
        "flags": list(DEFAULT_FLAGS),
        "compiler": find_compiler(),
        "machine": {
            "cpus": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0],
            "platform": platform.platform(),
            "python": sys.version.split()[0],
            "casadi": ca.__version__,
            "numpy": np.__version__,
            "nspi_sym": nspi_sym.__version__,
        },
    }
    batch.close()
    batch1.close()
    write_results(args.out, result, trailing_newline=True)
    print(f"N = {n} states, medians over {args.repeat} repeats ((b): {len(t_b)})")
    for k in ("compiled", "compiled_1thread", "casadi_map", "numpy"):
        print(f"  {k:18s} {med[k] * 1e3:9.3f} ms  ({med[k] / n * 1e9:7.1f} ns/state)")
    print(f"  casadi_map / compiled = {result['ratio_casadi_map_over_compiled']:.1f}x (target >= 5)")
    print(
        f"  numpy / compiled      = {result['ratio_numpy_over_compiled']:.2f}x (target >= 1); "
        f"with 1 thread {result['ratio_numpy_over_compiled_1thread']:.2f}x"
    )
    print("  chunk sweep (1 thread): " + ", ".join(f"{k}: {v * 1e3:.3f} ms" for k, v in chunks.items()))
    return result


if __name__ == "__main__":
    main()
