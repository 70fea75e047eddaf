"""``nspi show SCENARIO [--json]``: the scenario's parameters and their values."""

from __future__ import annotations

import json

from nspi_sym import scenarios


def register(sub) -> None:
    p = sub.add_parser("show", help="list a scenario's parameters")
    p.add_argument("scenario", help=f"one of {scenarios.names()}")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=main)


def main(args) -> int:
    info = scenarios.get(args.scenario).describe()
    if args.json:
        print(json.dumps(info, indent=2, ensure_ascii=False))
        return 0
    print(f"{info['name']}: {info['description']}")
    width = max(len(k) for k in info["parameters"])
    for name, par in info["parameters"].items():
        unit = f" [{par['unit']}]" if par["unit"] else ""
        print(f"  {name:<{width}}  {par['value']!r}{unit}  {par['doc']}")
    return 0
