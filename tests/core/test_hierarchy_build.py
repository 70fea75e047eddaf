"""Building a hierarchy: construction errors, one compiled call over a batch, rebuilding with new
controllers, and the singular points where a level's terms are undefined (dropped, stopped or warned about).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios, tasks
from nspi_sym.errors import ConfigError, DerivationError, ModelError
from support.hierarchy import C, active_states, two_agents


# ----------------------------------------------------------------------------- construction errors
def test_task_from_another_system_is_a_clear_error():
    uni, other = ns.models.unicycle(), ns.models.unicycle()
    with pytest.raises(ModelError, match=r"level 2 \(task 'goal'\) does not fit system 'unicycle'.*another system"):
        ns.Hierarchy(uni, [(tasks.obstacle_distance(uni), ns.PD(3.0)), (tasks.position(other), ns.PD(1.0, 1.0))])


def test_wrong_gain_shape_names_gain_and_shapes():
    uni = ns.models.unicycle()
    with pytest.raises(ConfigError, match=r"gain goal\.kd has shape \(3,\); the task has dimension 2"):
        ns.Hierarchy(uni, [(tasks.position(uni), ns.PD(1.0, [1.0, 2.0, 3.0]))])
    with pytest.raises(ConfigError, match=r"gain obstacle\.kp has shape \(2, 2\); the task has dimension 1"):
        ns.Hierarchy(uni, [(tasks.obstacle_distance(uni), ns.PD(np.eye(2)))])


def test_other_construction_errors():
    uni = ns.models.unicycle()
    goal = tasks.position(uni)
    with pytest.raises(ConfigError, match="projector='stacked'"):
        ns.Hierarchy(uni, [(goal, ns.PD(1.0))], projector="stacked")
    with pytest.raises(ConfigError, match="damping=-0.1"):
        ns.Hierarchy(uni, [(goal, ns.PD(1.0))], damping=-0.1)
    with pytest.raises(ConfigError, match="at least one level"):
        ns.Hierarchy(uni, [])
    with pytest.raises(ConfigError, match="unique"):
        ns.Hierarchy(uni, [(goal, ns.PD(1.0)), (tasks.position(uni), ns.PD(1.0))])
    with pytest.raises(ConfigError, match="not a PD"):
        ns.Hierarchy(uni, [(goal, object())])
    with pytest.raises(DerivationError, match="level 1 \\(task 'speed'\\).*relative degree"):
        # σ = [s, p_x]: ṡ = a has relative degree 1, p̈_x = a cos θ − ... has 2
        ns.Hierarchy(uni, [(ns.Task("speed", h=ca.vertcat(uni.x[2], uni.x[0]), target=[0.0, 0.0]), ns.PD(1.0))])


def test_one_compiled_call_evaluates_a_batch():
    """The whole hierarchy is one SX function: mapping it over states equals state-by-state calls."""
    h = two_agents()
    fn = h.control_function()
    states = active_states("two", n=6, seed=20)
    batch = fn.map(len(states))
    X = np.array(states).T
    p = h.parameter_vector()
    U = np.asarray(
        batch(X, np.zeros((0, len(states))), np.zeros((0, len(states))), np.tile(p[:, None], len(states)))[0]
    )
    for i, x in enumerate(states):
        np.testing.assert_allclose(U[:, i], np.asarray(fn(x, [], [], p)[0]).ravel(), atol=1e-13)


def test_a_level_must_be_a_pair():
    uni = ns.models.unicycle()
    with pytest.raises(ConfigError, match=r"level 1 must be a Level or a \(task, controller\) pair, got 3 elements"):
        ns.Hierarchy(uni, [(tasks.position(uni), ns.PD(1.0, 1.0), 3)])
    with pytest.raises(ConfigError, match=r"level 2 must be a Level or a \(task, controller\) pair, got Task"):
        ns.Hierarchy(uni, [(tasks.position(uni), ns.PD(1.0, 1.0)), tasks.obstacle_distance(uni)])


def test_one_external_controller_instance_on_two_levels_is_refused():
    import casadi as ca

    from nspi_sym.controllers.path_integral import PathIntegral

    uni = ns.models.unicycle()
    pi = PathIntegral(samples=4, noise_variance=0.1, alpha=1.0, running_cost=ca.SX(0.0))
    with pytest.raises(ConfigError, match=r"levels 1 and 2 share one PathIntegral instance"):
        ns.Hierarchy(uni, [(tasks.position(uni), pi), (tasks.obstacle_distance(uni), pi)])
    shared_pd = ns.PD(1.0, 1.0)  # an inline controller holds no state: sharing it is fine
    ns.Hierarchy(uni, [(tasks.obstacle_distance(uni), shared_pd), (tasks.position(uni), shared_pd)])


def test_with_controllers_rebuilds_with_the_levels_new_controllers():
    """h.with_controllers({...}) equals the hierarchy built anew with those controllers."""
    h = two_agents(projector="augmented", damping=0.01)
    names = [e.task.name for e in h.levels]
    new = {names[1]: ns.PD(2.0, 3.0), 2: ns.PD(0.5, 0.7)}
    rebuilt = h.with_controllers(new)
    assert (rebuilt.projector, rebuilt.damping, rebuilt.name) == ("augmented", 0.01, h.name)
    assert (rebuilt.rank_tol, rebuilt.derivatives, rebuilt.metric) == (h.rank_tol, h.derivatives, h.metric)
    assert [e.controller for e in rebuilt.levels] == [h.levels[0].controller, new[names[1]], new[2]]
    expected = ns.Hierarchy(
        h.system,
        [(e.task, c) for e, c in zip(h.levels, [e.controller for e in rebuilt.levels])],
        projector="augmented",
        damping=0.01,
    )
    for x in active_states("two", n=3, seed=5):
        u = [np.asarray(g.control_function()(x, [], [], g.parameter_vector())[0]) for g in (rebuilt, expected, h)]
        np.testing.assert_array_equal(u[0], u[1])
        assert not np.allclose(u[0], u[2])
    with pytest.raises(ConfigError, match="no level with task 'nope'"):
        h.with_controllers({"nope": ns.PD(1.0)})


# ----------------------------------------------------------------------------- singular points
def _distance_above_goal(projector, damping):
    import casadi as ca

    uni = ns.models.unicycle()
    p = uni.select("position")
    distance = ns.Task("dist", h=ca.norm_2(p - ca.DM(C)), target=[12.0])
    goal = tasks.position(uni, target=[40.0, 0.0])
    return ns.Hierarchy(uni, [(distance, ns.PD(3.0, 1.0)), (goal, ns.PD(0.04, 0.05))], projector, damping)


@pytest.mark.parametrize("projector", ["successive", "augmented"])
def test_with_the_exact_inverse_a_level_drops_out_where_its_terms_are_undefined(projector):
    """At the obstacle centre ∂‖p − c‖/∂p = 0/0: the exact inverse counts the NaN row as a zero
    row, so u is the goal level's alone; ``defined`` flags the level."""
    import casadi as ca

    h = _distance_above_goal(projector, 0.0)
    uni = h.system
    alone = ns.Hierarchy(uni, [(tasks.position(uni, target=[40.0, 0.0]), ns.PD(0.04, 0.05))])
    centre = np.array([C[0], C[1], 1.0, 0.3])
    args = (np.zeros(h.n_mem), np.zeros(h.n_v), h.parameter_vector())
    u = np.asarray(h.control_function()(centre, *args)[0]).ravel()
    u_alone = np.asarray(alone.control_function()(centre, np.zeros(0), np.zeros(0), alone.parameter_vector())[0])
    np.testing.assert_allclose(u, u_alone.ravel(), rtol=1e-12, atol=1e-15)
    defined = ca.Function("d", h.inputs, [h.defined])
    np.testing.assert_array_equal(np.asarray(defined(centre, *args)).ravel(), [0.0, 1.0])
    np.testing.assert_array_equal(np.asarray(defined(centre + [1.0, 0, 0, 0], *args)).ravel(), [1.0, 1.0])


def test_with_damping_a_singular_point_stops_the_simulation_and_names_the_level():
    from nspi_sym.derive import SingularTermsWarning

    h = _distance_above_goal("successive", 0.1)
    with pytest.warns(SingularTermsWarning, match=r"level 1 \(task 'dist'\) is undefined at t = 0 s"):
        with pytest.raises(FloatingPointError, match=r"level 1 \('dist'\) had undefined terms on the way"):
            ns.simulate(h, [C[0], C[1], 1.0, 0.3], 0.05, 0.01)


def test_simulate_warns_once_per_level_with_the_state():
    from nspi_sym.derive import SingularTermsWarning

    setup = scenarios.get("single-agent").build("pd", {"T": 0.05})
    start = np.array([20.0, 0.0, 0.0, 0.0])  # at the centre, at rest: stays there for a few steps
    with pytest.warns(SingularTermsWarning) as record:
        r = ns.simulate(setup.hierarchy, start, 0.05, 0.01)
    ours = [w for w in record if issubclass(w.category, SingularTermsWarning)]
    assert len(ours) == 1
    message = str(ours[0].message)
    assert "level 1 (task 'obstacle') is undefined at t = 0 s, state [px=20, py=0, s=0, theta=0]" in message
    assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.u))


def test_term_functions_warn_at_a_singular_point():
    from nspi_sym.derive import SingularTermsWarning

    setup = scenarios.get("single-agent").build("pd")
    terms = setup.hierarchy.levels[0].terms
    with pytest.warns(SingularTermsWarning, match=r"obstacle_Lambda is undefined \(non-finite\) at x = \[20\.0, 0\.0"):
        value = terms.Lambda([20.0, 0.0, 1.0, 0.0], terms.params.vector())
    assert np.all(np.isnan(np.asarray(value)))  # the value itself stays NaN: no number is made up
