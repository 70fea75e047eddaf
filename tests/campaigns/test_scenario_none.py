"""A scenario's "none" values: 0 (stored) or None (its other spelling) for horizon, threads and ess_target."""

from __future__ import annotations

from nspi_sym import scenarios
from nspi_sym.campaigns.report import reproduce_command
from nspi_sym.campaigns.spec import make_spec


def test_none_is_read_as_the_stored_zero():
    scen = scenarios.get("single-agent")
    given = {"pi.horizon": None, "sampler.threads": None, "pi.ess_target": None, "mppi.ess_target": None}
    values = scen.values(given)
    assert values["pi.horizon"] == 0 and isinstance(values["pi.horizon"], int)
    assert values["sampler.threads"] == 0 and values["pi.ess_target"] == 0.0 and values["mppi.ess_target"] == 0.0
    setup = scen.build("pi", given)
    ctrl = setup.hierarchy.level("goal").controller
    assert ctrl.horizon is None and ctrl.threads is None and ctrl.ess_target is None


def test_a_campaign_given_none_is_the_campaign_given_zero():
    a = make_spec("run", "single-agent", ["pi"], 1, 0, {"pi.horizon": None})
    b = make_spec("run", "single-agent", ["pi"], 1, 0, {"pi.horizon": 0})
    assert a.key == b.key
    assert "--set pi.horizon=None" in reproduce_command(a)
