"""Trials of one controller on one scenario: seeds, the worker entry point, metrics, summaries.

A *trial* is one closed-loop simulation of a scenario with one controller and one seed. Its
seed is derived from the campaign seed S and the trial index i alone,
``SeedSequence(S, spawn_key=(i,))`` (the i-th child of ``SeedSequence(S)``), so a trial's
result does not depend on how many workers run the campaign or in which order.

:func:`run_trial` is what a worker process (local or Dask) executes: it builds the scenario,
simulates and returns the trajectory arrays. The metrics of a trial are computed from those
arrays alone (:func:`trial_metrics`), so a summary rebuilt from stored trial files equals the
summary of the run that produced them.

Metrics (per trial, then aggregated by :func:`summarize`):

* ``final_error``: the goal task's error ‖σ_d − σ‖ at T (m for position tasks).
* ``min_clearance``: the smallest distance to any obstacle surface over the run (m); negative
  means the robot was inside an obstacle (a collision). ``None`` when the scenario has none.
* success: final error ≤ the scenario's ``tolerance`` and no collision.
* ``time_to_tolerance``: the first time (s) the goal error is within the tolerance (``None``
  if never). It is a first passage: a controller that overshoots out again still has one.
* ``control_effort``: ∫‖u‖² dt ≈ Σ_i ‖u_i‖² Δt over the run (input units² · s).
* ``ms_per_step``: wall time the controller took per control step, pooled over all steps of
  all trials (median, 95th percentile): a measurement, so it differs from run to run.
* ``controller_stats``: the per-step statistics the controller reports
  (:attr:`SimulationResult.stats`, e.g. the path integral's effective sample size), pooled.
* ``diverged``: trials whose state became non-finite (``FloatingPointError`` from the
  simulation). Such a trial is stored with its error message and counts as a failure; its
  metrics are ``None`` and it is left out of the means and the figures. Any other exception
  stops the campaign (it is a bug or a bad parameter, not an outcome).
"""

from __future__ import annotations

import importlib
import json
import math
import os
import platform
import socket
import sys
import time
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError

SUMMARY_FORMAT = 1


@dataclass(frozen=True)
class ControllerKind:
    """A controller the CLI can run: how to build the scenario and how to simulate it."""

    name: str
    build_kind: str  # the kind passed to Scenario.build ("pd", "pi", "ilqr")
    module: str | None  # module that must be importable for it to be available
    doc: str
    whole: bool = False  # simulate the whole problem with iLQR (no hierarchy in the loop)


CONTROLLERS: dict[str, ControllerKind] = {
    "pd": ControllerKind("pd", "pd", None, "PD on every level (the paper's baseline)"),
    "pi": ControllerKind("pi", "pi", "nspi_sym.path_integral", "path integral on the goal level, PD elsewhere (the paper's method)"),
    "ilqr": ControllerKind("ilqr", "ilqr", "nspi_sym.ilqr", "receding-horizon iLQR on the goal level, PD elsewhere"),
    "ilqr-whole": ControllerKind("ilqr-whole", "ilqr", "nspi_sym.ilqr",
                                 "iLQR on the whole problem, no hierarchy (nspi_sym.ilqr.simulate_whole_problem)", whole=True),
}


def controller_available(name: str) -> tuple[bool, str]:
    """(True, "") if controller ``name`` can run in this installation, else (False, why)."""
    kind = CONTROLLERS.get(name)
    if kind is None:
        return False, f"unknown controller {name!r}; valid: {list(CONTROLLERS)}"
    if kind.module is None:
        return True, ""
    try:
        module = importlib.import_module(kind.module)
    except ModuleNotFoundError as exc:
        if exc.name == kind.module:
            return False, f"controller {name!r} needs {kind.module}, which is not installed in this tree yet"
        raise
    if kind.whole and not hasattr(module, "simulate_whole_problem"):
        return False, f"controller {name!r} needs {kind.module}.simulate_whole_problem, which does not exist yet"
    return True, ""


def available_controllers() -> list[str]:
    return [name for name in CONTROLLERS if controller_available(name)[0]]


def parse_controllers(text_or_list, require_available: bool = True) -> list[str]:
    """Controller names from ``"pd,pi"`` or a list, checked: known, unique, (available)."""
    if isinstance(text_or_list, str):
        names = [n.strip() for n in text_or_list.split(",") if n.strip()]
    else:
        names = [str(n).strip() for n in text_or_list]
    if not names:
        raise ConfigError(f"no controller given; choose from {list(CONTROLLERS)}, e.g. --controllers pd,pi")
    unknown = [n for n in names if n not in CONTROLLERS]
    if unknown:
        raise ConfigError(f"unknown controller(s) {unknown}; valid names: {list(CONTROLLERS)}")
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ConfigError(f"controller(s) {dupes} given more than once; list each once")
    if require_available:
        for n in names:
            ok, why = controller_available(n)
            if not ok:
                raise ConfigError(f"{why}; available now: {available_controllers()}")
    return names


def check_trials(trials) -> int:
    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials < 1:
        raise ConfigError(f"trials={trials!r} must be an integer >= 1 (the number of seeds to run)")
    return int(trials)


def check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed={seed!r} must be an integer >= 0")
    return int(seed)


def trial_seed(seed: int, index: int) -> int:
    """The seed of trial ``index`` of a campaign seeded ``seed``: a 64-bit integer drawn from
    ``SeedSequence(seed, spawn_key=(index,))``, independent of worker count and order."""
    ss = np.random.SeedSequence(check_seed(seed), spawn_key=(int(index),))
    return int(ss.generate_state(1, dtype=np.uint64)[0])


# --------------------------------------------------------------------------- worker side
def build_setup(scenario: str, controller: str, overrides: dict | None = None):
    """The :class:`~nspi_sym.scenario.Setup` of ``scenario`` for controller ``controller``."""
    from . import scenarios

    kind = CONTROLLERS.get(controller)
    if kind is None:
        raise ConfigError(f"unknown controller {controller!r}; valid names: {list(CONTROLLERS)}")
    return scenarios.get(scenario).build(kind.build_kind, overrides or {})


def simulate_setup(setup, controller: str, seed: int):
    """Run ``setup`` once with ``controller`` and ``seed``; a :class:`SimulationResult`."""
    kind = CONTROLLERS[controller]
    if kind.whole:
        from .ilqr import simulate_whole_problem

        return simulate_whole_problem(setup, seed=seed)
    from .simulate import simulate

    return simulate(setup.hierarchy, setup.x0, setup.T, setup.dt, params=setup.params, seed=seed, method=setup.method)


def trial_arrays(setup, result) -> dict[str, np.ndarray]:
    """The arrays stored for one trial: the trajectory plus what its metrics need."""
    out = {}
    for key, val in result.to_npz_dict().items():
        arr = np.asarray(val)
        if arr.dtype == object:
            try:
                arr = arr.astype(float)
            except (TypeError, ValueError):
                continue  # a non-numeric statistic cannot be stored without pickling; skip it
        out[key] = arr
    out["level_names"] = np.asarray(result.level_names, dtype=str)
    goal = list(result.level_names).index(setup.goal_level)
    out["goal_index"] = np.asarray(goal)
    out["tolerance"] = np.asarray(float(setup.tolerance))
    out["dt"] = np.asarray(float(setup.dt))
    return out


def failed_arrays(setup, error: BaseException) -> dict[str, np.ndarray]:
    """What is stored for a trial whose simulation diverged (the state became non-finite)."""
    names = [e.task.name for e in setup.hierarchy.levels]
    return {
        "failed": np.asarray(1),
        "error": np.asarray(f"{type(error).__name__}: {error}"),
        "level_names": np.asarray(names, dtype=str),
        "goal_index": np.asarray(names.index(setup.goal_level)),
        "tolerance": np.asarray(float(setup.tolerance)),
        "dt": np.asarray(float(setup.dt)),
        "T": np.asarray(float(setup.T)),
    }


def is_failed(arrays: dict) -> bool:
    """Whether a stored trial diverged (no trajectory, counted as a failure)."""
    return "failed" in arrays and bool(int(arrays["failed"]))


def run_trial(task: dict) -> dict:
    """Worker entry point: simulate one trial described by ``task`` and return its arrays.

    ``task`` holds ``scenario``, ``controller``, ``overrides``, ``index`` and ``trial_seed``.
    Compiled CasADi libraries come from :mod:`nspi_sym.compile`'s disk cache (built at most
    once per machine) and its in-process table (loaded at most once per worker process).
    """
    t0 = time.perf_counter()
    setup = build_setup(task["scenario"], task["controller"], task.get("overrides"))
    try:
        result = simulate_setup(setup, task["controller"], task["trial_seed"])
    except FloatingPointError as exc:
        # The closed loop diverged: an outcome of this controller and seed (deterministic, so
        # recomputing cannot help), stored and counted as a failed trial.
        arrays = failed_arrays(setup, exc)
    else:
        arrays = trial_arrays(setup, result)
    return {
        "controller": task["controller"],
        "index": int(task["index"]),
        "trial_seed": int(task["trial_seed"]),
        "arrays": arrays,
        "worker": {"pid": os.getpid(), "host": socket.gethostname(), "wall_s": time.perf_counter() - t0},
    }


# --------------------------------------------------------------------------- metrics
def trial_metrics(arrays: dict) -> dict:
    """Metrics of one trial from its stored arrays (see the module docstring)."""
    if is_failed(arrays):
        return {"final_error": None, "min_clearance": None, "collided": False, "success": False,
                "time_to_tolerance": None, "control_effort": None, "diverged": True}
    errors = np.asarray(arrays["errors"], dtype=float)
    t = np.asarray(arrays["t"], dtype=float)
    u = np.asarray(arrays["u"], dtype=float)
    gi = int(arrays["goal_index"])
    tol = float(arrays["tolerance"])
    dt = float(arrays["dt"])
    goal_err = errors[:, gi]
    final = float(goal_err[-1])
    clearance = np.asarray(arrays["clearance"], dtype=float)
    min_clear = float(np.min(clearance)) if clearance.size else None
    collided = min_clear is not None and min_clear < 0
    within = np.flatnonzero(goal_err <= tol)
    ttt = float(t[within[0]]) if within.size else None
    effort = float(np.sum(u * u) * dt)
    return {
        "final_error": final,
        "min_clearance": min_clear,
        "collided": bool(collided),
        "success": bool(final <= tol and not collided),
        "time_to_tolerance": ttt,
        "control_effort": effort,
        "diverged": False,
    }


def _stats(values) -> dict:
    arr = np.asarray([v for v in values if v is not None], dtype=float)
    if arr.size == 0:
        return {"mean": None, "std": None, "min": None, "max": None}
    return {"mean": float(np.mean(arr)), "std": float(np.std(arr)), "min": float(np.min(arr)), "max": float(np.max(arr))}


def _pooled(arr) -> dict:
    arr = np.asarray(arr, dtype=float).ravel()
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return {"mean": None, "median": None, "p95": None, "max": None}
    return {"mean": float(np.mean(arr)), "median": float(np.median(arr)), "p95": float(np.percentile(arr, 95)),
            "max": float(np.max(arr))}


def is_timing_key(name: str) -> bool:
    """Whether a controller statistic is a wall-time measurement (differs between runs)."""
    base = name.rsplit(".", 1)[-1].lower()
    return base.endswith("_ms") or base.endswith("_s") or base in ("ms", "seconds") or "time" in base


def summarize(info: dict, controller: str, trials: list[dict]) -> dict:
    """Summary of one controller's trials (``trials`` sorted by index, each its arrays).

    ``info`` holds the campaign's ``scenario``, ``seed``, ``values`` (parameters used),
    ``overrides`` and ``method``/``T``.
    """
    metrics = [trial_metrics(a) for a in trials]
    n = len(trials)
    ran = [a for a in trials if not is_failed(a)]
    ms = np.concatenate([np.asarray(a["controller_ms"], dtype=float).ravel() for a in ran]) if ran else np.zeros(0)
    stats_keys = sorted({k for a in ran for k in a if k.startswith("stats_")})
    controller_stats = {}
    for key in stats_keys:
        pooled = [np.asarray(a[key], dtype=float).ravel() for a in ran if key in a]
        controller_stats[key[len("stats_"):]] = _pooled(np.concatenate(pooled) if pooled else [])
    first = trials[0] if trials else {}
    level_names = [str(s) for s in first.get("level_names", [])]
    ttt = [m["time_to_tolerance"] for m in metrics]
    reached = [v for v in ttt if v is not None]
    clear = [m["min_clearance"] for m in metrics]
    clear_known = [c for c in clear if c is not None]
    successes = sum(m["success"] for m in metrics)
    dt = float(first["dt"]) if trials else None
    if ran:
        steps = int(len(ran[0]["t"]) - 1)
    else:
        steps = int(round(float(first["T"]) / dt)) if trials else None
    summary = {
        "format": SUMMARY_FORMAT,
        "scenario": info["scenario"],
        "controller": controller,
        "controller_doc": CONTROLLERS[controller].doc if controller in CONTROLLERS else "",
        "trials": n,
        "seed": info["seed"],
        "trial_seeds": [trial_seed(info["seed"], i) for i in range(n)],
        "success_rate": successes / n if n else None,
        "successes": int(successes),
        "collisions": int(sum(m["collided"] for m in metrics)),
        "diverged": int(sum(m["diverged"] for m in metrics)),
        "diverged_trials": [{"trial": i, "error": str(a["error"])} for i, a in enumerate(trials) if is_failed(a)],
        "goal_level": level_names[int(first["goal_index"])] if trials else None,
        "tolerance": float(first["tolerance"]) if trials else None,
        "final_error": _stats(m["final_error"] for m in metrics),
        "final_errors": [m["final_error"] for m in metrics],
        "min_clearance": min(clear_known) if clear_known else None,
        "min_clearances": clear,
        "time_to_tolerance": {
            "reached": len(reached),
            "mean": float(np.mean(reached)) if reached else None,
            "median": float(np.median(reached)) if reached else None,
            "max": float(np.max(reached)) if reached else None,
        },
        "times_to_tolerance": ttt,
        "control_effort": _stats(m["control_effort"] for m in metrics),
        "control_efforts": [m["control_effort"] for m in metrics],
        "ms_per_step": {k: v for k, v in _pooled(ms).items() if k in ("median", "p95", "mean", "max")},
        "controller_stats": controller_stats,
        "levels": level_names,
        "T": float(steps * dt) if trials else None,
        "dt": dt,
        "steps": steps,
        "method": info.get("method", "euler"),
        "parameters": info["values"],
        "overrides": info.get("overrides", {}),
    }
    return clean_json(summary)


def deterministic_view(summary: dict) -> dict:
    """``summary`` without its wall-time measurements (``ms_per_step`` and timing statistics).

    Everything left is a function of the scenario, the parameters and the seeds only, so it is
    identical between runs, worker counts, schedulers and interrupted-then-resumed campaigns.
    """
    if "controllers" in summary and isinstance(summary["controllers"], dict):
        out = {k: v for k, v in summary.items() if k != "controllers"}
        out["controllers"] = {c: deterministic_view(s) for c, s in summary["controllers"].items()}
        return out
    out = {k: v for k, v in summary.items() if k != "ms_per_step"}
    if "controller_stats" in out:
        out["controller_stats"] = {k: v for k, v in out["controller_stats"].items() if not is_timing_key(k)}
    return out


def clean_json(obj):
    """``obj`` with NumPy scalars made Python numbers and non-finite floats made ``None``."""
    if isinstance(obj, dict):
        return {str(k): clean_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return clean_json(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


def versions() -> dict:
    """Versions of the software that produced a result."""
    import casadi
    import matplotlib

    from . import __version__

    out = {"python": platform.python_version(), "numpy": np.__version__, "casadi": casadi.__version__,
           "matplotlib": matplotlib.__version__, "nspi_sym": __version__}
    try:
        import scipy

        out["scipy"] = scipy.__version__
    except ImportError:  # pragma: no cover - scipy is a dependency
        pass
    return out


def machine() -> dict:
    """The machine a campaign ran on (no user or network identifiers beyond the host name)."""
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"platform": platform.platform(), "machine": platform.machine(), "cpu": cpu, "cpu_count": os.cpu_count(),
            "python_implementation": platform.python_implementation(), "executable": sys.executable}


# --------------------------------------------------------------------------- printing
def _fmt(v, spec=".3g", none="–"):
    return none if v is None else format(v, spec)


def summary_rows(summaries: dict[str, dict]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the metrics table (one row per controller)."""
    header = ["controller", "trials", "success", "final error (m) mean ± std", "time to tol. (s)",
              "min clearance (m)", "control effort", "ms/step median (p95)"]
    rows = []
    for name, s in summaries.items():
        fe = s["final_error"]
        tt = s["time_to_tolerance"]
        ms = s["ms_per_step"]
        rows.append([
            name, str(s["trials"]), f"{s['successes']}/{s['trials']} ({100 * s['success_rate']:.0f}%)"
            + (f", {s['diverged']} diverged" if s.get("diverged") else ""),
            f"{_fmt(fe['mean'])} ± {_fmt(fe['std'])}",
            f"{_fmt(tt['median'])} ({tt['reached']}/{s['trials']} reached)",
            _fmt(s["min_clearance"]) + (f" ({s['collisions']} collided)" if s["collisions"] else ""),
            _fmt(s["control_effort"]["mean"]),
            f"{_fmt(ms.get('median'))} ({_fmt(ms.get('p95'))})",
        ])
    return header, rows


def format_table(summaries: dict[str, dict]) -> str:
    """A plain-text table of :func:`summary_rows`."""
    header, rows = summary_rows(summaries)
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths]), *(line(r) for r in rows)])


def dumps(obj) -> str:
    """JSON text of a summary: sorted keys are not used, so fields keep their documented order."""
    return json.dumps(clean_json(obj), indent=2, ensure_ascii=False, allow_nan=False) + "\n"
