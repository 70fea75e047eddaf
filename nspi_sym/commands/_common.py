"""Argument helpers shared by the subcommands."""

from __future__ import annotations

from nspi_sym.campaigns.scenario import parse_assignment


def add_set_option(parser) -> None:
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a scenario parameter (a literal: number, list, True/False, word); repeatable",
    )


def overrides(args) -> dict:
    """The ``--set`` assignments of ``args`` as a dict (later ones win)."""
    return dict(parse_assignment(text) for text in args.overrides)
