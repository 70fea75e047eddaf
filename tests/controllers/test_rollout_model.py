"""PathIntegral(rollout=RolloutModel(...)): rollouts on another hierarchy through a state and an
input map; with the identity maps on the level's own hierarchy it is the plain PI step, bit for bit."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.controllers.path_integral import RolloutModel
from nspi_sym.errors import ConfigError
from support.path_integral import ACTIVE, bound_policy, path_integral, single_agent


def _maps(system, scale=1.0):
    x = ca.SX.sym("x", system.nx)
    u = ca.SX.sym("u", system.nu)
    return ca.Function("s", [x], [x]), ca.Function("m", [x, u], [scale * u])


@pytest.mark.parametrize("importance_sampling", [False, True])
@pytest.mark.parametrize("maps", [False, True])
def test_identity_rollout_model_equals_the_plain_step_to_the_last_bit(importance_sampling, maps):
    runs = []
    for with_rollout in (False, True):
        h, pi, _ = single_agent(samples=64, importance_sampling=importance_sampling, horizon=6)
        if with_rollout:
            s, m = _maps(h.system) if maps else (None, None)
            pi.rollout = RolloutModel(h, "goal", state_map=s, input_map=m)
        runs.append(ns.simulate(h, ACTIVE, T=0.05, dt=0.01, seed=3))
    np.testing.assert_array_equal(runs[0].u, runs[1].u)
    np.testing.assert_array_equal(runs[0].x, runs[1].x)


def test_another_hierarchy_is_rolled_out_and_the_input_map_gives_the_level_input():
    # the rollout hierarchy is a copy of the level's own (other objects, its own parameters and
    # memory, whose symbols the costs are of); the input map doubles the estimate: the level's
    # input is exactly twice the plain one
    h, _, _ = single_agent(samples=64, horizon=6)
    h_r, pi_r, _ = single_agent(samples=64, horizon=6)
    h2, _, _ = single_agent(pi=pi_r)
    s, m = _maps(h.system, scale=2.0)
    pi_r.rollout = RolloutModel(h_r, 1, state_map=s, input_map=m)
    plain, p, mem = bound_policy(h, ACTIVE, seed=9)
    mapped, _, _ = bound_policy(h2, ACTIVE, seed=9)
    assert mapped.h is h_r and mapped.outer is h2
    u = plain.command(0, 0.0, ACTIVE, mem)
    u2 = mapped.command(0, 0.0, ACTIVE, mem)
    np.testing.assert_array_equal(u2, 2.0 * u)


def test_bad_rollout_models_are_config_errors():
    h, pi, _ = single_agent(samples=16)
    x = ca.SX.sym("x", 3)
    with pytest.raises(ConfigError, match="level='nope'"):
        RolloutModel(h, "nope")
    with pytest.raises(ConfigError, match="must be external"):
        RolloutModel(h, 0)
    with pytest.raises(ConfigError, match="state_map gives 3 numbers"):
        RolloutModel(h, "goal", state_map=ca.Function("s", [x], [x]))
    with pytest.raises(ConfigError, match="casadi.Function"):
        RolloutModel(h, "goal", input_map=lambda x, u: u)
    with pytest.raises(ConfigError, match="params has 1 entries"):
        RolloutModel(h, "goal", params=[1.0])
    with pytest.raises(ConfigError, match="RolloutModel"):
        path_integral(samples=4, noise_variance=0.1, alpha=1.0, running_cost=ca.SX(0), rollout=h)


def test_a_rollout_model_of_another_size_needs_its_maps():
    # the level's own hierarchy on a unicycle (n_x = 4), the rollout hierarchy on a 3-D double
    # integrator (n_x = 6): without maps binding is refused, naming the map to give
    h, pi, _ = single_agent(samples=16)
    di = ns.models.double_integrator(dim=3)
    cost = ca.sumsqr(di.x[:3])
    pi_r = path_integral(samples=16, noise_variance=0.1, alpha=1.0, running_cost=cost)
    h_r = ns.Hierarchy(di, [(tasks.position(di, target=(1.0, 0.0, 0.0)), pi_r)])
    pi.rollout = RolloutModel(h_r, 0)
    with pytest.raises(ConfigError, match="give state_map"):
        pi.bind(h, 1)


def test_a_policy_with_a_rollout_model_is_not_exported():
    from nspi_sym.controllers.pi_sampler import PathIntegralPolicy

    h, pi, _ = single_agent(samples=16)
    pi.rollout = RolloutModel(h, "goal")
    with pytest.raises(ConfigError, match="cannot be exported"):
        PathIntegralPolicy.symbolic(pi, h, 1)
