"""PathIntegral(precision="float32"): the same estimator with float rollouts, checked against float64."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.controllers.path_integral import PathIntegral, Sampler
from nspi_sym.errors import ConfigError
from support.path_integral import ACTIVE, bound_policy, brute_force_control, single_agent

T, DT = 0.07, 0.01  # 7 steps: not a multiple of the block (3); 50 samples: not of the chunk (16)


def _command(precision: str, rng: str = "numpy", **kwargs):
    h, pi, cost = single_agent(keep_noise=True, precision=precision, rng=rng, **kwargs)
    policy, p, mem = bound_policy(h, ACTIVE, T=T, dt=DT)
    assert policy.backend == "lanes"
    return h, pi, cost, policy, p, policy.command(0, 0.0, ACTIVE, mem)


@pytest.mark.parametrize("rng", ["numpy", "philox"])
def test_float32_costs_and_input_match_the_brute_force_estimator(rng):
    h, pi, cost, policy, p, u = _command("float32", rng)
    noise = policy.noise[:, :7].astype(np.float64)
    ref, S_ref = brute_force_control(h, ACTIVE, noise, DT, pi.noise, pi.lam, cost, cost, p)
    S = policy.S[: pi.samples]
    # 7 float steps of the closed loop: relative rounding of a few 1e-7 on costs of ~60
    np.testing.assert_allclose(S, S_ref, rtol=2e-6)
    assert not np.allclose(S, S_ref, rtol=1e-10, atol=1e-10)  # the rollouts ran in float
    # weights exp(−ΔS/λ), λ = 1: cost errors of ~1e-4 move the weights by ~1e-4, and u (a weighted
    # mean of noise of scale ŝ/√Δt ≈ 3.2, here ~1e-3 from cancellation) by ~1e-6 absolute
    np.testing.assert_allclose(u, ref, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("rng", ["numpy", "philox"])
def test_the_same_seed_gives_float64s_normals_and_nearby_costs(rng):
    p64, u64 = _command("float64", rng)[3::2]
    p32, u32 = _command("float32", rng)[3::2]
    n64, n32 = p64.noise.astype(np.float64), p32.noise.astype(np.float64)
    # Box–Muller in float (numpy) or the same float64 normals (philox, rounded when read)
    np.testing.assert_allclose(n32, n64, rtol=0, atol=0 if rng == "philox" else 8 * 2.0**-23 * 6)
    np.testing.assert_allclose(p32.S, p64.S, rtol=2e-6)
    np.testing.assert_allclose(u32, u64, rtol=1e-4, atol=1e-5)


def test_float32_results_do_not_depend_on_the_threads_and_the_seed_fixes_them():
    runs = {}
    for threads, seed in ((1, 3), (2, 3), (3, 3), (2, 4)):
        h, _, _ = single_agent(samples=100, threads=threads, precision="float32")
        runs[threads, seed] = ns.simulate(h, ACTIVE, T=0.05, dt=0.01, seed=seed).u
    np.testing.assert_array_equal(runs[1, 3], runs[2, 3])
    np.testing.assert_array_equal(runs[1, 3], runs[3, 3])
    assert not np.array_equal(runs[2, 3], runs[2, 4])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(precision="float16"), r"precision='float16' must be one of \['float64', 'float32'\]"),
        (dict(precision="float32", backend="casadi"), "precision='float32' is an option of the lanes backend"),
        (dict(lanes=True), "lanes=True must be an integer"),
    ],
)
def test_bad_precision_arguments_name_the_argument(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        PathIntegral(samples=10, noise_variance=0.1, alpha=10.0, running_cost=ca.SX(1.0), sampler=Sampler(**kwargs))


def test_the_scenario_parameter_reaches_pi_and_mppi():
    scen = scenarios.get("single-agent")
    with pytest.raises(ConfigError, match="precision"):
        scen.values({"sampler.precision": "half"})
    setup = scen.build("pi", {"sampler.precision": "float32", "pi.samples": 64})
    assert setup.hierarchy.level("goal").controller.precision == "float32"
    assert scen.build("pi", {"pi.samples": 64}).hierarchy.level("goal").controller.precision == "float64"
    from nspi_sym.campaigns.sampling_options import mppi_setup_hierarchy

    h = mppi_setup_hierarchy(scen.build("pd", {"sampler.precision": "float32"}))
    assert h.external_levels[0].controller.precision == "float32"
    for name in scenarios.names():
        assert "sampler.precision" in scenarios.get(name).parameters, name


def test_the_tuner_searches_the_precision_as_a_choice():
    from nspi_sym.campaigns.tuning import make_tune_spec

    spec = make_tune_spec("single-agent", "pi", 2, fixed={"damping": 0.0})
    dim = next(d for d in spec.space if d.name == "sampler.precision")
    assert dim.kind == "choice" and set(dim.choices) == {"float64", "float32"}
    assert dim.describe() == "sampler.precision ∈ {float64, float32}"
    fixed = make_tune_spec("single-agent", "pi", 2, fixed={"damping": 0.0, "sampler.precision": "float64"})
    assert "sampler.precision" not in {d.name for d in fixed.space}
