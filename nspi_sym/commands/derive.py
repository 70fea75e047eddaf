"""``nspi derive SCENARIO``: print the derived terms (h, J, J̇, δ, Λ) of every task of a scenario."""

from __future__ import annotations

from nspi_sym import scenarios

from ._common import add_set_option, overrides


def register(sub) -> None:
    p = sub.add_parser("derive", help="print the derived task terms of a scenario's hierarchy")
    p.add_argument("scenario", help=f"one of {scenarios.names()}")
    add_set_option(p)
    p.set_defaults(func=main)


def main(args) -> int:
    setup = scenarios.get(args.scenario).build("pd", overrides(args))
    h = setup.hierarchy
    print(h.describe())
    print(
        f"state x = {h.system.state_names}, input u = {h.system.input_names}, configuration q = "
        f"{[str(h.system.q[i]) for i in range(h.system.nq)]}"
    )
    for e in h.levels:
        print(f"\n=== level {e.index + 1}: {e.task.name} ===")
        print(e.terms.describe())
    return 0
