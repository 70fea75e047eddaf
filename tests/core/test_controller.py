"""nspi_sym.Controller: stepped from a user's loop, it is simulate(); its state between steps; bad input."""

from __future__ import annotations

import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.errors import ConfigError, ModelError


@pytest.fixture(scope="module")
def pi_setup():
    """Single agent with a stochastic PI goal level (importance sampling, fixed horizon)."""
    return scenarios.get("single-agent").build(
        "pi", {"pi.samples": 64, "pi.horizon": 20, "pi.importance_sampling": True, "T": 0.6}
    )


@pytest.fixture(scope="module")
def shrinking_setup():
    return scenarios.get("single-agent").build("pi", {"pi.samples": 32, "pi.horizon": 0, "T": 0.3})


def user_loop(setup, seed, plant=None, steps=None):
    """The README's loop: a plant and a controller, stepped by hand."""
    h = setup.hierarchy
    plant = plant or ns.DesignPlant(h.system)
    n = steps or int(round(setup.T / setup.dt))
    xs, us = [plant.reset(setup.x0)], []
    with ns.Controller(h, dt=setup.dt, params=setup.params, seed=seed) as ctrl:
        ctrl.reset(xs[0], t0=0.0, T=setup.T)
        for i in range(n):
            us.append(ctrl.step(i * setup.dt, xs[-1]))
            xs.append(plant.step(us[-1], setup.dt))
    return np.array(xs), np.array(us), ctrl


def test_a_user_loop_with_the_design_plant_is_simulate(pi_setup):
    s = pi_setup
    x, u, _ = user_loop(s, seed=5)
    r = ns.simulate(s.hierarchy, s.x0, s.T, s.dt, params=s.params, seed=5)
    np.testing.assert_allclose(x, r.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(u, r.u, rtol=0, atol=1e-12)


def test_the_seed_fixes_a_stochastic_controller(pi_setup):
    a, _, _ = user_loop(pi_setup, seed=1, steps=10)
    b, _, _ = user_loop(pi_setup, seed=1, steps=10)
    c, _, _ = user_loop(pi_setup, seed=2, steps=10)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 1e-6


def test_reset_starts_over(pi_setup):
    s = pi_setup
    ctrl = ns.Controller(s.hierarchy, dt=s.dt, params=s.params, seed=3)
    first = []
    for _ in range(2):
        ctrl.reset(s.x0, T=s.T)
        first.append(np.array([ctrl.step(i * s.dt, s.x0) for i in range(3)]))
    ctrl.close()
    np.testing.assert_array_equal(first[0], first[1])


def test_stats_per_step_and_per_level(pi_setup):
    s = pi_setup
    _, _, ctrl = user_loop(s, seed=0, steps=7)
    assert len(ctrl.stats["step_ms"]) == 7
    level = ctrl.level_stats()
    ess = level[f"{s.goal_level}.ess"]
    assert ess.shape == (7,) and np.all((ess >= 1) & (ess <= 64))


def test_the_controller_acts_on_the_measurement_it_is_given(pi_setup):
    """The same measurement twice gives the PD rates of a standing robot, not a prediction."""
    s = scenarios.get("single-agent").build("pd", {"derivative": "finite_difference"})
    ctrl = ns.Controller(s.hierarchy, dt=s.dt, params=s.params)
    ctrl.reset(s.x0, T=s.T)
    x1 = ns.DesignPlant(s.hierarchy.system).reset(s.x0)
    ctrl.step(0.0, s.x0)
    assert not np.array_equal(ctrl.predicted, x1)  # it predicts a move...
    u_same = ctrl.step(s.dt, s.x0)  # ...but is told the state did not change
    ctrl2 = ns.Controller(s.hierarchy, dt=s.dt, params=s.params)
    ctrl2.reset(s.x0, T=s.T)
    ctrl2.step(0.0, s.x0)
    u_moved = ctrl2.step(s.dt, ctrl2.predicted)
    assert np.abs(u_same - u_moved).max() > 1e-9


def test_a_fixed_horizon_needs_no_final_time(pi_setup):
    s = pi_setup
    ctrl = ns.Controller(s.hierarchy, dt=s.dt, params=s.params)
    ctrl.reset(s.x0)  # horizon 20: no T needed
    assert np.all(np.isfinite(ctrl.step(0.0, s.x0)))
    ctrl.close()


def test_a_shrinking_horizon_needs_the_final_time(shrinking_setup):
    s = shrinking_setup
    ctrl = ns.Controller(s.hierarchy, dt=s.dt, params=s.params)
    with pytest.raises(ConfigError, match=r"shrinking horizon .*reset\(x0, t0, T=\.\.\.\)"):
        ctrl.reset(s.x0)
    ctrl.reset(s.x0, T=s.T)
    ctrl.step(0.0, s.x0)
    ctrl.close()


def test_input_limits_clip_the_input():
    s = scenarios.get("single-agent").build("pd")
    free = ns.Controller(s.hierarchy, dt=s.dt)
    free.reset(s.x0)
    u = free.step(0.0, s.x0)
    assert np.abs(u).max() > 0.05
    ctrl = ns.Controller(s.hierarchy, dt=s.dt, input_limits=(-0.05, 0.05))
    ctrl.reset(s.x0)
    np.testing.assert_array_equal(ctrl.step(0.0, s.x0), np.clip(u, -0.05, 0.05))


@pytest.mark.parametrize(
    "call, error, match",
    [
        (lambda c, s: c.step(0.0, s.x0), ConfigError, r"before reset\(x0\)"),
        (lambda c, s: (c.reset(s.x0), c.step(0.0, s.x0[:2])), ModelError, r"has 2 entries; system .* has 4 states"),
        (
            lambda c, s: (c.reset(s.x0), c.step(0.0, [0.0, np.nan, 1.0, 0.0])),
            ModelError,
            r"measured state is not finite in \['py'\]",
        ),
        (lambda c, s: (c.reset(s.x0), c.step(-1.0, s.x0)), ConfigError, r"before t0"),
        (lambda c, s: c.reset(s.x0, t0=1.0, T=0.5), ConfigError, r"T=0.5 must be a finite time after t0=1.0"),
    ],
)
def test_bad_use_is_named(call, error, match):
    s = scenarios.get("single-agent").build("pd")
    ctrl = ns.Controller(s.hierarchy, dt=s.dt)
    with pytest.raises(error, match=match):
        call(ctrl, s)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"dt": 0.0}, r"dt=0.0 must be a finite number > 0"),
        ({"dt": "fast"}, r"dt='fast' must be a number"),
        ({"dt": 0.01, "seed": -1}, r"seed=-1 must be None or an integer >= 0"),
        ({"dt": 0.01, "method": "rk45"}, r"method='rk45'"),
        ({"dt": 0.01, "input_limits": (1.0, -1.0)}, r"u_min .* exceeds u_max"),
        ({"dt": 0.01, "params": {"nope": 1.0}}, r"nope"),
    ],
)
def test_bad_arguments_are_named(kwargs, match):
    s = scenarios.get("single-agent").build("pd")
    with pytest.raises(ConfigError, match=match):
        ns.Controller(s.hierarchy, **kwargs)


def test_a_controller_needs_a_hierarchy():
    with pytest.raises(ConfigError, match="Controller needs a Hierarchy, got list"):
        ns.Controller([], dt=0.01)
