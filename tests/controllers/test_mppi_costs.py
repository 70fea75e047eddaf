"""MPPI's cost on an arm: joint-limit margins charged where the limit rows are active."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from nspi_sym.campaigns.trial import build_setup
from nspi_sym.controllers.mppi import mppi_costs


@pytest.fixture(scope="module")
def panda():
    return build_setup("panda-reach", "pd", {})


def running_cost(setup, **weights):
    L, _, params = mppi_costs(setup, goal_weight=0.0, terminal_weight=0.0, margin=0.0, **weights)
    x = setup.hierarchy.system.x
    fn = ca.Function("L", [x, *(p.symbol for p in params)], [L])
    return lambda state: float(fn(state, *(p.default for p in params)))


def test_a_joint_limit_is_charged_within_its_margin_while_approaching(panda):
    """L = w_o Σ (a ⊙ (σ_d − σ))² of the joint-limit rows (margin 0 silences the wall's
    penalty, the other weights are 0): (m·range − (u − q))² on joint 1's upper row when q is
    within the margin and moving toward u; nothing when it moves away or is outside the margin."""
    robot = panda.hierarchy.system.robot
    lo, hi = robot.lower_limits, robot.upper_limits
    fraction = panda.values["limit_margin"]
    L = running_cost(panda, obstacle_weight=2.0, task_weight=0.0)
    q = np.array(panda.x0[: robot.nq], dtype=float)
    assert L(panda.x0) == 0.0  # the start is inside every margin and at rest
    q[0] = hi[0] - 0.25 * fraction * (hi[0] - lo[0])  # a quarter of the margin left
    toward, away = np.zeros(robot.nv), np.zeros(robot.nv)
    toward[0], away[0] = 0.3, -0.3
    expected = 2.0 * (fraction * (hi[0] - lo[0]) - (hi[0] - q[0])) ** 2
    assert L(np.concatenate([q, toward])) == pytest.approx(expected, rel=1e-12)
    assert L(np.concatenate([q, away])) == 0.0


def test_other_tasks_keep_their_weight(panda):
    """The posture task (no activation) is charged w_t ‖σ_d − σ‖², the limits not by w_t."""
    robot = panda.hierarchy.system.robot
    L = running_cost(panda, obstacle_weight=0.0, task_weight=3.0)
    x = np.array(panda.x0, dtype=float)
    x[1] += 0.2
    x[robot.nq] = 0.5
    assert L(x) == pytest.approx(3.0 * 0.2**2, rel=1e-12)
