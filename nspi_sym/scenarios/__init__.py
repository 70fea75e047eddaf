"""The scenario registry (installed as :mod:`nspi_sym.scenarios`).

Each module defines ``SCENARIO``, a :class:`nspi_sym.campaigns.scenario.Scenario`. ``get(name)`` finds one
by its CLI name ("single-agent", "two-agents", ...). Scenario modules may import the core,
the task library, the controllers and :mod:`nspi_sym.campaigns.scenario`; the campaign
engine finds them here, at run time, by name.
"""

from __future__ import annotations

import importlib

from nspi_sym.errors import ConfigError

_MODULES = {
    "single-agent": "single_agent",
    "two-agents": "two_agents",
    "platoon": "platoon",
    "planar-arm": "planar_arm",
    "panda-reach": "panda_reach",
    "quadruped-reach": "quadruped_reach",
    "humanoid-reach": "humanoid_reach",
}


def names() -> list[str]:
    """Names of the scenarios that are installed."""
    out = []
    for name, module in _MODULES.items():
        try:
            importlib.import_module(f"{__name__}.{module}")
        except ModuleNotFoundError:
            continue
        out.append(name)
    return out


def get(name: str):
    """The :class:`~nspi_sym.campaigns.scenario.Scenario` called ``name``."""
    module = _MODULES.get(name)
    if module is None:
        raise ConfigError(f"unknown scenario {name!r}; available: {names()}")
    try:
        return importlib.import_module(f"{__name__}.{module}").SCENARIO
    except ModuleNotFoundError:
        raise ConfigError(f"unknown scenario {name!r}; available: {names()}") from None
