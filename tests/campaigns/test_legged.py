"""What legged scenarios share (nspi_sym.campaigns.legged): stance and force margins against NumPy,
the chain through the legs, MuJoCo's measured ground forces, the figures and bad input."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from nspi_sym.campaigns import legged
from nspi_sym.errors import ConfigError, ModelError
from nspi_sym.robots import ContactDynamics, Robot
from nspi_sym.scenarios.panda_reach import robots_directory

FEET = ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]
STANCE = ["FR_FOOT", "HL_FOOT", "HR_FOOT"]
LEGS = [[f"{leg}_SHOULDER", f"{leg}_UPPER_LEG", f"{leg}_LOWER_LEG", f"{leg}_FOOT"] for leg in ("FL", "FR", "HR", "HL")]
LIMITS = legged.StanceLimits(min_base_height=0.15, max_base_tilt=0.3, max_foot_slip=0.01)


def solo12_urdf() -> str:
    return str(robots_directory() / "solo_description" / "robots" / "solo12.urdf")


@pytest.fixture(scope="module")
def solo():
    robot = Robot.from_urdf(solo12_urdf(), floating_base=True)
    q0 = robot.neutral()
    q0[7:] = [0.0, 0.8, -1.6] * 4
    z = ca.Function("z", [robot.q], [ca.horzcat(*(robot.frame_position(f)[2] for f in FEET))])(q0)
    q0[2] = -float(np.mean(np.asarray(z)))
    dyn = ContactDynamics(robot, STANCE, q0=q0, baumgarte=(400.0, 40.0))
    return robot, dyn, q0


def random_states(robot, q0, n=6, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = q0.copy()
        q[:3] += rng.normal(0, 0.02, 3)
        xi = np.array([0.0, 0.0, 0.0, 1.0]) + rng.normal(0, 0.15, 4)
        q[3:7] = xi  # any norm: the margins normalise it
        q[7:] += rng.normal(0, 0.1, 12)
        out.append(np.concatenate([q, rng.normal(0, 0.3, robot.nv)]))
    return out


def rotation(xi):
    x, y, z, w = np.asarray(xi) / np.linalg.norm(xi)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_tilt_is_the_angle_between_the_base_and_world_z_axes():
    rng = np.random.default_rng(1)
    for _ in range(20):
        xi = rng.normal(size=4) * rng.uniform(0.5, 2.0)
        expected = np.arccos(np.clip(rotation(xi)[:, 2] @ [0, 0, 1], -1, 1))
        assert legged.tilt_angle(xi) == pytest.approx(expected, abs=1e-9)
        sym = ca.SX.sym("xi", 4)
        assert float(ca.Function("t", [sym], [legged.tilt_angle(sym)])(xi)) == pytest.approx(expected, abs=1e-9)
    assert legged.tilt_angle([0, 0, 0, 1]) == 0.0


def test_stance_margins_against_numpy(solo):
    robot, dyn, q0 = solo
    m = legged.stance_margins(dyn.system, STANCE, q0, LIMITS)
    assert list(m) == list(legged.STANCE_METRICS)
    feet = ca.Function("feet", [robot.q], [ca.horzcat(*(robot.frame_position(f) for f in STANCE))])
    start = np.asarray(feet(q0))[:2]
    x0 = np.concatenate([q0, np.zeros(robot.nv)])
    np.testing.assert_allclose(np.asarray(m["foot_slip"](x0)).ravel(), [0.01] * 3, atol=1e-12)
    for x in random_states(robot, q0):
        q = x[: robot.nq]
        assert float(m["base_height"](x)) == pytest.approx(q[2] - 0.15)
        tilt = np.arccos(np.clip(rotation(q[3:7])[2, 2], -1, 1))
        assert float(m["base_tilt"](x)) == pytest.approx(0.3 - tilt, abs=1e-9)
        slip = np.linalg.norm(np.asarray(feet(q))[:2] - start, axis=0)
        np.testing.assert_allclose(np.asarray(m["foot_slip"](x)).ravel(), 0.01 - slip, atol=1e-12)


def test_force_margins_and_signals_against_the_models_forces(solo):
    robot, dyn, q0 = solo
    m = legged.force_margins(dyn, mu=0.8)
    s = legged.signals(dyn)
    rng = np.random.default_rng(2)
    for x in random_states(robot, q0, n=4, seed=3):
        u = rng.normal(0, 1.0, 12)
        lam = dyn.forces_at(x, u).reshape(3, 3)
        np.testing.assert_allclose(np.asarray(s[legged.SIGNAL_FORCES](x, u)).ravel(), lam.ravel(), rtol=1e-9, atol=1e-9)
        cone = 0.8 * lam[:, 2] - np.linalg.norm(lam[:, :2], axis=1)
        np.testing.assert_allclose(np.asarray(m["friction_cone"](x, u)).ravel(), cone, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.asarray(m["normal_force"](x, u)).ravel(), lam[:, 2], rtol=1e-9, atol=1e-9)
        com = np.asarray(ca.Function("c", [robot.q], [robot.center_of_mass()])(x[: robot.nq])).ravel()
        np.testing.assert_allclose(np.asarray(s[legged.SIGNAL_COM](x)).ravel(), com)
    fields = legged.setup_fields(dyn, LIMITS, mu=0.8)
    assert set(fields["margins"]) == {*legged.STANCE_METRICS, *legged.FORCE_METRICS}
    assert callable(fields["figures"])


def test_the_chain_goes_out_and_back_along_each_leg_and_ends_at_the_swing_foot(solo):
    robot, dyn, q0 = solo
    chain = legged.chain_function(dyn.system, LEGS, last=0)
    x0 = np.concatenate([q0, np.zeros(robot.nv)])
    pts = np.asarray(chain(x0)).T
    at = lambda f: np.asarray(ca.Function("p", [robot.q], [robot.frame_position(f)])(q0)).ravel()  # noqa: E731
    order = ["FL_SHOULDER"]
    for leg in LEGS[1:]:
        order += leg + leg[-2::-1]
    order += LEGS[0]
    assert len(pts) == len(order) == 1 + 3 * 7 + 4
    np.testing.assert_allclose(pts, np.array([at(f) for f in order]), atol=1e-12)


def test_mujoco_measures_the_weight_on_the_feet_and_their_cone_margins(solo):
    pytest.importorskip("mujoco")
    robot, dyn, q0 = solo
    plant = legged.floor_plant(dyn.system, solo12_urdf(), FEET, 0.016, friction=1.0, physics_dt=0.0005)
    assert plant.identity()["options"]["cone"] == "mjCONE_ELLIPTIC"
    assert plant.identity()["options"]["impratio"] == legged.ELLIPTIC_IMPRATIO
    x = plant.reset(np.concatenate([q0, np.zeros(robot.nv)]))
    for _ in range(200):  # a stiff joint PD holds the standing pose for 1 s
        x = plant.step(5.0 * (q0[7:] - x[7:19]) - 0.1 * x[25:], 0.005)
    f = plant.info["foot_forces"].reshape(4, 3)
    mass = sum(link.inertial.mass for link in robot.description.links.values() if link.inertial is not None)
    assert f[:, 2].sum() == pytest.approx(mass * 9.81, rel=0.02)
    assert np.all(f[:, 2] > 0)
    np.testing.assert_allclose(plant.info["foot_friction_margin"], f[:, 2] - np.linalg.norm(f[:, :2], axis=1))
    assert plant.info["ground_contacts"] == 4 and plant.info["contacts"] == 0
    plant.close()


def test_the_figures_are_written(solo, tmp_path):
    robot, dyn, q0 = solo
    fields = legged.setup_fields(dyn, LIMITS, mu=1.0, plant_feet=FEET)  # the plant measures all four feet
    x = np.array(random_states(robot, q0, n=5, seed=4))
    u = np.zeros((4, 12))
    arrays = {"x": x, "t": np.arange(5) * 0.01}
    from nspi_sym.campaigns.trial import evaluate_along

    for name, fn in fields["signals"].items():
        arrays[f"signal_{name}"] = evaluate_along(fn, x, u)
    arrays["margin_friction_cone"] = evaluate_along(fields["margins"]["friction_cone"], x, u)
    arrays["stats_plant.foot_forces"] = np.ones((4, 12))

    class Scene:
        chain = legged.chain_function(dyn.system, LEGS, last=0)
        boxes = [((0.3, 0.15, 0.03), (0.01, 0.05, 0.03))]
        goal = (0.35, 0.15, 0.02)

    out = fields["figures"](Scene(), {"pd": [arrays], "pi": [arrays]}, tmp_path)
    assert [name for name, _, _ in out] == ["top_view", "contact_forces"]
    for _, path, caption in out:
        assert path.is_file() and path.stat().st_size > 1000 and caption


def test_bad_input_is_named(solo):
    robot, dyn, q0 = solo
    with pytest.raises(ConfigError, match="max_base_tilt"):
        legged.StanceLimits(0.1, -0.2)
    with pytest.raises(ConfigError, match="min_base_height"):
        legged.StanceLimits(float("nan"), 0.2)
    with pytest.raises(ModelError, match=r"no frame\(s\) \['FOOT'\]"):
        legged.stance_margins(dyn.system, ["FOOT"], q0, LIMITS)
    with pytest.raises(ConfigError, match="q0 has 3 values"):
        legged.stance_margins(dyn.system, STANCE, [0, 0, 0], LIMITS)
    with pytest.raises(ConfigError, match="must be a non-empty list"):
        legged.stance_margins(dyn.system, "FL_FOOT", q0, LIMITS)
    with pytest.raises(ConfigError, match="mu"):
        legged.force_margins(dyn, mu=0.0)
    with pytest.raises(ConfigError, match="last=4"):
        legged.chain_function(dyn.system, LEGS, last=4)
    with pytest.raises(ConfigError, match="legs="):
        legged.chain_function(dyn.system, ["FL_FOOT"])
    with pytest.raises(ConfigError, match="legged.StanceLimits"):
        legged.setup_fields(dyn, {"min_base_height": 0.1}, mu=1.0)
    fixed = Robot.from_urdf(solo12_urdf()).system("torque")
    with pytest.raises(ModelError, match="not a floating-base robot"):
        legged.stance_margins(fixed, STANCE, q0, LIMITS)


def test_forces_with_a_torque_offset_are_at_the_full_torque(solo):
    robot, dyn, q0 = solo
    offset = 0.1 * dyn.system.x[7:19]  # τ₀(x), any function of the state
    m = legged.force_margins(dyn, mu=1.0, torque_offset=offset)
    s = legged.signals(dyn, torque_offset=offset)
    rng = np.random.default_rng(5)
    for x in random_states(robot, q0, n=3, seed=6):
        u = rng.normal(0, 1.0, 12)
        lam = dyn.forces_at(x, u + 0.1 * x[7:19]).reshape(3, 3)
        np.testing.assert_allclose(np.asarray(s[legged.SIGNAL_FORCES](x, u)).ravel(), lam.ravel(), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.asarray(m["normal_force"](x, u)).ravel(), lam[:, 2], rtol=1e-9, atol=1e-9)
    with pytest.raises(ConfigError, match="torque_offset has shape"):
        legged.force_margins(dyn, mu=1.0, torque_offset=dyn.system.x[7:10])
    pytest.importorskip("mujoco")
    bad = ca.Function("bad", [dyn.system.x], [dyn.system.x[7:10]])
    with pytest.raises(ConfigError, match="torque_offset must be a casadi.Function x -> 12"):
        legged.floor_plant(dyn.system, solo12_urdf(), FEET, 0.016, torque_offset=bad)


def test_chain_maps_names_unknown_joints(solo):
    robot, dyn, q0 = solo
    with pytest.raises(ConfigError, match="chain_maps: joints="):
        legged.chain_maps(dyn.system, None, None, "swing_foot", ["FL_NOPE"])


def test_building_a_legged_scenario_does_not_import_matplotlib():
    """The figures import matplotlib when they are drawn (about 0.6 s of a cached build otherwise)."""
    import subprocess
    import sys

    code = "import sys, nspi_sym.campaigns.legged; sys.exit('matplotlib' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
