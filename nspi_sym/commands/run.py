"""``nspi run SCENARIO --controller C --trials N --seed S --out DIR``: N trials of one controller.

Writes ``DIR/summary.json``, the trajectories (``DIR/trials/C/trial-*.npz``), figures and
``report.md``/``report.html``, and prints a short table. The campaign options (workers, Dask
scheduler, resume, force, quiet) are shared with ``nspi compare``; see :mod:`nspi_sym.campaigns.engine`.
"""

from __future__ import annotations

from nspi_sym import scenarios
from nspi_sym.campaigns.controllers import CONTROLLERS
from nspi_sym.campaigns.summary import format_table
from nspi_sym.campaigns.timing import realtime_lines
from nspi_sym.errors import ConfigError

from ._common import add_plant_option, add_preset_option, add_set_option, overrides


def add_campaign_options(p) -> None:
    """Options shared by ``run`` and ``compare``."""
    p.add_argument("--trials", type=int, default=1, help="number of trials (seeds) per controller, >= 1")
    p.add_argument("--seed", type=int, default=0, help="campaign seed; trial i uses SeedSequence(seed, spawn_key=(i,))")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created; see --resume/--force)")
    add_preset_option(p)
    add_set_option(p)
    add_plant_option(p)
    p.add_argument(
        "--samples", type=int, default=None, metavar="M", help="path integral: samples (= --set pi.samples=M)"
    )
    p.add_argument(
        "--horizon",
        type=int,
        default=None,
        metavar="H",
        help="path integral: rollout steps, 0 = shrinking to T (= --set pi.horizon=H)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="W",
        help="local worker processes (default: all CPUs; 1 = run in this process)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the trials on an existing Dask cluster, e.g. tcp://10.0.0.5:8786",
    )
    p.add_argument("--timeout", type=float, default=10.0, metavar="S", help="seconds to wait for the Dask scheduler")
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--resume",
        action="store_true",
        help="reuse the finished trials in DIR (same campaign); compute only missing or damaged ones",
    )
    group.add_argument("--force", action="store_true", help="delete nspi's files in DIR first and recompute everything")
    p.add_argument("--no-report", action="store_true", help="write summary.json and trials only (no figures/report)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress messages")


def campaign_overrides(args) -> dict:
    """``--set`` assignments plus ``--samples``/``--horizon`` (which must not contradict them)."""
    values = overrides(args)
    for flag in ("samples", "horizon"):
        given, name = getattr(args, flag), f"pi.{flag}"
        if given is None:
            continue
        if name in values and values[name] != given:
            raise ConfigError(f"--{flag} {given} contradicts --set {name}={values[name]}; give it once")
        values[name] = given
    return values


def run_campaign_from_args(args, kind: str, controllers):
    from nspi_sym.campaigns.spec import make_spec

    spec = make_spec(
        kind, args.scenario, controllers, args.trials, args.seed, campaign_overrides(args), preset=args.preset
    )
    return run_spec(spec, args.out, args)


def run_spec(spec, out, args):
    """Run the campaign ``spec`` into ``out`` with the campaign options of ``args``."""
    from nspi_sym.campaigns.engine import run_campaign

    return run_campaign(
        spec,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        force=args.force,
        quiet=args.quiet,
        outputs=not args.no_report,
        connect_timeout=args.timeout,
    )


def print_outcome(outcome) -> None:
    print(format_table(outcome.summaries))
    print("\n".join(["", *realtime_lines(outcome.summaries)]))
    print(f"\n{outcome.computed} trial(s) computed, {outcome.reused} reused; results in {outcome.out}/")
    for path in outcome.files:
        if path.suffix in (".json", ".md", ".html"):
            print(f"  {path}")


def campaign_main(kind: str, controllers_of):
    """The ``main`` of a campaign command (``run``, ``compare``): the campaign ``kind`` of the
    controllers ``controllers_of(args)`` names, its table printed."""

    def main(args) -> int:
        print_outcome(run_campaign_from_args(args, kind, controllers_of(args)))
        return 0

    return main


def register(sub) -> None:
    p = sub.add_parser("run", help="run N trials of one controller on a scenario")
    p.add_argument("scenario", help=f"one of {scenarios.names()}")
    p.add_argument("--controller", default="pd", help=f"one of {list(CONTROLLERS)}")
    add_campaign_options(p)
    p.set_defaults(func=campaign_main("run", lambda args: [args.controller]))
