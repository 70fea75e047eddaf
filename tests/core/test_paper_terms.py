"""The paper's hand-derived task terms (Section V) against the derived ones.

Unicycle x = [p_x, p_y, s, θ], u = [a, ω], eq. (unicycle). Write r = p − c, d = ‖r‖,
e = (cos θ, sin θ), and r×e = r_y cos θ − r_x sin θ (the component of r across the heading).

Single agent, σ1 = ‖p − c‖ (eqs. sigma1, sigma1_ddot):
  σ̇1 = r·(s e)/d,   σ̈1 = δ1 + Λ1 [a, ω]ᵀ with (true values)
  δ1 = s² (r×e)² / d³ = s² [(p_y − c_y) cos θ − (p_x − c_x) sin θ]² / d³,
  Λ1 = [ (r·e)/d ,  s (r×e)/d ].
The paper's eq. (delta1) is s²[r_y² cos²θ + r_x² sin²θ]/d³: it drops the cross term
−2 r_x r_y s² sin θ cos θ / d³ of the square. Its eq. (lambda1) second entry is
s (r_y cos θ + r_x sin θ)/d: the r_x sin θ term has the wrong sign. Both agree with the true
value only where r_x r_y sin θ cos θ = 0 (δ1) or r_x s sin θ = 0 (Λ1), e.g. along the x axis
with θ = 0. The tests below pin the true values and record that the typeset ones differ.

σ2 = p (eq. sigma2_ddot): σ̈2 = Λ2 u, Λ2 = [[cos θ, −s sin θ], [sin θ, s cos θ]], δ2 = 0 (paper right).

Two agents (eqs. sigma2_ddot 2agents, sigma3_ddot 2agents): the centroid's Λ2 = ½[Λ2⁽¹⁾, Λ2⁽²⁾]
and, for σ3 = ½‖p⁽¹⁾ − p⁽²⁾‖² with Δ = p⁽¹⁾ − p⁽²⁾,
  δ3 = s⁽¹⁾² − 2 s⁽¹⁾ s⁽²⁾ cos(θ⁽¹⁾ − θ⁽²⁾) + s⁽²⁾² = ‖v⁽¹⁾ − v⁽²⁾‖²,
  Λ3 = [Δ·e⁽¹⁾, s⁽¹⁾ Δ×e⁽¹⁾, −Δ·e⁽²⁾, −s⁽²⁾ Δ×e⁽²⁾]  (paper right, typed in below as printed).
"""

from __future__ import annotations

import numpy as np
import pytest

from nspi_sym import compose, derive, models, tasks

N = 20


def _states(rng, n=N, zero_speed=4):
    """n unicycle states, positions around c = (20, 0); the first ``zero_speed`` have s = 0."""
    X = np.column_stack(
        [rng.uniform(10, 30, n), rng.uniform(-10, 10, n), rng.uniform(-2, 2, n), rng.uniform(0, 2 * np.pi, n)]
    )
    X[:zero_speed, 2] = 0.0
    return X


# ----------------------------------------------------------------------------- typed in from the paper


def paper_J1(px, py, s, th, cx, cy):
    """eq. (sigma1_dot): J1 = [(p_x − c_x)/‖p − c‖, (p_y − c_y)/‖p − c‖, 0] over q = [p_x, p_y, θ]."""
    d = np.hypot(px - cx, py - cy)
    return np.array([(px - cx) / d, (py - cy) / d, 0.0])


def paper_delta1(px, py, s, th, cx, cy):
    """eq. (delta1) as typeset."""
    d = np.hypot(px - cx, py - cy)
    return ((py - cy) ** 2 * s**2 * np.cos(th) ** 2 + (px - cx) ** 2 * s**2 * np.sin(th) ** 2) / d**3


def paper_Lambda1(px, py, s, th, cx, cy):
    """eq. (lambda1) as typeset."""
    d = np.hypot(px - cx, py - cy)
    return np.array(
        [
            (px - cx) / d * np.cos(th) + (py - cy) / d * np.sin(th),
            (py - cy) / d * s * np.cos(th) + (px - cx) / d * s * np.sin(th),
        ]
    )


def paper_Lambda2(px, py, s, th):
    """eq. (sigma2_ddot)."""
    return np.array([[np.cos(th), -s * np.sin(th)], [np.sin(th), s * np.cos(th)]])


def paper_Lambda2_two(x1, x2):
    """eq. (sigma2_ddot 2agents): ½ [[cos θ1, sin θ1], [−s1 sin θ1, s1 cos θ1], [cos θ2, sin θ2], [−s2 sin θ2, s2 cos θ2]]ᵀ."""
    (_, _, s1, t1), (_, _, s2, t2) = x1, x2
    return (
        0.5
        * np.array(
            [
                [np.cos(t1), np.sin(t1)],
                [-s1 * np.sin(t1), s1 * np.cos(t1)],
                [np.cos(t2), np.sin(t2)],
                [-s2 * np.sin(t2), s2 * np.cos(t2)],
            ]
        ).T
    )


def paper_delta3(x1, x2):
    """δ3 of eq. (sigma3_ddot 2agents)."""
    (_, _, s1, t1), (_, _, s2, t2) = x1, x2
    return s1**2 - 2 * s1 * s2 * (np.cos(t1) * np.cos(t2) + np.sin(t1) * np.sin(t2)) + s2**2


def paper_Lambda3(x1, x2):
    """Λ3 of eq. (sigma3_ddot 2agents), entry by entry as printed."""
    (px1, py1, s1, t1), (px2, py2, s2, t2) = x1, x2
    return np.array(
        [
            (px1 - px2) * np.cos(t1) + (py1 - py2) * np.sin(t1),
            (px2 - px1) * s1 * np.sin(t1) + (py1 - py2) * s1 * np.cos(t1),
            (px2 - px1) * np.cos(t2) + (py2 - py1) * np.sin(t2),
            (px1 - px2) * s2 * np.sin(t2) + (py2 - py1) * s2 * np.cos(t2),
        ]
    )


# ----------------------------------------------------------------------------- corrected closed forms


def true_delta1(px, py, s, th, cx, cy):
    """δ1 = s² ((p_y − c_y) cos θ − (p_x − c_x) sin θ)² / ‖p − c‖³."""
    d = np.hypot(px - cx, py - cy)
    return s**2 * ((py - cy) * np.cos(th) - (px - cx) * np.sin(th)) ** 2 / d**3


def true_Lambda1(px, py, s, th, cx, cy):
    """Λ1 = [((p_x − c_x) cos θ + (p_y − c_y) sin θ)/‖p − c‖, s ((p_y − c_y) cos θ − (p_x − c_x) sin θ)/‖p − c‖]."""
    d = np.hypot(px - cx, py - cy)
    return np.array(
        [
            ((px - cx) * np.cos(th) + (py - cy) * np.sin(th)) / d,
            s * ((py - cy) * np.cos(th) - (px - cx) * np.sin(th)) / d,
        ]
    )


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def single():
    """Derived terms of σ1 (obstacle) and σ2 (goal position) on the paper's unicycle."""
    sysm = models.unicycle()
    t1 = tasks.obstacle_distance(sysm, centre=(20.0, 0.0))
    t2 = tasks.position(sysm, target=(40.0, 0.0))
    return sysm, derive(sysm, t1.h, t1.params, name="obstacle"), derive(sysm, t2.h, t2.params, name="goal")


@pytest.fixture(scope="module")
def pair():
    """Two unicycles: σ1 per agent, σ2 = centroid, σ3 = ½‖p⁽¹⁾ − p⁽²⁾‖²."""
    team = compose([models.unicycle(), models.unicycle()])
    t1 = tasks.obstacle_distance(team, centre=(20.0, 0.0))
    t2 = tasks.centroid(team)
    t3 = tasks.half_squared_distance(team)
    return tuple([team] + [derive(team, t.h, t.params, name=t.name) for t in (t1, t2, t3)])


def _centres(rng):
    return [(20.0, 0.0)] + [tuple(rng.uniform(-5, 5, 2) + (20, 0)) for _ in range(2)]


def _obstacle_points(task, rng):
    """(c_x, c_y, p, x) for each centre of :func:`_centres` and each state of :func:`_states`
    around it, drawn from ``rng`` in that order; p is the task's parameter vector for the centre."""
    for cx, cy in _centres(rng):
        p = task.params.vector({"obstacle.centre": (cx, cy)})
        for x in _states(rng):
            yield cx, cy, p, x


# ----------------------------------------------------------------------------- single agent


def test_J1_matches_paper(single):
    """eq. (sigma1_dot): J1 = [(p − c)ᵀ/‖p − c‖, 0]; and J̇1 = (‖r‖² v − r (r·v)) / ‖r‖³ in the p columns, v = s e."""
    sysm, t1, _ = single
    rng = np.random.default_rng(1)
    for cx, cy, p, x in _obstacle_points(t1, rng):
        np.testing.assert_allclose(np.asarray(t1.J(x, p)).ravel(), paper_J1(*x, cx, cy), rtol=1e-13, atol=1e-15)
        r = x[:2] - (cx, cy)
        v = x[2] * np.array([np.cos(x[3]), np.sin(x[3])])
        d = np.linalg.norm(r)
        Jdot = np.append((d**2 * v - r * (r @ v)) / d**3, 0.0)
        np.testing.assert_allclose(np.asarray(t1.Jdot(x, p)).ravel(), Jdot, rtol=1e-12, atol=1e-14)


def test_delta1_true_closed_form(single):
    """Derived δ1 equals s²((p_y − c_y) cos θ − (p_x − c_x) sin θ)²/‖p − c‖³ (including s = 0, where δ1 = 0)."""
    sysm, t1, _ = single
    rng = np.random.default_rng(2)
    for cx, cy, p, x in _obstacle_points(t1, rng):
        np.testing.assert_allclose(float(t1.delta(x, p)), true_delta1(*x, cx, cy), rtol=1e-12, atol=1e-15)


def test_Lambda1_true_closed_form(single):
    """Derived Λ1 equals [(r·e)/d, s (r×e)/d]; its first entry is the paper's."""
    sysm, t1, _ = single
    rng = np.random.default_rng(3)
    for cx, cy, p, x in _obstacle_points(t1, rng):
        lam = np.asarray(t1.Lambda(x, p)).ravel()
        np.testing.assert_allclose(lam, true_Lambda1(*x, cx, cy), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(lam[0], paper_Lambda1(*x, cx, cy)[0], rtol=1e-12, atol=1e-15)


def test_paper_delta1_lacks_cross_term(single):
    """The typeset δ1 differs from the derived one by exactly the missing −2 r_x r_y s² sin θ cos θ / d³.

    Records the paper's error: at generic states the difference is far above rounding.
    """
    sysm, t1, _ = single
    rng = np.random.default_rng(4)
    X = _states(rng, zero_speed=0)
    p = t1.params.vector()
    cx, cy = 20.0, 0.0
    for x in X:
        px, py, s, th = x
        derived = float(t1.delta(x, p))
        paper = paper_delta1(*x, cx, cy)
        d = np.hypot(px - cx, py - cy)
        cross = -2 * (px - cx) * (py - cy) * s**2 * np.sin(th) * np.cos(th) / d**3
        np.testing.assert_allclose(paper + cross, derived, rtol=1e-10, atol=1e-15)
    relative = [
        abs(paper_delta1(*x, cx, cy) - float(t1.delta(x, p))) / max(abs(float(t1.delta(x, p))), 1e-12) for x in X
    ]
    assert np.median(relative) > 0.05, "the paper's δ1 should differ at generic states"
    # ... and agrees where the cross term vanishes: heading along an axis, or p on an axis through c
    for x in ([14.0, 3.0, 1.5, 0.0], [14.0, 3.0, 1.5, np.pi / 2], [14.0, 0.0, 1.5, 0.7]):
        np.testing.assert_allclose(paper_delta1(*x, cx, cy), float(t1.delta(np.array(x), p)), rtol=1e-12, atol=1e-15)


def test_paper_Lambda1_second_entry_has_wrong_sign(single):
    """Typeset Λ1[1] = s(r_y cos θ + r_x sin θ)/d; the derived one is s(r_y cos θ − r_x sin θ)/d.

    The difference is exactly 2 s r_x sin θ / d. At the paper's start (p = 0, c = (20, 0),
    r_y = 0) the typeset entry has the opposite sign of the true one whenever s sin θ ≠ 0.
    """
    sysm, t1, _ = single
    rng = np.random.default_rng(5)
    p = t1.params.vector()
    cx, cy = 20.0, 0.0
    diffs = []
    for x in _states(rng, zero_speed=0):
        px, py, s, th = x
        d = np.hypot(px - cx, py - cy)
        paper = paper_Lambda1(*x, cx, cy)[1]
        derived = np.asarray(t1.Lambda(x, p)).ravel()[1]
        np.testing.assert_allclose(paper - derived, 2 * s * (px - cx) * np.sin(th) / d, rtol=1e-10, atol=1e-14)
        diffs.append(abs(paper - derived))
    assert np.median(diffs) > 0.1
    x = np.array([0.0, 0.0, 1.0, 0.3])
    derived = np.asarray(t1.Lambda(x, p)).ravel()[1]
    assert np.sign(derived) == -np.sign(paper_Lambda1(*x, cx, cy)[1]) != 0
    np.testing.assert_allclose(derived, np.sin(0.3), rtol=1e-14)  # s (0 − (−20) sin θ)/20


def test_Lambda2_delta2_single(single):
    """σ2 = p: Λ2 = [[cos θ, −s sin θ], [sin θ, s cos θ]] and δ2 = 0 (paper's eq. sigma2_ddot); Λ2 singular at s = 0."""
    sysm, _, t2 = single
    rng = np.random.default_rng(6)
    p = t2.params.vector()
    for x in _states(rng):
        lam = np.asarray(t2.Lambda(x, p))
        np.testing.assert_allclose(lam, paper_Lambda2(*x), rtol=1e-14, atol=1e-16)
        np.testing.assert_array_equal(np.asarray(t2.delta(x, p)).ravel(), [0.0, 0.0])
        if x[2] == 0:
            assert np.linalg.matrix_rank(lam) == 1


# ----------------------------------------------------------------------------- two agents


def _pair_states(rng):
    X1, X2 = _states(rng), _states(rng, zero_speed=2)
    return [np.concatenate([a, b]) for a, b in zip(X1, X2)]


def test_delta3_Lambda3_match_paper(pair):
    """σ3 = ½‖p⁽¹⁾ − p⁽²⁾‖²: the paper's δ3 and Λ3 equal the derived ones (and ‖v⁽¹⁾ − v⁽²⁾‖² for δ3)."""
    team, _, _, t3 = pair
    p = t3.params.vector()
    rng = np.random.default_rng(7)
    for x in _pair_states(rng):
        x1, x2 = x[:4], x[4:]
        delta = float(t3.delta(x, p))
        np.testing.assert_allclose(delta, paper_delta3(x1, x2), rtol=1e-12, atol=1e-13)
        v1 = x1[2] * np.array([np.cos(x1[3]), np.sin(x1[3])])
        v2 = x2[2] * np.array([np.cos(x2[3]), np.sin(x2[3])])
        np.testing.assert_allclose(delta, np.sum((v1 - v2) ** 2), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(np.asarray(t3.Lambda(x, p)).ravel(), paper_Lambda3(x1, x2), rtol=1e-12, atol=1e-12)


def test_centroid_Lambda2_two_agents_matches_paper(pair):
    """σ2 = (p⁽¹⁾ + p⁽²⁾)/2: Λ2 = ½[Λ2⁽¹⁾ Λ2⁽²⁾] (paper's eq. sigma2_ddot 2agents), δ2 = 0."""
    team, _, t2, _ = pair
    p = t2.params.vector()
    rng = np.random.default_rng(8)
    for x in _pair_states(rng):
        np.testing.assert_allclose(np.asarray(t2.Lambda(x, p)), paper_Lambda2_two(x[:4], x[4:]), rtol=1e-14, atol=1e-16)
        np.testing.assert_array_equal(np.asarray(t2.delta(x, p)).ravel(), [0.0, 0.0])


def test_obstacle_two_agents_is_block_diagonal(pair):
    """σ1⁽ⁱ⁾ per agent: Λ1 = diag(Λ1⁽¹⁾, Λ1⁽²⁾) with the true single-agent blocks, δ1 = [δ1⁽¹⁾, δ1⁽²⁾]."""
    team, t1, _, _ = pair
    p = t1.params.vector()
    rng = np.random.default_rng(9)
    for x in _pair_states(rng):
        lam = np.asarray(t1.Lambda(x, p))
        expected = np.zeros((2, 4))
        expected[0, :2] = true_Lambda1(*x[:4], 20.0, 0.0)
        expected[1, 2:] = true_Lambda1(*x[4:], 20.0, 0.0)
        np.testing.assert_allclose(lam, expected, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(
            np.asarray(t1.delta(x, p)).ravel(),
            [true_delta1(*x[:4], 20.0, 0.0), true_delta1(*x[4:], 20.0, 0.0)],
            rtol=1e-12,
            atol=1e-15,
        )
