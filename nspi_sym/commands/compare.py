"""``nspi compare SCENARIO --controllers pd,pi,ilqr --trials N --seed S --out DIR``.

Runs every controller on the same trial seeds and writes ``DIR/summary.json`` (one entry per
controller), the figures and ``report.md``/``report.html``. Options as for ``nspi run``.
"""

from __future__ import annotations

from nspi_sym import scenarios
from nspi_sym.campaigns.controllers import CONTROLLERS

from .run import add_campaign_options, campaign_main


def register(sub) -> None:
    p = sub.add_parser("compare", help="run several controllers on the same seeds and write a report")
    p.add_argument("scenario", help=f"one of {scenarios.names()}")
    p.add_argument("--controllers", default="pd,pi,ilqr", help=f"comma-separated, from {list(CONTROLLERS)}")
    add_campaign_options(p)
    p.set_defaults(func=campaign_main("compare", lambda args: args.controllers))
