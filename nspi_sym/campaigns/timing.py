"""Real-time metrics of a campaign: does the controller keep up with its control period?

Computed from the stored arrays of each trial alone (``controller_ms``, the controller's wall
time per control step in ms, and ``dt``, the control period Δt in s), never from a clock:

* ``realtime_factor`` of a trial = simulated time / controller wall time
  = N·Δt / (Σ_i ms_i / 1000) for its N control steps. Above 1 the controller computes faster
  than the simulated robot moves; 0.1 means a 10 ms period costs 100 ms. Per controller:
  the median trial's factor and the worst (smallest) trial's, with that trial's index.
* ``deadline_misses``: control steps whose wall time exceeded Δt (ms_i > 1000·Δt), counted
  over every step of every trial and as a fraction of those steps; also the worst trial's
  fraction.

Both are measurements (they differ from run to run and with the machine's load), so
:func:`~nspi_sym.campaigns.summary.deterministic_view` leaves them out. Trials that ran at once
share the cores: time with ``--workers 1`` (one trial at a time) for the numbers a single
deployment sees; the report says how many trials shared the machine.
"""

from __future__ import annotations

import numpy as np

from .trial import is_failed

TIMING_FIELDS = ("realtime_factor", "deadline_misses")


def trial_timing(arrays: dict) -> dict | None:
    """``realtime_factor``, ``deadline_misses`` (count), ``steps`` of one stored trial; None if it diverged."""
    if is_failed(arrays):
        return None
    ms = np.asarray(arrays["controller_ms"], dtype=float).ravel()
    dt = float(arrays["dt"])
    wall_s = float(np.sum(ms)) / 1e3
    simulated_s = ms.size * dt
    return {
        "steps": int(ms.size),
        "simulated_s": simulated_s,
        "controller_s": wall_s,
        "realtime_factor": simulated_s / wall_s if wall_s > 0 else None,
        "deadline_misses": int(np.count_nonzero(ms > 1e3 * dt)),
    }


def realtime_summary(trials: list[dict]) -> dict:
    """The :data:`TIMING_FIELDS` of one controller's trials (``trials`` sorted by index)."""
    every = [trial_timing(a) for a in trials]
    per = [(i, t) for i, t in enumerate(every) if t is not None]
    factors = [(t["realtime_factor"], i) for i, t in per if t["realtime_factor"] is not None]
    steps = sum(t["steps"] for _, t in per)
    misses = sum(t["deadline_misses"] for _, t in per)
    worst = min(factors) if factors else (None, None)
    fractions = [t["deadline_misses"] / t["steps"] for _, t in per if t["steps"]]
    return {
        "realtime_factor": {
            "median_trial": float(np.median([f for f, _ in factors])) if factors else None,
            "worst_trial": worst[0],
            "worst_trial_index": worst[1],
            "per_trial": [None if t is None else t["realtime_factor"] for t in every],  # None: diverged
        },
        "deadline_misses": {
            "count": int(misses),
            "steps": int(steps),
            "fraction": misses / steps if steps else None,
            "worst_trial_fraction": max(fractions) if fractions else None,
        },
    }


def concurrency_note(record: dict) -> str:
    """How many trials shared the machine's cores while these were timed (from campaign.json)."""
    ex = record.get("executor") or {}
    cpus = (record.get("machine") or {}).get("cpu_count")
    on = f" on {cpus} logical CPUs" if cpus else ""
    if ex.get("mode") == "dask":
        return (
            f"Timed on a Dask cluster ({ex.get('dask_workers', '?')} workers), where trials may share a worker's "
            f"cores with other trials."
        )
    workers = ex.get("workers", 1 if ex.get("mode") == "inline" else None)
    if workers is None:
        return f"Trials ran in {ex.get('where', 'n/a')}{on}."
    if workers <= 1:
        return f"Timed one trial at a time (this process){on}: no other trial of this campaign shared the cores."
    return (
        f"{workers} trials ran at once and shared the cores{on}: their times include that contention; "
        f"time with --workers 1 for the numbers of a single deployment."
    )


def realtime_lines(summaries: dict) -> list[str]:
    """One line per controller for the terminal: real-time factor and deadline misses."""
    lines = []
    for name, s in summaries.items():
        rf, dm = s.get("realtime_factor") or {}, s.get("deadline_misses") or {}
        frac = dm.get("fraction")
        lines.append(
            f"{name}: real-time factor {_number(rf.get('median_trial'))} (median trial), "
            f"{_number(rf.get('worst_trial'))} (worst); {dm.get('count', 0)} of {dm.get('steps', 0)} steps "
            f"slower than Δt = {_number(s.get('dt') and 1e3 * s['dt'])} ms"
            + (f" ({100 * frac:.1f}%)" if frac is not None else "")
        )
    return lines


def _number(v) -> str:
    return "–" if v is None else format(v, ".3g")


def timing_blocks(summaries: dict, record: dict) -> list[tuple]:
    """The report's "Real time" section: one row per controller, and who shared the cores."""
    rows = []
    for name, s in summaries.items():
        rf = s.get("realtime_factor") or {}
        dm = s.get("deadline_misses") or {}
        frac = dm.get("fraction")
        ms = s.get("ms_per_step") or {}
        rows.append(
            [
                name,
                _number(s.get("dt") and 1e3 * s["dt"]),
                " / ".join(_number(ms.get(k)) for k in ("median", "p95", "max")),
                f"{_number(rf.get('median_trial'))} ({_number(rf.get('worst_trial'))})",
                f"{dm.get('count', 0)}/{dm.get('steps', 0)}" + (f" ({100 * frac:.1f}%)" if frac is not None else ""),
            ]
        )
    header = [
        "controller",
        "Δt (ms)",
        "step wall time (ms): median / p95 / max",
        "real-time factor: median trial (worst)",
        "deadline misses (steps > Δt)",
    ]
    text = (
        "Real-time factor: simulated time over the controller's wall time, per trial (> 1 keeps up with the "
        "control period). Deadline misses: control steps whose controller wall time exceeded Δt. "
        + concurrency_note(record)
    )
    return [("h2", "Real time"), ("table", header, rows), ("p", text)]
