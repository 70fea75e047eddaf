"""The PD task controller against the paper's eq. (q ddot PD), computed numerically.

u_k = Λ_k⁺ (σ̈_d + K_p σ̃ + K_d dσ̃/dt − δ_k), σ̃ = σ_d − σ, σ̈_d = 0 (constant targets),
with dσ̃/dt = −σ̇ taken here from a central difference of h along the drift (for a second-order
task σ̇ = L_f h does not depend on u) and Λ⁺ from numpy.linalg.pinv.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.errors import ConfigError


def level_function(h: ns.Hierarchy, k: int = 0):
    e = h.levels[k]
    return h.function("pd_probe", [e.u, h.u], ["u_k", "u"])


def eval_u(h, x, params=None, mem=None, k=0):
    f = level_function(h, k)
    mem = h.initial_memory(x, h.parameter_vector(params or {})) if mem is None else mem
    r = f(x=x, mem=mem, v=np.zeros(h.n_v), p=h.parameter_vector(params or {}))
    return np.asarray(r["u_k"]).ravel()


def numeric_terms(h: ns.Hierarchy, x, params=None, k=0, eps=1e-6):
    """σ, σ̇ (central difference of h along f), Λ, δ at x."""
    e = h.levels[k]
    terms = e.terms
    p = h.parameter_vector(params or {})
    # the task's own parameter vector: its params are a subset of the hierarchy's, by name
    tp = np.concatenate([h.params.unpack(p)[n] for n in terms.params.names]) if terms.params.size else None
    args = (lambda xx: (xx, tp)) if tp is not None else (lambda xx: (xx,))
    hfun = lambda xx: np.asarray(terms.h(*args(xx))).ravel()
    f = np.asarray(h.system.dynamics_function()(x, np.zeros(h.system.nu), [])).ravel()
    sigma_dot = (hfun(x + eps * f) - hfun(x - eps * f)) / (2 * eps)
    Lam = np.asarray(terms.Lambda(*args(x)))
    delta = np.asarray(terms.delta(*args(x))).ravel()
    return hfun(x), sigma_dot, Lam, delta, h.params.unpack(p)


def paper_pd(Kp, Kd, target, sigma, sigma_dot, Lam, delta):
    err = target - sigma
    return np.linalg.pinv(Lam) @ (Kp @ err + Kd @ (-sigma_dot) - delta)


def as_matrix(g, m):
    g = np.asarray(g, dtype=float)
    if g.size == 1:
        return float(g.reshape(-1)[0]) * np.eye(m)
    if g.ndim == 1:
        return np.diag(g)
    return g


GAINS = {
    "scalar": (0.7, 1.3),
    "vector": ([0.5, 2.0], [1.5, 0.25]),
    "matrix": (np.array([[1.0, 0.4], [-0.3, 2.0]]), np.array([[0.8, -0.6], [0.1, 1.1]])),  # not symmetric
}


@pytest.mark.parametrize("kind", sorted(GAINS))
def test_pd_matches_paper_formula_position_task(kind):
    kp, kd = GAINS[kind]
    uni = ns.models.unicycle()
    h = ns.Hierarchy(uni, [(tasks.position(uni, target=(4.0, -2.0)), ns.PD(kp, kd))])
    rng = np.random.default_rng(0)
    for _ in range(10):
        x = np.array([*rng.uniform(-5, 5, 2), rng.uniform(0.2, 3) * rng.choice([-1, 1]), rng.uniform(-np.pi, np.pi)])
        sigma, sdot, Lam, delta, vals = numeric_terms(h, x)
        expected = paper_pd(as_matrix(kp, 2), as_matrix(kd, 2), vals["goal.goal"], sigma, sdot, Lam, delta)
        np.testing.assert_allclose(eval_u(h, x), expected, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("kind", sorted(GAINS))
def test_pd_matches_paper_formula_arm_end_effector(kind):
    """A task with δ ≠ 0 (centripetal terms) on a 3-DOF arm: Λ is 2×3, Λ⁺ a right inverse."""
    kp, kd = GAINS[kind]
    arm = ns.models.planar_arm(3, lengths=[1.0, 0.8, 0.5])
    h = ns.Hierarchy(arm, [(tasks.frame_position(arm, target=(0.5, 1.2), name="end_effector"), ns.PD(kp, kd))])
    rng = np.random.default_rng(1)
    for _ in range(10):
        x = np.r_[rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2, 2, 3)]
        sigma, sdot, Lam, delta, vals = numeric_terms(h, x)
        assert np.abs(delta).max() > 1e-3
        expected = paper_pd(as_matrix(kp, 2), as_matrix(kd, 2), vals["end_effector.target"], sigma, sdot, Lam, delta)
        np.testing.assert_allclose(eval_u(h, x), expected, rtol=1e-6, atol=1e-8)


def test_pd_matches_paper_formula_obstacle_task():
    uni = ns.models.unicycle()
    h = ns.Hierarchy(uni, [(tasks.obstacle_distance(uni, activation="always"), ns.PD(3.0, 0.4))])
    rng = np.random.default_rng(2)
    for _ in range(10):
        x = np.array([*rng.uniform(5, 15, 2), rng.uniform(0.5, 3), rng.uniform(-np.pi, np.pi)])
        sigma, sdot, Lam, delta, vals = numeric_terms(h, x)
        expected = paper_pd(np.eye(1) * 3.0, np.eye(1) * 0.4, vals["obstacle.safe_distance"], sigma, sdot, Lam, delta)
        np.testing.assert_allclose(eval_u(h, x), expected, rtol=1e-7, atol=1e-9)


def test_gains_are_parameters_overridable_by_name():
    uni = ns.models.unicycle()
    K0 = GAINS["matrix"][0]
    h = ns.Hierarchy(uni, [(tasks.position(uni, target=(4.0, -2.0)), ns.PD(K0, 0.5))])
    assert h.params["goal.kp"].size == 4 and h.params["goal.kd"].size == 1
    x = np.array([1.0, 2.0, 1.5, 0.3])
    K = np.array([[2.0, -1.0], [0.5, 3.0]])
    sigma, sdot, Lam, delta, vals = numeric_terms(h, x)
    # a matrix override by name is that matrix (not its transpose), as a nested list or row-major flat
    for value in (K, K.tolist(), K.ravel()):
        expected = paper_pd(K, 0.5 * np.eye(2), vals["goal.goal"], sigma, sdot, Lam, delta)
        np.testing.assert_allclose(eval_u(h, x, {"goal.kp": value}), expected, rtol=1e-9)
    expected = paper_pd(K0, 2.5 * np.eye(2), np.array([0.0, 9.0]), sigma, sdot, Lam, delta)
    np.testing.assert_allclose(eval_u(h, x, {"goal.kd": 2.5, "goal.goal": [0.0, 9.0]}), expected, rtol=1e-9)
    with pytest.raises(ConfigError, match=r"'goal\.kd' needs 1 value\(s\), got 2"):
        eval_u(h, x, {"goal.kd": [1.0, 2.0]})


# ----------------------------------------------------------------------------- finite-difference derivative
def _goal_hierarchy(derivative):
    uni = ns.models.unicycle()
    return ns.Hierarchy(
        uni, [(tasks.position(uni, target=(6.0, 3.0)), ns.PD(0.5, 1.2, derivative))], name=f"pd_fd_{derivative}"
    )


def test_finite_difference_rate_matches_analytic_along_smooth_trajectory():
    """u with dσ̃/dt ≈ (σ̃(x_t) − σ̃(x_{t−Δt}))/Δt → u with −σ̇, error O(Δt)."""
    ha, hf = _goal_hierarchy("analytic"), _goal_hierarchy("finite_difference")
    assert hf.n_mem == 2 and "goal.fd_dt" in hf.params and ha.n_mem == 0

    # a smooth trajectory of the unicycle's dynamics under a smooth input (a, ω) = (0.3, 0.5 sin t)
    sol = solve_ivp(
        lambda t, x: [x[2] * np.cos(x[3]), x[2] * np.sin(x[3]), 0.3, 0.5 * np.sin(t)],
        (0.0, 2.5),
        [0.0, 0.0, 1.0, 0.2],
        dense_output=True,
        rtol=1e-12,
        atol=1e-12,
    )
    traj = sol.sol

    err_fun = hf.function("err", [hf.levels[0].error], ["e"])
    p = lambda dt: hf.parameter_vector({"goal.fd_dt": dt})
    diffs = []
    for dt in (1e-2, 1e-3, 1e-4):
        worst = 0.0
        for t in (0.3, 1.1, 2.0):
            prev = np.asarray(err_fun(x=traj(t - dt), mem=np.zeros(2), v=[], p=p(dt))["e"]).ravel()
            u_fd = eval_u(hf, traj(t), {"goal.fd_dt": dt}, mem=prev)
            worst = max(worst, np.abs(u_fd - eval_u(ha, traj(t))).max())
        diffs.append(worst)
    assert diffs[2] < 1e-3
    assert 5 < diffs[0] / diffs[1] < 20 and 5 < diffs[1] / diffs[2] < 20  # first order in Δt


@pytest.mark.slow
def test_finite_difference_closed_loop_converges_to_analytic():
    x0 = np.array([0.0, 0.0, 1.0, 0.2])
    gaps = []
    for dt in (1e-2, 1e-3):
        ra = ns.simulate(_goal_hierarchy("analytic"), x0, 4.0, dt)
        rf = ns.simulate(_goal_hierarchy("finite_difference"), x0, 4.0, dt)
        gaps.append(np.abs(ra.x - rf.x).max())
    assert gaps[1] < 5e-3 and gaps[0] / gaps[1] > 5
    # and it does use the memory: the first step's rate is zero (memory starts at the current error)
    h = _goal_hierarchy("finite_difference")
    p = h.parameter_vector({"goal.fd_dt": 0.01})
    np.testing.assert_allclose(h.initial_memory(x0, p), np.array([6.0, 3.0]) - x0[:2])


# ----------------------------------------------------------------------------- relative degree 1
def test_relative_degree_one_first_order_form():
    kin = ns.models.kinematic_unicycle()
    goal = tasks.position(kin, target=(3.0, -1.0))
    heading = tasks.heading(kin, target=0.8)
    h = ns.Hierarchy(kin, [(heading, ns.PD(2.0)), (goal, ns.PD([0.7, 1.4]))])
    assert [e.terms.relative_degree for e in h.levels] == [1, 1]
    assert "heading.kd" not in h.params and "goal.kd" not in h.params  # no derivative term, no gain
    rng = np.random.default_rng(3)
    for _ in range(8):
        x = np.array([*rng.uniform(-4, 4, 2), rng.uniform(-np.pi, np.pi)])
        # heading: σ̇ = ω, Λ = [0, 1], δ = 0
        np.testing.assert_allclose(eval_u(h, x, k=0), [0.0, 2.0 * (0.8 - x[2])], atol=1e-12)
        # position: σ̇ = v (cos θ, sin θ), Λ = [[cos θ, 0], [sin θ, 0]] (rank 1), δ = 0
        Lam = np.array([[np.cos(x[2]), 0.0], [np.sin(x[2]), 0.0]])
        expected = np.linalg.pinv(Lam) @ (np.diag([0.7, 1.4]) @ (np.array([3.0, -1.0]) - x[:2]))
        np.testing.assert_allclose(eval_u(h, x, k=1), expected, atol=1e-12)


def test_relative_degree_one_closed_loop_is_first_order():
    """σ̇ = K_p σ̃ exactly, so θ(t) = θ_d + (θ_0 − θ_d) e^{−K_p t} (Euler to O(Δt))."""
    kin = ns.models.kinematic_unicycle()
    h = ns.Hierarchy(kin, [(tasks.heading(kin, target=1.0), ns.PD(2.0))], name="kin_heading")
    r = ns.simulate(h, [0.0, 0.0, -0.5], 2.0, 1e-3)
    exact = 1.0 + (-0.5 - 1.0) * np.exp(-2.0 * r.t)
    np.testing.assert_allclose(r.x[:, 2], exact, atol=3e-3)
    np.testing.assert_allclose(r.x[:, 2], 1.0 + (-0.5 - 1.0) * (1 - 2.0 * 1e-3) ** np.arange(r.t.size), atol=1e-12)


def test_relative_degree_one_rejects_derivative_gain():
    kin = ns.models.kinematic_unicycle()
    with pytest.raises(ConfigError, match=r"level 1 \(heading\): the task has relative degree 1.*kd=0\.5"):
        ns.Hierarchy(kin, [(tasks.heading(kin), ns.PD(2.0, 0.5))])


# ----------------------------------------------------------------------------- bad gains
@pytest.mark.parametrize(
    "kp, kd, pattern",
    [
        (
            [1.0, 2.0, 3.0],
            0.0,
            r"gain goal\.kp has shape \(3,\); the task has dimension 2.*scalar, a vector of 2 or a 2×2 matrix",
        ),
        (1.0, np.eye(3), r"gain goal\.kd has shape \(3, 3\); the task has dimension 2"),
        (np.ones((2, 3)), 0.0, r"gain goal\.kp has shape \(2, 3\)"),
    ],
)
def test_wrong_shape_gain_is_clear_error(kp, kd, pattern):
    uni = ns.models.unicycle()
    with pytest.raises(ConfigError, match=pattern):
        ns.Hierarchy(uni, [(tasks.position(uni), ns.PD(kp, kd))])


@pytest.mark.parametrize(
    "kwargs, pattern",
    [
        ({"kp": "fast"}, r"kp='fast' must be a number"),
        ({"kp": np.ones((2, 2, 2))}, r"kp has shape \(2, 2, 2\); give a number, a vector or a square matrix"),
        ({"kp": 1.0, "kd": [1.0, float("nan")]}, r"kd=\[1\.0, nan\] must be finite"),
        ({"kp": 1.0, "derivative": "central"}, r"derivative='central' must be 'analytic' or 'finite_difference'"),
    ],
)
def test_bad_pd_arguments(kwargs, pattern):
    with pytest.raises(ConfigError, match=pattern):
        ns.PD(**kwargs)


@pytest.mark.parametrize(
    "kp, kd, pattern",
    [
        (-1.0, 0.0, r"kp=-1\.0 must be >= 0: a negative gain drives the task away"),
        (1.0, [0.5, -0.5], r"kd=\[0\.5, -0\.5\] must be >= 0"),
        ([[1.0, 0.0], [0.0, -2.0]], 0.0, r"kp matrix has a symmetric part with eigenvalue -2 < 0"),
    ],
)
def test_negative_gains_are_refused(kp, kd, pattern):
    with pytest.raises(ConfigError, match=pattern):
        ns.PD(kp, kd)


def test_a_positive_semidefinite_gain_matrix_is_accepted():
    ns.PD([[2.0, 1.0], [-1.0, 2.0]], 0.0)  # skew part allowed: symmetric part 2 I
