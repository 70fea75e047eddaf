"""Plain MPPI on the whole system: estimator against brute-force NumPy, validation, campaigns."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from nspi_sym import cli, scenarios
from nspi_sym.controllers.mppi import mppi_costs, mppi_hierarchy, simulate_mppi
from nspi_sym.errors import ConfigError

WEIGHTS = dict(goal_weight=0.07, terminal_weight=1.0, obstacle_weight=50.0, margin=3.0, task_weight=1.0)
CENTRE, RADIUS, GOAL = np.array([20.0, 0.0]), 8.0, np.array([40.0, 0.0])


def brute_force_mppi(x0, nominal, noise, dt, s_hat, lam, w):
    """MPPI written out sample by sample in NumPy: unicycle rollouts, the tasks as costs,
    the importance-sampling correction λ ūᵀΣ⁻¹(ŝε/√Δt)Δt + (λ/2) ūᵀΣ⁻¹ū Δt, the usual update."""
    M, H, _ = noise.shape
    alpha = lam / s_hat**2
    S = np.zeros(M)
    for j in range(M):
        px, py, s, th = x0
        for t in range(H):
            u = nominal[t] + s_hat * noise[j, t] / math.sqrt(dt)
            d = math.hypot(px - CENTRE[0], py - CENTRE[1])
            L = w["goal_weight"] * ((px - GOAL[0]) ** 2 + (py - GOAL[1]) ** 2)
            L += w["obstacle_weight"] * max(0.0, w["margin"] - (d - RADIUS)) ** 2
            S[j] += L * dt + alpha * s_hat * nominal[t] @ noise[j, t] * math.sqrt(dt)
            S[j] += 0.5 * alpha * nominal[t] @ nominal[t] * dt
            px, py, s, th = px + dt * s * math.cos(th), py + dt * s * math.sin(th), s + dt * u[0], th + dt * u[1]
        S[j] += w["terminal_weight"] * ((px - GOAL[0]) ** 2 + (py - GOAL[1]) ** 2)
    wts = np.exp(-(S - S.min()) / lam)
    wts /= wts.sum()
    updated = nominal + s_hat / math.sqrt(dt) * np.einsum("j,jti->ti", wts, noise)
    return updated, S


@pytest.fixture(scope="module")
def single_agent():
    return scenarios.get("single-agent").build("pd", {"start": [10.0, 2.0, 1.5, 0.1]})


@pytest.mark.parametrize("backend", ["lanes", "casadi"])
def test_estimator_equals_brute_force_numpy_mppi(single_agent, backend):
    setup = single_agent
    h, ctrl = mppi_hierarchy(setup, samples=37, noise_variance=0.5, lam=2.0, horizon=7, keep_noise=True, **WEIGHTS)
    ctrl.backend, ctrl.chunk, ctrl.block = backend, 16, 3  # 37 samples, 7 steps: neither a multiple
    level = h.external_levels[0]
    policy = ctrl.bind(h, level.index)
    p = h.parameter_vector()
    x0 = np.asarray(setup.x0, dtype=float)
    policy.reset(x0=x0, mem=np.zeros(0), t0=0.0, T=1.0, dt=0.01, p=p, rng=np.random.default_rng(3))
    nominal = np.random.default_rng(1).normal(scale=0.7, size=(7, 2))
    policy.nominal[:7] = nominal
    u = policy.command(0, 0.0, x0, np.zeros(0))
    noise = policy.noise[:, :7]
    ref, S_ref = brute_force_mppi(x0, nominal, noise, 0.01, ctrl.noise, ctrl.lam, WEIGHTS)
    np.testing.assert_allclose(policy.S[:37], S_ref, rtol=1e-9)
    np.testing.assert_allclose(u, ref[0], rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(policy.nominal[:6], ref[1:], rtol=1e-7, atol=1e-12)  # warm start: shifted


def test_costs_cover_every_task_with_named_weights():
    setup = scenarios.get("two-agents").build("pd", {})
    L, phi, params = mppi_costs(setup, **WEIGHTS)
    names = [p.name for p in params]
    assert {f"mppi.{k}" for k in WEIGHTS} <= set(names)
    assert "obstacle.centre" in names and "spacing.distance" in names  # obstacle penalty, spacing error


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"horizon": 0}, "horizon=0 must be an integer >= 1"),
        ({"horizon": 2.5}, "horizon=2.5"),
        ({"noise_variance": -1.0}, "noise_variance=-1.0 must be a finite number > 0"),
        ({"lam": 0.0}, "lam=0.0 must be a finite number > 0"),
        ({"samples": 0}, "samples=0 must be an integer >= 1"),
        ({"obstacle_weight": -2.0}, "obstacle_weight=-2.0 must be a finite number >= 0"),
        ({"margin": float("nan")}, "margin=nan"),
        ({"goal_weight": True}, "goal_weight=True"),
    ],
)
def test_bad_input_is_rejected(single_agent, kwargs, message):
    args = dict(samples=10, noise_variance=1.0, lam=1.0, horizon=5, **WEIGHTS)
    args.update(kwargs)
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(".", r"\.")):
        mppi_hierarchy(single_agent, **args)


def test_missing_or_unknown_weight_is_rejected(single_agent):
    weights = dict(WEIGHTS)
    del weights["margin"]
    with pytest.raises(ConfigError, match=r"missing \['margin'\]"):
        mppi_hierarchy(single_agent, samples=10, noise_variance=1.0, lam=1.0, horizon=5, **weights)


def test_closed_loop_reports_the_scenario_diagnostics_and_is_seeded(single_agent):
    args = dict(samples=64, noise_variance=1.0, lam=1.0, horizon=20, T=0.3, **WEIGHTS)
    a = simulate_mppi(single_agent, seed=5, **args)
    b = simulate_mppi(single_agent, seed=5, **args)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.level_names == ["obstacle", "goal"] and a.errors.shape == (31, 2)
    d = np.linalg.norm(a.x[:, :2] - CENTRE, axis=1) - RADIUS
    np.testing.assert_allclose(a.clearance[:, 0], d, rtol=1e-12)
    np.testing.assert_allclose(a.errors[:, 1], np.linalg.norm(a.x[:, :2] - GOAL, axis=1), rtol=1e-12)
    assert "mppi.ess" in a.stats and len(a.stats["mppi.ess"]) == 30
    c = simulate_mppi(single_agent, seed=6, **args)
    assert not np.array_equal(a.x, c.x)


def test_input_limits_clip_the_applied_input(single_agent):
    r = simulate_mppi(
        single_agent,
        seed=0,
        samples=64,
        noise_variance=4.0,
        lam=1.0,
        horizon=10,
        T=0.2,
        input_limits=([-0.1, -0.05], [0.1, 0.05]),
        **WEIGHTS,
    )
    assert np.all(np.abs(r.u[:, 0]) <= 0.1) and np.all(np.abs(r.u[:, 1]) <= 0.05)
    assert np.any(np.isclose(np.abs(r.u[:, 0]), 0.1))


@pytest.mark.slow
def test_mppi_runs_in_a_campaign(tmp_path, capsys):
    out = tmp_path / "m"
    code = cli.main(
        [
            "run",
            "two-agents",
            "--controller",
            "mppi",
            "--trials",
            "1",
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
            "--set",
            "T=1.0",
            "--set",
            "mppi.samples=64",
        ]
    )
    capsys.readouterr()
    assert code == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["controller"] == "mppi" and s["levels"] == ["obstacle", "centroid", "spacing"]
    assert "mppi.ess" in s["controller_stats"]
    assert "plain MPPI" in (out / "report.md").read_text()
