"""The humanoid-reach scenario (Talos): it builds, stands at rest, the balance rows are the CoM's
distances to the soles' polygon, and the reduced model's input map makes the whole body's hand
acceleration the one the upper-body chain predicts. Evaluated by CasADi's interpreter; the
campaign is ``nspi compare humanoid-reach --controllers pd,pi --trials 20``."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from nspi_sym.campaigns.trial import build_setup
from nspi_sym.errors import ConfigError
from nspi_sym.robots.contact import support_polygon_margin
from nspi_sym.scenarios import humanoid_reach as hr
from nspi_sym.scenarios import panda_reach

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


def test_balance_rows_are_the_distances_to_the_soles_polygon():
    pd_setup = build_setup("humanoid-reach", "pd", {"balance": "polygon"})
    h = pd_setup.hierarchy
    robot = h.system.robot
    q0 = pd_setup.x0[: robot.nq]
    rows = np.asarray(ca.Function("b", [h.system.x], [h.level("balance").sigma])(pd_setup.x0)).ravel()
    corners = np.array([np.asarray(c).ravel()[:2] for c in ca.Function("c", [robot.q], hr.sole_corners(robot))(q0)])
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
    v = np.asarray(rollout.input_map(x, u_r)).ravel()
    x_r = np.asarray(rollout.state_map(x)).ravel()
    inner, outer = h_r.level("hand"), h.level("hand")
    predicted = ca.Function("a", [h_r.system.x, h_r.p], [inner.delta + ca.mtimes(inner.Lambda, ca.DM(u_r))])
    executed = ca.Function("a", [h.system.x, h.p], [outer.delta + ca.mtimes(outer.Lambda, ca.DM(v))])
    a_r = np.asarray(predicted(x_r, h_r.parameter_vector())).ravel()
    a = np.asarray(executed(x, h.parameter_vector())).ravel()
    np.testing.assert_allclose(a, a_r, rtol=1e-9, atol=1e-9)


def test_bad_wall_is_a_config_error():
    with pytest.raises(ConfigError, match="wall_half_extents"):
        build_setup("humanoid-reach", "pd", {"wall_half_extents": [0.02, 0.0, 0.08]})
