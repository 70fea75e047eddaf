"""Contact-consistent dynamics (:class:`nspi_sym.robots.ContactDynamics`) against Pinocchio.

At 20 seeded random states (base in [−1, 1]³ with a uniform random unit quaternion, joints inside
their limits, v in [−1, 1], τ in [−5, 5] N·m) of Solo12 on its four point feet and Talos on its two
flat soles, v̇ and the contact forces λ equal Pinocchio's constrained forward dynamics
(``forwardDynamics`` with Pinocchio's own LOCAL_WORLD_ALIGNED contact Jacobian and classical
acceleration drift, a KKT solve), ‖ours − pin‖_∞ / max(‖pin‖_∞, 1) ≤ 1e-9, and J_c v̇ + J̇_c v = 0
to 1e-9 for any τ. The Baumgarte terms equal Pinocchio's ``constraintDynamics`` with
``RigidConstraintModel`` s and their Baumgarte corrector (point contacts) and the documented
a_c* = −K_d J_c v − K_p e (flat contacts, e from Pinocchio's placements).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from nspi_sym.errors import ConfigError, ModelError
from nspi_sym.robots import ContactDynamics, Robot
from support.contact import SOLO, SOLO_FEET, TALOS, TALOS_SOLES, FreeFlyer, built, random_state
from support.robots import THREE_LINK, needs_erd, pin, rel_err, robot_path

TOL = 1e-9
N_STATES = 20

ROBOTS = [
    pytest.param(SOLO, SOLO_FEET, id="solo12-4-point-feet"),
    pytest.param(TALOS, TALOS_SOLES, id="talos-2-flat-soles"),
]


def _terms(dyn: ContactDynamics) -> ca.Function:
    s = dyn.system
    return ca.Function("terms", [s.x, s.u, s.params.symbol], [dyn.vdot, dyn.forces, dyn.contact_acceleration])


@needs_erd
@pytest.mark.parametrize(("rel", "contacts"), ROBOTS)
def test_constrained_dynamics_match_pinocchio(rel, contacts):
    dyn = built(rel, contacts)
    robot, ref = dyn.robot, FreeFlyer(rel, dyn.robot)
    fn, p = _terms(dyn), dyn.system.params.vector()
    rng = np.random.default_rng(11)
    worst = {"vdot": 0.0, "forces": 0.0, "contact_acceleration": 0.0}
    for _ in range(N_STATES):
        q, v, tau = random_state(robot, rng)
        vdot, lam, acc = (np.asarray(o, float).ravel() for o in fn(np.concatenate([q, v]), tau, p))
        qp, vp, tp = ref.state(q, v, tau)
        J, drift = ref.contact_terms(qp, vp, dyn.contacts)
        ddq = pin.forwardDynamics(ref.model, ref.data, qp, vp, tp, J, drift)
        worst["vdot"] = max(worst["vdot"], rel_err(vdot, ddq[ref.iv]))
        worst["forces"] = max(worst["forces"], rel_err(lam, ref.data.lambda_c))
        worst["contact_acceleration"] = max(worst["contact_acceleration"], rel_err(acc, np.zeros_like(acc)))
    bad = {k: v for k, v in worst.items() if not v <= TOL}
    assert not bad, f"{rel}: above {TOL}: {bad}"


@needs_erd
def test_no_torque_moves_the_contacts():
    """J_c G_c = 0: the contact accelerations are 0 for any τ, also far beyond the effort limits."""
    dyn = built(SOLO, SOLO_FEET)
    s, nq = dyn.system, dyn.robot.nq
    JG = ca.Function("JG", [s.x], [ca.mtimes(dyn.Jc, s.G[nq:, :])])
    acc = dyn.acceleration_function()
    rng = np.random.default_rng(5)
    for _ in range(N_STATES):
        q, v, _ = random_state(dyn.robot, rng)
        x = np.concatenate([q, v])
        assert np.abs(np.asarray(JG(x))).max() <= TOL
        for scale in (1.0, 1e3):
            out = acc(x=x, u=scale * rng.normal(size=s.nu), p=[])
            assert np.abs(np.asarray(out["contact"])).max() <= TOL * max(1.0, scale)


@needs_erd
def test_point_contact_baumgarte_matches_pinocchios_corrector():
    """a_c* = −K_d J_c v − K_p (p − p*) is Pinocchio's Baumgarte corrector of 3-D LOCAL_WORLD_ALIGNED
    ``RigidConstraintModel`` s anchored at the feet's positions at q0, at states around q0."""
    rng = np.random.default_rng(2)
    robot = Robot.from_urdf(robot_path(SOLO), floating_base=True)
    q0, _, _ = random_state(robot, rng)
    kp, kd = 30.0, 7.0
    dyn = ContactDynamics(robot, SOLO_FEET, q0=q0, baumgarte=(kp, kd))
    assert dyn.params.names == [f"contact.{f}.position" for f in SOLO_FEET]
    ref = FreeFlyer(SOLO, robot)
    model, data = ref.model, ref.data
    pin.framesForwardKinematics(model, data, ref.state(q0, np.zeros(robot.nv), np.zeros(12))[0])
    models, datas = pin.StdVec_RigidConstraintModel(), pin.StdVec_RigidConstraintData()
    for foot in SOLO_FEET:
        frame = model.frames[ref.frame(foot)]
        cm = pin.RigidConstraintModel(
            pin.ContactType.CONTACT_3D,
            model,
            frame.parentJoint,
            frame.placement,
            0,
            data.oMf[ref.frame(foot)],
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
        )
        cm.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(kp, kd))
        models.append(cm)
        datas.append(cm.createData())
    pin.initConstraintDynamics(model, data, models, datas)
    fn, p = _terms(dyn), dyn.system.params.vector()
    for _ in range(N_STATES):
        q = q0.copy()
        q[:3] += rng.uniform(-0.05, 0.05, 3)
        q[7:] += rng.uniform(-0.1, 0.1, 12)
        v, tau = rng.uniform(-1, 1, robot.nv), rng.uniform(-5, 5, 12)
        vdot, lam, _ = (np.asarray(o, float).ravel() for o in fn(np.concatenate([q, v]), tau, p))
        qp, vp, tp = ref.state(q, v, tau)
        ddq = pin.constraintDynamics(model, data, qp, vp, tp, models, datas, pin.ProximalSettings(1e-14, 0.0, 1))
        assert rel_err(vdot, ddq[ref.iv]) <= TOL
        assert rel_err(lam, data.lambda_c) <= TOL


@needs_erd
def test_flat_contact_baumgarte_pulls_position_and_orientation_back():
    """On Talos's soles J_c v̇ + J̇_c v = −K_d J_c v − K_p e, e = (p − p*; ½ vee(R R*ᵀ − R* Rᵀ)) from
    Pinocchio's placements; moving the anchor parameters moves the target accordingly."""
    rng = np.random.default_rng(4)
    robot = Robot.from_urdf(robot_path(TALOS), floating_base=True)
    q0 = robot.neutral()
    kp, kd = 50.0, 10.0
    dyn = ContactDynamics(robot, TALOS_SOLES, q0=q0, baumgarte=(kp, kd))
    ref = FreeFlyer(TALOS, robot)
    acc, pset = dyn.acceleration_function(), dyn.system.params
    anchors = {}
    for frame, _ in TALOS_SOLES:
        turn = rng.normal(size=3) * 0.1
        R = pin.exp3(turn)
        anchors[frame] = (rng.uniform(-0.1, 0.1, 3), R)
    values = {}
    for frame, (p_star, R_star) in anchors.items():
        values[f"contact.{frame}.position"] = p_star
        values[f"contact.{frame}.orientation"] = R_star.ravel()
    p = pset.vector(values)
    for _ in range(5):
        q, v, tau = random_state(robot, rng)
        out = acc(x=np.concatenate([q, v]), u=tau, p=p)
        qp, vp, _ = ref.state(q, v, tau)
        J, _ = ref.contact_terms(qp, vp, dyn.contacts)
        errors = []
        for frame, (p_star, R_star) in anchors.items():
            M = ref.data.oMf[ref.frame(frame)]
            W = M.rotation @ R_star.T
            errors += [
                M.translation - p_star,
                0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]),
            ]
        expected = -kd * J @ vp - kp * np.concatenate(errors)
        assert rel_err(np.asarray(out["contact"]).ravel(), expected) <= TOL


def test_the_baumgarte_error_grows_as_the_frames_move_away():
    """d/dt e = J_c v at the anchors (central difference along q ⊕ v t): the position and the
    orientation error rows rise with the frame's velocity rows, so −K_p e − K_d J_c v pulls them back."""
    robot = Robot.from_urdf(THREE_LINK.read_text().replace('<link name="base">', _BASE_MASS, 1), floating_base=True)
    rng = np.random.default_rng(7)
    q0 = np.concatenate([[0.1, -0.2, 0.3], [0.0, 0.0, np.sin(0.2), np.cos(0.2)], [0.3, -0.4, 0.02]])
    dyn = ContactDynamics(robot, [("tool", "flat")], q0=q0, baumgarte=(1.0, 0.0))
    s = dyn.system
    error = ca.Function("e", [s.x, s.params.symbol], [-dyn.target_acceleration])  # K_p = 1, K_d = 0: −e
    step = ca.Function("step", [robot.q, robot.v], [robot.integrate(robot.q, robot.v)])
    J = np.asarray(ca.Function("J", [robot.q], [dyn.Jc])(q0), float)
    p, h = s.params.vector(), 1e-5
    for _ in range(5):
        v = rng.normal(size=robot.nv)
        e = [
            np.asarray(error(np.concatenate([np.asarray(step(q0, k * h * v)).ravel(), v]), p)).ravel() for k in (1, -1)
        ]
        assert rel_err((e[0] - e[1]) / (2 * h), J @ v) <= 1e-8


@needs_erd
def test_the_system_is_the_robots_torque_system_held_by_its_contacts():
    dyn = built(SOLO, SOLO_FEET)
    s, robot = dyn.system, dyn.robot
    assert (s.nx, s.nu, s.control, s.robot, s.contacts) == (37, 12, "torque", robot, dyn)
    assert dyn.rows == 12 and dyn.row_names[:3] == ["FL_FOOT.fx", "FL_FOOT.fy", "FL_FOOT.fz"]
    assert s.groups == robot.system("torque").groups
    rng = np.random.default_rng(8)
    q, v, tau = random_state(robot, rng)
    x = np.concatenate([q, v])
    dx = 0.01 * np.asarray(s.dynamics_function()(x, tau, []), float).ravel()
    free = robot.system("torque")
    np.testing.assert_array_equal(np.asarray(s.retract(x, dx)), np.asarray(free.retract(x, dx)))
    lam = dyn.forces_at(x, tau)
    np.testing.assert_allclose(lam, np.asarray(dyn.force_function()(x, tau, [])).ravel(), rtol=0, atol=0)
    assert "ContactDynamics('solo'" in repr(dyn)


@needs_erd
def test_the_contact_forces_carry_the_robot_newtons_law():
    """Σ_i f_i = m (c̈ − g) at v = 0 (c̈ = J_com v̇ there): the feet carry the weight and accelerate the CoM."""
    dyn = built(SOLO, SOLO_FEET)
    robot, s = dyn.robot, dyn.system
    mass = sum(link.inertial.mass for link in robot.description.links.values() if link.inertial is not None)
    com_acc = ca.mtimes(robot.center_of_mass_jacobian(), dyn.vdot)
    fn = ca.Function("newton", [s.x, s.u], [com_acc, sum(dyn.forces[3 * k : 3 * k + 3] for k in range(4))])
    rng = np.random.default_rng(6)
    for _ in range(N_STATES):
        q, _, tau = random_state(robot, rng)
        c_acc, total = (np.asarray(o, float).ravel() for o in fn(np.concatenate([q, np.zeros(robot.nv)]), tau))
        assert rel_err(total, mass * (c_acc - np.array([0.0, 0.0, -9.81]))) <= TOL


@needs_erd
@pytest.mark.slow
def test_the_compiled_force_function_gives_the_same_forces(monkeypatch):
    monkeypatch.delenv("NSPI_SYM_NO_COMPILE", raising=False)
    dyn = built(SOLO, SOLO_FEET)
    compiled, plain = dyn.force_function(compiled=True), dyn.force_function()
    assert compiled is not plain
    rng = np.random.default_rng(12)
    for _ in range(5):
        q, v, tau = random_state(dyn.robot, rng)
        x = np.concatenate([q, v])
        assert rel_err(np.asarray(compiled(x, tau, [])), np.asarray(plain(x, tau, []))) <= 1e-12


# ----------------------------------------------------------------------------- bad input


@needs_erd
def test_an_unknown_contact_frame_is_named_with_close_names():
    robot = Robot.from_urdf(robot_path(SOLO), floating_base=True)
    with pytest.raises(ModelError, match=r"no frame 'FL_FOT'.*'FL_FOOT'"):
        ContactDynamics(robot, ["FL_FOT", "FR_FOOT"])


@needs_erd
def test_contacts_that_over_constrain_the_robot_are_named():
    robot = Robot.from_urdf(robot_path(SOLO), floating_base=True)
    # the foot is fixed to the lower leg: its rows repeat the flat contact's
    with pytest.raises(ModelError, match=r"rank 6 < 9 .*\['FL_FOOT.fx', 'FL_FOOT.fy', 'FL_FOOT.fz'\]"):
        ContactDynamics(robot, [("FL_LOWER_LEG", "flat"), "FL_FOOT"])
    with pytest.raises(ModelError, match=r"24 rows but the robot has only n_v = 18"):
        ContactDynamics(robot, [(f, "flat") for f in SOLO_FEET])


def test_a_robot_without_inertials_cannot_have_contact_dynamics():
    text = THREE_LINK.read_text()
    while "<inertial>" in text:
        start = text.index("<inertial>")
        text = text[:start] + text[text.index("</inertial>", start) + len("</inertial>") :]
    robot = Robot.from_urdf(text, floating_base=True)
    with pytest.raises(ModelError, match=r"contact dynamics need the robot's masses and inertias: .*inertial"):
        ContactDynamics(robot, ["tip"])


def test_contacts_need_a_floating_base_and_well_formed_arguments():
    fixed = Robot.from_urdf(THREE_LINK)
    with pytest.raises(ModelError, match=r"floating-base robot.*floating_base=True"):
        ContactDynamics(fixed, ["tip"])
    robot = Robot.from_urdf(THREE_LINK.read_text().replace('<link name="base">', _BASE_MASS, 1), floating_base=True)
    with pytest.raises(ConfigError, match=r"kind='line'.*\['point', 'flat'\]"):
        ContactDynamics(robot, [("tip", "line")])
    with pytest.raises(ConfigError, match=r"\['tip'\] given more than once"):
        ContactDynamics(robot, ["tip", "tip"])
    with pytest.raises(ConfigError, match=r"non-empty list"):
        ContactDynamics(robot, [])
    with pytest.raises(ConfigError, match=r"q0 has shape \(3,\); give 10 numbers"):
        ContactDynamics(robot, ["tip"], q0=[0, 0, 0])
    with pytest.raises(ConfigError, match=r"baumgarte\[1\]=-1.0 must be a finite number >= 0 \(K_d"):
        ContactDynamics(robot, ["tip"], baumgarte=(10.0, -1.0))
    with pytest.raises(ConfigError, match=r"baumgarte=10.0 must be None or a pair"):
        ContactDynamics(robot, ["tip"], baumgarte=10.0)


_BASE_MASS = (
    '<link name="base"><inertial><mass value="3.0"/>'
    '<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial>'
)
