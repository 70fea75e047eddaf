"""Metrics of one trial and the summary of many: what summary.json and the reports show.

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
* ``realtime_factor``, ``deadline_misses``: does the controller keep up with Δt
  (:mod:`nspi_sym.campaigns.timing`); measurements too.
* ``controller_stats``: the per-step statistics the controller reports
  (:attr:`SimulationResult.stats`, e.g. the path integral's effective sample size), pooled.
* ``min_<name>`` and ``<name>_violated``, for each signed margin ``name`` a scenario declares
  (``Setup.margins``, stored as ``margin_<name>``, e.g. a robot's distance to its joint limits
  in rad): the smallest margin over the run and whether it went negative. A violation counts
  as a failure, as a collision does; summaries give ``min_<name>`` over the trials and the
  number of violating trials, ``<name>_violations``.
* ``contact_steps`` (a physics plant, e.g. MuJoCo): the control steps in which the robot touched
  an obstacle; a touch counts as a collision, whatever the controller's model of the geometry
  says. Summaries give ``contact_trials``, the number of trials with a touch.
* ``diverged``: trials whose state became non-finite (``FloatingPointError`` from the
  simulation). Such a trial is stored with its error message and counts as a failure; its
  metrics are ``None`` and it is left out of the means and the figures. Any other exception
  stops the campaign (it is a bug or a bad parameter, not an outcome).
"""

from __future__ import annotations

import numpy as np

from .controllers import CONTROLLERS
from .json_output import clean_json
from .parameter_names import with_old_names
from .spec import trial_seed
from .timing import TIMING_FIELDS, realtime_summary
from .trial import is_failed

SUMMARY_FORMAT = 1


def trial_metrics(arrays: dict) -> dict:
    """Metrics of one trial from its stored arrays (see the module docstring)."""
    if is_failed(arrays):
        return {
            "final_error": None,
            "min_clearance": None,
            "collided": False,
            "success": False,
            "time_to_tolerance": None,
            "control_effort": None,
            "diverged": True,
        }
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
    contact = {}
    if "plant_contacts" in arrays:  # a physics plant: a touch is a collision, whatever the model says
        steps = int(np.count_nonzero(np.asarray(arrays["plant_contacts"], dtype=float) > 0))
        contact = {"contact_steps": steps}
        collided = collided or steps > 0
    within = np.flatnonzero(goal_err <= tol)
    ttt = float(t[within[0]]) if within.size else None
    effort = float(np.sum(u * u) * dt)
    margins = {k[len("margin_") :]: float(np.min(v)) for k, v in arrays.items() if k.startswith("margin_")}
    violated = any(m < 0 for m in margins.values())
    spacing = {}
    if "final_spacings" in arrays and "spacing_desired" in arrays:  # the worst pair's |d − l| at T (m)
        gaps = np.abs(np.asarray(arrays["final_spacings"], dtype=float) - float(arrays["spacing_desired"]))
        spacing = {"final_spacing_error": float(np.max(gaps)) if gaps.size else None}
    return {
        "final_error": final,
        "min_clearance": min_clear,
        "collided": bool(collided),
        "success": bool(final <= tol and not collided and not violated),
        "time_to_tolerance": ttt,
        "control_effort": effort,
        "diverged": False,
        **{f"min_{k}": m for k, m in margins.items()},
        **{f"{k}_violated": bool(m < 0) for k, m in margins.items()},
        **spacing,
        **contact,
    }


def _stats(values) -> dict:
    arr = np.asarray([v for v in values if v is not None], dtype=float)
    if arr.size == 0:
        return {"mean": None, "std": None, "min": None, "max": None}
    return {
        "mean": float(np.mean(arr)),
        "std": float(np.std(arr)),
        "min": float(np.min(arr)),
        "max": float(np.max(arr)),
    }


def _pooled(arr) -> dict:
    arr = np.asarray(arr, dtype=float).ravel()
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return {"mean": None, "median": None, "p95": None, "max": None}
    return {
        "mean": float(np.mean(arr)),
        "median": float(np.median(arr)),
        "p95": float(np.percentile(arr, 95)),
        "max": float(np.max(arr)),
    }


def input_smoothness(trials: list[dict]) -> dict:
    """How smooth the applied inputs are: the rates r_t = ‖u_{t+1} − u_t‖/Δt (input units per s)
    of every step of every trial, pooled; their mean and 95th percentile (None without steps)."""
    rates = [
        np.linalg.norm(np.diff(np.asarray(a["u"], dtype=float), axis=0), axis=1) / float(a["dt"])
        for a in trials
        if "u" in a and len(a["u"]) > 1
    ]
    pooled = np.concatenate(rates) if rates else np.zeros(0)
    pooled = pooled[np.isfinite(pooled)]
    if pooled.size == 0:
        return {"mean": None, "p95": None}
    return {"mean": float(np.mean(pooled)), "p95": float(np.percentile(pooled, 95))}


def _spacing_summary(metrics: list[dict]) -> dict:
    """The final spacing error |d − l| (m, worst pair) per trial and how many trials end within
    0.5, 1 and 2 m of the desired spacing l (scenarios with ``spacing`` and spacing pairs)."""
    errors = [m.get("final_spacing_error") for m in metrics]
    if all(e is None for e in errors):
        return {}
    known = [e for e in errors if e is not None]
    return {
        "final_spacing_errors": errors,
        "final_spacing_within": {f"{tol:g} m": int(sum(e <= tol for e in known)) for tol in (0.5, 1.0, 2.0)},
    }


def _margin_summary(metrics: list[dict]) -> dict:
    """``min_<name>`` over the trials, ``min_<name>s`` per trial and ``<name>_violations`` (Setup.margins)."""
    names = sorted({k[len("min_") :] for m in metrics for k in m if k.startswith("min_") and k != "min_clearance"})
    out = {}
    for name in names:
        values = [m.get(f"min_{name}") for m in metrics]
        known = [v for v in values if v is not None]
        out[f"min_{name}"] = min(known) if known else None
        out[f"min_{name}s"] = values
        out[f"{name}_violations"] = int(sum(bool(m.get(f"{name}_violated")) for m in metrics))
    return out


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
        controller_stats[key[len("stats_") :]] = _pooled(np.concatenate(pooled) if pooled else [])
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
        **(
            {"contact_trials": int(sum(m.get("contact_steps", 0) > 0 for m in metrics))}
            if any("contact_steps" in m for m in metrics)
            else {}
        ),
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
        "smoothness": input_smoothness(ran),
        "ms_per_step": {k: v for k, v in _pooled(ms).items() if k in ("median", "p95", "mean", "max")},
        **realtime_summary(trials),  # realtime_factor, deadline_misses (nspi_sym.campaigns.timing)
        "controller_stats": controller_stats,
        "levels": level_names,
        **_margin_summary(metrics),
        **_spacing_summary(metrics),
        "T": float(steps * dt) if trials else None,
        "dt": dt,
        "steps": steps,
        "method": info.get("method", "euler"),
        "parameters": with_old_names(info["values"]),
        "overrides": info.get("overrides", {}),
        "preset": info.get("preset"),
    }
    return clean_json(summary)


def deterministic_view(summary: dict) -> dict:
    """``summary`` without its wall-time measurements (``ms_per_step``, :data:`TIMING_FIELDS`, timing
    statistics) and its provenance (``source``, the commit the trials ran on).

    Everything left is a function of the scenario, the parameters and the seeds only, so it is
    identical between runs, worker counts, schedulers and interrupted-then-resumed campaigns.
    """
    if "controllers" in summary and isinstance(summary["controllers"], dict):
        out = {k: v for k, v in summary.items() if k not in ("controllers", "source")}
        out["controllers"] = {c: deterministic_view(s) for c, s in summary["controllers"].items()}
        return out
    out = {k: v for k, v in summary.items() if k not in ("ms_per_step", "source", *TIMING_FIELDS)}
    if "controller_stats" in out:
        out["controller_stats"] = {k: v for k, v in out["controller_stats"].items() if not is_timing_key(k)}
    return out


def format_number(v, spec=".3g", none="–"):
    """``v`` formatted with ``spec``, or ``none`` when it is missing."""
    return none if v is None else format(v, spec)


def summary_rows(summaries: dict[str, dict]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the metrics table (one row per controller)."""
    header = [
        "controller",
        "trials",
        "success",
        "final error (m) mean ± std",
        "time to tol. (s)",
        "min clearance (m)",
        "control effort",
        "ms/step median (p95)",
    ]
    rows = []
    for name, s in summaries.items():
        fe = s["final_error"]
        tt = s["time_to_tolerance"]
        ms = s["ms_per_step"]
        rows.append(
            [
                name,
                str(s["trials"]),
                f"{s['successes']}/{s['trials']} ({100 * s['success_rate']:.0f}%)"
                + (f", {s['diverged']} diverged" if s.get("diverged") else ""),
                f"{format_number(fe['mean'])} ± {format_number(fe['std'])}",
                f"{format_number(tt['median'])} ({tt['reached']}/{s['trials']} reached)",
                format_number(s["min_clearance"]) + (f" ({s['collisions']} collided)" if s["collisions"] else ""),
                format_number(s["control_effort"]["mean"]),
                f"{format_number(ms.get('median'))} ({format_number(ms.get('p95'))})",
            ]
        )
    return header, rows


def format_table(summaries: dict[str, dict]) -> str:
    """A plain-text table of :func:`summary_rows`."""
    header, rows = summary_rows(summaries)
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths]), *(line(r) for r in rows)])
