"""composition="compensated": each level gets the task acceleration it asks for whatever the levels
above do (where its rows are free), and strict priority holds as with the paper's composition."""

from __future__ import annotations

import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym.errors import ConfigError
from support.hierarchy import EXACT, Free, Probe, two_agent_state, two_agents


def rebuilt(composition, external=()):
    h = two_agents()
    levels = [(e.task, Free() if e.task.name in external else e.controller) for e in h.levels]
    return ns.Hierarchy(h.system, levels, projector="augmented", composition=composition, name=f"two_{composition}")


def one_agent_active(n, seed=0):
    """States with one agent's obstacle row active: 1 + 2 + 1 rows on the 4 inputs, every level's
    rows free of the ones above."""
    rng = np.random.default_rng(seed)
    return [two_agent_state(rng, (i % 2 == 0, i % 2 == 1)) for i in range(n)]


def asked_and_got(probe, x):
    """Per level: Λ_k u_k (what the level asks for, alone) and Λ_k u (what it gets), on its active rows."""
    out = probe(x)
    rows = []
    for k in range(probe.K):
        active = out["a"][k] == 1.0
        L = out["L"][k]
        rows.append(((L @ out["u_k"][k])[active], (L @ out["u"])[active]))
    return rows


def test_a_compensated_level_gets_the_acceleration_it_asks_for():
    compensated, projected = Probe(rebuilt("compensated")), Probe(rebuilt("projected"))
    worst_projected = 0.0
    for x in one_agent_active(8):
        for asked, got in asked_and_got(compensated, x):
            assert np.max(np.abs(got - asked), initial=0.0) <= EXACT * max(1.0, np.max(np.abs(asked), initial=0.0))
        for asked, got in asked_and_got(projected, x)[1:]:
            worst_projected = max(worst_projected, np.max(np.abs(got - asked), initial=0.0))
    assert worst_projected > 1e-3  # the paper's composition leaves the levels above's share uncorrected


def test_compensated_levels_keep_strict_priority():
    h = rebuilt("compensated", external=("centroid", "spacing"))
    probe = Probe(h)
    rng = np.random.default_rng(1)
    for x in one_agent_active(6, seed=2):
        base = probe(x, v=np.zeros(h.n_v))
        moved = probe(x, v=rng.normal(0.0, 3.0, h.n_v))
        active = base["a"][0] == 1.0
        np.testing.assert_allclose(moved["acc"][0][active], base["acc"][0][active], rtol=0, atol=EXACT)
        lower_only = np.concatenate([np.zeros(h.system.nu), rng.normal(0.0, 3.0, h.system.nu)])
        np.testing.assert_allclose(probe(x, v=lower_only)["acc"][1], base["acc"][1], rtol=0, atol=EXACT)


def test_the_first_level_and_a_one_level_hierarchy_are_unchanged():
    x = one_agent_active(1)[0]
    a, b = Probe(rebuilt("compensated"))(x), Probe(rebuilt("projected"))(x)
    active = b["a"][0] == 1.0
    np.testing.assert_allclose(a["acc"][0][active], b["acc"][0][active], rtol=0, atol=EXACT)
    h = two_agents()
    single = [
        ns.Hierarchy(h.system, [(h.levels[1].task, h.levels[1].controller)], composition=c)
        for c in ("projected", "compensated")
    ]
    np.testing.assert_array_equal(Probe(single[0])(x)["u"], Probe(single[1])(x)["u"])
    assert "composition=compensated" in rebuilt("compensated").describe()
    assert h.with_controllers({}).composition == "projected"
    assert rebuilt("compensated").with_controllers({}).composition == "compensated"


def test_an_unknown_composition_is_named():
    h = two_agents()
    with pytest.raises(ConfigError, match=r"composition='summed' must be one of \['projected', 'compensated'\]"):
        ns.Hierarchy(h.system, [(e.task, e.controller) for e in h.levels], composition="summed")


def test_a_path_integral_level_of_a_compensated_hierarchy_samples_through_the_levels_below():
    """G̃ = G ∂u/∂v_k, the map of the level's input to ẋ with the levels below reacting; with the
    paper's composition it is G N_k ∂u_k/∂v_k."""
    import casadi as ca

    from nspi_sym.controllers.pi_sampler import PathIntegralPolicy

    h = two_agents()
    cost = ca.sumsqr(h.levels[1].error)
    x = one_agent_active(1)[0]
    for composition in ("projected", "compensated"):
        pi = ns.PathIntegral(samples=8, noise_variance=0.1, alpha=1.0, running_cost=cost, horizon=3)
        levels = [(e.task, pi if e.task.name == "centroid" else e.controller) for e in h.levels]
        hc = ns.Hierarchy(h.system, levels, projector="augmented", composition=composition)
        policy = PathIntegralPolicy.symbolic(pi, hc, 1)
        G2 = ca.Function("G2", hc.inputs, [policy.G2])
        v_k = hc.v[hc.levels[1].external_slice]
        exact = ca.Function(
            "G", hc.inputs, [ca.mtimes(hc.system.G, ca.jacobian(hc.u, v_k))[hc.system.actuated_rows(), :]]
        )
        args = (x, np.zeros(hc.n_mem), np.zeros(hc.n_v), hc.parameter_vector())
        np.testing.assert_allclose(np.asarray(G2(*args)), np.asarray(exact(*args)), rtol=0, atol=1e-12)
