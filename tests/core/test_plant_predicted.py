"""Delay compensation: the design model's prediction over the k inputs already sent (Predicted)."""

from __future__ import annotations

import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.errors import ConfigError, ModelError
from nspi_sym.plant import Disturbed, Predicted


def rolled(system, x0, inputs, dt):
    """x0 stepped through ``inputs`` by the design plant (Euler)."""
    plant = ns.DesignPlant(system)
    x = plant.reset(x0)
    for u in inputs:
        x = plant.step(u, dt)
    return x


def test_the_prediction_rolls_the_measurement_through_the_inputs_sent(unicycle):
    rng = np.random.default_rng(3)
    inputs = rng.normal(size=(8, 2))
    x0 = np.array([0.1, -0.2, 0.8, 0.3])
    k, dt = 3, 0.05
    plant = Predicted(Disturbed(ns.DesignPlant(unicycle), delay=k), k, dt)
    first = plant.reset(x0)
    np.testing.assert_array_equal(first, rolled(unicycle, x0, np.zeros((k, 2)), dt))  # k zeros at start-up
    applied = np.vstack([np.zeros((k, 2)), inputs])
    for i, u in enumerate(inputs):
        x_hat = plant.step(u, dt)
        # the true state after i + 1 periods, then the k inputs queued behind it
        np.testing.assert_array_equal(plant.state, rolled(unicycle, x0, applied[: i + 1], dt))
        np.testing.assert_array_equal(x_hat, rolled(unicycle, plant.state, applied[i + 1 : i + 1 + k], dt))
    identity = plant.identity()
    assert identity["delay_steps"] == k and identity["predicted_steps"] == k
    assert identity["predictor"] == {"kind": "design", "method": "euler", "substeps": 1}


@pytest.fixture(scope="module")
def unicycle():
    return ns.models.unicycle()


@pytest.mark.parametrize("k", [1, 3])
@pytest.mark.parametrize("kind, values", [("pd", {}), ("pi", {"pi.samples": 64, "pi.horizon": 10})])
def test_a_compensated_delay_is_the_undelayed_loop_on_the_design_model(k, kind, values):
    """With a delay of k periods and the prediction on, the closed loop from x0 is, after the k
    start-up periods of zero input, the undelayed closed loop from x_k to the last bit: the
    controller sees the same states, draws the same samples and sends the same inputs."""
    s = scenarios.get("two-agents").build(kind, {"T": 2.0, **values})
    h, system, dt = s.hierarchy, s.hierarchy.system, s.dt
    n = int(round(s.T / dt))
    plant = Predicted(Disturbed(ns.DesignPlant(system), delay=k), k, dt)
    delayed = ns.simulate(h, s.x0, s.T, dt, params=s.params, seed=5, plant=plant)
    x_k = rolled(system, s.x0, np.zeros((k, system.nu)), dt)
    undelayed = ns.simulate(h, x_k, (n - k) * dt, dt, params=s.params, seed=5, plant=ns.DesignPlant(system))
    np.testing.assert_array_equal(delayed.x[k:], undelayed.x)
    np.testing.assert_array_equal(delayed.u[: n - k], undelayed.u)
    # without the prediction the same delay changes the loop
    blind = ns.simulate(h, s.x0, s.T, dt, params=s.params, seed=5, plant=Disturbed(ns.DesignPlant(system), delay=k))
    assert np.abs(blind.x[k:] - undelayed.x).max() > 1e-3


def test_delay_zero_passes_the_measurement_through(unicycle):
    plant = Predicted(ns.DesignPlant(unicycle), 0, 0.1)
    x0 = np.array([0.0, 0.0, 1.0, 0.0])
    np.testing.assert_array_equal(plant.reset(x0), x0)
    np.testing.assert_array_equal(plant.step([0.3, 0.1], 0.1), plant.state)


def test_a_diverging_prediction_is_a_divergence_not_a_bad_measurement(unicycle):
    plant = Predicted(Disturbed(ns.DesignPlant(unicycle), delay=1), 1, 0.1)
    plant.reset(np.zeros(4))
    with pytest.raises(FloatingPointError, match=r"predicted over the delay of 1 period\(s\) became non-finite"):
        plant.step([np.inf, 0.0], 0.1)  # not applied yet (the plant is finite); the prediction steps through it
    assert np.isfinite(plant.state).all()


def test_bad_predictor_use_is_named(unicycle):
    with pytest.raises(ConfigError, match=r"delay=-1 must be an integer >= 0 \(whole control periods"):
        Predicted(ns.DesignPlant(unicycle), -1, 0.1)
    with pytest.raises(ConfigError, match=r"dt=0"):
        Predicted(ns.DesignPlant(unicycle), 1, 0.0)
    two = scenarios.get("two-agents").build("pd").hierarchy.system
    with pytest.raises(ConfigError, match=r"the model's system .* does not match the plant's 'unicycle'"):
        Predicted(ns.DesignPlant(unicycle), 1, 0.1, model=ns.DesignPlant(two))
    plant = Predicted(ns.DesignPlant(unicycle), 1, 0.1)
    plant.reset(np.zeros(4))
    with pytest.raises(ConfigError, match=r"control period dt=0.1 it predicts over, not 0.2"):
        plant.step([0.0, 0.0], 0.2)
    with pytest.raises(ModelError, match=r"u has 3 entries"):
        plant.step([0.0, 0.0, 0.0], 0.1)


def test_the_plant_wrappers_are_in_the_package_namespace():
    assert ns.Predicted is Predicted and ns.Disturbed is Disturbed
