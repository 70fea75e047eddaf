"""Closed-loop real-time benchmark: per scenario and preset, the distribution of the control
step's wall time (median, p95, max), the real-time factor (median and worst trial), the deadline
misses (steps slower than Δt) and the success rate, from a campaign run with ``--workers 1``
(one trial at a time in this process; :mod:`nspi_sym.campaigns.timing`).

Cases are (scenario, controller, ``--set`` values, preset name or None); the built-in ones are
:data:`CASES` (the scenarios' ``realtime`` presets among them), and
``--preset PATH`` adds the best point of an ``nspi tune`` run (its ``best-preset.json``). The
machine's 1-minute load average is recorded before and after each case: other programs share
the cores, and their load inflates the step times. Writes benchmarks/results/realtime.json.

Usage: python benchmarks/bench_realtime.py [--trials N] [--cases a,b] [--preset PATH ...] [--out DIR] [--results FILE]
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import tempfile
from pathlib import Path

from results_io import RESULTS, host, write_results

from nspi_sym.campaigns.engine import run_campaign
from nspi_sym.campaigns.spec import make_spec
from nspi_sym.campaigns.tuning import load_preset

# The project's options (docs/results.md): importance sampling, terminal and clearance weights,
# velocity-based obstacle activation.
OPTIONS = {
    "pi.importance_sampling": True,
    "cost.terminal_weight": 1.0,
    "cost.clearance_weight": 100.0,
    "approach": "velocity",
}
CASES = {
    # Nav2's benchmark size (2048 samples × 100 steps) with the project's options, Δt = 10 ms.
    "single-agent/options-2048x100": ("single-agent", "pi", {**OPTIONS, "pi.samples": 2048, "pi.horizon": 100}, None),
    # The options of docs/results.md on two agents (M = 10⁴, shrinking horizon), Δt = 100 ms.
    "two-agents/options": ("two-agents", "pi", {**OPTIONS, "pi.task_space": True}, None),
    "two-agents/options-2048x30": (
        "two-agents",
        "pi",
        {**OPTIONS, "pi.task_space": True, "pi.samples": 2048, "pi.horizon": 30},
        None,
    ),
    # the scenarios' realtime presets (nspi show SCENARIO), as validated in results/*-realtime
    **{
        f"{scenario}/realtime-{controller}": (scenario, controller, {}, "realtime")
        for scenario, controller in (
            ("single-agent", "pi"),
            ("single-agent", "mppi"),
            ("two-agents", "pi"),
            ("two-agents", "mppi"),
            ("platoon", "pi"),
            ("panda-reach", "pi"),
        )
    },
}


def run_case(
    name: str, scenario: str, controller: str, values: dict, preset: str | None, trials: int, seed: int, root: Path
) -> dict:
    load_before = os.getloadavg()[0]
    spec = make_spec("run", scenario, [controller], trials, seed, values, preset=preset)
    outcome = run_campaign(spec, root / name.replace("/", "__"), workers=1, quiet=True, outputs=False)
    s = outcome.summary
    ms, rf, dm = s["ms_per_step"], s["realtime_factor"], s["deadline_misses"]
    dt_ms = 1e3 * s["dt"]
    sets = " ".join(
        [*(["--preset", preset] if preset else []), *(f"--set {shlex.quote(f'{k}={v}')}" for k, v in values.items())]
    )
    row = {
        "scenario": scenario,
        "controller": controller,
        "values": values,
        "preset": preset,
        "command": f"nspi run {scenario} --controller {controller} --trials {trials} --seed {seed} --workers 1 --out DIR {sets}",
        "trials": trials,
        "dt_ms": dt_ms,
        "step_ms": {"median": ms["median"], "p95": ms["p95"], "max": ms["max"]},
        "p95_within_dt": ms["p95"] <= dt_ms,
        "realtime_factor": {"median_trial": rf["median_trial"], "worst_trial": rf["worst_trial"]},
        "deadline_misses": {"count": dm["count"], "steps": dm["steps"], "fraction": dm["fraction"]},
        "success_rate": s["success_rate"],
        "collisions": s["collisions"],
        "diverged": s["diverged"],
        "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},
    }
    print(
        f"{name}: step {ms['median']:.2f} ms median, {ms['p95']:.2f} p95, {ms['max']:.1f} max (Δt {dt_ms:g} ms); "
        f"real-time factor {rf['median_trial']:.2f} (worst {rf['worst_trial']:.2f}); "
        f"{dm['count']}/{dm['steps']} steps over Δt; success {s['successes']}/{trials}",
        flush=True,
    )
    return row


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=3, help="trials per case (seeded)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, from {list(CASES)}")
    ap.add_argument("--preset", action="append", default=[], metavar="PATH", help="an nspi tune best-preset.json")
    ap.add_argument("--out", default=None, metavar="DIR", help="keep the campaigns here (default: a temporary dir)")
    ap.add_argument("--results", default=str(RESULTS / "realtime.json"), metavar="FILE", help="the results file")
    args = ap.parse_args()
    cases = {}
    for name in [c for c in args.cases.split(",") if c]:
        if name not in CASES:
            sys.exit(f"unknown case {name!r}; choose from {list(CASES)}")
        cases[name] = CASES[name]
    for path in args.preset:
        scenario, controller, values = load_preset(path)
        cases[f"{scenario}/preset:{Path(path).stem}"] = (scenario, controller, values, None)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.out or tmp)
        rows = {name: run_case(name, *case, args.trials, args.seed, root) for name, case in cases.items()}
    results = {
        "machine": host(),
        "workers": 1,
        "note": (
            "one trial at a time (--workers 1), sampler threads = all cores; the machine was shared with "
            "other jobs (load_average_1min per case), which inflates the step times"
        ),
        "cases": rows,
    }
    write_results(Path(args.results), results)


if __name__ == "__main__":
    main()
