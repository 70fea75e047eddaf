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


def _params_map(system, p):
    """π: x ↦ p, a constant parameter map of the state of ``system``."""
    x = ca.SX.sym("x", system.nx)
    return ca.Function("pi", [x], [ca.DM(np.asarray(p, dtype=float))])


@pytest.mark.parametrize("importance_sampling", [False, True])
def test_a_constant_params_map_is_the_plain_step_to_the_last_bit(importance_sampling):
    # on the level's own hierarchy, π(x) = the simulation's p: the same run, bit for bit
    runs = []
    for with_map in (False, True):
        h, pi, _ = single_agent(samples=64, importance_sampling=importance_sampling, horizon=6)
        if with_map:
            pi.rollout = RolloutModel(h, "goal", params_map=_params_map(h.system, h.parameter_vector()))
        runs.append(ns.simulate(h, ACTIVE, T=0.05, dt=0.01, seed=3))
    np.testing.assert_array_equal(runs[0].u, runs[1].u)
    np.testing.assert_array_equal(runs[0].x, runs[1].x)


def test_a_params_map_sets_the_rollouts_parameters_at_each_step():
    # on another hierarchy: π(x) = p* is the rollout model with params=p*, to the last bit, and
    # another goal than the hierarchy's own gives another estimate
    h, _, _ = single_agent(samples=64, horizon=6)
    estimates = []
    for how in ("params", "params_map", "default"):
        h_r, pi_r, _ = single_agent(samples=64, horizon=6)
        h2, _, _ = single_agent(pi=pi_r)
        p_star = h_r.params.vector({"goal.goal": [10.0, 30.0]})
        given = {"params": {"params": p_star}, "params_map": {"params_map": _params_map(h.system, p_star)}}
        pi_r.rollout = RolloutModel(h_r, 1, **given.get(how, {}))
        policy, _, mem = bound_policy(h2, ACTIVE, seed=9)
        estimates.append(policy.command(0, 0.0, ACTIVE, mem))
        np.testing.assert_array_equal(policy.p, p_star if how != "default" else h_r.parameter_vector())
    np.testing.assert_array_equal(estimates[0], estimates[1])
    assert np.all(np.isfinite(estimates[2])) and not np.array_equal(estimates[1], estimates[2])


def test_a_params_map_follows_the_state_and_leaves_the_callers_p_alone():
    # π(x) puts the goal at the agent's position plus (5, 0): policy.p is rewritten per step, the p
    # passed to reset is not
    h, _, _ = single_agent(samples=16, horizon=3)
    h_r, pi_r, _ = single_agent(samples=16, horizon=3)
    h2, _, _ = single_agent(pi=pi_r)
    x = ca.SX.sym("x", h.system.nx)
    params = h_r.params
    p_r = ca.substitute(params.symbol, params["goal.goal"].symbol, x[0:2] + ca.DM([5.0, 0.0]))
    p_r = ca.substitute(p_r, params.symbol, ca.DM(h_r.parameter_vector()))
    pi_r.rollout = RolloutModel(h_r, 1, params_map=ca.Function("pi", [x], [p_r]))
    policy, p, mem = bound_policy(h2, ACTIVE, seed=1)
    before = p.copy()
    for x0 in (ACTIVE, ACTIVE + [1.0, -2.0, 0.0, 0.0]):
        policy.command(0, 0.0, x0, mem)
        np.testing.assert_array_equal(params.unpack(policy.p)["goal.goal"], x0[0:2] + [5.0, 0.0])
    np.testing.assert_array_equal(p, before)


def test_bad_params_maps_are_config_errors():
    h, pi, _ = single_agent(samples=16)
    x = ca.SX.sym("x", h.system.nx)
    n_p = h.params.size
    with pytest.raises(ConfigError, match="params_map gives 1 numbers"):
        RolloutModel(h, "goal", params_map=ca.Function("pi", [x], [x[0]]))
    with pytest.raises(ConfigError, match="params_map=.*casadi.Function"):
        RolloutModel(h, "goal", params_map=lambda x: x)
    with pytest.raises(ConfigError, match="params and params_map"):
        RolloutModel(h, "goal", params=np.zeros(n_p), params_map=_params_map(h.system, np.zeros(n_p)))
    short = ca.SX.sym("x", 2)
    pi.rollout = RolloutModel(h, "goal", params_map=ca.Function("pi", [short], [ca.DM.zeros(n_p)]))
    with pytest.raises(ConfigError, match="params_map takes 2 numbers"):
        pi.bind(h, 1)


@pytest.mark.parametrize("importance_sampling", [False, True])
def test_a_rollout_step_of_the_control_period_is_the_plain_step_to_the_last_bit(importance_sampling):
    runs = []
    for with_dt in (False, True):
        h, pi, _ = single_agent(samples=64, importance_sampling=importance_sampling, horizon=6)
        if with_dt:
            pi.rollout = RolloutModel(h, "goal", dt=0.01)
        runs.append(ns.simulate(h, ACTIVE, T=0.05, dt=0.01, seed=3))
    np.testing.assert_array_equal(runs[0].u, runs[1].u)
    np.testing.assert_array_equal(runs[0].x, runs[1].x)


def test_a_longer_rollout_step_rolls_out_at_it_and_advances_the_nominal_by_the_fraction():
    # rollouts at Δt_r = 0.02 s under a control period of 0.01 s: the first estimate is the plain
    # policy's at Δt = 0.02 s, bit for bit; the nominal then advances by half a rollout step
    h, _, _ = single_agent(samples=64, importance_sampling=True, horizon=6)
    plain, _, mem = bound_policy(h, ACTIVE, dt=0.02, seed=5)
    u_plain = plain.command(0, 0.0, ACTIVE, mem)
    h2, pi2, _ = single_agent(samples=64, importance_sampling=True, horizon=6)
    pi2.rollout = RolloutModel(h2, "goal", dt=0.02)
    longer, _, _ = bound_policy(h2, ACTIVE, dt=0.01, seed=5)
    assert longer.dt == 0.02 and longer.ratio == 0.5
    u_longer = longer.command(0, 0.0, ACTIVE, mem)
    np.testing.assert_array_equal(u_longer, u_plain)
    # the plain nominal after its shift is ū_1, ..., ū_5, 0 (the same update); a half step gives
    # the midpoints ½(ū_i + ū_{i+1}) and ½ū_5 at the end
    u = plain.nominal[:5]
    np.testing.assert_array_equal(longer.nominal[1:5], 0.5 * u[:4] + 0.5 * u[1:5])
    np.testing.assert_array_equal(longer.nominal[5], 0.5 * u[4])


def test_bad_rollout_steps_are_config_errors():
    h, pi, _ = single_agent(samples=16, horizon=4)
    with pytest.raises(ConfigError, match="RolloutModel: dt=-1"):
        RolloutModel(h, "goal", dt=-1.0)
    pi.rollout = RolloutModel(h, "goal", dt=0.005)
    with pytest.raises(ConfigError, match="shorter than the control period"):
        bound_policy(h, ACTIVE, dt=0.01)
    h, pi, _ = single_agent(samples=16)
    pi.rollout = RolloutModel(h, "goal", dt=0.02)
    with pytest.raises(ConfigError, match="needs a fixed horizon"):
        bound_policy(h, ACTIVE, dt=0.01)
