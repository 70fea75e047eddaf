"""Floating-base robots (``Robot.from_urdf(path, floating_base=True)``) against Pinocchio's free flyer.

Pinocchio's model is ``buildModelFromUrdf(path, JointModelFreeFlyer())``: q = (x, y, z, qx, qy, qz,
qw, joints), v = (base linear and angular velocity in base axes, joints). At seeded random states
(base position in [−1, 1]³, a uniform random unit quaternion, joints inside their limits, v and the
generalised force uniform) each of these is compared by joint and link name, relative error
‖ours − pin‖_∞ / max(‖pin‖_∞, 1) ≤ 1e-9:

* every link frame's world position and rotation, Jacobian (LOCAL_WORLD_ALIGNED, n_v columns) and
  J̇v (the classical acceleration at v̇ = 0);
* M (``crba``), b (``rnea`` at v̇ = 0), v̇ = M⁻¹(τ − b) (``aba``);
* the centre of mass (``centerOfMass``) and its Jacobian (``jacobianCenterOfMass``);
* q ⊕ v Δt (``integrate``), the quaternion up to its sign.

The robots are listed in FLOATING_ROBOTS, one line each with the number of states.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from nspi_sym import derive, tasks
from nspi_sym.errors import DerivationError, ModelError
from nspi_sym.robots import Robot
from nspi_sym.robots.floating import quaternion_rotation
from support.robots import THREE_LINK, needs_erd, rel_err, robot_path, sample_q

pin = pytest.importorskip("pinocchio")

TOL = 1e-9
DT = 0.37  # s, the step of the integrate comparison (rotations up to about 0.6 rad)

# (URDF under example-robot-data's robots folder, number of random states); adding a robot is one line
FLOATING_ROBOTS = [
    ("solo_description/robots/solo12.urdf", 20),
    ("go1_description/urdf/go1.urdf", 20),
    ("go2_description/urdf/go2.urdf", 20),
    ("anymal_b_simple_description/robots/anymal.urdf", 20),
    ("anymal_c_simple_description/urdf/anymal.urdf", 20),
    ("talos_data/robots/talos_reduced.urdf", 20),  # 32 joints, 38 rates
]
SOLO = FLOATING_ROBOTS[0][0]


class FreeFlyer:
    """Pinocchio's free-flyer model of a URDF and our (q, v) mapped into it by joint name."""

    def __init__(self, path: str, joint_names: list[str]):
        self.model = pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        joints = [self.model.joints[self.model.getJointId(n)] for n in joint_names]
        assert all(j.nq == 1 for j in joints), "continuous joints are not in these robots"
        self.iq = list(range(7)) + [j.idx_q for j in joints]
        self.iv = list(range(6)) + [j.idx_v for j in joints]

    def q(self, q):
        out = pin.neutral(self.model)
        out[self.iq] = q
        return out

    def v(self, v):
        out = np.zeros(self.model.nv)
        out[self.iv] = v
        return out


def random_state(robot, rng):
    """(q, v, τ): base in [−1, 1]³ with a uniform random unit quaternion, joints inside their limits."""
    xi = rng.normal(size=4)
    q = np.concatenate([rng.uniform(-1, 1, 3), xi / np.linalg.norm(xi), sample_q(robot, rng)])
    return q, rng.uniform(-1, 1, robot.nv), rng.uniform(-5, 5, robot.nv)


def terms(robot) -> ca.Function:
    links, tau = robot.links, ca.SX.sym("tau", robot.nv)
    outs = [
        ca.horzcat(*(robot.frame_position(k) for k in links)),
        ca.horzcat(*(robot.frame_rotation(k) for k in links)),
        ca.horzcat(*(robot.frame_jacobian(k) for k in links)),
        ca.horzcat(*(robot.frame_acceleration_bias(k) for k in links)),
        robot.mass_matrix(),
        robot.bias_forces(),
        robot.forward_dynamics(tau),
        robot.center_of_mass(),
        robot.center_of_mass_jacobian(),
        robot.integrate(robot.q, robot.v, DT),
    ]
    return ca.Function("terms", [robot.q, robot.v, tau], outs)


def same_quaternion_sign(ours: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``ours`` with its quaternion (entries 3–6) negated if that is closer to ``ref`` (ξ and −ξ are one rotation)."""
    out = ours.copy()
    if np.abs(-ours[3:7] - ref[3:7]).max() < np.abs(ours[3:7] - ref[3:7]).max():
        out[3:7] = -ours[3:7]
    return out


def compare(rel: str, n_states: int, seed: int = 13) -> dict[str, float]:
    robot = Robot.from_urdf(robot_path(rel), floating_base=True)
    ref = FreeFlyer(robot_path(rel), robot.joint_names)
    model, data, iv, nv = ref.model, ref.data, ref.iv, robot.nv
    fn, links = terms(robot), robot.links
    fids = [model.getFrameId(k, pin.FrameType.BODY) for k in links]
    assert all(f < len(model.frames) for f in fids)
    keys = ("position", "rotation", "jacobian", "jdot_v", "M", "b", "aba", "com", "com_jacobian", "integrate")
    worst = dict.fromkeys(keys, 0.0)

    def note(key, ours, theirs):
        worst[key] = max(worst[key], rel_err(ours, theirs))

    rng = np.random.default_rng(seed)
    for _ in range(n_states):
        q, v, tau = random_state(robot, rng)
        P, R, J, A, M, b, vdot, c, Jc, q_next = (np.asarray(o, float) for o in fn(q, v, tau))
        qp, vp = ref.q(q), ref.v(v)
        pin.forwardKinematics(model, data, qp, vp, np.zeros(model.nv))
        pin.computeJointJacobians(model, data, qp)
        pin.updateFramePlacements(model, data)
        for k, fid in enumerate(fids):
            note("position", P[:, k], data.oMf[fid].translation)
            note("rotation", R[:, 3 * k : 3 * k + 3], data.oMf[fid].rotation)
            note(
                "jacobian",
                J[:, nv * k : nv * (k + 1)],
                pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:, iv],
            )
            acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            note("jdot_v", A[:, k], np.concatenate([acc.linear, acc.angular]))
        Mp = pin.crba(model, data, qp)
        note("M", M, (np.triu(Mp) + np.triu(Mp, 1).T)[np.ix_(iv, iv)])
        note("b", b.ravel(), pin.rnea(model, data, qp, vp, np.zeros(model.nv))[iv])
        note("aba", vdot.ravel(), pin.aba(model, data, qp, vp, ref.v(tau))[iv])
        note("com", c.ravel(), pin.centerOfMass(model, data, qp))
        note("com_jacobian", Jc, pin.jacobianCenterOfMass(model, data, qp)[:, iv])
        q_ref = pin.integrate(model, qp, vp * DT)[ref.iq]
        note("integrate", same_quaternion_sign(q_next.ravel(), q_ref), q_ref)
    return worst


# ----------------------------------------------------------------------------- against Pinocchio


@pytest.mark.slow
@needs_erd
@pytest.mark.parametrize(("rel", "n_states"), FLOATING_ROBOTS, ids=lambda r: str(r).split("/")[0])
def test_floating_robots_match_pinocchio(rel, n_states):
    """Frames, Jacobians, J̇v, M, b, ABA, centre of mass and its Jacobian, integrate: ≤ 1e-9 relative."""
    worst = compare(rel, n_states)
    bad = {k: v for k, v in worst.items() if not v <= TOL}
    assert not bad, f"{rel}: relative errors above {TOL}: {bad}"


@needs_erd
def test_coordinates_are_pinocchios():
    robot = Robot.from_urdf(robot_path(SOLO), floating_base=True)
    ref = FreeFlyer(robot_path(SOLO), robot.joint_names)
    assert (robot.nq, robot.nv) == (ref.model.nq, ref.model.nv) == (19, 18)
    assert robot.nq == robot.nv + 1 and robot.n_joints == 12
    assert robot.coordinate_names[:7] == ["base_x", "base_y", "base_z", "base_qx", "base_qy", "base_qz", "base_qw"]
    assert robot.rate_names[:6] == ["base_vx", "base_vy", "base_vz", "base_wx", "base_wy", "base_wz"]
    np.testing.assert_array_equal(ref.q(robot.neutral()), pin.neutral(ref.model))


@needs_erd
@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 1e-3, 2e-3, 0.5, 3.0, 6.0])
def test_integrate_matches_pinocchio_at_every_rotation_angle(angle):
    """The exponential's series near 0 and its closed form beyond (the switch at θ² = 1e-6)."""
    robot = Robot.from_urdf(robot_path(SOLO), floating_base=True)
    ref = FreeFlyer(robot_path(SOLO), robot.joint_names)
    fn = ca.Function("int", [robot.q, robot.v], [robot.integrate(robot.q, robot.v)])
    rng = np.random.default_rng(int(angle * 1e3) + 1)
    for _ in range(5):
        q, v, _ = random_state(robot, rng)
        w = rng.normal(size=3)
        v[3:6] = angle * w / np.linalg.norm(w)
        q_ref = pin.integrate(ref.model, ref.q(q), ref.v(v))[ref.iq]
        ours = same_quaternion_sign(np.asarray(fn(q, v), float).ravel(), q_ref)
        assert rel_err(ours, q_ref) <= 1e-14
        assert abs(np.linalg.norm(ours[3:7]) - 1) <= 1e-15


# ----------------------------------------------------------------------------- q̇ = T(q) v and the retraction


@needs_erd
def test_the_configuration_rate_is_the_derivative_of_integrate():
    """T(q) v = d/dt (q ⊕ v t) at t = 0 (central difference of Pinocchio's integrate), and
    tangent(q, T(q) v) = v (the left inverse the retraction uses)."""
    robot = Robot.from_urdf(robot_path(SOLO), floating_base=True)
    ref = FreeFlyer(robot_path(SOLO), robot.joint_names)
    dq = ca.SX.sym("dq", robot.nq)
    fn = ca.Function(
        "T", [robot.q, robot.v, dq], [ca.mtimes(robot.configuration_rate_matrix(), robot.v), robot.tangent(robot.q, dq)]
    )
    rng, eps = np.random.default_rng(3), 1e-6
    for _ in range(10):
        q, v, _ = random_state(robot, rng)
        qdot, _ = (np.asarray(o, float).ravel() for o in fn(q, v, np.zeros(robot.nq)))
        plus = pin.integrate(ref.model, ref.q(q), ref.v(v) * eps)[ref.iq]
        minus = pin.integrate(ref.model, ref.q(q), -ref.v(v) * eps)[ref.iq]
        assert rel_err(qdot, (plus - minus) / (2 * eps)) <= 1e-8
        _, back = (np.asarray(o, float).ravel() for o in fn(q, v, qdot))
        assert rel_err(back, v) <= 1e-14


def test_the_rotation_of_a_quaternion_does_not_depend_on_its_norm():
    xi = ca.SX.sym("xi", 4)
    fn = ca.Function("R", [xi], [quaternion_rotation(xi)])
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.normal(size=4)
        R1, R2 = np.asarray(fn(x / np.linalg.norm(x)), float), np.asarray(fn(3.7 * x), float)
        assert rel_err(R1, R2) <= 1e-15 and rel_err(R1.T @ R1, np.eye(3)) <= 1e-15


@needs_erd
@pytest.mark.parametrize("control", ["velocity", "acceleration", "torque"])
def test_a_step_through_the_retraction_is_q_plus_v_dt_on_the_manifold(control):
    """x ⊕ Δt ẋ with ẋ = f + G u (the Euler step through ``system.retract``) is (q ⊕ v Δt, v + Δt v̇),
    v̇ = Pinocchio's ABA with the base unactuated at the torque level; the quaternion stays unit."""
    robot = Robot.from_urdf(robot_path(SOLO), floating_base=True)
    ref = FreeFlyer(robot_path(SOLO), robot.joint_names)
    system = robot.system(control)
    nq, nv = robot.nq, robot.nv
    assert system.nx == (nq if control == "velocity" else nq + nv)
    assert system.nu == (robot.n_joints if control == "torque" else nv)
    xdot = system.dynamics_function()
    rng, dt = np.random.default_rng(5), 0.01
    for _ in range(5):
        q, v, tau = random_state(robot, rng)
        u = {"velocity": v, "acceleration": tau, "torque": tau[6:]}[control]
        x = q if control == "velocity" else np.concatenate([q, v])
        step = np.asarray(xdot(x, u, system.params.vector()), float).ravel() * dt
        x_next = np.asarray(system.retract(x, step), float).ravel()
        v_used = u if control == "velocity" else v
        q_ref = pin.integrate(ref.model, ref.q(q), ref.v(v_used) * dt)[ref.iq]
        assert rel_err(same_quaternion_sign(x_next[:nq], q_ref), q_ref) <= 1e-14
        if control == "acceleration":
            assert rel_err(x_next[nq:], v + dt * u) <= 1e-14
        if control == "torque":
            vdot = pin.aba(ref.model, ref.data, ref.q(q), ref.v(v), ref.v(np.concatenate([np.zeros(6), u])))[ref.iv]
            assert rel_err(x_next[nq:], v + dt * vdot) <= 1e-12
    if control == "torque":
        return  # (explicit Euler on the torque-free dynamics diverges over long runs)
    # a thousand fast-spinning Euler steps keep a unit quaternion
    x = np.concatenate([robot.neutral(), np.full(nv, 3.0)]) if control != "velocity" else robot.neutral()
    u = np.zeros(system.nu) if control != "velocity" else np.full(nv, 3.0)
    for _ in range(1000):
        x = np.asarray(system.retract(x, dt * np.asarray(xdot(x, u, system.params.vector()), float).ravel()))
        x = x.ravel()
    assert abs(np.linalg.norm(x[3:7]) - 1) <= 1e-14


@needs_erd
def test_euler_through_retract_is_exact_and_rk4_with_project_has_order_four_for_a_constant_twist():
    """At v̇ = 0 the base twist is constant and q(t) = q₀ ⊕ v t (Pinocchio). Euler through ``retract`` is
    exact (exp₆ of one twist composes); the classical RK4 followed by ``project`` converges with order 4."""
    robot = Robot.from_urdf(robot_path(SOLO), floating_base=True)
    ref = FreeFlyer(robot_path(SOLO), robot.joint_names)
    system = robot.system("acceleration")
    F, nq = system.dynamics_function(), robot.nq
    u, p = np.zeros(system.nu), system.params.vector()
    rhs = lambda x: np.asarray(F(x, u, p), float).ravel()
    v = np.concatenate([[0.3, -0.2, 0.1, 2.0, -1.5, 1.0], np.full(12, 0.5)])
    x0, T = np.concatenate([robot.neutral(), v]), 0.4
    exact = same_quaternion_sign(
        pin.integrate(ref.model, ref.q(robot.neutral()), ref.v(v) * T)[ref.iq], robot.neutral()
    )
    x = x0
    for _ in range(40):
        x = np.asarray(system.retract(x, 0.01 * rhs(x)), float).ravel()
    assert rel_err(same_quaternion_sign(x[:nq], exact), exact) <= 1e-13
    errors = []
    for dt in (0.04, 0.02):
        x = x0
        for _ in range(round(T / dt)):
            k1 = rhs(x)
            k2 = rhs(x + dt / 2 * k1)
            k3 = rhs(x + dt / 2 * k2)
            k4 = rhs(x + dt * k3)
            x = np.asarray(system.project(x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)), float).ravel()
        assert abs(np.linalg.norm(x[3:7]) - 1) <= 1e-15
        errors.append(rel_err(same_quaternion_sign(x[:nq], exact), exact))
    assert errors[0] < 1e-5 and 3.7 < np.log2(errors[0] / errors[1]) < 4.3, errors


def test_system_groups_and_the_fixed_base_retraction_is_absent():
    robot = Robot.from_urdf(THREE_LINK, floating_base=True)
    system = robot.system("acceleration")
    nq = robot.nq
    assert system.groups["base_position"] == [0, 1, 2] and system.groups["base_orientation"] == [3, 4, 5, 6]
    assert system.groups["joints"] == list(range(7, nq))
    assert system.groups["base_velocity"] == list(range(nq, nq + 6))
    assert system.groups["joint_rates"] == list(range(nq + 6, nq + robot.nv))
    assert system.robot is robot and robot.floating_base
    assert getattr(Robot.from_urdf(THREE_LINK).system("torque"), "retract", None) is None


# ----------------------------------------------------------------------------- fixed base: centre of mass


@needs_erd
@pytest.mark.parametrize("path", ["panda", "three_link"])
def test_fixed_base_center_of_mass_matches_pinocchio(path):
    """Pinocchio leaves the links fixed to the world out of a fixed-base robot's centre of mass; so do we."""
    path = str(THREE_LINK) if path == "three_link" else robot_path("panda_description/urdf/panda.urdf")
    robot = Robot.from_urdf(path)
    model = pin.buildModelFromUrdf(path)
    data = model.createData()
    fn = ca.Function("c", [robot.q], [robot.center_of_mass(), robot.center_of_mass_jacobian()])
    idx = [model.joints[model.getJointId(n)].idx_v for n in robot.joint_names]
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = sample_q(robot, rng)
        qp = pin.neutral(model)
        for name, value in zip(robot.joint_names, q):
            joint = model.joints[model.getJointId(name)]
            qp[joint.idx_q : joint.idx_q + joint.nq] = [np.cos(value), np.sin(value)] if joint.nq == 2 else value
        c, J = (np.asarray(o, float) for o in fn(q))
        assert rel_err(c.ravel(), pin.centerOfMass(model, data, qp)) <= TOL
        assert rel_err(J, pin.jacobianCenterOfMass(model, data, qp)[:, idx]) <= TOL


# ----------------------------------------------------------------------------- tasks and errors


def test_joint_space_tasks_use_the_joint_coordinates_of_a_floating_robot():
    robot = Robot.from_urdf(THREE_LINK, floating_base=True)
    system = robot.system("velocity")
    posture = tasks.posture(system, target=[0.1, 0.2, 0.03])
    assert ca.simplify(posture.h - robot.q_joints).is_zero()
    limits = tasks.joint_limits(system)
    assert not ca.depends_on(limits.h, robot.q[0:7])


def test_collision_spheres_of_a_floating_robot_include_its_base():
    """With a floating base every sphere moves, the base link's included (a fixed base's never do)."""
    fixed = tasks.collision_distance(Robot.from_urdf(THREE_LINK).system("velocity"), centre=(0.3, 0.2, 0.5))
    free = Robot.from_urdf(THREE_LINK, floating_base=True)
    floating = tasks.collision_distance(free.system("velocity"), centre=(0.3, 0.2, 0.5))
    every = sum(len(free.collision_spheres(k)) for k in free.links if free.description.links[k].collisions)
    assert len(free.collision_spheres("base")) > 0 and floating.h.numel() == every > fixed.h.numel()


def test_the_centre_of_mass_of_a_free_floating_robot_is_not_driven_by_its_torques():
    """Without contacts m c̈ = m g whatever the joint torques: derive() names the rows the inputs never reach."""
    text = THREE_LINK.read_text().replace(
        '<link name="base">',
        '<link name="base"><inertial><mass value="3"/><inertia ixx="0.02" iyy="0.02" izz="0.03"/></inertial>',
    )
    system = Robot.from_urdf(text, floating_base=True).system("torque")
    task = tasks.center_of_mass(system)
    with pytest.raises(DerivationError, match="the input never reaches them"):
        derive(system, task.h, task.params)
    orientation = tasks.base_orientation(system)  # the base can be turned by the joints (angular momentum aside)
    assert derive(system, orientation.h, orientation.params).relative_degree == 2


def test_errors_name_the_problem():
    with pytest.raises(ModelError, match="supports mimic='independent' only"):
        Robot.from_urdf(THREE_LINK, floating_base=True, mimic="follow")
    light = Robot.from_urdf(THREE_LINK, floating_base=True)  # massless base link, one joint on it
    with pytest.raises(ModelError, match="M\\(q\\) is singular; give the root link an <inertial>"):
        light.mass_matrix()
    with pytest.raises(ModelError, match="has a fixed base, whose orientation never changes"):
        tasks.base_orientation(Robot.from_urdf(THREE_LINK).system("velocity"))
    with pytest.raises(ModelError, match="axes='xq' must be distinct letters"):
        tasks.center_of_mass(light.system("velocity"), axes="xq")
    with pytest.raises(ModelError, match="must be 2 numbers"):
        tasks.center_of_mass(light.system("velocity"), axes="xy", target=[0, 0, 0])
