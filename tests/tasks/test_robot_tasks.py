"""The robot tasks of nspi_sym/tasks/frames.py, nspi_sym/tasks/collision.py and nspi_sym/tasks/joint_space.py: values and errors.

Their derived terms are checked against finite differences in tests/core/test_derive.py; here the
task maps themselves: against SciPy's rotation vectors, brute-force NumPy distances and the
Panda from example-robot-data (a hierarchy that derives, mesh links that need spheres).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.errors import ModelError
from nspi_sym.robots import Robot
from nspi_sym.tasks.frames import exp_map, log_map
from support import THREE_LINK


@pytest.fixture(scope="module")
def robot():
    return Robot.from_urdf(THREE_LINK)


def values(system, task, x, p=None):
    fn = ca.Function(
        "t",
        [system.x, task.params.symbol],
        [task.h, task.target] + ([task.activation] if task.activation is not None else []),
    )
    return [np.asarray(v, dtype=float).ravel() for v in fn(x, task.params.vector(p))]


def test_frame_position_and_relative_position(robot):
    system = robot.system("velocity")
    q = np.array([0.3, -0.5, 0.04])
    task = tasks.frame_position(system, "tip", target=(0.1, 0.2, 0.3))
    h, target = values(system, task, q)
    ref = ca.Function(
        "p", [robot.q], [robot.frame_position("tip"), robot.frame_position("upper"), robot.frame_rotation("upper")]
    )
    p_tip, p_up, R_up = (np.asarray(v) for v in ref(q))
    np.testing.assert_allclose(h, p_tip.ravel(), rtol=1e-15)
    np.testing.assert_array_equal(target, [0.1, 0.2, 0.3])
    default = tasks.frame_position(system, "tip", name="fp")  # target: the position at the neutral q = 0
    np.testing.assert_allclose(values(system, default, q)[1], np.asarray(ref(np.zeros(3))[0]).ravel())
    rel = tasks.relative_position(system, "upper", "tip", expressed_in="a")
    np.testing.assert_allclose(values(system, rel, q)[0], R_up.T @ (p_tip - p_up).ravel(), atol=1e-15)
    rel_w = tasks.relative_position(system, "upper", "tip", name="rw")
    np.testing.assert_allclose(values(system, rel_w, q)[0], (p_tip - p_up).ravel(), atol=1e-15)


def test_log_and_exp_maps_match_scipy():
    rng = np.random.default_rng(0)
    for angle in (0.0, 1e-7, 1e-3, 0.5, 2.0, 3.1):
        axis = rng.normal(size=3)
        w = angle * axis / np.linalg.norm(axis)
        R = Rotation.from_rotvec(w).as_matrix()
        got_R = np.asarray(ca.Function("e", [], [exp_map(ca.SX(w))])()["o0"])
        got_w = np.asarray(ca.Function("l", [], [log_map(ca.SX(R))])()["o0"]).ravel()
        np.testing.assert_allclose(got_R, R, atol=1e-14)
        np.testing.assert_allclose(got_w, w, atol=1e-9 if angle > 3 else 1e-13)
    # the derivative of the log map at the identity is finite (the series branch)
    x = ca.SX.sym("x", 3)
    J = ca.Function("J", [x], [ca.jacobian(log_map(exp_map(x)), x)])
    np.testing.assert_allclose(np.asarray(J([0, 0, 0])), np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.asarray(J([1e-5, -2e-5, 1e-5])), np.eye(3), atol=1e-9)


def test_frame_orientation_error_is_the_rotation_vector(robot):
    system = robot.system("torque")
    target = Rotation.from_rotvec([0.1, -0.4, 0.2]).as_matrix()
    task = tasks.frame_orientation(system, "tool", target=target)
    q = np.array([0.2, 0.7, 0.01])
    R = np.asarray(ca.Function("R", [robot.q], [robot.frame_rotation("tool")])(q))
    h, desired = values(system, task, np.r_[q, 0, 0, 0])
    np.testing.assert_allclose(h, Rotation.from_matrix(target.T @ R).as_rotvec(), atol=1e-12)
    np.testing.assert_array_equal(desired, 0)
    at_target = tasks.frame_orientation(system, "tool", target=R, name="o2")
    np.testing.assert_allclose(values(system, at_target, np.r_[q, 0, 0, 0])[0], 0, atol=1e-12)
    with pytest.raises(ModelError, match="is not a rotation matrix"):
        tasks.frame_orientation(system, "tool", target=2 * np.eye(3))


def _box_distance(x, centre, half):
    z = np.abs(x - centre) - half
    return np.linalg.norm(np.maximum(z, 0)) + min(z.max(), 0)


@pytest.mark.parametrize("obstacle", ["sphere", "box", "plane"])
def test_collision_distance_rows_are_sphere_clearances(robot, obstacle):
    system = robot.system("torque")
    kw = {
        "sphere": {"centre": (0.3, 0.1, 0.4), "radius": 0.12},
        "box": {"centre": (0.3, 0.1, 0.4), "half_extents": (0.1, 0.2, 0.05)},
        "plane": {"normal": (0.0, 1.0, 2.0), "offset": 0.1},
    }[obstacle]
    task = tasks.collision_distance(system, links=["fore", "tool"], obstacle=obstacle, threshold=0.5, **kw)
    spheres = [("fore", c, r) for c, r in robot.collision_spheres("fore")] + [
        ("tool", c, r) for c, r in robot.collision_spheres("tool")
    ]
    place = ca.Function(
        "pl",
        [robot.q, robot.v],
        [
            ca.horzcat(
                *(
                    ca.vertcat(
                        robot.frame_position(k),
                        ca.vec(robot.frame_rotation(k)),
                        robot.frame_jacobian(k)[:3, :] @ robot.v,
                        robot.frame_jacobian(k)[3:, :] @ robot.v,
                    )
                    for k, _, _ in spheres
                )
            )
        ],
    )
    centre = np.array(kw.get("centre", (0, 0, 0)))
    normal = np.array(kw.get("normal", (0, 0, 1))) / np.linalg.norm(kw.get("normal", (0, 0, 1)))

    def dist(y):
        if obstacle == "sphere":
            return np.linalg.norm(y - centre) - kw["radius"]
        if obstacle == "box":
            return _box_distance(y, centre, np.array(kw["half_extents"]))
        return normal @ y - kw["offset"]

    seen = set()
    q = np.array([0.4, -0.3, 0.05])
    for v in (np.array([0.5, -1.0, 0.2]), np.array([0.5, 1.0, 0.2]), np.array([-1.0, 0.3, 0.2])):
        h, target, act = values(system, task, np.r_[q, v])
        assert h.size == len(spheres)
        np.testing.assert_array_equal(target, 0.05)
        P = np.asarray(place(q, v))
        for i, (_, c, r) in enumerate(spheres):
            p, R, pdot, w = P[:3, i], P[3:12, i].reshape(3, 3, order="F"), P[12:15, i], P[15:18, i]
            x = p + R @ c
            xdot = pdot + np.cross(w, R @ c)  # the sphere centre's velocity
            assert h[i] == pytest.approx(dist(x) - r, abs=1e-14)
            # set-based: active within the threshold while approaching
            ddot = (dist(x + 1e-7 * xdot) - dist(x - 1e-7 * xdot)) / 2e-7
            assert act[i] == float(dist(x) - r < 0.5 and ddot < 0)
            seen.add(act[i])
    assert seen == {0.0, 1.0}


def test_collision_distance_at_the_velocity_level_ignores_approach(robot):
    system = robot.system("velocity")
    task = tasks.collision_distance(system, links=["tool"], centre=(0.3, 0.1, 0.4), threshold=10.0)
    h, _, act = values(system, task, np.array([0.4, -0.3, 0.05]))
    np.testing.assert_array_equal(act, 1.0)


def test_collision_distance_errors(robot):
    system = robot.system("torque")
    with pytest.raises(ModelError, match="has no link 'hand'"):
        tasks.collision_distance(system, links=["hand"])
    with pytest.raises(ModelError, match="link 'base' is fixed to the base"):
        tasks.collision_distance(system, links=["base"])
    with pytest.raises(ModelError, match="link 'tip' has no collision geometry; give its spheres"):
        tasks.collision_distance(system, links=["tip"])
    with pytest.raises(ModelError, match="obstacle='cone' must be one of"):
        tasks.collision_distance(system, obstacle="cone")
    with pytest.raises(ModelError, match="radius -1.0"):
        tasks.collision_distance(system, links=["tip"], spheres={"tip": [((0, 0, 0), -1.0)]})
    with pytest.raises(ModelError, match=r"half_extents=\(0.1, 0, 0.1\) must be > 0"):
        tasks.collision_distance(system, obstacle="box", half_extents=(0.1, 0, 0.1))
    given = tasks.collision_distance(system, links=["tip"], spheres={"tip": [((0, 0, 0.01), 0.02)]}, name="c2")
    assert given.dim == 1


def test_joint_limits_rows_and_activation(robot):
    system = robot.system("torque")
    task = tasks.joint_limits(system, margin=0.1)
    # rows: shoulder [-2.5, 2.5] and extend [-0.05, 0.1] (the continuous elbow has none)
    x = np.array([2.1, 0.0, -0.045, 1.0, 0.0, -0.5])  # shoulder 0.4 from its upper limit, extend near its lower
    h, target, act = values(system, task, x)
    np.testing.assert_allclose(h, [0.4, 4.6, 0.145, 0.005])
    np.testing.assert_allclose(target, [0.5, 0.5, 0.015, 0.015])
    np.testing.assert_array_equal(act, [1, 0, 0, 1])
    x_away = x.copy()
    x_away[3:] = [-1.0, 0.0, 0.5]  # moving away from both limits: inactive
    np.testing.assert_array_equal(values(system, task, x_away)[2], 0)
    np.testing.assert_allclose(values(system, task, x, {"joint_limits.margin": 0.05})[1], [0.25, 0.25, 0.0075, 0.0075])
    assert task.clearance is None  # clearances are distances to obstacles (m), not to joint limits
    with pytest.raises(ModelError, match=r"margin=0.6 is a fraction of each joint's range; it must be in \(0, 0.5\)"):
        tasks.joint_limits(system, margin=0.6)
    with pytest.raises(ModelError, match=r"joints \['wrist'\] are not movable joints"):
        tasks.joint_limits(system, joints=["wrist"])
    with pytest.raises(ModelError, match="none of the joints"):
        tasks.joint_limits(system, joints=["elbow"])


def test_posture_default_is_mid_range(robot):
    system = robot.system("acceleration")
    task = tasks.posture(system)
    np.testing.assert_allclose(values(system, task, np.zeros(6))[1], [0.0, 0.0, 0.025])
    sub = tasks.posture(system, target=[0.3], joints=["elbow"], name="p2")
    np.testing.assert_allclose(values(system, sub, np.r_[0.1, 0.7, 0, 0, 0, 0])[0], [0.7])
    with pytest.raises(ModelError, match="centre needs 3 values"):
        tasks.posture(system, target=[0.0, 1.0])


def frame_position_tip(s):
    return tasks.frame_position(s, "tip")


@pytest.mark.parametrize(
    "build",
    [
        frame_position_tip,
        lambda s: tasks.frame_orientation(s, "tip"),
        lambda s: tasks.relative_position(s, "upper", "tip"),
        lambda s: tasks.collision_distance(s),
        tasks.joint_limits,
        tasks.posture,
    ],
    ids=["frame_position", "frame_orientation", "relative_position", "collision_distance", "joint_limits", "posture"],
)
def test_robot_tasks_need_a_robot_system(build):
    # frame_position and posture also take a planar arm (tests/tasks/test_task_names.py), not a unicycle
    with pytest.raises(ModelError, match="is not a robot model; build it with nspi_sym.robots.Robot"):
        build(ns.models.unicycle() if build in (tasks.posture, frame_position_tip) else ns.models.planar_arm(3))


def test_frame_tasks_name_an_unknown_or_missing_link(robot):
    system = robot.system("velocity")
    with pytest.raises(ModelError, match="has no link 'hand'"):
        tasks.frame_position(system, "hand")
    with pytest.raises(ModelError, match="give link=..., one of"):
        tasks.frame_orientation(system)
    with pytest.raises(ModelError, match="link_a and link_b are both 'tip'"):
        tasks.relative_position(system, "tip", "tip")


# ----------------------------------------------------------------------------- the Panda

from support.robots import needs_erd, robot_path  # noqa: E402


@needs_erd
def test_panda_hand_hierarchy_derives_at_the_torque_level():
    """Joint limits > collision > hand position > posture on the Panda (fingers locked): Λ = J M⁻¹ for the hand."""
    panda = Robot.from_urdf(
        robot_path("panda_description/urdf/panda_collision.urdf"),
        locked_joints={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02},
    )
    system = panda.system("torque")
    hand = tasks.frame_position(system, "panda_hand", target=(0.4, 0.3, 0.5))
    h = ns.Hierarchy(
        system,
        [
            (tasks.joint_limits(system, margin=0.05), ns.PD(kp=10, kd=5)),
            (
                tasks.collision_distance(system, links=["panda_link5", "panda_hand"], centre=(0.45, 0, 0.45)),
                ns.PD(kp=10, kd=5),
            ),
            (hand, ns.PD(kp=10, kd=5)),
            (tasks.posture(system), ns.PD(kp=1, kd=2)),
        ],
    )
    terms = h.level("frame_position").terms
    x = np.r_[panda.neutral() + 0.1, 0.2 * np.ones(7)]
    p = terms.params.vector()
    JM = ca.Function("JM", [panda.q], [panda.frame_jacobian("panda_hand")[:3, :], panda.mass_matrix()])
    J, M = (np.asarray(a) for a in JM(x[:7]))
    np.testing.assert_allclose(np.asarray(terms.Lambda(x, p)), J @ np.linalg.inv(M), rtol=1e-10, atol=1e-12)
    u = np.asarray(
        h.control_function()(x, h.initial_memory(x, h.parameter_vector()), np.zeros(h.n_v), h.parameter_vector())[0]
    ).ravel()
    assert u.shape == (7,) and np.all(np.isfinite(u))


@needs_erd
def test_panda_mesh_links_need_spheres():
    panda = Robot.from_urdf(robot_path("panda_description/urdf/panda.urdf"))
    with pytest.raises(ModelError, match="link 'panda_link1': cannot fit spheres to a mesh"):
        tasks.collision_distance(panda.system("velocity"))


def test_smooth_activation_and_approach_off(robot):
    system = robot.system("torque")
    x_away = np.array([2.1, 0.0, -0.045, -1.0, 0.0, 0.5])  # near two limits, moving away from both
    hard = tasks.joint_limits(system, margin=0.1, approach=None)
    np.testing.assert_array_equal(values(system, hard, x_away)[2], [1, 0, 0, 1])  # the margin alone decides
    smooth = tasks.joint_limits(system, margin=0.1, activation="smooth", sharpness=50.0, name="js")
    act = values(system, smooth, x_away)[2]
    assert np.all((act > 0) & (act < 1)) and smooth.smooth
    always = tasks.collision_distance(system, links=["tool"], activation="always", name="ca")
    assert always.activation is None


def _panda_reach(metric: bool):
    panda = Robot.from_urdf(
        robot_path("panda_description/urdf/panda.urdf"),
        locked_joints={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02},
    )
    system = panda.system("torque")
    q0 = panda.neutral()
    hand_at = np.asarray(ca.Function("p", [panda.q], [panda.frame_position("panda_hand")])(q0)).ravel()
    hand = tasks.frame_position(system, "panda_hand", target=tuple(hand_at + [0.2, 0.2, -0.15]))  # 0.32 m away
    levels = [(hand, ns.PD(kp=25, kd=10)), (tasks.posture(system), ns.PD(kp=1, kd=2))]
    h = ns.Hierarchy(system, levels, metric=panda.mass_matrix() if metric else None, name=f"panda_metric_{metric}")
    return panda, h, np.r_[q0, np.zeros(panda.nv)]


@needs_erd
def test_the_torque_level_needs_the_dynamically_consistent_inverse_on_a_redundant_arm():
    # The torque of least norm, (J M⁻¹)⁺ r, drives the Panda's light wrist joints without bound;
    # Khatib's Jᵀ(J M⁻¹ Jᵀ)⁻¹ r (metric = M) reaches the target with moderate joint speeds.
    panda, plain, x0 = _panda_reach(metric=False)
    with pytest.raises(FloatingPointError, match="step 168"):
        ns.simulate(plain, x0, 2.0, 0.002, method="rk4")
    panda, consistent, x0 = _panda_reach(metric=True)
    res = ns.simulate(consistent, x0, 2.0, 0.002, method="rk4")
    assert res.final_errors[0] < 2e-4  # m
    assert np.abs(res.x[:, panda.nq :]).max() < 5.0  # rad/s


@needs_erd
def test_the_dynamically_consistent_hierarchy_keeps_strict_priority_and_is_khatibs_inverse():
    panda, h, _ = _panda_reach(metric=True)
    rng = np.random.default_rng(3)
    fn = h.function("terms", [h.levels[0].Lambda, h.levels[1].N, h.levels[0].u, h.levels[0].delta])
    JM = ca.Function("JM", [panda.q], [panda.frame_jacobian("panda_hand")[:3, :], panda.mass_matrix()])
    p = h.parameter_vector()
    for _ in range(5):
        q = panda.neutral() + rng.uniform(-0.4, 0.4, panda.nq)
        x = np.r_[q, rng.normal(0, 0.5, panda.nv)]
        Lam, N2, u1, delta = (np.asarray(a) for a in fn(x, h.initial_memory(x, p), np.zeros(h.n_v), p))
        assert np.abs(Lam @ N2).max() < 1e-9 * max(1.0, np.abs(Lam).max())  # level 2 cannot move level 1
        J, M = (np.asarray(a) for a in JM(q))
        r = Lam @ u1  # the level's demanded task acceleration minus δ, as realised
        khatib = J.T @ np.linalg.solve(J @ np.linalg.solve(M, J.T), r)
        np.testing.assert_allclose(u1, khatib, rtol=1e-8, atol=1e-10)
