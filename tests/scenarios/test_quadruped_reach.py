"""quadruped-reach: Solo12 on three feet, its front-left foot to a target behind a low obstacle.

The start configuration, the hierarchy, PD's stall in front of the obstacle on the design model,
every metric against NumPy, the MuJoCo plant's contacts, the figures and bad input.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from nspi_sym.campaigns import legged
from nspi_sym.campaigns.summary import trial_metrics
from nspi_sym.campaigns.trial import build_setup, run_trial, simulate_setup, trial_arrays
from nspi_sym.errors import ConfigError, ModelError
from nspi_sym.robots.contact import support_polygon_margin
from nspi_sym.scenarios import quadruped_reach as qr
from nspi_sym.scenarios import solo12
from support.path_integral import executed_and_predicted

try:
    qr.urdf_path()
except ConfigError as exc:
    pytest.skip(f"{exc}", allow_module_level=True)

LEVELS = ["support_polygon", "base", "joint_limits", "collision", "swing_foot", "posture"]

pytestmark = pytest.mark.usefixtures("interpreted")  # tests/conftest.py: CasADi's interpreter


@pytest.fixture(scope="module")
def pd_setup():
    return build_setup("quadruped-reach", "pd", {"T": 1.5})


@pytest.fixture(scope="module")
def pd_run(pd_setup):
    return simulate_setup(pd_setup, "pd", seed=0)


def positions(robot, q, frames):
    return np.asarray(ca.Function("p", [robot.q], [ca.horzcat(*(robot.frame_position(f) for f in frames))])(q))


def test_start_has_three_feet_down_the_swing_foot_lifted_and_the_com_inside(pd_setup):
    v = pd_setup.values
    robot = pd_setup.contact_dynamics.robot
    q0 = pd_setup.x0[: robot.nq]
    stand = solo12.standing(robot)
    p, p_stand = positions(robot, q0, qr.FEET), positions(robot, stand, qr.FEET)
    stance = [qr.FEET.index(f) for f in qr.STANCE]
    swing = qr.FEET.index(qr.SWING_FOOT)
    np.testing.assert_allclose(p[:, stance], p_stand[:, stance], atol=1e-6)
    np.testing.assert_allclose(p[:, swing], p_stand[:, swing] + [0, 0, v["lift"]], atol=1e-6)
    np.testing.assert_allclose(q0[3:7], [0, 0, 0, 1])
    com = np.asarray(ca.Function("c", [robot.q], [robot.center_of_mass()])(q0)).ravel()
    assert support_polygon_margin(p[:2, stance].T, com[:2]) == pytest.approx(v["start_margin"], abs=1e-6)
    assert np.all(pd_setup.x0[robot.nq :] == 0)


def test_hierarchy_levels_geometry_and_dynamics(pd_setup):
    h = pd_setup.hierarchy
    assert [e.task.name for e in h.levels] == LEVELS
    assert h.composition == "compensated"
    dyn = pd_setup.contact_dynamics
    assert [c.frame for c in dyn.contacts] == qr.STANCE
    ((centre, half),) = pd_setup.boxes
    goal = np.asarray(pd_setup.goal)
    foot = positions(dyn.robot, pd_setup.x0[: dyn.robot.nq], [qr.SWING_FOOT]).ravel()
    assert centre[2] - half[2] == pytest.approx(-qr.FOOT_RADIUS)  # the obstacle stands on the floor
    assert foot[0] < centre[0] - half[0] and centre[0] + half[0] < goal[0]  # between the foot and the target
    assert goal[2] < centre[2] + half[2]  # the target is lower than the obstacle's top
    assert np.linalg.norm(goal - foot) == pytest.approx(np.hypot(pd_setup.values["reach"], foot[2] - goal[2]))
    assert pd_setup.chain.size1_out(0) == 3
    pts = np.asarray(pd_setup.chain(pd_setup.x0)).T
    np.testing.assert_allclose(pts[-1], foot, atol=1e-12)  # the chain ends at the swing foot


def test_pd_stalls_in_front_of_the_obstacle_on_the_design_model(pd_setup, pd_run):
    arrays = trial_arrays(pd_setup, pd_run)
    m = trial_metrics(arrays)
    assert m["final_error"] >= 0.05  # what "stalls" means here: ≥ 5 cm from the target
    assert not m["success"] and not m["collided"]
    assert m["min_clearance"] > 0
    for name in (*legged.STANCE_METRICS, *legged.FORCE_METRICS, "joint_limit_margin"):
        assert m[f"{name}_violated"] is False


def test_every_metric_against_numpy(pd_setup, pd_run):
    v = pd_setup.values
    arrays = trial_arrays(pd_setup, pd_run)
    dyn = pd_setup.contact_dynamics
    robot = dyn.robot
    x, u = pd_run.x, pd_run.u
    np.testing.assert_allclose(arrays["margin_base_height"][:, 0], x[:, 2] - v["min_base_height"], atol=1e-12)
    xi = x[:, 3:7] / np.linalg.norm(x[:, 3:7], axis=1, keepdims=True)
    tilt = np.arccos(np.clip(1 - 2 * (xi[:, 0] ** 2 + xi[:, 1] ** 2), -1, 1))
    np.testing.assert_allclose(arrays["margin_base_tilt"][:, 0], v["max_base_tilt"] - tilt, atol=1e-9)
    start = positions(robot, x[0, : robot.nq], qr.STANCE)[:2]
    slip = np.array([np.linalg.norm(positions(robot, xk[: robot.nq], qr.STANCE)[:2] - start, axis=0) for xk in x])
    np.testing.assert_allclose(arrays["margin_foot_slip"], v["max_foot_slip"] - slip, atol=1e-12)
    gravity = ca.Function("g", [robot.q], [qr.joint_gravity(robot)])  # u = τ − τ_g(q): the forces are at τ
    tau = [u[k] + np.asarray(gravity(x[k, : robot.nq])).ravel() for k in range(len(u))]
    lam = np.array([dyn.forces_at(x[k], tau[k]) for k in range(len(u))]).reshape(len(u), 3, 3)
    np.testing.assert_allclose(arrays["signal_contact_forces"], lam.reshape(len(u), 9), rtol=1e-8, atol=1e-8)
    cone = v["friction"] * lam[:, :, 2] - np.linalg.norm(lam[:, :, :2], axis=2)
    np.testing.assert_allclose(arrays["margin_friction_cone"], cone, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(arrays["margin_normal_force"], lam[:, :, 2], rtol=1e-8, atol=1e-8)
    q = x[:, 7 : robot.nq]
    lo, hi = robot.lower_limits, robot.upper_limits
    np.testing.assert_allclose(arrays["margin_joint_limit_margin"], np.minimum(q - lo, hi - q), atol=1e-12)
    m = trial_metrics(arrays)
    assert m["min_foot_slip"] == pytest.approx(float(arrays["margin_foot_slip"].min()))
    bad = {**arrays, "margin_foot_slip": arrays["margin_foot_slip"] - 1.0}  # a slipping foot fails the trial
    assert trial_metrics(bad)["foot_slip_violated"] is True and trial_metrics(bad)["success"] is False


def test_pi_builds_and_runs_a_few_steps():
    small = {"T": 0.06, "pi.samples": 8, "pi.horizon": 3, "sampler.threads": 1}
    out = run_trial(
        {"scenario": "quadruped-reach", "controller": "pi", "overrides": small, "index": 0, "trial_seed": 1}
    )
    arrays = out["arrays"]
    assert arrays["x"].shape == (4, 37) and np.all(np.isfinite(arrays["x"]))
    assert "margin_friction_cone" in arrays and "signal_contact_forces" in arrays


def test_pi_rolls_out_on_the_swing_leg_and_the_whole_body_executes_its_foot_acceleration():
    setup = build_setup("quadruped-reach", "pi", {"pi.samples": 8, "pi.horizon": 3})
    h = setup.hierarchy
    rollout = h.level("swing_foot").controller.rollout
    h_r = rollout.hierarchy
    assert h_r.system.nu == 3 and [e.task.name for e in h_r.levels] == LEVELS[2:]
    assert h_r.system.robot.joint_names == qr.SWING_JOINTS
    np.testing.assert_allclose(rollout.input_limits[1], setup.values["pi.input_limit"])
    robot = h.system.robot
    rng = np.random.default_rng(0)
    x = setup.x0.copy()
    x[robot.nq + 6 :] = 0.1 * rng.standard_normal(12)  # joints moving
    u_r = rng.standard_normal(3)
    x_r = np.asarray(rollout.state_map(x)).ravel()
    rows = [robot.joint_names.index(j) for j in qr.SWING_JOINTS]
    np.testing.assert_array_equal(x_r, np.concatenate([x[7:19][rows], x[robot.nq + 6 :][rows]]))
    a, a_r = executed_and_predicted(h, rollout, "swing_foot", x, u_r)
    np.testing.assert_allclose(a, a_r, rtol=1e-9, atol=1e-9)
    # the chain's foot is the whole body's, seen from the base at its start
    foot = ca.Function("p", [h_r.system.x], [h_r.level("swing_foot").task.h])
    p_r = np.asarray(foot(x_r)).ravel()
    p = positions(robot, x[: robot.nq], [qr.SWING_FOOT]).ravel()
    np.testing.assert_allclose(p_r + setup.x0[:3], p, atol=1e-12)


def test_floor_rows_guard_the_swing_foot_but_are_not_an_obstacle(pd_setup):
    h = pd_setup.hierarchy
    collision = h.level("collision").task
    assert collision.dim == 5 and collision.clearance.size1() == 4  # box rows only in the clearance
    sigma = ca.Function("s", [h.system.x, h.p], [collision.h])(pd_setup.x0, h.parameter_vector())
    assert float(sigma[-1]) == pytest.approx(pd_setup.values["lift"], abs=1e-6)  # the foot's height above the floor


def test_mujoco_holds_the_three_feet_and_measures_their_forces():
    pytest.importorskip("mujoco")
    out = run_trial(
        {"scenario": "quadruped-reach", "controller": "pd", "overrides": {"T": 0.2, "plant": "mujoco"}, "index": 0,
         "trial_seed": 1}
    )  # fmt: skip
    a = out["arrays"]
    f = np.asarray(a["stats_plant.foot_forces"]).reshape(-1, 4, 3)
    assert f.shape == (10, 4, 3)
    assert np.all(f[:, 0, :] == 0)  # the swing foot is off the ground
    mass = 2.5
    assert f[-1, :, 2].sum() == pytest.approx(mass * 9.81, rel=0.15)
    assert np.all(np.asarray(a["stats_plant.ground_contacts"]) == 3)
    m = trial_metrics(a)
    assert m["contact_steps"] == 0 and not m["foot_slip_violated"]


def test_figures(tmp_path, pd_setup, pd_run):
    from nspi_sym.campaigns.plots import figure_set

    arrays = trial_arrays(pd_setup, pd_run)
    figs = figure_set(pd_setup, {"pd": [arrays]}, tmp_path, summaries=None, scenario="quadruped-reach")
    names = [f[0] for f in figs]
    assert names[:2] == ["paths", "joint_positions"] and {"top_view", "contact_forces"} <= set(names)
    for _, path, _ in figs:
        assert path.stat().st_size > 5_000


def test_bad_parameters_are_named():
    with pytest.raises(ConfigError, match="obstacle_half_extents"):
        qr.SCENARIO.build("pd", {"obstacle_half_extents": [0.0, 0.1, 0.03]})
    with pytest.raises(ConfigError, match="must end before the target"):
        qr.SCENARIO.build("pd", {"reach": 0.05})
    with pytest.raises(ConfigError, match="lift"):
        qr.SCENARIO.build("pd", {"lift": 0.5})
    with pytest.raises(ModelError, match="no start configuration"):
        qr.start_configuration(qr.solo12(), lift=0.02, margin=0.2)


def test_the_contact_force_filter_keeps_the_model_forces_in_their_cones():
    # at floor friction 0.3 and a stiffer swing foot the PD hierarchy's forces leave the cone; with
    # contact_force_filter the QP below the contacts keeps each stance foot's pyramid 1 N inside
    values = {"T": 0.3, "friction": 0.3, "goal_kp": 100.0, "goal_kd": 20.0}
    plain = build_setup("quadruped-reach", "pd", values)
    filtered = build_setup("quadruped-reach", "pd", {**values, "contact_force_filter": True})
    assert plain.input_filter is None and filtered.input_filter is not None
    margins = {}
    for name, setup in (("plain", plain), ("filtered", filtered)):
        arrays = trial_arrays(setup, simulate_setup(setup, "pd", seed=0))
        margins[name] = float(np.min(arrays["margin_friction_cone"]))
    assert margins["plain"] < 0 < margins["filtered"]
    assert np.min(arrays["margin_normal_force"]) > 0 and np.all(np.isfinite(arrays["x"]))
