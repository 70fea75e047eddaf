"""The one registry of the controllers a trial runs (nspi_sym.campaigns.controllers)."""

from __future__ import annotations

import numpy as np

from nspi_sym.campaigns import trial
from nspi_sym.campaigns.controllers import CONTROLLERS, exported, run_hierarchy
from nspi_sym.campaigns.scenario import LEVEL_KINDS
from nspi_sym.commands import demo
from nspi_sym.controllers.path_integral import PathIntegral

TINY = {"T": 0.1, "pi.samples": 16, "pi.horizon": 5, "mppi.samples": 16, "mppi.horizon": 5, "ilqr.horizon": 5}


def test_one_entry_per_name_each_building_a_level_kind():
    assert list(CONTROLLERS) == ["pd", "pi", "ilqr", "ilqr-whole", "mppi"]  # the names stored results use
    assert all(name == c.name and c.builds in LEVEL_KINDS and c.doc for name, c in CONTROLLERS.items())
    assert {n: c.builds for n, c in CONTROLLERS.items()} == {
        "pd": "pd",
        "pi": "pi",
        "ilqr": "ilqr",
        "ilqr-whole": "ilqr",
        "mppi": "pd",
    }
    assert exported() == ("pd", "pi", "ilqr") == LEVEL_KINDS
    assert all(CONTROLLERS[n].run is run_hierarchy for n in exported())
    assert trial.CONTROLLERS is CONTROLLERS and demo.CONTROLLERS == tuple(CONTROLLERS)


def test_each_controller_runs_through_its_entry():
    for name in CONTROLLERS:
        setup = trial.build_setup("single-agent", name, TINY)
        result = trial.simulate_setup(setup, name, 3)
        assert result.x.shape == (11, 4) and np.all(np.isfinite(result.x)), name
        assert list(result.level_names) == ["obstacle", "goal"], name
        sampled = trial.sampler_hierarchy(setup, name)
        pi_levels = [e for e in sampled.external_levels if isinstance(e.controller, PathIntegral)]
        assert len(pi_levels) == (1 if name in ("pi", "mppi") else 0), name
        if name == "mppi":
            assert len(sampled.levels) == 1 and sampled is not setup.hierarchy
