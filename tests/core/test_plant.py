"""Plants: the design model held over a step, the disturbed loop (noise, delay, saturation), bad input."""

from __future__ import annotations

import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.errors import ConfigError, ModelError
from nspi_sym.plant import Disturbed, noise_vector


@pytest.fixture(scope="module")
def unicycle():
    return ns.models.unicycle()


def test_design_plant_euler_is_x_plus_dt_xdot(unicycle):
    plant = ns.DesignPlant(unicycle)
    x0 = np.array([1.0, 2.0, 0.5, 0.3])
    u = np.array([0.2, -0.1])
    plant.reset(x0)
    x1 = plant.step(u, 0.1)
    xdot = np.asarray(unicycle.dynamics_function()(x0, u, [])).ravel()
    np.testing.assert_allclose(x1, x0 + 0.1 * xdot, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(plant.state, x1)


def test_design_plant_rk4_holds_the_input(unicycle):
    """RK4 with u held: on ṡ = a, θ̇ = ω the speed and heading are exact, the position 4th order."""
    x0 = np.array([0.0, 0.0, 1.0, 0.0])
    u = np.array([0.5, 0.4])
    exact_s, exact_th = 1.0 + 0.5 * 1.0, 0.4 * 1.0
    errs = []
    for n in (10, 20):
        plant = ns.DesignPlant(unicycle, "rk4")
        plant.reset(x0)
        for _ in range(n):
            x = plant.step(u, 1.0 / n)
        assert x[2] == pytest.approx(exact_s, abs=1e-14) and x[3] == pytest.approx(exact_th, abs=1e-14)
        fine = ns.DesignPlant(unicycle, "rk4")
        fine.reset(x0)
        for _ in range(400):
            ref = fine.step(u, 1.0 / 400)
        errs.append(np.abs(x[:2] - ref[:2]).max())
    assert 12 < errs[0] / errs[1] < 20


def test_noise_per_group_is_the_standard_deviation_asked_for():
    s = scenarios.get("two-agents").build("pd")
    system = s.hierarchy.system
    std = noise_vector(system, {"position": 0.1, "agent2.heading": 0.02})
    assert std.tolist() == [0.1, 0.1, 0, 0, 0.1, 0.1, 0, 0.02]
    plant = Disturbed(ns.DesignPlant(system), noise={"position": 0.1, "agent2.heading": 0.02}, seed=4)
    y0 = plant.reset(s.x0)
    draws = np.array([plant.step(np.zeros(system.nu), s.dt) - plant.state for _ in range(4000)])
    np.testing.assert_allclose(draws.std(axis=0), std, atol=0.005)
    assert np.all(draws[:, std == 0] == 0) and not np.array_equal(y0, s.x0)


def test_noise_is_seeded():
    system = ns.models.unicycle()
    runs = []
    for seed in (1, 1, 2):
        plant = Disturbed(ns.DesignPlant(system), noise=0.1, seed=seed)
        runs.append([plant.reset(np.zeros(4))] + [plant.step([0.1, 0.0], 0.1) for _ in range(5)])
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


def test_a_delay_of_k_periods_applies_each_input_k_steps_later(unicycle):
    rng = np.random.default_rng(0)
    inputs = rng.normal(size=(12, 2))
    x0 = np.array([0.0, 0.0, 1.0, 0.2])
    delayed = Disturbed(ns.DesignPlant(unicycle), delay=3)
    delayed.reset(x0)
    xs = [delayed.step(u, 0.05) for u in inputs]
    reference = ns.DesignPlant(unicycle)
    reference.reset(x0)
    shifted = np.vstack([np.zeros((3, 2)), inputs[:-3]])
    np.testing.assert_array_equal(xs, [reference.step(u, 0.05) for u in shifted])


def test_saturation_clips_at_the_actuator(unicycle):
    sat = Disturbed(ns.DesignPlant(unicycle), saturation=([-0.1, -0.2], [0.1, 0.2]))
    ref = ns.DesignPlant(unicycle)
    x0 = np.zeros(4)
    sat.reset(x0), ref.reset(x0)
    np.testing.assert_array_equal(sat.step([5.0, -5.0], 0.1), ref.step([0.1, -0.2], 0.1))
    assert sat.identity()["saturation"] == [[-0.1, -0.2], [0.1, 0.2]]


def test_simulate_takes_a_plant_and_records_its_true_state():
    s = scenarios.get("single-agent").build("pd", {"T": 1.0})
    h = s.hierarchy
    clean = ns.simulate(h, s.x0, s.T, s.dt, params=s.params)
    plant = Disturbed(ns.DesignPlant(h.system), noise={"position": 0.05}, seed=0)
    noisy = ns.simulate(h, s.x0, s.T, s.dt, params=s.params, plant=plant)
    assert 1e-4 < np.abs(noisy.x - clean.x).max() < 1.0
    np.testing.assert_array_equal(noisy.x[0], s.x0)  # the true start, not its measurement
    again = ns.simulate(
        h, s.x0, s.T, s.dt, params=s.params, plant=Disturbed(ns.DesignPlant(h.system), noise={"position": 0.05}, seed=0)
    )
    np.testing.assert_array_equal(noisy.x, again.x)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"noise": -0.1}, r"noise=-0.1 must be a finite number >= 0"),
        ({"noise": {"altitude": 0.1}}, r"'altitude' is neither a state group .* nor a state"),
        ({"noise": [0.1, 0.2]}, r"noise has 2 entries; give one number or 4"),
        ({"delay": -1}, r"delay=-1 must be an integer >= 0 \(whole control periods\)"),
        ({"delay": 1.5}, r"delay=1.5"),
        ({"saturation": (1.0, -1.0)}, r"u_min \[1.0, 1.0\] exceeds u_max"),
        ({"saturation": 3.0}, r"saturation=3.0 must be a pair"),
    ],
)
def test_bad_disturbances_are_named(unicycle, kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Disturbed(ns.DesignPlant(unicycle), **kwargs)


def test_bad_plant_use_is_named(unicycle):
    plant = ns.DesignPlant(unicycle)
    with pytest.raises(ConfigError, match=r"before reset\(x0\)"):
        plant.step([0.0, 0.0], 0.1)
    plant.reset(np.zeros(4))
    with pytest.raises(ModelError, match=r"u has 3 entries; system 'unicycle' takes 2 inputs"):
        plant.step([0.0, 0.0, 0.0], 0.1)
    with pytest.raises(ConfigError, match=r"method='midpoint'"):
        ns.DesignPlant(unicycle, "midpoint")
    s = scenarios.get("two-agents").build("pd")
    with pytest.raises(ConfigError, match=r"plant of system 'unicycle' \(4 states, 2 inputs\) does not match"):
        ns.simulate(s.hierarchy, s.x0, 0.1, s.dt, plant=plant)


def test_a_floating_base_is_integrated_on_its_manifold():
    """The design plant and simulate's closed loop step x ⊕ Δt ẋ through ``system.retract``: the
    base quaternion of a spinning Solo12 stays unit (1e-14) where x + Δt ẋ would drift off it."""
    from nspi_sym import tasks
    from nspi_sym.robots import Robot
    from support.robots import needs_erd, robot_path  # noqa: F401 (skips without example-robot-data)

    robot = Robot.from_urdf(robot_path("solo_description/robots/solo12.urdf"), floating_base=True)
    system = robot.system("acceleration")
    x0 = np.concatenate([robot.neutral(), np.full(robot.nv, 3.0)])
    plant = ns.DesignPlant(system)
    x = plant.reset(x0)
    for _ in range(300):
        x = plant.step(np.zeros(system.nu), 0.01)
    assert abs(np.linalg.norm(x[3:7]) - 1) <= 1e-14
    expected = np.asarray(
        system.retract(x0, 0.01 * np.asarray(system.dynamics_function()(x0, np.zeros(system.nu), [])))
    )
    plant.reset(x0)
    np.testing.assert_allclose(plant.step(np.zeros(system.nu), 0.01), expected.ravel(), rtol=0, atol=1e-15)
    h = ns.Hierarchy(system, [(tasks.base_orientation(system), ns.PD(4.0, 4.0))])
    r = ns.simulate(h, x0, 1.0, 0.01)
    assert np.abs(np.linalg.norm(r.x[:, 3:7], axis=1) - 1).max() <= 1e-14


def test_a_system_with_parameters_steps_with_them_fixed():
    import casadi as ca

    x, u = ca.SX.sym("x"), ca.SX.sym("u")
    a = ns.parameter("a", 2.0)
    system = ns.ControlAffineSystem(x=x, u=u, f=-a.symbol * x, G=ca.SX(1.0), params=[a], name="decay")
    x0, dt = np.array([1.0]), 0.1
    default = ns.DesignPlant(system)
    default.reset(x0)
    np.testing.assert_array_equal(default.step([0.5], dt), x0 + dt * (-2.0 * x0 + 0.5))
    other = ns.DesignPlant(system, params={"a": 3.0})
    other.reset(x0)
    np.testing.assert_array_equal(other.step([0.5], dt), x0 + dt * (-3.0 * x0 + 0.5))
    assert other.identity()["params"] == {"a": 3.0} and "params" not in default.identity()
    with pytest.raises(ConfigError, match=r"unknown parameter\(s\) \['b'\]"):
        ns.DesignPlant(system, params={"b": 1.0})
    with pytest.raises(ConfigError, match="system 'unicycle' has no parameters"):
        ns.DesignPlant(ns.models.unicycle(), params={"a": 1.0})
