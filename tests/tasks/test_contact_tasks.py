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
