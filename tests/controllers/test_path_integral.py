"""Path-integral controller: estimator, weights, sampler invariances, bad input."""

from __future__ import annotations

import math
from contextlib import nullcontext

import casadi as ca
import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.controllers.path_integral import PathIntegral, normalised_weights
from nspi_sym.errors import ConfigError, ModelError, NspiDeprecationWarning
from support.path_integral import ACTIVE, bound_policy, brute_force_control, level_input, path_integral, single_agent


@pytest.mark.parametrize("backend", ["lanes", "casadi"])
def test_estimator_matches_brute_force_numpy(backend):
    h, pi, cost = single_agent(keep_noise=True, backend=backend)
    T, dt = 0.07, 0.01  # 7 steps: not a multiple of the block (3); 50 samples: not of the chunk (16)
    policy, p, mem = bound_policy(h, ACTIVE, T=T, dt=dt)
    assert policy.backend == backend
    u = policy.command(0, 0.0, ACTIVE, mem)
    noise = policy.noise[:, :7]
    ref, S_ref = brute_force_control(h, ACTIVE, noise, dt, pi.noise, pi.lam, cost, cost, p)
    np.testing.assert_allclose(policy.S[: pi.samples], S_ref, rtol=1e-10, atol=1e-10)
    # the lane kernel's vector sin/cos (libmvec, ≤ 4 ulp) differ from scalar libm in the last bits;
    # exp(−S/λ) turns cost differences of ~1e-13 into weight differences of ~1e-9
    np.testing.assert_allclose(u, ref, rtol=1e-7, atol=1e-12)
    # the obstacle task is active here, so the projector is rank deficient: u is in its range
    assert h.diagnostics_function()(ACTIVE, mem, np.zeros(h.n_v), p)[1][0] == 1


@pytest.mark.parametrize("backend", ["lanes", "casadi"])
def test_rollouts_with_input_limits_equal_a_brute_force_clipped_rollout(backend):
    """With input limits the rollouts clip u like simulate: same costs as clipping by hand."""
    h, pi, cost = single_agent(keep_noise=True, backend=backend)
    T, dt = 0.07, 0.01
    lo, hi = np.array([-0.4, -0.3]), np.array([0.5, 0.2])
    policy, p, mem = bound_policy(h, ACTIVE, T=T, dt=dt, input_limits=(lo, hi))
    u = policy.command(0, 0.0, ACTIVE, mem)
    noise = policy.noise[:, :7]
    ref, S_ref = brute_force_control(h, ACTIVE, noise, dt, pi.noise, pi.lam, cost, cost, p, limits=(lo, hi))
    np.testing.assert_allclose(policy.S[: pi.samples], S_ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(u, ref, rtol=1e-7, atol=1e-12)
    _, S_free = brute_force_control(h, ACTIVE, noise, dt, pi.noise, pi.lam, cost, cost, p)
    assert np.max(np.abs(S_free - S_ref)) > 1e-3  # the limits are active: clipping changes the costs


def _two_agents(task_space: bool, **pi_kwargs):
    """Obstacle (PD) above the centroid (PI) above the spacing (PD), two unicycles."""
    system = ns.compose([ns.models.unicycle(), ns.models.unicycle()], names=["a", "b"])
    obstacle = tasks.obstacle_distance(system, approach="velocity")
    centroid = tasks.centroid(system, target=(40.0, -5.0))
    spacing = tasks.half_squared_distance(system, target=4.0)
    cost = 0.04 * ca.sumsqr(centroid.h - centroid.params["centroid.goal"].symbol)
    opts = dict(
        samples=40,
        noise_variance=0.1,
        alpha=10.0,
        running_cost=cost,
        terminal_cost=cost,
        chunk=16,
        block=3,
        keep_noise=True,
        task_space=task_space,
    )
    opts.update(pi_kwargs)
    pi = path_integral(**opts)
    h = ns.Hierarchy(system, [(obstacle, ns.PD(3.0, 0.0)), (centroid, pi), (spacing, ns.PD(1.0, 1.0))])
    return h, pi, cost


# agent a inside the activation zone heading for the centre, agent b outside it
TWO_ACTIVE = np.array([11.0, 1.0, 1.5, 0.1, 8.0, -4.0, 1.0, 0.0])


@pytest.mark.parametrize("backend", ["lanes", "casadi"])
@pytest.mark.parametrize("task_space", [False, True], ids=["paper", "task-space"])
def test_estimator_matches_brute_force_on_two_agents(task_space, backend):
    """Three levels, PI in the middle, obstacle active for one agent: the same estimator, with
    G̃ = G N₂ (the paper's) or G N₂ Λ₂⁺Λ₂ (task space)."""
    h, pi, cost = _two_agents(task_space, backend=backend)
    T, dt = 0.5, 0.1
    policy, p, mem = bound_policy(h, TWO_ACTIVE, T=T, dt=dt)
    u = policy.command(0, 0.0, TWO_ACTIVE, mem)
    ref, S_ref = brute_force_control(
        h, TWO_ACTIVE, policy.noise[:, :5], dt, pi.noise, pi.lam, cost, cost, p, task_space=task_space
    )
    # CasADi's code agrees to ~1e-14; the lane kernel's libmvec sin/cos (≤ 4 ulp) through this
    # hierarchy's pseudo-inverses move costs of ~55 by up to ~7e-9
    np.testing.assert_allclose(policy.S[: pi.samples], S_ref, rtol=1e-12 if backend == "casadi" else 1e-9)
    np.testing.assert_allclose(u, ref, rtol=1e-7, atol=1e-12)
    Lam = ca.Function("L", h.inputs, [h.levels[1].Lambda])(TWO_ACTIVE, mem, np.zeros(h.n_v), p).full()
    in_row_space = np.allclose(np.linalg.pinv(Lam) @ Lam @ u, u, atol=1e-9)
    assert in_row_space == task_space  # the paper's ũ also moves the spacing's directions


def test_task_space_input_ignores_the_null_space_of_its_task():
    """u(x, v) with task_space: moving v along null(Λ₂) changes nothing; along its rows it acts.
    Level 1's acceleration (its active rows) never depends on v (strict priority)."""
    h, _, _ = _two_agents(True)
    p = h.parameter_vector()
    level1 = h.levels[0]
    fn = ca.Function("f", h.inputs, [h.u, h.levels[1].Lambda, level1.activation * h.task_acceleration(0)])
    rng = np.random.default_rng(4)
    for x in [TWO_ACTIVE, *(rng.normal(size=8) * np.tile([10.0, 10.0, 2.0, 3.0], 2) for _ in range(5))]:
        v = rng.normal(size=4)
        u0, Lam, acc0 = (o.full() for o in fn(x, np.zeros(0), v, p))
        null = np.linalg.svd(Lam)[2][np.linalg.matrix_rank(Lam) :].T  # basis of null(Λ₂)
        for n in null.T:
            u1, _, acc1 = (o.full() for o in fn(x, np.zeros(0), v + 3.0 * n, p))
            np.testing.assert_allclose(u1, u0, atol=1e-9)
        row = np.linalg.pinv(Lam) @ Lam @ rng.normal(size=4)
        u2, _, acc2 = (o.full() for o in fn(x, np.zeros(0), v + row, p))
        assert np.abs(u2 - u0).max() > 1e-3
        np.testing.assert_allclose(acc2, acc0, atol=1e-9)


def test_shrinking_horizon_counts_down_and_receding_is_fixed():
    h, pi, _ = single_agent(samples=20)
    res = ns.simulate(h, [0, 0, 1, 0], T=0.05, dt=0.01, seed=3)
    assert list(res.stats["goal.horizon"]) == [5, 4, 3, 2, 1]
    h, pi, _ = single_agent(samples=20, horizon=4)
    res = ns.simulate(h, [0, 0, 1, 0], T=0.05, dt=0.01, seed=3)
    assert list(res.stats["goal.horizon"]) == [4] * 5


def test_weights_stay_finite_for_huge_costs():
    S = np.array([1e6, 1e6 + 1.0, 2e6, 5e5 + 3.0])
    w = normalised_weights(S, lam=1.0)
    assert np.all(np.isfinite(w)) and math.isclose(w.sum(), 1.0)
    assert w.argmax() == 3 and w[3] > 0
    w = normalised_weights(np.array([1e6, 1e6]), lam=1e-3)
    np.testing.assert_allclose(w, [0.5, 0.5])


def test_non_finite_costs_are_dropped_and_all_non_finite_is_an_error():
    w = normalised_weights(np.array([np.nan, 1.0, np.inf, 2.0]), lam=1.0)
    assert w[0] == 0 and w[2] == 0 and math.isclose(w.sum(), 1.0)
    with pytest.raises(FloatingPointError, match="non-finite"):
        normalised_weights(np.array([np.nan, np.inf]), lam=1.0)


def test_dropped_samples_are_counted_in_stats():
    system = ns.models.double_integrator(dim=1)
    x = system.x
    task = ns.Task("p", h=x[0], target=[1.0])
    # log(p) is NaN for p < 0: rollouts that cross zero get a non-finite cost
    pi = path_integral(samples=64, noise_variance=1.0, alpha=1.0, running_cost=ca.log(x[0]), chunk=16, block=4)
    h = ns.Hierarchy(system, [(task, pi)])
    policy, p, mem = bound_policy(h, [0.05, 0.0], T=0.2, dt=0.01)
    policy.command(0, 0.0, np.array([0.05, 0.0]), mem)
    dropped = policy.stats["dropped"][0]
    assert 0 < dropped < 64
    assert np.isfinite(policy.stats["ess"][0])
    policy, p, mem = bound_policy(h, [-1.0, 0.0], T=0.2, dt=0.01)
    with pytest.raises(FloatingPointError, match="non-finite"):
        policy.command(0, 0.0, np.array([-1.0, 0.0]), mem)


def test_thread_count_does_not_change_results():
    outs = []
    for threads in (1, 2, 3):
        h, pi, _ = single_agent(samples=100, threads=threads)
        res = ns.simulate(h, ACTIVE, T=0.05, dt=0.01, seed=11)
        outs.append(res.x)
    np.testing.assert_array_equal(outs[0], outs[1])
    np.testing.assert_array_equal(outs[0], outs[2])


def test_seed_fixes_the_result_and_different_seeds_differ():
    runs = []
    for seed in (5, 5, 6):
        h, _, _ = single_agent(samples=40)
        runs.append(ns.simulate(h, ACTIVE, T=0.05, dt=0.01, seed=seed).u)
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


def test_memory_is_bounded_without_importance_sampling():
    h, pi, _ = single_agent(samples=50)
    policy, p, mem = bound_policy(h, ACTIVE, T=1.0, dt=0.01)
    assert policy.noise_all is None
    noise = policy._scratch[0]["noise"]
    assert noise.size == policy.chunk * pi.block * 2  # one block of one chunk at a time
    assert policy.eps0.size == policy.M_pad * 2


def test_importance_sampling_weights_are_unbiased():
    """Around a nominal ū ≠ 0, the IS-corrected estimate agrees with the plain one (both → ũ*)."""
    system = ns.models.double_integrator(dim=1)
    x = system.x
    task = ns.Task("p", h=x[0], target=[0.0])
    cost = 2.0 * x[0] ** 2
    estimates = {}
    for label, nominal in (("plain", None), ("is", 0.8)):
        pi = path_integral(
            samples=40_000,
            noise_variance=0.5,
            alpha=2.0,
            running_cost=cost,
            terminal_cost=cost,
            importance_sampling=nominal is not None,
            chunk=512,
            block=5,
        )
        h = ns.Hierarchy(system, [(task, pi)])
        policy, p, mem = bound_policy(h, [1.0, 0.0], T=0.1, dt=0.01, seed=1)
        if nominal is not None:
            policy.nominal[:] = nominal
        estimates[label] = policy.command(0, 0.0, np.array([1.0, 0.0]), mem)
    # Monte Carlo error of each estimate is ~ ŝ/√dt / √ESS ≈ 0.04 here
    assert abs(estimates["plain"][0] - estimates["is"][0]) < 0.15
    assert abs(estimates["is"][0] - 0.8) > 0.3  # the correction matters: not just the nominal back


def test_pi_in_the_middle_keeps_strict_priority():
    """Two agents: PI on the centroid between obstacle (PD) and spacing (PD)."""
    from nspi_sym import scenarios

    setup = scenarios.get("two-agents").build("pi", {"pi.samples": 32})
    h = setup.hierarchy
    rng = np.random.default_rng(0)
    acc = ca.Function("acc", h.inputs, [h.task_acceleration(0), h.levels[0].activation])
    p = h.parameter_vector()
    checked = 0
    for _ in range(200):
        x = np.concatenate(
            [[rng.uniform(10, 14), rng.uniform(-4, 4), rng.uniform(0.5, 2), rng.uniform(-0.5, 0.5)] for _ in range(2)]
        )
        a1, act = acc(x, np.zeros(0), np.zeros(h.n_v), p)
        if float(np.min(act.full())) < 1:
            continue
        for _ in range(3):
            v = rng.normal(scale=5.0, size=h.n_v)
            a2, _ = acc(x, np.zeros(0), v, p)
            np.testing.assert_allclose(a2.full(), a1.full(), atol=1e-9)
        checked += 1
    assert checked > 5


def test_several_pi_levels_in_one_hierarchy():
    system = ns.compose([ns.models.unicycle(), ns.models.unicycle()], names=["a", "b"])
    centroid = tasks.centroid(system, target=(5.0, 0.0))
    spacing = tasks.half_squared_distance(system, target=2.0)
    c_cost = ca.sumsqr(centroid.h - centroid.params["centroid.goal"].symbol)
    s_cost = (spacing.h[0] - 2.0) ** 2
    pi1 = path_integral(samples=64, noise_variance=0.1, alpha=10.0, running_cost=c_cost, horizon=10, chunk=32)
    pi2 = path_integral(samples=64, noise_variance=0.1, alpha=10.0, running_cost=s_cost, horizon=10, chunk=32)
    h = ns.Hierarchy(system, [(centroid, pi1), (spacing, pi2)])
    assert h.n_v == 8
    x0 = [0, -1, 0.5, 0, 0, 1, 0.5, 0]
    r1 = ns.simulate(h, x0, T=0.5, dt=0.1, seed=2)
    r2 = ns.simulate(h, x0, T=0.5, dt=0.1, seed=2)
    np.testing.assert_array_equal(r1.x, r2.x)
    assert set(r1.stats) >= {"centroid.ess", "spacing.ess"}
    assert len(r1.stats["spacing.ess"]) == 5
    assert np.all(np.isfinite(r1.x))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(samples=0), "samples"),
        (dict(noise_variance=0.0), "noise_variance"),
        (dict(noise_variance=None, noise=-1.0), "noise"),
        (dict(alpha=0.0), "alpha"),
        (dict(alpha=None, lam=-1.0), "lam"),
        (dict(horizon=0), "horizon"),
        (dict(noise_variance=0.1, alpha=10.0, lam=3.0), "lam"),
        (dict(noise_variance=None, alpha=None), "two of"),
        (dict(running_cost=ca.SX.sym("x", 2)), "scalar"),
        (dict(running_cost=ca.MX.sym("m")), "MX"),
        (dict(noise_variance=1e300), r"noise variance ŝ² = 1e\+300 is above 1e\+100"),
        (dict(noise_variance=None, noise=1e60), r"noise variance ŝ² = 1e\+120 is above"),
        (dict(samples=1e12), r"samples=1000000000000\.0 must be an integer >= 1"),
    ],
)
def test_bad_input_is_rejected(kwargs, match):
    opts = dict(samples=10, noise_variance=0.1, alpha=10.0, running_cost=ca.SX(1.0))
    opts.update(kwargs)
    # noise= is the deprecated spelling of noise_variance: it warns, and its value is checked too
    deprecated = pytest.warns(NspiDeprecationWarning, match="noise=") if "noise" in kwargs else nullcontext()
    with deprecated, pytest.raises((ConfigError, ModelError), match=match):
        PathIntegral(**opts)


def test_cost_of_foreign_symbols_or_input_is_rejected():
    system = ns.models.unicycle()
    goal = tasks.position(system)
    bad = PathIntegral(samples=10, noise_variance=0.1, alpha=10.0, running_cost=ca.SX.sym("stranger") ** 2)
    h = ns.Hierarchy(system, [(goal, bad)])
    with pytest.raises(ModelError, match="stranger"):
        bad.bind(h, 0)
    uses_u = PathIntegral(samples=10, noise_variance=0.1, alpha=10.0, running_cost=system.u[0] ** 2)
    h = ns.Hierarchy(system, [(goal, uses_u)])
    with pytest.raises(ModelError, match="input u"):
        uses_u.bind(h, 0)


# ----------------------------------------------------------------------------- importance sampling, exactly
def brute_force_importance_sampling(h, x0, noise, nominal, dt, pi, p, level, task_space):
    """One importance-sampled PI step in NumPy: corrected costs S̃_j, the updated nominal of every
    step of the horizon and the applied (projected) input.

    S̃_j = Σ_t [L(x_t) Δt + α ŝ ū_t·ε_{j,t} √Δt + (α/2)‖ū_t‖² Δt] + φ(x_H), rollouts driven by
    v_t = ū_t + ŝ ε_{j,t}/√Δt; ū_t ← ū_t + (ŝ/√Δt) Σ_j w_j ε_{j,t}."""
    control = h.control_function()
    system = h.system
    xdot = ca.Function("xdot", [system.x, system.u], [system.f + ca.mtimes(system.G, system.u)])
    L = ca.Function("L", [system.x, h.p], [pi.running_cost])
    phi = ca.Function("phi", [system.x, h.p], [pi.terminal_cost])
    M, H, _ = noise.shape
    s_hat, alpha = pi.noise, pi.alpha
    S = np.zeros(M)
    for j in range(M):
        x = np.array(x0, dtype=float)
        for t in range(H):
            v = nominal[t] + s_hat * noise[j, t] / math.sqrt(dt)
            u, _ = control(x, np.zeros(0), v, p)
            x_start = x
            x = x + dt * xdot(x, u).full().ravel()
            # cost_timing "start": the state at the start of the step, as iLQR; "end": after it
            S[j] += float(L(x_start if pi.cost_timing == "start" else x, p)) * dt
            S[j] += alpha * s_hat * float(nominal[t] @ noise[j, t]) * math.sqrt(dt)
            S[j] += 0.5 * alpha * float(nominal[t] @ nominal[t]) * dt
        S[j] += float(phi(x, p))
    w = np.exp(-(S - S.min()) / pi.lam)
    w /= w.sum()
    updated = nominal[:H] + s_hat / math.sqrt(dt) * np.einsum("j,jti->ti", w, noise)
    return S, updated, level_input(h, x0, p, level, task_space, updated[0])


@pytest.mark.parametrize("backend", ["lanes", "casadi"])
@pytest.mark.parametrize("task_space", [False, True], ids=["paper", "task-space"])
def test_importance_sampling_matches_brute_force_at_every_step(task_space, backend):
    """Fixed noise (the sampler's own draws, read back) and a nonzero nominal: the corrected costs,
    the update of every step of the nominal, its shift by one step and the applied input agree
    with NumPy, for two consecutive control steps (the second runs on the shifted nominal)."""
    if task_space:
        h, pi, _ = _two_agents(True, importance_sampling=True, backend=backend)
        x0, level, T, dt = TWO_ACTIVE, 1, 0.5, 0.1
    else:
        h, pi, _ = single_agent(importance_sampling=True, backend=backend)
        x0, level, T, dt = ACTIVE, 1, 0.07, 0.01
    policy, p, mem = bound_policy(h, x0, T=T, dt=dt)
    H = int(round(T / dt))
    rng = np.random.default_rng(13)
    policy.nominal[:H] = rng.normal(0.0, 0.3, (H, h.system.nu))
    policy.nominal[H:] = 0.0
    rtol = 1e-12 if backend == "casadi" else 1e-8  # libmvec's sin/cos, ≤ 4 ulp, in the lane kernel
    x = np.array(x0, dtype=float)
    for step in range(2):
        nominal = policy.nominal.copy()
        u = policy.command(step, step * dt, x, mem)
        horizon = H - step
        S_ref, updated, u_ref = brute_force_importance_sampling(
            h, x, policy.noise[:, :horizon], nominal, dt, pi, p, level, task_space
        )
        np.testing.assert_allclose(policy.S[: pi.samples], S_ref, rtol=rtol)
        np.testing.assert_allclose(u, u_ref, rtol=1e-6, atol=1e-10)
        # the nominal, updated at every step of the horizon, then shifted by one step
        np.testing.assert_allclose(policy.nominal[: horizon - 1], updated[1:], rtol=1e-6, atol=1e-10)
        np.testing.assert_array_equal(policy.nominal[-1], 0.0)
        x = (
            x
            + dt
            * np.asarray(
                ca.Function("f", [h.system.x, h.system.u], [h.system.f + ca.mtimes(h.system.G, h.system.u)])(
                    x, h.control_function()(x, np.zeros(h.n_mem), np.zeros(h.n_v), p)[0]
                )
            ).ravel()
        )


@pytest.mark.parametrize("backend", ["lanes", "casadi"])
def test_the_papers_cost_timing_charges_the_state_after_each_step(backend):
    h, pi, _ = single_agent(importance_sampling=True, backend=backend, cost_timing="end")
    x0, T, dt = ACTIVE, 0.07, 0.01
    policy, p, mem = bound_policy(h, x0, T=T, dt=dt)
    H = int(round(T / dt))
    policy.nominal[:H] = np.random.default_rng(5).normal(0.0, 0.3, (H, h.system.nu))
    nominal = policy.nominal.copy()
    policy.command(0, 0.0, np.asarray(x0, dtype=float), mem)
    S_ref, _, _ = brute_force_importance_sampling(h, x0, policy.noise[:, :H], nominal, dt, pi, p, 1, False)
    np.testing.assert_allclose(policy.S[: pi.samples], S_ref, rtol=1e-12 if backend == "casadi" else 1e-8)
    with pytest.raises(ConfigError, match="cost_timing='middle' must be one of"):
        PathIntegral(samples=10, noise_variance=0.1, alpha=10.0, running_cost=ca.SX(0), cost_timing="middle")


@pytest.mark.slow
def test_closed_loop_pi_gets_past_the_obstacle_in_seconds():
    """The paper's single-agent scenario with a small sampler (M = 100, receding H = 100 steps of
    0.02 s): where PD stays stuck 34.6 m from the goal in front of the obstacle, the PI level
    steers around it (x beyond the obstacle's far side, 20 + 8 m) without touching it."""
    from nspi_sym import scenarios

    s = scenarios.get("single-agent").build("pi", {"pi.samples": 100, "pi.horizon": 100, "dt": 0.02})
    r = ns.simulate(s.hierarchy, s.x0, s.T, s.dt, seed=0)
    assert r.x[-1, 0] > 28.0
    assert r.min_clearance > 0.0
    assert r.final_errors[1] < 10.0
    again = ns.simulate(s.hierarchy, s.x0, s.T, s.dt, seed=0)
    np.testing.assert_array_equal(r.x, again.x)
