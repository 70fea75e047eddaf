"""Contact metrics of :class:`nspi_sym.robots.ContactDynamics` against brute-force NumPy versions:
normal forces and friction-cone margins from λ(x, τ), and the CoM's margin inside the support polygon.
"""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest

from nspi_sym.errors import ConfigError, ModelError
from nspi_sym.robots import support_polygon_margin
from support.contact import SOLO, SOLO_FEET, TALOS, TALOS_SOLES, built, random_state
from support.robots import needs_erd

MU = 0.7


def brute_force_margin(points: np.ndarray, c: np.ndarray) -> float:
    """Inside: c lies in some triangle of the points; the boundary: every pair (i, j) with all points on
    one side of the line through them; the margin is ± the distance to the nearest boundary segment."""
    n = len(points)

    def side(a, b, p):
        return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])

    def in_triangle(a, b, d):
        s = [side(a, b, c), side(b, d, c), side(d, a, c)]
        return all(v >= 0 for v in s) or all(v <= 0 for v in s)

    def seg(a, b):
        t = np.clip((c - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1) if np.any(b != a) else 0.0
        return np.linalg.norm(c - (a + t * (b - a)))

    inside = any(in_triangle(*points[list(t)]) for t in itertools.combinations(range(n), 3))
    edges = [
        (i, j)
        for i, j in itertools.combinations(range(n), 2)
        if all(side(points[i], points[j], points[k]) >= -1e-12 for k in range(n))
        or all(side(points[i], points[j], points[k]) <= 1e-12 for k in range(n))
    ]
    d = min(seg(points[i], points[j]) for i, j in edges)
    area = any(abs(side(*points[list(t)])) > 1e-12 for t in itertools.combinations(range(n), 3))
    return d if inside and area else -d


def test_support_polygon_margin_matches_the_brute_force_one():
    rng = np.random.default_rng(3)
    for k in range(300):
        points = rng.uniform(-1, 1, (int(rng.integers(3, 8)), 2))
        c = rng.uniform(-1.3, 1.3, 2) if k % 3 else points.mean(axis=0)
        assert abs(support_polygon_margin(points, c) - brute_force_margin(points, c)) <= 1e-12


def test_support_polygon_margin_of_a_square_and_of_degenerate_supports():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]])  # an inner point is no vertex
    assert support_polygon_margin(square, [0.5, 0.5]) == pytest.approx(0.5)
    assert support_polygon_margin(square, [0.9, 0.3]) == pytest.approx(0.1)
    assert support_polygon_margin(square, [2.0, 0.5]) == pytest.approx(-1.0)
    assert support_polygon_margin(square, [2.0, 2.0]) == pytest.approx(-np.sqrt(2))
    # two feet: a segment has no inside; one foot: a point
    assert support_polygon_margin([[0, 0], [1, 0]], [0.5, 0.0]) == 0.0
    assert support_polygon_margin([[0, 0], [1, 0]], [0.5, 0.3]) == pytest.approx(-0.3)
    assert support_polygon_margin([[0, 0]], [0.3, 0.4]) == pytest.approx(-0.5)
    with pytest.raises(ConfigError, match=r"points has shape \(3,\)"):
        support_polygon_margin([0, 1, 2], [0, 0])


@needs_erd
def test_force_metrics_match_numpy_on_lambda():
    """f_n = λ_z per contact, μ f_n − ‖(λ_x, λ_y)‖, min over the steps and the count of steps that break
    them; the support margin of Solo's CoM over its feet against the brute-force polygon."""
    dyn = built(SOLO, SOLO_FEET)
    robot = dyn.robot
    rng = np.random.default_rng(9)
    xs, us = [np.concatenate([robot.neutral(), np.zeros(robot.nv)])], [np.zeros(robot.n_joints)]  # standing, τ = 0
    for _ in range(11):
        q, v, tau = random_state(robot, rng)
        xs.append(np.concatenate([q, v]))
        us.append(tau)
    xs, us = np.array(xs), np.array(us)
    m = dyn.metrics(xs, us, mu=MU)
    lam = np.array([dyn.forces_at(x, u) for x, u in zip(xs, us)]).reshape(len(xs), 4, 3)
    normal = lam[:, :, 2]
    margin = MU * normal - np.hypot(lam[:, :, 0], lam[:, :, 1])
    np.testing.assert_allclose(m["normal_force"], normal, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(m["friction_margin"], margin, rtol=1e-12, atol=1e-12)
    assert m["min_normal_force"] == pytest.approx(normal.min())
    assert m["min_friction_margin"] == pytest.approx(margin.min())
    assert m["unilateral_violations"] == int(np.any(normal < 0, axis=1).sum())
    assert m["friction_violations"] == int(np.any(margin < 0, axis=1).sum())
    assert np.all(normal[0] > 0) and np.all(margin[0] > 0)  # standing: pushed down, inside the cone
    assert 0 < m["unilateral_violations"] < len(xs)  # random states and torques pull some feet off the ground
    pos = ca.Function(
        "p", [robot.q], [ca.horzcat(*(robot.frame_position(f) for f in SOLO_FEET)), robot.center_of_mass()]
    )
    for x, got in zip(xs, m["support_margin"]):
        feet, c = (np.asarray(o, float) for o in pos(x[: robot.nq]))
        assert got == pytest.approx(brute_force_margin(feet[0:2].T, c[0:2].ravel()), abs=1e-12)
    assert m["min_support_margin"] == pytest.approx(m["support_margin"].min())


@needs_erd
def test_flat_contacts_report_forces_but_no_support_polygon():
    dyn = built(TALOS, TALOS_SOLES)
    rng = np.random.default_rng(1)
    q, v, tau = random_state(dyn.robot, rng)
    x = np.concatenate([q, v])
    m = dyn.metrics(x[None], tau[None], mu=MU)
    lam = dyn.forces_at(x, tau).reshape(2, 6)
    np.testing.assert_allclose(m["normal_force"][0], lam[:, 2], rtol=1e-12)
    assert "support_margin" not in m
    with pytest.raises(ModelError, match=r"3 or more point contacts, got 0"):
        dyn.support_margin(x)


@needs_erd
def test_metrics_name_bad_arguments():
    dyn = built(SOLO, SOLO_FEET)
    x = np.concatenate([dyn.robot.neutral(), np.zeros(18)])
    with pytest.raises(ConfigError, match=r"mu=0.0 must be a finite number > 0 \(the friction coefficient\)"):
        dyn.metrics(x[None], np.zeros((1, 12)), mu=0.0)
    with pytest.raises(ConfigError, match=r"us \(1, 11\); give T × 37 states and T × 12 torques"):
        dyn.metrics(x[None], np.zeros((1, 11)), mu=MU)
    with pytest.raises(ConfigError, match=r"u has shape \(3,\); give 12 numbers \(joint torques"):
        dyn.forces_at(x, [1, 2, 3])
