"""``nspi demo --out DIR``: a reduced comparison of both paper scenarios, in minutes on 2 cores.

Runs ``nspi compare`` on ``two-agents`` and ``single-agent`` with every controller of
:data:`CONTROLLERS` that is installed (and says which are not), at the reduced settings of
:data:`DEMO` (fewer trials; the two-agent path integral with the options of docs/results.md), writing
``DIR/<scenario>/report.html`` etc. Running it again reuses the finished trials; a directory
holding an older demo's results (other settings) is replaced. The full reproduction is
``nspi compare two-agents --trials 100 ...`` with the scenario defaults (see the README).
"""

from __future__ import annotations

import time
from pathlib import Path

from nspi_sym.errors import ConfigError

CONTROLLERS = ("pd", "pi", "ilqr", "ilqr-whole")

# The project's options (docs/results.md): importance sampling, terminal and clearance weights,
# the velocity-based activation test, and (two agents) the task-space PI input.
OPTIONS = {"importance_sampling": True, "terminal_weight": 1.0, "clearance_weight": 100.0, "approach": "velocity"}

# scenario -> (trials, overrides). Two agents: M = 10⁴, shrinking horizon, with the options that
# take the path integral from 19 % to 100 % success over 100 trials with the spacing kept, at 10
# trials. Single agent: the paper's settings (M = 10⁴, 1000-step shrinking horizon, about 100 s
# per PI trial), 2 trials, one per core.
DEMO = {
    "two-agents": (10, {**OPTIONS, "task_space": True}),
    "single-agent": (2, {}),
}


def register(sub) -> None:
    p = sub.add_parser("demo", help="compare the controllers on both paper scenarios at reduced settings")
    p.add_argument("--out", default="demo-out", metavar="DIR", help="output directory (default demo-out)")
    p.add_argument("--workers", type=int, default=None, metavar="W", help="local worker processes (default: all CPUs)")
    p.add_argument("--force", action="store_true", help="recompute everything instead of reusing finished trials")
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress messages")
    p.set_defaults(func=main)


def _mode(root: Path, spec, force: bool) -> dict:
    """resume when ``root`` holds this campaign, force when it holds an older demo, else new."""
    from nspi_sym.campaigns.storage import CAMPAIGN_FILE, load_campaign

    if force:
        return {"force": True}
    if not (root / CAMPAIGN_FILE).exists():
        return {}
    old, _ = load_campaign(root)
    if old.key == spec.key and old.kind == spec.kind:
        return {"resume": True}
    print(f"{root} holds an earlier demo with other settings; replacing it")
    return {"force": True}


def main(args) -> int:
    from nspi_sym.campaigns.engine import run_campaign
    from nspi_sym.campaigns.spec import make_spec
    from nspi_sym.campaigns.summary import format_table
    from nspi_sym.campaigns.trial import controller_available

    ran, skipped = [], {}
    for c in CONTROLLERS:
        ok, why = controller_available(c)
        (ran.append(c) if ok else skipped.__setitem__(c, why))
    print(
        f"nspi demo: controllers {', '.join(ran)}"
        + ("; skipped " + "; ".join(f"{c} ({why})" for c, why in skipped.items()) if skipped else "")
    )
    out = Path(args.out)
    reports = []
    t0 = time.time()
    for scenario, (trials, overrides) in DEMO.items():
        spec = make_spec("compare", scenario, ran, trials, 0, overrides)
        root = out / scenario
        try:
            outcome = run_campaign(spec, root, workers=args.workers, quiet=args.quiet, **_mode(root, spec, args.force))
        except ConfigError as exc:
            raise ConfigError(f"demo {scenario}: {exc}") from None
        changed = ", ".join(f"{k}={v}" for k, v in overrides.items()) or "the scenario's parameters"
        print(f"\n== {scenario}: {trials} trials, {changed} ==")
        print(format_table(outcome.summaries))
        reports.append(root / "report.html")
    print(f"\ndemo finished in {time.time() - t0:.0f} s; reports:")
    for path in reports:
        print(f"  {path}  (and {path.with_suffix('.md')})")
    return 0
