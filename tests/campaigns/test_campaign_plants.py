"""The plant of a campaign's trials: disturbances by --set plant.*, seeded, recorded; MuJoCo on panda-reach."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nspi_sym.campaigns.controllers import CONTROLLERS
from nspi_sym.campaigns.engine import run_campaign
from nspi_sym.campaigns.plants import disturbances, trial_plant
from nspi_sym.campaigns.spec import make_spec
from nspi_sym.campaigns.summary import deterministic_view, trial_metrics
from nspi_sym.campaigns.trial import build_setup, simulate_setup, trial_arrays
from nspi_sym.errors import ConfigError
from nspi_sym.plant import DesignPlant, Disturbed, Predicted

TINY = {"T": 1.0, "pi.samples": 32, "pi.horizon": 5}
NOISY = {**TINY, "plant.noise.position": 0.05, "plant.delay": 1}


def summary(path) -> dict:
    return json.loads((Path(path) / "summary.json").read_text())


def test_no_disturbance_is_the_design_model_of_simulate():
    setup = build_setup("single-agent", "pi", TINY)
    assert disturbances(setup) == {} and trial_plant(setup, 0) is None


def test_disturbances_come_from_the_plant_values():
    setup = build_setup("two-agents", "pd", {"plant.noise.position": 0.1, "plant.delay": 2, "plant.saturation": 0.5})
    plant = trial_plant(setup, 3)
    assert isinstance(plant, Disturbed) and plant.delay == 2
    assert plant.std.tolist() == [0.1, 0.1, 0, 0, 0.1, 0.1, 0, 0]
    assert plant.saturation[1].tolist() == [0.5] * 4


@pytest.mark.slow
def test_the_noise_is_seeded_by_the_trial_and_independent_of_the_workers(tmp_path):
    """A stochastic controller on a noisy, delayed plant: one process and two workers agree."""
    spec = make_spec("run", "single-agent", ["pi"], 4, 0, NOISY)
    one = run_campaign(spec, tmp_path / "one", workers=1, quiet=True, outputs=False)
    two = run_campaign(spec, tmp_path / "two", workers=2, quiet=True, outputs=False)
    assert deterministic_view(summary(one.out)) == deterministic_view(summary(two.out))
    clean = run_campaign(
        make_spec("run", "single-agent", ["pi"], 4, 0, TINY), tmp_path / "clean", workers=1, quiet=True, outputs=False
    )
    errors = lambda s: s["final_errors"]  # noqa: E731 (a run's summary is its controller's)
    assert errors(summary(one.out)) != errors(summary(clean.out))
    record = json.loads((tmp_path / "one" / "campaign.json").read_text())
    plant = record["identity"]["plant"]["pi"]
    assert plant["kind"] == "design" and plant["delay_steps"] == 1 and plant["noise_std"][:2] == [0.05, 0.05]


def test_two_seeds_draw_two_noise_sequences():
    setup = build_setup("single-agent", "pd", {"T": 1.0, "plant.noise.position": 0.05})
    a, b, c = (simulate_setup(setup, "pd", s).x for s in (1, 1, 2))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-6


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"plant": "mujoco"}, r"parameter 'plant' = 'mujoco' must be one of \['design'\]"),
        ({"plant.delay": -1}, r"'plant.delay' = -1 must be >= 0"),
        ({"plant.noise.altitude": 0.1}, r"no parameter\(s\) \['plant.noise.altitude'\]"),
    ],
)
def test_bad_plant_values_fail_before_any_trial(overrides, match):
    with pytest.raises(ConfigError, match=match):
        build_setup("single-agent", "pd", overrides)


def test_delay_compensation_puts_the_predictor_in_every_controllers_loop():
    """controller.delay_compensation: the trial's plant is the delayed one behind the design
    model's prediction; for MPPI (a controller of the whole plant) on the design model the loop is
    then the undelayed one from x_k, after k = 2 start-up periods of zero input, to the last bit."""
    values = {"T": 1.0, "mppi.samples": 32, "mppi.horizon": 5, "plant.delay": 2}
    setup = build_setup("two-agents", "pd", {**values, "controller.delay_compensation": True})
    plant = trial_plant(setup, 0)
    assert isinstance(plant, Predicted) and plant.delay == 2 and isinstance(plant.plant, Disturbed)
    compensated = simulate_setup(setup, "mppi", 7)
    start = DesignPlant(setup.hierarchy.system)
    start.reset(setup.x0)
    x_k = [start.step(np.zeros(setup.hierarchy.system.nu), setup.dt) for _ in range(2)][-1]
    undelayed = build_setup("two-agents", "pd", {**values, "plant.delay": 0, "T": 0.8})
    undelayed.x0 = x_k
    reference = CONTROLLERS["mppi"].run(undelayed, 7, DesignPlant(undelayed.hierarchy.system))
    np.testing.assert_array_equal(compensated.x[2:], reference.x)
    blind = simulate_setup(build_setup("two-agents", "pd", values), "mppi", 7)
    assert np.abs(blind.x[2:] - reference.x).max() > 1e-3
    # off by default, and no predictor without a delay; at its default it leaves the campaign key alone
    assert not isinstance(trial_plant(build_setup("two-agents", "pd", values), 0), Predicted)
    assert trial_plant(build_setup("two-agents", "pd", {"controller.delay_compensation": True}), 0) is None
    plain, off = (
        make_spec("run", "two-agents", ["pd"], 1, 0, v) for v in ({}, {"controller.delay_compensation": False})
    )
    on = make_spec("run", "two-agents", ["pd"], 1, 0, {"controller.delay_compensation": True})
    assert plain.key == off.key != on.key and "controller.delay_compensation" not in plain.values


def test_whole_problem_ilqr_runs_on_a_disturbed_plant():
    clean = simulate_setup(build_setup("single-agent", "ilqr", {"T": 0.2}), "ilqr-whole", 0)
    delayed = simulate_setup(build_setup("single-agent", "ilqr", {"T": 0.2, "plant.delay": 2}), "ilqr-whole", 0)
    assert delayed.x[2, 2] == delayed.x[0, 2] != clean.x[2, 2]  # no input reaches the speed for 2 steps...
    assert np.abs(delayed.x[-1] - clean.x[-1]).max() > 1e-6  # ...then the late inputs move it


@pytest.mark.slow
def test_panda_reach_in_mujoco_counts_the_wall_contacts():
    pytest.importorskip("mujoco")
    setup = build_setup("panda-reach", "pd", {"T": 0.4, "plant": "mujoco"})
    setup.values = {**setup.values, "wall_centre": [0.40, 0.0, 0.487]}  # nearer than the controller thinks
    result = simulate_setup(setup, "pd", 0)
    assert result.stats["plant.substeps"].tolist() == [10] * 20
    assert result.stats["plant.contacts"].sum() > 0  # the wall moved onto the hand's path
    metrics = trial_metrics(trial_arrays(setup, result))
    assert metrics["contact_steps"] > 0 and metrics["collided"]  # a touch is a collision
    assert metrics["min_clearance"] > 0  # though the controller's model of the wall says otherwise
    free = simulate_setup(build_setup("panda-reach", "pd", {"T": 0.4, "plant": "mujoco"}), "pd", 0)
    assert free.stats["plant.contacts"].sum() == 0
    assert trial_metrics(trial_arrays(setup, free))["contact_steps"] == 0
