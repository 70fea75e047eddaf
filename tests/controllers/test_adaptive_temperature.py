"""Adaptive temperature (``ess_target``) of the path-integral sampler and of MPPI.

The ESS solve (:func:`~nspi_sym.controllers.pi_sampler.temperature_for_ess`) against a dense grid
over λ in NumPy, its limits, and closed loops that hold ESS = ess_target·M at every step while
the costs (with the importance-sampling correction at the configured α) stay those of λ fixed.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.campaigns.tuning import make_tune_spec
from nspi_sym.controllers.mppi import simulate_mppi
from nspi_sym.controllers.path_integral import PathIntegral, normalised_weights
from nspi_sym.controllers.pi_sampler import ESS_RTOL, effective_sample_size, temperature_for_ess
from nspi_sym.errors import ConfigError
from support.path_integral import ACTIVE, bound_policy, single_agent


def grid_ess(S: np.ndarray, log_lams: np.ndarray) -> np.ndarray:
    """ESS(λ) = (Σw)²/Σw², w_j = exp(−(S_j − min S)/λ) over the finite S_j, at every λ of the grid."""
    S = S[np.isfinite(S)]
    d = S - S.min()
    w = np.exp(-d[None, :] / np.exp(log_lams)[:, None])
    return w.sum(axis=1) ** 2 / (w**2).sum(axis=1)


def brute_force_root(S: np.ndarray, target: float) -> tuple[float, float]:
    """The grid interval [λ_a, λ_b] in which ESS crosses ``target`` (dense grid, step 10⁻³ in log λ)."""
    d = S[np.isfinite(S)] - np.nanmin(S[np.isfinite(S)])
    gaps = d[d > 0]
    log_lams = np.arange(math.log(gaps.min()) - 8.0, math.log(gaps.max()) + 22.0, 1e-3)
    ess = grid_ess(S, log_lams)
    assert np.all(np.diff(ess) >= -1e-9 * ess[1:])  # ESS does not decrease with λ
    i = int(np.argmax(ess >= target))
    assert 0 < i, "the grid must start below the target"
    return math.exp(log_lams[i - 1]), math.exp(log_lams[i])


COSTS = {
    "exponential": lambda r: r.exponential(10.0, 200),
    "wide": lambda r: 10.0 ** r.uniform(-3, 4, 60),
    "huge": lambda r: 1e6 + r.normal(0, 50.0, 100),
    "ties": lambda r: np.concatenate([np.full(5, 2.0), 2.0 + r.exponential(1.0, 45)]),
    "non-finite": lambda r: np.concatenate([r.exponential(1.0, 40), [np.inf, np.nan, -np.inf, np.nan]]),
}


@pytest.mark.parametrize("kind", sorted(COSTS))
@pytest.mark.parametrize("fraction", [0.02, 0.1, 0.3, 0.9])
def test_the_temperature_matches_a_dense_grid_over_lambda(kind, fraction):
    r = np.random.default_rng(sorted(COSTS).index(kind))
    S = COSTS[kind](r)
    n = int(np.isfinite(S).sum())
    n0 = int(np.sum(S[np.isfinite(S)] == np.min(S[np.isfinite(S)])))
    target = max(fraction * S.size, n0 + 0.5)
    if target >= n:
        target = n - 0.5
    lam = temperature_for_ess(S, target, lam_default=1.0)
    lo, hi = brute_force_root(S, target)
    assert lo / (1 + ESS_RTOL) <= lam <= hi * (1 + ESS_RTOL)
    ess = effective_sample_size(S, lam)
    assert ess == pytest.approx(target, rel=5 * ESS_RTOL)
    # the weights the sampler forms at λ give that ESS: (Σw)²/Σw² of the normalised weights
    w = normalised_weights(S, lam)
    assert 1.0 / np.sum(w**2) == pytest.approx(ess, rel=1e-12)


def test_equal_costs_or_a_single_finite_one_keep_the_default_temperature():
    assert temperature_for_ess(np.full(10, 3.5), 4.0, lam_default=0.7) == 0.7
    assert temperature_for_ess(np.array([np.nan, 1.0, np.inf]), 2.0, lam_default=2.5) == 2.5
    assert temperature_for_ess(np.array([5.0]), 1.0, lam_default=1.0) == 1.0


def test_targets_beyond_the_reachable_range_take_the_bracket_ends():
    S = np.array([0.0, 0.0, 1.0, 2.0, 3.0, np.nan])  # ESS(0⁺) = 2 (two minimisers), ESS(∞) = 5
    lo = temperature_for_ess(S, 1.0, lam_default=1.0)
    assert lo == pytest.approx(1.0 / 700.0) and effective_sample_size(S, lo) == pytest.approx(2.0, rel=1e-12)
    hi = temperature_for_ess(S, 6.0, lam_default=1.0)  # more than the 5 finite costs: as uniform as it gets
    assert hi == pytest.approx(3.0e9) and effective_sample_size(S, hi) == pytest.approx(5.0, rel=1e-9)


def test_no_finite_cost_or_a_bad_target_is_an_error():
    with pytest.raises(FloatingPointError, match="non-finite"):
        temperature_for_ess(np.array([np.nan, np.inf]), 1.0, lam_default=1.0)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ConfigError, match="target"):
            temperature_for_ess(np.array([0.0, 1.0]), bad, lam_default=1.0)


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5, math.nan, True, "0.1"])
def test_a_bad_ess_target_names_the_argument(bad):
    with pytest.raises(ConfigError, match="ess_target="):
        PathIntegral(samples=10, noise_variance=0.1, alpha=1.0, running_cost=ca.SX(0), ess_target=bad)


def test_the_scenario_parameters_are_checked_and_reach_the_controllers():
    scen = scenarios.get("single-agent")
    for name in ("pi.ess_target", "mppi.ess_target"):
        with pytest.raises(ConfigError, match=f"'{name}' = 1.5 is above its limit 1"):
            scen.values({name: 1.5})
        with pytest.raises(ConfigError, match=f"'{name}' = -0.1 must be >= 0"):
            scen.values({name: -0.1})
    ctrl = scen.build("pi", {"pi.ess_target": 0.2, "pi.samples": 64}).hierarchy.level("goal").controller
    assert ctrl.ess_target == 0.2
    assert scen.build("pi", {"pi.samples": 64}).hierarchy.level("goal").controller.ess_target is None
    for name in scenarios.names():
        params = scenarios.get(name).parameters
        assert "pi.ess_target" in params and ("mppi.ess_target" in params) == ("mppi.samples" in params), name


def test_the_tuner_searches_the_ess_target_as_a_choice():
    spec = make_tune_spec("single-agent", "pi", 2, fixed={"damping": 0.0})
    dim = next(d for d in spec.space if d.name == "pi.ess_target")
    assert dim.kind == "choice" and 0.0 in dim.choices and all(0 <= c <= 1 for c in dim.choices)
    with pytest.raises(ConfigError, match="--range pi.ess_target: a choice among"):
        make_tune_spec("single-agent", "pi", 2, ranges={"pi.ess_target": (0.0, 0.5)})


# ----------------------------------------------------------------------------- closed loop
def _single_agent(**kwargs):
    h, pi, _ = single_agent(samples=120, chunk=32, block=4, **kwargs)
    return h, pi


def _bound(h, T, dt, seed):
    policy, _, mem = bound_policy(h, ACTIVE, T=T, dt=dt, seed=seed)
    return policy, mem


@pytest.mark.parametrize("backend", ["lanes", "casadi"])
def test_each_step_holds_the_ess_and_weights_the_same_costs_at_lambda_t(backend):
    """With importance sampling and a nonzero nominal: the rollout costs S̃ (their Girsanov
    correction at the configured α) equal those of the fixed-λ sampler on the same noise, λ_t gives
    ESS = q·M, and the nominal's update is the NumPy one with the weights at λ_t."""
    q, dt, H = 0.25, 0.01, 9
    fixed, _ = _single_agent(importance_sampling=True, horizon=H, backend=backend)
    adaptive, pi = _single_agent(importance_sampling=True, horizon=H, backend=backend, ess_target=q)
    pa, mem = _bound(adaptive, 1.0, dt, seed=4)
    pf, _ = _bound(fixed, 1.0, dt, seed=4)
    nominal = np.random.default_rng(2).normal(0.0, 0.5, (H, 2))
    for policy in (pa, pf):
        policy.nominal[:H] = nominal
    x = ACTIVE.copy()
    for step in range(4):
        before = pa.nominal[:H].copy()
        pa.command(step, step * dt, x, mem)
        pf.nominal[:] = 0.0
        pf.nominal[:H] = before
        pf.command(step, step * dt, x, mem)
        M = pi.samples
        np.testing.assert_array_equal(pa.S[:M], pf.S[:M])  # same noise, same costs: only λ differs
        lam = pa.stats["lam"][-1]
        assert pf.stats["lam"][-1] == pi.lam and lam != pi.lam
        assert pa.stats["ess"][-1] == pytest.approx(q * M, rel=5 * ESS_RTOL)
        w = normalised_weights(pa.S[:M], lam)
        updated = before + pi.noise / math.sqrt(dt) * np.einsum("j,jti->ti", w, pa.noise[:, :H])
        np.testing.assert_allclose(pa.nominal[: H - 1], updated[1:], rtol=1e-9, atol=1e-12)


def test_a_closed_loop_holds_the_ess_target_at_every_step_and_is_seeded():
    h, pi = _single_agent(ess_target=0.1, horizon=30)
    a = ns.simulate(h, ACTIVE, T=0.2, dt=0.01, seed=3)
    b = ns.simulate(_single_agent(ess_target=0.1, horizon=30)[0], ACTIVE, T=0.2, dt=0.01, seed=3)
    np.testing.assert_array_equal(a.u, b.u)
    ess, lam = np.asarray(a.stats["goal.ess"]), np.asarray(a.stats["goal.lam"])
    assert ess.shape == (20,) and lam.shape == (20,)
    np.testing.assert_allclose(ess, 0.1 * pi.samples, rtol=5 * ESS_RTOL)
    assert np.all(lam > 0) and np.ptp(lam) > 0  # a temperature per step
    off = ns.simulate(_single_agent(horizon=30)[0], ACTIVE, T=0.2, dt=0.01, seed=3)
    np.testing.assert_array_equal(off.stats["goal.lam"], np.full(20, pi.lam))


def test_mppi_holds_the_ess_target_at_every_step():
    setup = scenarios.get("single-agent").build("pd", {"start": [10.0, 2.0, 1.5, 0.1]})
    weights = dict(goal_weight=0.07, terminal_weight=1.0, obstacle_weight=50.0, margin=3.0, task_weight=1.0)
    args = dict(samples=96, noise_variance=0.5, lam=1.0, horizon=15, T=0.2, **weights)
    res = simulate_mppi(setup, seed=2, ess_target=0.3, **args)
    np.testing.assert_allclose(res.stats["mppi.ess"], 0.3 * 96, rtol=5 * ESS_RTOL)
    assert np.ptp(res.stats["mppi.lam"]) > 0
    fixed = simulate_mppi(setup, seed=2, **args)
    np.testing.assert_array_equal(fixed.stats["mppi.lam"], np.full(20, 1.0))
