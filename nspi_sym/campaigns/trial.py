"""One trial: build a scenario for one controller, simulate it with one seed, return its arrays.

The controllers and what each builds and runs are the registry :data:`.controllers.CONTROLLERS`.

:func:`run_trial` is what a worker process (local or Dask) executes: it builds the scenario,
simulates and returns the trajectory arrays. A trial whose state became non-finite
(``FloatingPointError`` from the simulation) is an outcome, not an error: it is stored with its
error message and counts as a failure. Any other exception stops the campaign (it is a bug or
a bad parameter). The metrics of a trial are computed from the returned arrays alone
(:mod:`nspi_sym.campaigns.summary`), so a summary rebuilt from stored trial files equals the
summary of the run that produced them.
"""

from __future__ import annotations

import os
import socket
import time

import numpy as np

from ..errors import ConfigError
from .controllers import CONTROLLERS
from .plants import trial_plant


def controller_available(name: str) -> tuple[bool, str]:
    """(True, "") if controller ``name`` can run in this installation, else (False, why)."""
    if name not in CONTROLLERS:
        return False, f"unknown controller {name!r}; valid: {list(CONTROLLERS)}"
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


def build_setup(scenario: str, controller: str, overrides: dict | None = None):
    """The :class:`~nspi_sym.campaigns.scenario.Setup` of ``scenario`` for controller ``controller``
    (the build its entry of :data:`~.controllers.CONTROLLERS` names)."""
    from .. import scenarios

    kind = CONTROLLERS.get(controller)
    if kind is None:
        raise ConfigError(f"unknown controller {controller!r}; valid names: {list(CONTROLLERS)}")
    return scenarios.get(scenario).build(kind.builds, overrides or {})


def sampler_hierarchy(setup, controller: str):
    """The hierarchy whose path-integral levels a trial of ``controller`` binds (MPPI: its own
    one-level hierarchy on the plant), for finding the campaign's sampler identity."""
    return CONTROLLERS[controller].sampled(setup)


def simulate_setup(setup, controller: str, seed: int):
    """Run ``setup`` once with ``controller`` and ``seed`` on the plant its values name (the
    design model by default, :mod:`nspi_sym.campaigns.plants`); a :class:`SimulationResult`."""
    plant = trial_plant(setup, seed)
    try:
        return CONTROLLERS[controller].run(setup, seed, plant)
    finally:
        if plant is not None:
            plant.close()


def evaluate_along(fn, x, u) -> np.ndarray:
    """A casadi.Function of x (one row per state of ``x``) or of (x, u) (one row per control step:
    x_k, u_k for k < len(u)) along a trajectory, as a (rows × outputs) float array."""
    x, u = np.atleast_2d(np.asarray(x, dtype=float)), np.atleast_2d(np.asarray(u, dtype=float))
    if fn.n_in() == 1:
        return np.asarray(fn.map(len(x))(x.T), dtype=float).T
    if fn.n_in() == 2:
        n = min(len(u), len(x))
        return np.asarray(fn.map(n)(x[:n].T, u[:n].T), dtype=float).T
    raise ConfigError(f"Function {fn.name()!r} has {fn.n_in()} inputs; a margin or signal takes x or (x, u)")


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
    for key in ("plant.contacts", "plant.penetration"):  # what a physics plant observed, per step
        if f"stats_{key}" in out:
            out[key.replace(".", "_")] = np.asarray(out[f"stats_{key}"], dtype=float)
    for name, fn in getattr(setup, "margins", {}).items():  # signed margins of Setup.margins, per state
        out[f"margin_{name}"] = evaluate_along(fn, result.x, result.u)
    for name, fn in getattr(setup, "signals", {}).items():  # what the scenario's figures draw
        out[f"signal_{name}"] = evaluate_along(fn, result.x, result.u)
    desired = (getattr(setup, "values", None) or {}).get("spacing")
    if setup.spacing_pairs and isinstance(desired, (int, float)) and not isinstance(desired, bool):
        x_final = np.asarray(result.x)[-1]
        xy = [x_final[list(idx)] for idx in setup.agent_positions]
        out["final_spacings"] = np.asarray([np.linalg.norm(xy[i] - xy[j]) for i, j in setup.spacing_pairs])
        out["spacing_desired"] = np.asarray(float(desired))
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
    Compiled CasADi libraries come from :mod:`nspi_sym.codegen.compile`'s disk cache (built at most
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
