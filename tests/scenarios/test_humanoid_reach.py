"""The humanoid-reach scenario (Talos): it builds, stands at rest, the balance rows are the CoM's
distances to the soles' polygon, and the reduced model's input map makes the whole body's hand
acceleration the one the upper-body chain predicts. Evaluated by CasADi's interpreter; the
campaign is ``nspi compare humanoid-reach --controllers pd,pi --trials 20``."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from nspi_sym.campaigns.trial import build_setup
from nspi_sym.errors import ConfigError
from nspi_sym.robots.contact import support_polygon_margin
from nspi_sym.scenarios import humanoid_reach as hr
from nspi_sym.scenarios import panda_reach, talos_soles
from support.path_integral import executed_and_predicted

try:
    panda_reach.robots_directory()
except ConfigError as exc:
    pytest.skip(f"{exc}", allow_module_level=True)

pytestmark = pytest.mark.usefixtures("interpreted")  # tests/conftest.py: CasADi's interpreter

LEVELS = ["balance", "joint_limits", "collision", "hand", "posture"]


@pytest.fixture(scope="module")
def pd_setup():
    return build_setup("humanoid-reach", "pd", {})


@pytest.fixture(scope="module")
def pi_setup():
    return build_setup("humanoid-reach", "pi", {"pi.samples": 16, "pi.horizon": 2})


def test_levels_and_start_state(pd_setup):
    h = pd_setup.hierarchy
    assert [e.task.name for e in h.levels] == LEVELS
    assert h.system.nu == 21 and h.system.nx == 28 + 27  # left arm, head, grippers locked
    hand = ca.Function("hand", [h.system.x], [h.level("hand").sigma])
    start = np.asarray(hand(pd_setup.x0)).ravel()
    wall_x = pd_setup.values["wall_centre"][0] - pd_setup.values["wall_half_extents"][0]
    assert start[0] < wall_x < pd_setup.values["target"][0]  # the wall between the hand and the target
    assert {"base_height", "base_tilt", "foot_slip", "friction_cone", hr.JOINT_MARGIN_METRIC} <= set(pd_setup.margins)
    for name, fn in pd_setup.margins.items():  # every state margin holds at the start
        if fn.n_in() == 1:
            assert np.all(np.asarray(fn(pd_setup.x0)) > 0), name


def test_start_stands_at_rest_under_the_hierarchy():
    # with the hand's target at its start and exact pseudo-inverses (damping 0; damping leaves
    # each level a residual of order μ) nothing moves: ẋ = 0 at the start state
    pd_setup = build_setup("humanoid-reach", "pd", {"damping": 0.0})
    h = pd_setup.hierarchy
    values = {"hand.target": np.asarray(ca.Function("h", [h.system.x], [h.level("hand").sigma])(pd_setup.x0)).ravel()}
    p = h.parameter_vector(values)
    u = np.asarray(h.control_function()(pd_setup.x0, h.initial_memory(pd_setup.x0, p), np.zeros(0), p)[0]).ravel()
    s = h.system
    xdot = ca.Function("xd", [s.x, s.u, s.params.symbol], [s.f + ca.mtimes(s.G, s.u)])
    assert np.max(np.abs(np.asarray(xdot(pd_setup.x0, u, s.params.vector())))) < 1e-6


def test_balance_upright_stacks_the_base_orientation_below_the_com():
    # balance_hold="upright": CoM xy over the soles, then the base's rotation vector, upright desired
    setup = build_setup("humanoid-reach", "pd", {"balance_hold": "upright"})
    h = setup.hierarchy
    x = setup.x0.copy()
    level = h.level("balance")
    f = ca.Function("b", [h.system.x, h.p], [level.sigma, level.task.target])
    p = h.parameter_vector()
    rows, target = (np.asarray(v).ravel() for v in f(x, p))
    assert rows.size == 5
    np.testing.assert_allclose(rows, target, atol=1e-12)  # the start is where the level holds it
    angle = 0.05  # the base turned about world x: its rotation vector is (angle, 0, 0)
    x[3:7] = [np.sin(angle / 2), 0.0, 0.0, np.cos(angle / 2)]
    np.testing.assert_allclose(np.asarray(f(x, p)[0]).ravel()[2:], [angle, 0.0, 0.0], atol=1e-12)
    assert (
        h.level("balance").sigma.numel() == 5
        and build_setup("humanoid-reach", "pd", {}).hierarchy.level("balance").sigma.numel() == 2
    )


def test_the_mujoco_plant_keeps_or_replaces_the_urdfs_joint_losses(pd_setup):
    pytest.importorskip("mujoco")
    arm = hr.RIGHT_ARM
    urdf = hr.mujoco_plant(pd_setup)
    replaced = hr.mujoco_plant(
        dataclasses.replace(
            pd_setup, values={**pd_setup.values, "plant.joint_friction": 0.0, "plant.joint_damping": 0.25}
        )
    )
    try:
        joints, changed = urdf.identity()["joints"], replaced.identity()["joints"]
        assert all(joints[j]["frictionloss"] == 1.0 and joints[j]["damping"] == 1.0 for j in arm)  # the URDF's
        assert all(changed[j]["frictionloss"] == 0.0 and changed[j]["damping"] == 0.25 for j in joints)
    finally:
        urdf.close()
        replaced.close()


def test_balance_rows_are_the_distances_to_the_soles_polygon():
    pd_setup = build_setup("humanoid-reach", "pd", {"balance": "polygon", "balance_hold": "com"})
    h = pd_setup.hierarchy
    robot = h.system.robot
    q0 = pd_setup.x0[: robot.nq]
    rows = np.asarray(ca.Function("b", [h.system.x], [h.level("balance").sigma])(pd_setup.x0)).ravel()
    corners = np.array(
        [np.asarray(c).ravel()[:2] for c in ca.Function("c", [robot.q], talos_soles.sole_corners(robot))(q0)]
    )
    com = np.asarray(ca.Function("c", [robot.q], [robot.center_of_mass()])(q0)).ravel()[:2]
    assert rows.size == 4  # the two soles side by side: a rectangle
    assert np.min(rows) == pytest.approx(support_polygon_margin(corners, com), abs=1e-12)


def test_input_map_executes_the_chains_hand_acceleration(pi_setup):
    h = pi_setup.hierarchy
    ctrl = h.level("hand").controller
    rollout = ctrl.rollout
    h_r = rollout.hierarchy
    assert h_r.system.nu == 7 and [e.task.name for e in h_r.levels] == LEVELS[1:]
    rng = np.random.default_rng(0)
    x = pi_setup.x0.copy()
    x[h.system.robot.nq + 6 :] = 0.1 * rng.standard_normal(21)  # joints moving
    u_r = rng.standard_normal(7)
    a, a_r = executed_and_predicted(h, rollout, "hand", x, u_r)
    np.testing.assert_allclose(a, a_r, rtol=1e-9, atol=1e-9)


def _moved(setup, rng):
    """A state of ``setup``'s robot with the base shifted, turned and tilted, the joints off their
    start and moving."""
    robot = setup.hierarchy.system.robot
    x = setup.x0.copy()
    x[:3] += [0.03, -0.02, -0.04]
    axis = rng.standard_normal(3)
    half = 0.5 * 0.2 * axis / np.linalg.norm(axis)  # 0.2 rad about a random axis
    x[3:7] = [*np.sin(np.linalg.norm(half)) * half / np.linalg.norm(half), np.cos(np.linalg.norm(half))]
    x[7 : robot.nq] += 0.1 * rng.standard_normal(robot.nq - 7)
    x[robot.nq + 6 :] = 0.1 * rng.standard_normal(robot.nv - 6)
    return x


def test_the_params_map_puts_the_target_where_the_torso_sees_it(pi_setup):
    # the chain's hand-to-target and hand-to-wall vectors at π(x) are the whole body's, turned into
    # the chain's root axes: the same lengths however the base has moved; at the start π(x₀) is
    # the fixed parameters of the base at the start (pi.rollout_frame="start")
    h = pi_setup.hierarchy
    rollout = h.level("hand").controller.rollout
    h_r = rollout.hierarchy
    start = build_setup("humanoid-reach", "pi", {"pi.samples": 16, "pi.horizon": 2, "pi.rollout_frame": "start"})
    fixed = start.hierarchy.level("hand").controller.rollout
    assert fixed.params_map is None
    at_start = np.asarray(rollout.params_map(pi_setup.x0)).ravel()
    np.testing.assert_allclose(at_start, fixed.hierarchy.parameter_vector(), rtol=0, atol=1e-12)
    x = _moved(pi_setup, np.random.default_rng(1))
    p_r = h_r.params.unpack(np.asarray(rollout.params_map(x)).ravel())
    hand_r = ca.Function("p", [h_r.system.x], [h_r.level("hand").sigma])(rollout.state_map(x))
    hand = ca.Function("p", [h.system.x], [h.level("hand").sigma])(x)
    for chain_point, world_point in ((p_r["hand.target"], "target"), (p_r["collision.centre"], "wall_centre")):
        seen = np.linalg.norm(np.asarray(hand_r).ravel() - chain_point)
        assert seen == pytest.approx(np.linalg.norm(np.asarray(hand).ravel() - pi_setup.values[world_point]), abs=1e-9)


@pytest.mark.parametrize("executed_by", ["body", "arm"])
def test_the_whole_body_executes_the_turned_and_bounded_hand_acceleration(executed_by):
    # a = R a_r, the chain's hand acceleration in the world's axes, bounded in norm; with
    # executed_by="arm" only the right arm's torques carry it
    limit = 2.0
    values = {"pi.samples": 16, "pi.horizon": 2, "pi.executed_by": executed_by, "pi.hand_acceleration_limit": limit}
    setup = build_setup("humanoid-reach", "pi", {**values, "pi.rollout_input_limit": 5.0})
    h = setup.hierarchy
    rollout = h.level("hand").controller.rollout
    assert rollout.input_limits == (-5.0, 5.0)  # the chain's rollouts clip their input
    h_r = rollout.hierarchy
    rng = np.random.default_rng(2)
    x = _moved(setup, rng)
    inner, outer = h_r.level("hand"), h.level("hand")
    predicted = ca.Function("a", [h_r.system.x, h_r.p, h_r.v], [inner.delta + ca.mtimes(inner.Lambda, h_r.v)])
    executed = ca.Function("a", [h.system.x, h.p, h.v], [outer.delta + ca.mtimes(outer.Lambda, h.v)])
    torso, robot = hr.CHAIN_LINKS[0], h.system.robot
    R = np.asarray(ca.Function("R", [robot.q], [robot.frame_rotation(torso)])(x[: robot.nq]))
    R0 = np.asarray(ca.Function("R", [robot.q], [robot.frame_rotation(torso)])(setup.x0[: robot.nq]))
    x_r, p_r = rollout.state_map(x), rollout.params_map(x)
    for scale in (1e-3, 10.0):  # within the bound and beyond it
        u_r = scale * rng.standard_normal(7)
        v = np.asarray(rollout.input_map(x, u_r)).ravel()
        a_r = R @ R0.T @ np.asarray(predicted(x_r, p_r, u_r)).ravel()
        a = np.asarray(executed(x, h.parameter_vector(), v)).ravel()
        want = a_r * min(1.0, limit / np.linalg.norm(a_r))
        np.testing.assert_allclose(a, want, rtol=1e-8, atol=1e-8)
        if executed_by == "arm":
            others = [i for i, n in enumerate(robot.joint_names) if n not in hr.UPPER_BODY]
            assert np.all(v[others] == 0)


def test_bad_wall_is_a_config_error():
    with pytest.raises(ConfigError, match="wall_half_extents"):
        build_setup("humanoid-reach", "pd", {"wall_half_extents": [0.02, 0.0, 0.08]})
