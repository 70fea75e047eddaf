"""The MuJoCo plant: the design-property Panda follows the design model, touches are counted,
the Menagerie properties are what they say, and bad input fails with a clear error."""

from __future__ import annotations

import json
import re

import casadi as ca
import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import nspi_sym as ns  # noqa: E402
from nspi_sym import scenarios  # noqa: E402
from nspi_sym.errors import ConfigError, ModelError  # noqa: E402
from nspi_sym.plant import DesignPlant  # noqa: E402
from nspi_sym.plants import MujocoPlant, lock_joints, panda_plant  # noqa: E402
from nspi_sym.plants.mjspec import set_joint_properties  # noqa: E402
from nspi_sym.scenarios import panda_reach  # noqa: E402

SLIDER = """<mujoco>
  <option gravity="0 0 0" timestep="0.005"/>
  <worldbody>
    <body name="cart">
      <joint name="slide" type="slide" axis="1 0 0"/>
      <geom type="sphere" size="0.1" mass="2"/>
    </body>
  </worldbody>
</mujoco>"""


@pytest.fixture(scope="module")
def setup():
    return scenarios.get("panda-reach").build("pd", {})


@pytest.fixture(scope="module")
def control(setup):
    """The PD hierarchy's input at a state: (x, mem) -> (u, mem_next)."""
    h = setup.hierarchy
    fn, p, v = h.control_function(), h.parameter_vector(), np.zeros(h.n_v)

    def step(x, mem):
        u, mem_next = fn(x, mem, v, p)
        return np.asarray(u, dtype=float).ravel(), np.asarray(mem_next, dtype=float).ravel()

    return step, h.initial_memory(setup.x0, p)


@pytest.fixture(scope="module")
def design(setup):
    return panda_plant(setup.hierarchy.system, setup.values, joint_properties="design", spheres=panda_reach.SPHERES)


@pytest.fixture(scope="module")
def menagerie(setup):
    return panda_plant(setup.hierarchy.system, setup.values, spheres=panda_reach.SPHERES)


def slider_system():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    return ns.ControlAffineSystem(x=x, u=u, f=ca.vertcat(x[1], 0), G=ca.vertcat(0, 0.5), name="slider")


def test_design_properties_follow_the_design_model(setup, control, design):
    """Under the PD hierarchy (its input from MuJoCo's state), the same held inputs drive the
    design model (RK4 at MuJoCo's 1 ms step): the joint trajectories agree over 0.5 s."""
    law, mem = control
    system = setup.hierarchy.system
    reference = DesignPlant(system, "rk4")
    x = design.reset(setup.x0)
    xd = np.ravel(reference.reset(setup.x0))
    n_sub = design.substeps(setup.dt)
    worst = 0.0
    for _ in range(int(round(0.5 / setup.dt))):
        u, mem = law(x, mem)
        x = design.step(u, setup.dt)
        for _ in range(n_sub):
            xd = np.ravel(reference.step(u, design.physics_dt))
        worst = max(worst, float(np.abs(x[:7] - xd[:7]).max()))
    assert np.abs(x[:7] - setup.x0[:7]).max() > 0.05  # the arm moved
    assert worst <= 1e-6, f"MuJoCo (design properties) differs from the design model by {worst:.3g} rad"
    assert design.info["substeps"] == n_sub == 20


def test_mass_matrix_and_gravity_are_the_robot_models(setup, design):
    robot = setup.hierarchy.system.robot
    q = np.array(panda_reach.READY) + np.linspace(-0.3, 0.3, 7)
    M = ca.Function("M", [robot.q], [robot.mass_matrix()])(q).full()
    g = ca.Function("g", [robot.q], [ca.substitute(robot.bias_forces(), robot.v, ca.SX.zeros(7))])(q).full().ravel()
    design.reset(np.concatenate([q, np.zeros(7)]))
    M_mj = np.zeros((7, 7))
    mujoco.mj_fullM(design.model, design.data, M_mj)
    np.testing.assert_allclose(M_mj, M, atol=1e-10)
    np.testing.assert_allclose(design.data.qfrc_gravcomp, g, atol=1e-10)
    assert design.model.body_mass.sum() == pytest.approx(17.451901, abs=1e-9)  # the URDF's, fingers included


def test_menagerie_properties(menagerie):
    ident = menagerie.identity()
    assert ident["kind"] == "mujoco" and ident["mujoco"] == mujoco.__version__
    assert ident["integrator"] == "mjINT_IMPLICITFAST" and ident["timestep"] == 0.002
    joints = ident["joints"]
    assert list(joints) == [f"panda_joint{i}" for i in range(1, 8)]
    assert all(j["armature"] == 0.1 and j["damping"] == 1.0 and j["frictionloss"] == 0.0 for j in joints.values())
    assert [j["actuator_force_range"][1] for j in joints.values()] == [87.0] * 4 + [12.0] * 3
    assert ident["obstacles"][0]["name"] == "wall" and ident["collision_spheres"] == 12
    assert ident["gravity_compensation"] is True


def test_identity_changes_with_the_numbers(design, menagerie):
    a, b = design.identity(), menagerie.identity()
    assert json.loads(json.dumps(a)) == a  # recorded with a campaign's results
    assert a["model_sha256"] != b["model_sha256"]
    assert a["integrator"] == "mjINT_RK4" and a["timestep"] == 0.001
    assert all(j["actuator_force_range"] is None and j["armature"] == 0.0 for j in a["joints"].values())


def test_a_touch_of_the_wall_is_counted(setup, control):
    """The controller believes the wall at x = 0.457 m; the plant's stands 5.7 cm nearer: PD
    drives the hand against it, and the contact shows in ``info``."""
    law, mem = control
    values = {**setup.values, "wall_centre": [0.40, 0.0, 0.45]}
    plant = panda_plant(setup.hierarchy.system, values, spheres=panda_reach.SPHERES)
    x = plant.reset(setup.x0)
    assert plant.info["contacts"] == 0
    touched = []
    for _ in range(25):
        u, mem = law(x, mem)
        x = plant.step(u, setup.dt)
        if plant.info["contacts"]:
            touched.append(dict(plant.info))
    assert touched, "the hand never touched the nearer wall"
    assert touched[0]["penetration"] > 0 and touched[0]["contact_steps"] >= 1
    assert {body for body, _ in plant.contact_pairs()} <= set(panda_reach.SPHERES)
    assert all(obstacle == "wall" for _, obstacle in plant.contact_pairs())


def test_a_generic_mjcf_follows_its_design_model(tmp_path):
    path = tmp_path / "slider.xml"
    path.write_text(SLIDER)
    system = slider_system()
    plant = MujocoPlant(system, path, state_map=["slide"], integrator="rk4")
    assert plant.model.nu == 1  # a torque motor added for the mapped joint
    x = plant.reset([0.0, 1.0])
    x = plant.step([4.0], 0.1)  # q̈ = u / m = 2 for 0.1 s
    np.testing.assert_allclose(x, [0.1 + 0.5 * 2 * 0.01, 1.2], atol=1e-12)
    assert plant.info["substeps"] == 20 and plant.info["contacts"] == 0
    doubled = MujocoPlant(system, path, state_map=["slide"], input_map=lambda u, model, data: 2 * u)
    doubled.reset([0.0, 0.0])
    assert doubled.step([1.0], 0.005)[1] == pytest.approx(0.005)
    plant.close()


def test_locked_joints_weld_their_bodies_at_the_value():
    chain = """<mujoco><worldbody><body pos="0.1 0.2 0.3" quat="0.9 0.1 0.3 0.2">
      <joint name="h" type="hinge" pos="0.05 -0.1 0.2" axis="0.3 1 0.2"/><geom size=".1" mass="1"/>
      <body pos="0.2 0 0.1" quat="0.8 0.3 0.1 0.4"><joint name="s" type="slide" axis="1 0.5 0.2" ref="0.01"/>
        <geom size=".1" mass="1"/><body pos="0 0.3 0"><geom size=".1" mass="1"/></body></body>
    </body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(chain)
    data = mujoco.MjData(model)
    data.qpos[:] = [0.7, 0.05]
    mujoco.mj_kinematics(model, data)
    spec = mujoco.MjSpec.from_string(chain)
    lock_joints(spec, {"h": 0.7, "s": 0.05})
    welded = spec.compile()
    rest = mujoco.MjData(welded)
    mujoco.mj_kinematics(welded, rest)
    assert welded.nq == 0 and welded.body_mass.sum() == model.body_mass.sum()
    np.testing.assert_allclose(rest.xpos, data.xpos, atol=1e-12)
    np.testing.assert_allclose(rest.xmat, data.xmat, atol=1e-12)
    with pytest.raises(ModelError, match=r"locked joints \['x'\] are not joints"):
        lock_joints(mujoco.MjSpec.from_string(chain), {"x": 0.0})


def test_set_joint_properties_changes_only_what_it_is_given():
    chain = """<mujoco><worldbody><body><joint name="a" damping="2" frictionloss="3"/><geom size=".1" mass="1"/>
      <body pos="0 0 0.3"><joint name="b" damping="2" frictionloss="3"/><geom size=".1" mass="1"/></body>
    </body></worldbody></mujoco>"""
    spec = mujoco.MjSpec.from_string(chain)
    set_joint_properties(spec, ["a"], frictionloss=0.5)
    model = spec.compile()
    np.testing.assert_array_equal(model.dof_frictionloss, [0.5, 3.0])  # b, not named, keeps its own
    np.testing.assert_array_equal(model.dof_damping, [2.0, 2.0])  # damping not given: unchanged
    set_joint_properties(spec, armature=0.1, damping=0.0)  # every joint
    model = spec.compile()
    np.testing.assert_array_equal(model.dof_armature, [0.1, 0.1])
    np.testing.assert_array_equal(model.dof_damping, [0.0, 0.0])
    with pytest.raises(ModelError, match=r"joints \['c'\] are not joints"):
        set_joint_properties(spec, ["c"], damping=1.0)
    with pytest.raises(ConfigError, match="damping=-1"):
        set_joint_properties(spec, damping=-1.0)


def test_joint_names_that_do_not_match(tmp_path, setup):
    path = tmp_path / "slider.xml"
    path.write_text(SLIDER)
    with pytest.raises(ConfigError, match=r"joints \['slide'\].*do not match the system's \['track'\]"):
        MujocoPlant(slider_system(), path, state_map=["track"])
    with pytest.raises(ConfigError, match="panda_joint1"):
        MujocoPlant(setup.hierarchy.system, path)  # the Panda's 7 joints against one slider


def test_wrong_sizes_and_steps(menagerie, setup):
    with pytest.raises(ModelError, match="x0 has 13 entries"):
        menagerie.reset(setup.x0[:-1])
    menagerie.reset(setup.x0)
    with pytest.raises(ModelError, match="u has 6 entries"):
        menagerie.step(np.zeros(6), setup.dt)
    with pytest.raises(FloatingPointError, match="not finite"):
        menagerie.step(np.full(7, np.nan), setup.dt)
    with pytest.raises(ConfigError, match="not a whole number of MuJoCo steps"):
        menagerie.step(np.zeros(7), 0.003)
    with pytest.raises(ConfigError, match=r"input_map has shape \(7, 3\)"):
        MujocoPlant(slider_system(), mujoco.MjSpec.from_string(SLIDER), state_map=["slide"], input_map=np.zeros((7, 3)))


def test_a_state_that_goes_nan_is_reported_as_a_divergence(tmp_path, monkeypatch):
    """A NaN state or input is an outcome of the closed loop (FloatingPointError, which a trial
    stores as diverged, as simulate's own divergence), named with the state and the input."""
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to MUJOCO_LOG.TXT in the working directory
    path = tmp_path / "slider.xml"
    path.write_text(SLIDER)
    plant = MujocoPlant(slider_system(), path, state_map=["slide"])
    plant.reset([0.0, 0.0])
    plant.data.qvel[0] = np.nan
    with pytest.raises(FloatingPointError, match="MuJoCo's state went non-finite"):
        plant.step([0.0], 0.005)
    with pytest.raises(ConfigError, match="before reset"):
        plant.step([0.0], 0.005)
    plant.reset([0.0, 0.0])
    with pytest.raises(FloatingPointError, match=r"input to the MuJoCo plant is not finite: u = \[nan\]"):
        plant.step([np.nan], 0.005)


def test_a_divergence_is_reported_at_the_physics_step_where_it_happened(tmp_path, monkeypatch):
    """MuJoCo resets its state (and time) when an acceleration blows up; the message names the
    physics step that blew up and the state at the start of the control period, not the reset's."""
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "slider.xml"
    path.write_text(SLIDER)
    plant = MujocoPlant(slider_system(), path, state_map=["slide"])
    x_start = plant.reset([0.1, 0.0])
    for _ in range(3):
        x_start = plant.step([0.0], 0.005)
    t_start = plant.data.time
    plant.data.qvel[0] = np.nan
    with pytest.raises(FloatingPointError) as raised:
        plant.step([0.0], 0.005)
    message = str(raised.value)
    ending = float(re.search(r"physics step ending at t = ([\d.e-]+) s", message)[1])
    assert t_start < ending <= t_start + 0.005 + 1e-12
    # the state the period started from (the NaN rate set into it), not MuJoCo's reset state
    assert f"x = [{float(x_start[0])!r}, nan] at the start of this control period (t = {t_start:g} s)" in message


def test_models_that_do_not_compile(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint type='wobble'/></body></worldbody></mujoco>")
    with pytest.raises(ModelError, match=r"MuJoCo cannot load .*bad\.xml: .*wobble"):
        MujocoPlant(slider_system(), bad, state_map=["slide"])
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(
        '<robot name="r"><link name="a"/><joint name="j" type="revolute"><parent link="a"/></joint></robot>'
    )
    with pytest.raises(ModelError, match=r"bad\.urdf"):
        MujocoPlant(slider_system(), urdf, state_map=["j"])
    with pytest.raises(ConfigError, match="does not exist"):
        MujocoPlant(slider_system(), tmp_path / "absent.xml", state_map=["slide"])
