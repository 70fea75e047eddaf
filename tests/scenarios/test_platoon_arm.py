"""The platoon and planar-arm scenarios: registered, parameterised, and PD stuck in front of the
obstacle where the same PD reaches the goal once the obstacle is out of the way."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.campaigns import summary, trial
from nspi_sym.errors import ConfigError


def simulate(name, **overrides):
    setup = scenarios.get(name).build("pd", overrides)
    res = ns.simulate(setup.hierarchy, setup.x0, setup.T, setup.dt, params=setup.params, method=setup.method)
    return setup, res, summary.trial_metrics(trial.trial_arrays(setup, res))


def test_both_are_registered_and_describe_their_parameters():
    assert {"platoon", "planar-arm"} <= set(scenarios.names())
    platoon = scenarios.get("platoon").describe()["parameters"]
    assert platoon["agents"]["value"] == 8 and "pi.samples" in platoon and "pi.horizon" in platoon
    arm = scenarios.get("planar-arm").describe()["parameters"]
    assert arm["lengths"]["value"] == [1.0, 1.0, 1.0] and arm["target"]["unit"] == "m"


def test_platoon_structure_follows_the_number_of_agents():
    setup = scenarios.get("platoon").build("pd", {"agents": 3, "T": 1.0})
    h = setup.hierarchy
    assert h.system.nx == 12 and h.system.nu == 6
    assert [e.task.name for e in h.levels] == ["obstacle", "centroid", "formation"]
    assert [e.task.dim for e in h.levels] == [3, 2, 4]
    assert setup.spacing_pairs == [(0, 1), (1, 2)]
    xy = np.array([setup.x0[i] for idx in setup.agent_positions for i in idx]).reshape(3, 2)
    np.testing.assert_allclose(np.linalg.norm(np.diff(xy, axis=0), axis=1), 3.0)  # neighbours l = 3 m apart
    np.testing.assert_allclose(xy.mean(axis=0)[1], 0.0, atol=0.5)
    with pytest.raises(ConfigError, match="'agents' = 0 must be >= 1"):
        scenarios.get("platoon").build("pd", {"agents": 0})


@pytest.mark.parametrize("formation", ["chain", "reference"])
def test_platoon_starts_in_its_formation(formation):
    """Level 3's desired offsets are the start's: zero formation error at x0, either form."""
    setup = scenarios.get("platoon").build("pd", {"agents": 4, "formation": formation})
    h = setup.hierarchy
    level = h.level("formation")
    assert level.task.dim == 6
    p = h.parameter_vector(setup.params)
    err = ca.Function("err", [h.system.x, h.p], [level.error])(setup.x0, p).full().ravel()
    np.testing.assert_allclose(err, 0.0, atol=1e-12)


def test_platoon_of_one_has_no_formation_level():
    setup = scenarios.get("platoon").build("pd", {"agents": 1})
    assert [e.task.name for e in setup.hierarchy.levels] == ["obstacle", "centroid"]
    assert setup.spacing_pairs == []


@pytest.mark.slow
def test_platoon_step_cost_grows_linearly_with_the_chain_formation():
    """Instructions of the closed-loop input u(x): O(N) with neighbour offsets, superlinear with
    offsets from agent 1 (every row shares it, so its Λ Λᵀ is dense)."""

    def count(n, formation):
        h = scenarios.get("platoon").build("pd", {"agents": n, "formation": formation}).hierarchy
        return h.function("u", [h.u]).n_instructions()

    chain = [count(n, "chain") for n in (4, 8, 16)]
    assert chain[2] / chain[1] < 2.2 and chain[1] / chain[0] < 2.2
    reference = [count(n, "reference") for n in (4, 8, 16)]
    assert reference[2] / reference[1] > 3.0


def test_platoon_pd_is_stuck_in_front_of_the_obstacle():
    setup, res, m = simulate("platoon")
    assert m["final_error"] > 25.0 and not m["success"]
    assert m["min_clearance"] > 0  # stuck, not crashed
    centroid_x = np.mean([res.x[:, idx[0]] for idx in setup.agent_positions], axis=0)
    assert centroid_x.max() < setup.obstacles[0][0][0] - setup.obstacles[0][1]  # never got past the obstacle's front
    _, _, free = simulate("platoon", obstacle_centre=[200.0, 200.0])
    assert free["success"] and free["final_error"] < 2.0  # the same PD reaches the goal without the obstacle


def test_platoon_velocity_activation_protects_reversing_agents():
    _, _, heading = simulate("platoon", approach="heading")
    assert heading["min_clearance"] < 0  # the paper's heading test lets reversing agents in
    _, _, velocity = simulate("platoon")
    assert velocity["min_clearance"] > 0


def test_arm_pd_is_stuck_behind_the_wall():
    setup, res, m = simulate("planar-arm")
    assert m["final_error"] > 1.0 and not m["success"] and m["min_clearance"] > 0
    ee_err = res.errors[:, res.level_names.index("end_effector")]
    assert np.ptp(ee_err[len(ee_err) // 2 :]) < 0.1  # settled: a local minimum, not slow progress
    _, _, free = simulate("planar-arm", obstacle_a=[50.0, 50.0], obstacle_b=[50.0, 50.5])
    assert free["success"] and free["time_to_tolerance"] < 6.0


def test_arm_chain_is_its_forward_kinematics():
    setup = scenarios.get("planar-arm").build("pd", {})
    x = np.array([0.3, -0.4, 0.9, 0.0, 0.0, 0.0])
    pts = np.asarray(setup.chain(x))
    a = np.cumsum(x[:3])
    expected = np.vstack([[0.0, 0.0], np.cumsum(np.c_[np.cos(a), np.sin(a)], axis=0)]).T
    np.testing.assert_allclose(pts, expected, atol=1e-12)
    ee = setup.hierarchy.level("end_effector").sigma
    import casadi as ca

    np.testing.assert_allclose(np.asarray(ca.Function("ee", [setup.hierarchy.system.x], [ee])(x)).ravel(), pts[:, -1])
    assert len(setup.obstacles) == 2 and setup.hierarchy.level("obstacle").task.dim == 4
