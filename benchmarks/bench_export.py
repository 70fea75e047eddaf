"""Exported C controllers against the Python-called compiled ones, on one machine in one run.

* PD step (single agent): ``nspi_controller_step`` vs the compiled hierarchy input called from
  Python (:class:`nspi_sym.codegen.compile.BufferedCall`, what :func:`nspi_sym.simulate` calls).
* iLQR iteration (single agent, H = 100): the exported controller with one iteration per step
  and no warm start (a step is then the start rollout plus one iteration: backward pass and line
  search) vs ``ILQRSolver.start`` + ``iterate`` from Python, both from zero inputs at the start.
* PI step (single agent, M = 1000, H = 100, one thread): the exported step (through ctypes) vs the
  Python sampler at one thread, with NumPy's noise (the default) and with the shared Philox
  noise, interleaved in one process (see :func:`pi_interleaved`).
* Export plus compile (``make``) of the two-agent PI controller, wall time.
* ``nspi export two-agents --controller pi [--preset options] --out DIR && make -C DIR && DIR/example``:
  the exported closed loop's final centroid error, smallest obstacle clearance and final spacing.

Exported builds: the Makefile's defaults (-O3, portable: any CPU of the architecture, libm) and
``make FAST=1`` (-O3 -march=native, fused multiply-adds, glibc's libmvec: the flags nspi_sym
compiles its own code with). Writes
benchmarks/results/export.json. Usage: python benchmarks/bench_export.py [--repeat R]
"""

from __future__ import annotations

import argparse
import ctypes
import itertools
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from results_io import RESULTS, host, timings_ms, write_results  # noqa: E402

from nspi_sym import scenarios  # noqa: E402
from nspi_sym.codegen.compile import BufferedCall, compile_function  # noqa: E402
from nspi_sym.commands.bench import bind_setup  # noqa: E402
from nspi_sym.commands.export import export_scenario  # noqa: E402
from nspi_sym.deploy import export  # noqa: E402

HERE = Path(__file__).parent
BUILDS = {"default": [], "fast": ["FAST=1"]}


def timed(fn, repeat: int) -> dict:
    times = timings_ms(fn, repeat)
    return {"median_ms": float(np.median(times)), "p95_ms": float(np.percentile(times, 95)), "repeat": repeat}


def exported_timing(setup, kind: str, repeat: int, root: Path) -> dict:
    """Median step time of the exported controller of ``setup`` (a scenario Setup), per build."""
    out = {}
    for build, flags in BUILDS.items():
        d = export(setup.hierarchy, root / f"{kind}-{build}", x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)
        subprocess.run(["make", "-C", str(d), "libnspi_controller.a", *flags], check=True, capture_output=True)
        exe = d / "export_timing"
        cflags = ["-O3", "-march=native"] if flags else ["-O3"]  # the harness itself: as the library
        subprocess.run(
            [
                "cc",
                *cflags,
                "-std=c99",
                "-I",
                str(d),
                str(HERE / "export_timing.c"),
                str(d / "libnspi_controller.a"),
                *(["-lmvec"] if flags else []),
                "-lm",
                "-o",
                str(exe),
            ],
            check=True,
        )
        med, p95, iterations, ess = subprocess.run(
            [str(exe), str(repeat)], check=True, capture_output=True, text=True
        ).stdout.split()
        out[build] = {
            "median_ms": float(med),
            "p95_ms": float(p95),
            "repeat": repeat,
            **({"iterations": int(iterations)} if kind == "ilqr" else {}),
            **({"ess": float(ess)} if kind == "pi" else {}),
        }
    return out


def pd_python(repeat: int) -> dict:
    setup = scenarios.get("single-agent").build("pd")
    h = setup.hierarchy
    call = BufferedCall(compile_function(h.control_function()))
    p = h.parameter_vector(setup.params)
    mem = h.initial_memory(setup.x0, p)
    v = np.zeros(h.n_v)
    return timed(lambda: call(setup.x0, mem, v, p), repeat)


def ilqr_setup(overrides: dict):
    """The single agent's iLQR level with one iteration per step and no warm start."""
    setup = scenarios.get("single-agent").build("ilqr", overrides)
    setup.hierarchy.external_levels[0].controller.warm_start = False
    return setup


def ilqr_python(repeat: int, overrides: dict) -> dict:
    setup = ilqr_setup(overrides)
    policy, x0 = bind_setup(setup)
    solver = policy.solver
    U0 = np.zeros((setup.hierarchy.external_levels[0].controller.horizon, policy.nu))

    def one():
        solver.start(x0, U0, policy.P)
        solver.iterate()

    return timed(one, repeat)


def pi_setup(overrides: dict, rng: str):
    setup = scenarios.get("single-agent").build("pi", overrides)
    setup.hierarchy.external_levels[0].controller.rng = rng
    return setup


def pi_interleaved(repeat: int, overrides: dict, root: Path) -> dict:
    """One PI step of each variant in turn, ``repeat`` rounds, in this process.

    The Python sampler (NumPy noise and Philox noise) and the exported libraries (default and
    FAST=1 builds, called through ctypes: ~1 µs of a several-ms step) alternate, so a change
    in the shared machine's load hits every variant alike; the ratio is the median of the
    per-round ratios.
    """
    variants = {}
    for rng in ("numpy", "philox"):
        setup = pi_setup(overrides, rng)
        h = setup.hierarchy
        level = h.external_levels[0]
        policy = level.controller.bind(h, level.index)
        p = h.parameter_vector(setup.params)
        mem = h.initial_memory(setup.x0, p)
        policy.reset(x0=setup.x0, mem=mem, t0=0.0, T=setup.T, dt=setup.dt, p=p, rng=np.random.default_rng(0))
        counter = itertools.count()
        variants[f"python_{rng}_rng"] = lambda pol=policy, x0=setup.x0, mem=mem, counter=counter: pol.command(
            next(counter), 0.0, x0, mem
        )
    setup = pi_setup(overrides, "philox")
    libs = []
    for build, flags in BUILDS.items():
        d = export(setup.hierarchy, root / f"pi-lib-{build}", x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)
        subprocess.run(["make", "-C", str(d), "libnspi_controller.so", *flags], check=True, capture_output=True)
        lib = ctypes.CDLL(str(d / "libnspi_controller.so"))
        lib.nspi_controller_new.restype = ctypes.c_void_p
        lib.nspi_controller_new.argtypes = [ctypes.c_void_p]
        lib.nspi_controller_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p]
        lib.nspi_controller_free.argtypes = [ctypes.c_void_p]
        c = lib.nspi_controller_new(None)
        x0 = np.ascontiguousarray(setup.x0, dtype=float)
        u = np.zeros(setup.hierarchy.system.nu)
        libs.append((lib, c, x0, u))
        variants[f"exported_{build}"] = lambda lib=lib, c=c, x0=x0, u=u: lib.nspi_controller_step(
            c, 0.0, x0.ctypes.data, u.ctypes.data
        )
    times = {name: [] for name in variants}
    for fn in variants.values():
        fn()  # warm-up
    names = list(variants)
    for r in range(repeat):
        for name in names[r % len(names) :] + names[: r % len(names)]:
            t0 = time.perf_counter()
            variants[name]()
            times[name].append((time.perf_counter() - t0) * 1e3)
    for lib, c, _, _ in libs:
        lib.nspi_controller_free(c)
    out = {name: {"median_ms": float(np.median(t)), "p95_ms": float(np.percentile(t, 95))} for name, t in times.items()}
    for build in BUILDS:
        for ref in ("python_numpy_rng", "python_philox_rng"):
            ratio = np.array(times[f"exported_{build}"]) / np.array(times[ref])
            out[f"exported_{build}_over_{ref}"] = float(np.median(ratio))
    out["repeat"] = repeat
    out["threads"] = 1
    return out


def export_compile_time(root: Path) -> dict:
    t0 = time.perf_counter()
    d = export_scenario("two-agents", "pi", root / "two-agents-pi")
    t1 = time.perf_counter()
    subprocess.run(["make", "-C", str(d)], check=True, capture_output=True)
    t2 = time.perf_counter()
    return {"export_s": t1 - t0, "make_s": t2 - t1, "total_s": t2 - t0, "target_s": 30.0}


def two_agents_closed_loop(root: Path) -> dict:
    """The exported two-agent PI example, paper settings and the project's options (one seed: 0)."""
    from nspi_sym.cli import main as nspi

    out = {}
    for preset in ("paper", "options"):
        d = root / f"two-agents-{preset}"
        t0 = time.perf_counter()
        assert nspi(["export", "two-agents", "--controller", "pi", "--preset", preset, "--out", str(d)]) == 0
        subprocess.run(["make", "-C", str(d)], check=True, capture_output=True)
        t1 = time.perf_counter()
        csv = subprocess.run([str(d / "example")], check=True, capture_output=True, text=True).stdout
        t2 = time.perf_counter()
        rows = np.genfromtxt(csv.splitlines(), delimiter=",", names=True)
        p1 = np.stack([rows["agent1_px"], rows["agent1_py"]], axis=1)
        p2 = np.stack([rows["agent2_px"], rows["agent2_py"]], axis=1)
        centroid_error = np.linalg.norm((p1 + p2) / 2 - np.array([40.0, -5.0]), axis=1)
        clearance = np.minimum(np.linalg.norm(p1 - [20.0, 0.0], axis=1), np.linalg.norm(p2 - [20.0, 0.0], axis=1)) - 8
        out[preset] = {
            "final_centroid_error_m": float(centroid_error[-1]),
            "reached_goal": bool(centroid_error[-1] <= 5.0 and clearance.min() >= 0),
            "min_clearance_m": float(clearance.min()),
            "final_spacing_m": float(np.linalg.norm(p1[-1] - p2[-1])),
            "export_make_s": t1 - t0,
            "run_s": t2 - t1,
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=30, help="timed PI steps and iLQR iterations")
    args = ap.parse_args()
    pi_values = {"pi.samples": 1000, "pi.horizon": 100, "sampler.threads": 1}
    ilqr_values = {"ilqr.horizon": 100, "ilqr.max_iterations": 1}
    results = {"machine": host(versions=True)}
    with tempfile.TemporaryDirectory(prefix="nspi-bench-export-") as tmp:
        root = Path(tmp)
        results["export_compile_two_agents_pi"] = export_compile_time(root)
        print("export + make, two-agent PI:", results["export_compile_two_agents_pi"])
        results["pd_step"] = {
            "python_compiled": pd_python(20_000),
            "exported": exported_timing(scenarios.get("single-agent").build("pd"), "pd", 20_000, root),
        }
        print("PD step:", results["pd_step"])
        # one iteration per step, no warm start: the Python side times start + iterate from zeros
        results["ilqr_iteration"] = {
            "python_compiled": ilqr_python(args.repeat * 10, ilqr_values),
            "exported": exported_timing(ilqr_setup(ilqr_values), "ilqr", args.repeat * 10, root),
            "horizon": 100,
        }
        print("iLQR iteration:", results["ilqr_iteration"])
        results["pi_step"] = {"samples": 1000, "horizon": 100, **pi_interleaved(args.repeat, pi_values, root)}
        print("PI step:", results["pi_step"])
        results["two_agents_example"] = two_agents_closed_loop(root)
        print("two agents:", results["two_agents_example"])
    write_results(RESULTS / "export.json", results, trailing_newline=True)


if __name__ == "__main__":
    main()
