"""The contact-frame tasks: values, targets and errors (their derived terms are checked by finite
differences through tests/support/derive_cases.py)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import derive, tasks
from nspi_sym.errors import ConfigError, ModelError
from nspi_sym.robots import Robot
from support.contact import SOLO, SOLO_FEET, built, random_state
from support.robots import THREE_LINK, needs_erd


@pytest.fixture(scope="module")
def arm():
    return Robot.from_urdf(THREE_LINK).system("torque")


def _value(system, expr, q):
    return np.asarray(ca.Function("v", [system.robot.q], [expr])(q), float).ravel()


def test_contact_frames_stack_positions_and_orientation_errors(arm):
    robot = arm.robot
    q0 = np.array([0.3, -0.2, 0.05])
    task = tasks.contact_frames(arm, ["tip", ("tool", "flat")], q0=q0)
    assert task.dim == 9 and task.name == "contact_frames"
    assert task.params.names == [
        "contact_frames_tip_position.target",
        "contact_frames_tool_position.target",
        "contact_frames_tool_orientation.target",
    ]
    targets = task.params.vector()
    np.testing.assert_allclose(targets[0:3], _value(arm, robot.frame_position("tip"), q0), atol=1e-15)
    np.testing.assert_allclose(targets[3:6], _value(arm, robot.frame_position("tool"), q0), atol=1e-15)
    fn = ca.Function("h", [arm.x, task.params.symbol], [task.h - task.target])
    held = np.asarray(fn(np.concatenate([q0, np.zeros(3)]), targets), float).ravel()
    assert np.abs(held).max() <= 1e-12  # at q0 every row is on target
    moved = np.asarray(fn(np.concatenate([q0 + 0.1, np.zeros(3)]), targets), float).ravel()
    assert np.abs(moved[6:9]).max() > 1e-3  # the tool turned: its orientation rows see it


def test_support_center_is_the_com_minus_the_mean_of_the_feet(arm):
    robot = arm.robot
    task = tasks.support_center(arm, feet=["upper", "tool", "tip"], target=(0.1, 0.0))
    q = np.array([0.4, 0.3, 0.02])
    feet = np.array([_value(arm, robot.frame_position(f), q) for f in ("upper", "tool", "tip")])
    expected = _value(arm, robot.center_of_mass(), q)[0:2] - feet[:, 0:2].mean(axis=0)
    np.testing.assert_allclose(_value(arm, task.h, q), expected, atol=1e-14)
    np.testing.assert_array_equal(task.params.vector(), [0.1, 0.0])


@needs_erd
def test_contact_frames_rows_are_the_contact_dynamics_rows():
    """On the acceleration-level floating base, σ̈ = J̇_c v + J_c v̇ of the point feet: the task's Λ and δ
    are ContactDynamics' J_c and J̇_c v, so the task at the top of a hierarchy holds the same contacts."""
    dyn = built(SOLO, SOLO_FEET)
    s = dyn.robot.system("acceleration")
    task = tasks.contact_frames(s, SOLO_FEET)
    terms = derive(s, task.h, task.params, name=task.name)
    fn = ca.Function("t", [s.x, task.params.symbol], [terms.expr["Lambda"], terms.expr["delta"], dyn.Jc, dyn.drift])
    rng = np.random.default_rng(2)
    for _ in range(5):
        q, v, _ = random_state(dyn.robot, rng)
        lam, delta, J, drift = (np.asarray(o, float) for o in fn(np.concatenate([q, v]), task.params.vector()))
        np.testing.assert_allclose(lam, J, rtol=0, atol=1e-12)
        np.testing.assert_allclose(delta, drift, rtol=0, atol=1e-10)


@needs_erd
def test_a_standing_solo_keeps_its_com_over_its_feet():
    """support_center on the contact-consistent Solo: its Λ has full rank 2 when the feet are held."""
    dyn = built(SOLO, SOLO_FEET)
    task = tasks.support_center(dyn.system, SOLO_FEET)
    terms = derive(dyn.system, task.h, task.params, name=task.name)
    q = dyn.robot.neutral()
    q[7:] = [0.0, 0.8, -1.6] * 4
    lam = np.asarray(ca.Function("L", [dyn.system.x], [terms.expr["Lambda"]])(np.concatenate([q, np.zeros(18)])))
    assert lam.shape == (2, 12) and np.linalg.matrix_rank(lam, tol=1e-8) == 2


def test_contact_tasks_name_bad_arguments(arm):
    with pytest.raises(ModelError, match=r"contact_frames: give contacts="):
        tasks.contact_frames(arm)
    with pytest.raises(ModelError, match=r"contact_frames: robot .* has no frame 'tipp'; close frame names: \['tip'\]"):
        tasks.contact_frames(arm, ["tipp"])
    with pytest.raises(ConfigError, match=r"contact_frames: q0 has shape \(2,\); give 3 numbers \(\['shoulder'"):
        tasks.contact_frames(arm, ["tip"], q0=[0.0, 0.0])
    with pytest.raises(ModelError, match=r"support_center: feet='tip' must be a list of frame names"):
        tasks.support_center(arm, feet="tip")
    with pytest.raises(ModelError, match=r"target=\(1.0,\) must be 2 numbers"):
        tasks.support_center(arm, feet=["tip"], target=(1.0,))
    with pytest.raises(ModelError, match=r"not a robot model"):
        tasks.support_center(ns.models.unicycle(), feet=["tip"])


@needs_erd
def test_support_polygon_rows_are_the_signed_edge_distances_and_their_minimum_the_margin():
    """Solo12 on its four feet: the rows are brute-force NumPy signed distances of the CoM's ground
    projection to the edges of the feet's quadrilateral, taken counter-clockwise (by angle about
    its centre) as at q0; inside, the smallest is support_polygon_margin."""
    from nspi_sym.robots.contact import support_polygon_margin

    dyn = built(SOLO, SOLO_FEET)
    s, robot = dyn.system, dyn.robot
    task = tasks.support_polygon(s, SOLO_FEET, margin=0.04, q0=dyn.q0)
    assert task.dim == 4 and task.params.vector().tolist() == [0.04]
    f = ca.Function("f", [s.x], [task.h, robot.center_of_mass()] + [robot.frame_position(k) for k in SOLO_FEET])
    start = np.array([np.asarray(o, float).ravel()[:2] for o in f(np.concatenate([dyn.q0, np.zeros(robot.nv)]))[2:]])
    centre = start.mean(axis=0)
    order = np.argsort(np.arctan2(*(start - centre).T[::-1]))  # counter-clockwise at q0
    rng = np.random.default_rng(4)
    inside = 0
    for _ in range(20):
        q, v, _ = random_state(robot, rng)
        q[3:7], q[7:] = dyn.q0[3:7], dyn.q0[7:] + rng.uniform(-0.3, 0.3, robot.n_joints)  # upright, near the stance
        h, com, *p = (np.asarray(o, float).ravel() for o in f(np.concatenate([q, v])))
        pts, c = np.array([pi[:2] for pi in p])[order], com[:2]
        edges = [(k, (k + 1) % 4) for k in range(4)]
        signed = [
            ((pts[j] - pts[i])[0] * (c - pts[i])[1] - (pts[j] - pts[i])[1] * (c - pts[i])[0])
            / np.linalg.norm(pts[j] - pts[i])
            for i, j in edges
        ]
        np.testing.assert_allclose(np.sort(h), np.sort(signed), rtol=0, atol=1e-12)
        if np.all(h > 0):
            inside += 1
            assert h.min() == pytest.approx(support_polygon_margin(pts, c), abs=1e-12)
    assert inside >= 3


@needs_erd
def test_support_polygon_rows_act_near_their_edge_and_when_approaching():
    feet = ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]
    dyn = built(SOLO, feet)
    s = dyn.system
    loose = tasks.support_polygon(s, feet, margin=10.0, approach=None)  # every row inside a 10 m margin
    tight = tasks.support_polygon(s, feet, margin=1e-6, approach=None)  # no row that close at the start
    x0 = np.concatenate([dyn.q0, np.zeros(dyn.robot.nv)])
    a = ca.Function("a", [s.x, loose.params.symbol, tight.params.symbol], [loose.activation, tight.activation])
    on, off = (np.asarray(o, float).ravel() for o in a(x0, loose.params.vector(), tight.params.vector()))
    assert loose.dim == 4 and np.all(on == 1.0) and np.all(off == 0.0)
    approaching = tasks.support_polygon(s, feet, margin=10.0)  # at rest nothing approaches an edge
    act = ca.Function("b", [s.x, approaching.params.symbol], [approaching.activation])(x0, approaching.params.vector())
    assert np.all(np.asarray(act) == 0.0)


def test_support_polygon_needs_three_feet_that_span_a_polygon(arm):
    with pytest.raises(
        ModelError, match=r"support_polygon: feet=\['upper', 'tip'\] must be at least three frame names"
    ):
        tasks.support_polygon(arm, feet=["upper", "tip"])
    with pytest.raises(ModelError, match=r"support_polygon: approach='heading' must be 'velocity'"):
        tasks.support_polygon(arm, feet=["upper", "tool", "tip"], approach="heading")
