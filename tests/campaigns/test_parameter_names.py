"""Prefixed scenario parameter names: the deprecated spellings still work, with a warning, and
stored campaigns keep their keys."""

from __future__ import annotations

import json

import pytest

from nspi_sym import cli, scenarios
from nspi_sym.campaigns.parameter_names import CONVERTED, RENAMED, canonical, legacy, with_old_names
from nspi_sym.campaigns.presets import load_preset_file
from nspi_sym.campaigns.spec import make_spec
from nspi_sym.errors import ConfigError
from support import ROOT


def test_every_new_name_is_a_parameter_of_the_scenarios_that_had_the_old_one():
    for name in scenarios.names():
        params = scenarios.get(name).parameters
        assert not set(params) & (set(RENAMED) | set(CONVERTED)), name
        for new in RENAMED.values():
            if new in params:
                assert new.split(".")[0] in ("pi", "ilqr", "mppi", "sampler", "smoothing", "cost"), new


def test_an_old_name_warns_naming_the_new_one_and_sets_it():
    scen = scenarios.get("single-agent")
    with pytest.warns(FutureWarning, match="'samples' is deprecated; it is now 'pi.samples'"):
        values = scen.values({"samples": 64})
    assert values["pi.samples"] == 64 and "samples" not in values
    with pytest.warns(FutureWarning, match="'ilqr_horizon' is deprecated; it is now 'ilqr.horizon'"):
        assert scen.build("ilqr", {"ilqr_horizon": 7}).hierarchy.level("goal").controller.horizon == 7


def test_both_spellings_of_one_parameter_are_refused():
    with pytest.raises(ConfigError, match="'samples' and 'pi.samples' name the same parameter; give only 'pi.samples'"):
        scenarios.get("single-agent").values({"samples": 64, "pi.samples": 32})


def test_mppi_lambda_becomes_alpha_over_the_noise_variance_and_keeps_the_temperature():
    scen = scenarios.get("two-agents")
    with pytest.warns(FutureWarning, match="'mppi_lambda' is deprecated; it is now 'mppi.alpha' = λ/ŝ²"):
        values = scen.values({"mppi_lambda": 0.3, "mppi.noise_variance": 0.25})
    assert values["mppi.alpha"] == 0.3 / 0.25 and values["mppi.noise_variance"] == 0.25
    with pytest.warns(FutureWarning):
        default_variance = scen.values({"mppi_lambda": 0.3})  # ŝ² from the defaults
    assert default_variance["mppi.alpha"] == 0.3 / scen.parameters["mppi.noise_variance"].default
    assert legacy(values)["mppi_lambda"] == pytest.approx(0.3, rel=1e-15)
    from nspi_sym.campaigns.sampling_options import mppi_options

    setup = scen.build("pd", {"mppi.alpha": 0.4, "mppi.noise_variance": 0.25})
    assert mppi_options(setup)["lam"] == 0.1  # λ = α ŝ²


def test_a_deprecated_name_under_a_preset_overrides_the_presets_new_one():
    with pytest.warns(FutureWarning):
        spec = make_spec("run", "two-agents", ["pi"], 1, 0, {"samples": 64}, preset="recommended")
    assert spec.values["pi.samples"] == 64 and spec.assignments == {"pi.samples": 64}


def test_a_preset_file_with_old_names_loads_under_the_new_ones(tmp_path):
    path = tmp_path / "old.json"
    path.write_text(json.dumps({"scenario": "single-agent", "values": {"samples": 64, "alpha": 2.0}}))
    with pytest.warns(FutureWarning, match="preset file"):
        preset = load_preset_file(path, "single-agent")
    assert preset.values == {"pi.samples": 64, "cost.alpha": 2.0}


def test_an_old_set_name_runs_from_the_command_line(capsys):
    with pytest.warns(FutureWarning, match="'horizon' is deprecated; it is now 'pi.horizon'"):
        code = cli.main(["show", "single-agent", "--set", "horizon=7"])
    out = capsys.readouterr().out
    assert code == 0 and "pi.horizon" in out


@pytest.mark.parametrize(
    "stored",
    [
        "results/sweep-two-agents-delay/plant.delay=2/campaign.json",  # MPPI's λ and PI values renamed
        "results/panda-reach-mujoco-menagerie/campaign.json",
    ],
)
def test_a_campaign_stored_under_the_old_names_keeps_its_key(stored):
    record = json.loads((ROOT / stored).read_text())
    assert "samples" in record["values"]  # written before the prefixes
    spec = make_spec(
        record["kind"],
        record["scenario"],
        record["controllers"],
        record["trials"],
        record["seed"],
        canonical(record["assignments"], warn=False),
        preset=record["preset"]["name"],
    )
    assert spec.key == record["key"]
    stored_values = canonical(record["values"], warn=False)
    assert {k: v for k, v in stored_values.items() if k != "sampler.threads"} == {
        k: v for k, v in spec.values.items() if k != "sampler.threads"
    }


def test_summaries_carry_the_old_names_too_for_one_release():
    values = scenarios.get("two-agents").values({"mppi.alpha": 0.4, "mppi.noise_variance": 0.25})
    both = with_old_names(values)
    assert both["pi.samples"] == both["samples"] == values["pi.samples"]
    assert both["mppi_lambda"] == 0.1 and both["mppi.alpha"] == 0.4
    assert canonical({k: v for k, v in both.items() if k in values}, warn=False) == values
