"""A floating-base robot in MuJoCo: the free joint maps to the free flyer's (p, ξ, ν, ω) exactly,
MuJoCo follows the design model of a free-floating Solo12, and on a floor the feet touch the
ground without counting as collisions."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from nspi_sym.errors import ModelError  # noqa: E402
from nspi_sym.plant import DesignPlant  # noqa: E402
from nspi_sym.plants import MujocoPlant, add_floor, add_free_joint, add_spheres, load_spec  # noqa: E402
from nspi_sym.robots import Robot  # noqa: E402
from nspi_sym.scenarios.panda_reach import robots_directory  # noqa: E402

SOLO = "solo_description/robots/solo12.urdf"
FEET = ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]
FOOT_RADIUS = 0.016  # m


@pytest.fixture(scope="module")
def solo():
    path = robots_directory() / SOLO
    if not path.is_file():
        pytest.skip("example-robot-data is not installed")
    robot = Robot.from_urdf(str(path), floating_base=True)
    return str(path), robot, robot.system("torque")


def random_state(robot, rng):
    xi = rng.normal(size=4)
    q = np.concatenate([rng.uniform(-1, 1, 3), xi / np.linalg.norm(xi), rng.uniform(-0.5, 0.5, robot.n_joints)])
    return np.concatenate([q, rng.uniform(-1, 1, robot.nv)])


def test_the_free_joint_maps_to_the_free_flyers_coordinates(solo):
    path, robot, system = solo
    plant = MujocoPlant(system, path)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = random_state(robot, rng)
        assert np.max(np.abs(plant.reset(x) - x)) <= 1e-15
    d, nq = plant.data, robot.nq
    xi = x[3:7]
    assert np.allclose(d.qpos[3:7], [xi[3], xi[0], xi[1], xi[2]], atol=1e-15)  # MuJoCo's (w, x, y, z)
    mujoco.mj_forward(plant.model, d)
    base = plant.model.body("base_link").id
    R = d.xmat[base].reshape(3, 3)
    np.testing.assert_allclose(d.qvel[:3], R @ x[nq : nq + 3], atol=1e-14)  # ν in base axes -> world
    assert plant.identity()["floating_base"] == "base_link"


@pytest.mark.slow
def test_mujoco_follows_the_design_model_of_a_free_floating_solo(solo):
    path, robot, system = solo
    dt, physics_dt = 0.01, 0.0005
    mj_plant = MujocoPlant(system, path, physics_dt=physics_dt, integrator="rk4")
    design = DesignPlant(system, "rk4", substeps=round(dt / physics_dt))
    rng = np.random.default_rng(1)
    x0 = random_state(robot, rng)
    a, b = mj_plant.reset(x0), design.reset(x0)
    for _ in range(5):
        u = rng.uniform(-0.5, 0.5, system.nu)
        a, b = mj_plant.step(u, dt), design.step(u, dt)
    assert np.max(np.abs(a - b)) <= 1e-6 * max(1.0, np.max(np.abs(b)))
    assert mj_plant.info["ground_contacts"] == 0 and mj_plant.info["contacts"] == 0


def test_on_a_floor_the_feet_touch_the_ground_and_are_no_collision(solo):
    path, robot, system = solo
    spec = load_spec(path)
    add_floor(spec, friction=1.0)
    add_spheres(spec, {foot: [((0.0, 0.0, 0.0), FOOT_RADIUS)] for foot in FEET})
    plant = MujocoPlant(system, spec, physics_dt=0.001)
    q = robot.neutral()
    q[2] = 0.5  # dropped from 0.5 m with straight legs (0.33 m from hip to the foot's centre)
    x = plant.reset(np.concatenate([q, np.zeros(robot.nv)]))
    for _ in range(400):  # 0.8 s, the joints held by Solo's usual PD (K_p = 3 N·m/rad, K_d = 0.05 N·m·s/rad)
        qj, vj = x[7 : robot.nq], x[robot.nq + 6 :]
        x = plant.step(-3.0 * (qj - q[7:]) - 0.05 * vj, 0.002)
    assert plant.info["ground_contacts"] == 4 and plant.info["contacts"] == 0 and plant.contact_pairs() == []
    assert 0.3 < x[2] < 0.36 and np.max(np.abs(x[robot.nq : robot.nq + 6])) < 0.05  # standing, at rest
    assert abs(np.linalg.norm(x[3:7]) - 1.0) <= 1e-12


def test_a_floating_base_that_is_not_a_child_of_the_world_is_refused(solo):
    spec = load_spec(solo[0])
    with pytest.raises(ModelError, match="floating base 'FL_SHOULDER' must be a child of the world body"):
        add_free_joint(spec, "FL_SHOULDER")
    with pytest.raises(ModelError, match="floating base 'trunk' is not a body of the MuJoCo model"):
        add_free_joint(spec, "trunk")
    add_free_joint(spec, "base_link")
    add_free_joint(spec, "base_link")  # once only
    assert sum(j.type == mujoco.mjtJoint.mjJNT_FREE for j in spec.joints) == 1


def test_the_contact_consistent_standing_controller_stands_in_mujoco(solo, monkeypatch):
    """benchmarks/solo_stand_mujoco.py for 50 ms (uncompiled): examples/standing_solo12.py's PD on
    the four held feet, stepped against MuJoCo with a floor and the elliptic cone, keeps the feet
    on the ground, the base upright and MuJoCo's contact forces near the model's λ."""
    import importlib.util

    from support import ROOT

    monkeypatch.setenv("NSPI_SYM_NO_COMPILE", "1")
    spec = importlib.util.spec_from_file_location("solo_stand_mujoco", ROOT / "benchmarks" / "solo_stand_mujoco.py")
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    ex = bench.example()
    dyn, h, x0 = ex.build()
    plant = bench.mujoco_plant(ex, dyn, friction=1.0, elliptic=True)
    row = bench.stand(ex, dyn, h, x0, plant, seconds=0.05)
    assert not row["fell"] and row["ground_contacts"] == 4 and row["collisions"] == 0
    assert row["foot_slip_max_m"] < 1e-3 and row["base_tilt_max_rad"] < 0.01
    assert row["mujoco_tangential_ratio_max"] < 1.0 and row["model_normal_force_min_N"] > 0
    assert (
        abs(row["mujoco_normal_force_min_N"] - row["model_normal_force_min_N"]) < 0.5 * row["model_normal_force_min_N"]
    )
