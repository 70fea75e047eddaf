"""Closed-loop simulation: integrators, the result object, input limits, seeding, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios, tasks
from nspi_sym.controllers.base import ExternalController, Policy
from nspi_sym.errors import ConfigError, ModelError
from nspi_sym.simulate import ResourceUsageWarning, check_run


def arm_hierarchy():
    """A smooth closed loop (no activation switch): end effector > joint centring on a 3-link arm."""
    arm = ns.models.planar_arm(3)
    return ns.Hierarchy(
        arm,
        [
            (tasks.frame_position(arm, target=(1.2, 1.6), name="end_effector"), ns.PD(4.0, 3.0)),
            (tasks.posture(arm, name="joint_centering"), ns.PD(1.0, 2.0)),
        ],
        name="sim_arm",
    )


ARM_X0 = np.array([0.3, 0.8, -0.4, 0.0, 0.5, 0.0])


def single_agent():
    return scenarios.get("single-agent").build("pd")


# ----------------------------------------------------------------------------- integrators
def test_euler_and_rk4_agree_as_dt_goes_to_zero():
    h = arm_hierarchy()
    gaps = []
    for dt in (1e-2, 1e-3):
        xe = ns.simulate(h, ARM_X0, 2.0, dt, method="euler").x[-1]
        xr = ns.simulate(h, ARM_X0, 2.0, dt, method="rk4").x[-1]
        gaps.append(np.abs(xe - xr).max())
    assert gaps[1] < 5e-3
    assert 5 < gaps[0] / gaps[1] < 20  # Euler's global error is first order in Δt


def test_rk4_is_fourth_order():
    h = arm_hierarchy()
    ref = ns.simulate(h, ARM_X0, 2.0, 0.005, method="rk4").x[-1]
    e1 = np.abs(ns.simulate(h, ARM_X0, 2.0, 0.1, method="rk4").x[-1] - ref).max()
    e2 = np.abs(ns.simulate(h, ARM_X0, 2.0, 0.05, method="rk4").x[-1] - ref).max()
    assert 10 < e1 / e2 < 24  # 2⁴ = 16: the PD levels are re-evaluated at every stage


def test_euler_step_is_x_plus_dt_xdot():
    s = single_agent()
    r = ns.simulate(s.hierarchy, s.x0, 0.5, 0.01)
    xdot = s.hierarchy.system.dynamics_function()
    for i in (0, 10, 49):
        np.testing.assert_allclose(r.x[i + 1], r.x[i] + 0.01 * np.asarray(xdot(r.x[i], r.u[i], [])).ravel(), atol=1e-12)


# ----------------------------------------------------------------------------- the result object
def test_result_shapes_and_contents():
    s = scenarios.get("two-agents").build("pd")
    h = s.hierarchy
    calls = []
    r = ns.simulate(h, s.x0, 2.0, 0.1, progress=lambda i, n: calls.append((i, n)))
    n, K = 20, 3
    assert r.t.shape == (n + 1,) and r.t[0] == 0.0 and r.t[-1] == pytest.approx(2.0)
    assert r.x.shape == (n + 1, 8) and r.u.shape == (n, 4)
    assert r.errors.shape == (n + 1, K) and r.activation.shape == (n + 1, K)
    assert r.clearance.shape == (n + 1, 2)  # one obstacle, two agents
    assert r.controller_ms.shape == (n,) and np.all(r.controller_ms >= 0) and np.all(np.isfinite(r.controller_ms))
    assert r.level_names == ["obstacle", "centroid", "spacing"]
    assert calls == [(i, n) for i in range(1, n + 1)]
    np.testing.assert_array_equal(r.x[0], s.x0)
    # per-level errors are ‖σ_d − σ‖ of the states
    centroid = (r.x[:, 0:2] + r.x[:, 4:6]) / 2
    np.testing.assert_allclose(r.errors[:, 1], np.linalg.norm(centroid - [40.0, -5.0], axis=1), atol=1e-12)
    np.testing.assert_allclose(r.clearance[:, 0], np.linalg.norm(r.x[:, 0:2] - [20.0, 0.0], axis=1) - 8.0, atol=1e-12)
    assert r.final_errors.shape == (K,) and r.min_clearance == pytest.approx(r.clearance.min())
    assert set(np.unique(r.activation[:, 0])) <= {0.0, 1.0}
    assert set(r.params) == set(h.params.names)
    npz = r.to_npz_dict()
    assert set(npz) >= {"t", "x", "u", "errors", "activation", "clearance", "controller_ms"}


def test_activation_flags_follow_the_paper_condition():
    s = single_agent()
    r = ns.simulate(s.hierarchy, s.x0, s.T, s.dt)
    d = np.linalg.norm(r.x[:, :2] - [20.0, 0.0], axis=1)
    toward = np.cos(np.arctan2(-r.x[:, 1], 20.0 - r.x[:, 0]) - r.x[:, 3]) > 0
    np.testing.assert_array_equal(r.activation[:, 0], ((d < 10.0) & toward).astype(float))
    assert r.activation[:, 0].any() and not r.activation[:, 0].all()


def test_params_override_by_name():
    s = single_agent()
    r = ns.simulate(s.hierarchy, s.x0, 1.0, 0.01, params={"goal.goal": [0.0, 40.0]})
    assert r.params["goal.goal"].tolist() == [0.0, 40.0]
    assert r.errors[0, 1] == pytest.approx(40.0)
    assert r.x[-1, 3] > 0.1  # it turns toward the new goal


# ----------------------------------------------------------------------------- input limits
def test_input_limits_respected_and_applied():
    s = single_agent()
    h = s.hierarchy
    lo, hi = np.array([-2.0, -0.3]), np.array([1.0, 0.3])
    r = ns.simulate(h, s.x0, s.T, s.dt, input_limits=(lo, hi))
    assert np.all(r.u >= lo) and np.all(r.u <= hi)
    assert np.isclose(r.u[:, 0], 1.0).any() and np.isclose(r.u[:, 0], -2.0).any()  # the limits were active
    # the recorded input is the clipped hierarchy input, and it is what drives the state
    ctrl = h.control_function()
    p = h.parameter_vector()
    xdot = h.system.dynamics_function()
    for i in range(0, r.u.shape[0], 97):
        u_free = np.asarray(ctrl(r.x[i], [], [], p)[0]).ravel()
        np.testing.assert_allclose(r.u[i], np.clip(u_free, lo, hi), atol=1e-12)
        np.testing.assert_allclose(r.x[i + 1], r.x[i] + s.dt * np.asarray(xdot(r.x[i], r.u[i], [])).ravel(), atol=1e-12)
    unlimited = ns.simulate(h, s.x0, s.T, s.dt)
    assert np.abs(unlimited.u[:, 0]).max() > 5  # without limits the obstacle task brakes harder


def test_input_limits_break_strict_priority():
    """Clipping after the projection changes what level 1 gets: with |a| ≤ 6 m/s² the obstacle
    task can no longer brake in time and the robot enters the obstacle; at a saturated state level
    1's acceleration δ_1 + Λ_1 clip(u) depends on the goal task's gains."""
    s = single_agent()
    h = s.hierarchy
    assert ns.simulate(h, s.x0, s.T, s.dt).min_clearance > 0.1
    assert ns.simulate(h, s.x0, s.T, s.dt, input_limits=(-6.0, 6.0)).min_clearance < 0.0
    e = h.levels[0]
    f = h.function("acc_terms", [e.delta, e.terms.expr["Lambda"], h.u], ["delta", "L", "u"])
    x = np.array([11.0, 0.5, 4.0, 0.1])  # 9 m from the centre, closing in fast: active, saturated
    lo, hi = np.array([-6.0, -6.0]), np.array([6.0, 6.0])
    acc = []
    for kp in (0.04, 2.0):
        r = f(x=x, mem=[], v=[], p=h.parameter_vector({"goal.kp": kp}))
        u = np.asarray(r["u"]).ravel()
        assert np.any(u < lo) or np.any(u > hi)
        acc.append(float(np.asarray(r["delta"]).ravel()[0] + (np.asarray(r["L"]) @ np.clip(u, lo, hi))[0]))
        unclipped = float(np.asarray(r["delta"]).ravel()[0] + (np.asarray(r["L"]) @ u)[0])
        if kp == 0.04:
            unclipped0 = unclipped
    assert unclipped == pytest.approx(unclipped0, abs=1e-9)  # without limits: independent of goal.kp
    assert abs(acc[0] - acc[1]) > 1e-3  # with them: not


def test_input_limits_scalar_broadcast_and_infinite():
    s = single_agent()
    r = ns.simulate(s.hierarchy, s.x0, 5.0, 0.01, input_limits=(-1.5, 1.5))
    assert np.abs(r.u).max() <= 1.5 + 1e-15
    r2 = ns.simulate(s.hierarchy, s.x0, 5.0, 0.01, input_limits=([-np.inf, -np.inf], [np.inf, np.inf]))
    np.testing.assert_array_equal(r2.x, ns.simulate(s.hierarchy, s.x0, 5.0, 0.01).x)


# ----------------------------------------------------------------------------- seeding
class NoisyLevel(ExternalController):
    """A stochastic external controller: v_k ~ N(0, 0.1²) from the rng simulate() hands it."""

    def bind(self, hierarchy, level_index):
        return _NoisyPolicy(hierarchy.system.nu)


class _NoisyPolicy(Policy):
    def __init__(self, nu):
        self.nu, self.stats = nu, {"calls": []}

    def reset(self, *, x0, mem, t0, T, dt, p, rng, method="euler", input_limits=None):
        self.rng = rng

    def command(self, step, t, x, mem):
        self.stats["calls"].append(step)
        return 0.1 * self.rng.normal(size=self.nu)


def test_seed_makes_stochastic_runs_reproducible():
    uni = ns.models.unicycle()
    h = ns.Hierarchy(
        uni, [(tasks.obstacle_distance(uni), ns.PD(3.0)), (tasks.position(uni), NoisyLevel())], name="noisy"
    )
    x0 = [0.0, 0.0, 1.0, 0.0]
    a, b = ns.simulate(h, x0, 1.0, 0.01, seed=5), ns.simulate(h, x0, 1.0, 0.01, seed=5)
    c = ns.simulate(h, x0, 1.0, 0.01, seed=6)
    np.testing.assert_array_equal(a.x, b.x)
    assert np.abs(a.x - c.x).max() > 1e-6
    assert a.stats["goal.calls"].tolist() == list(range(100))


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, error, pattern",
    [
        ({"x0": [0.0, np.nan, 1.0, 0.0]}, ModelError, r"x0 is not finite in \['py'\]"),
        ({"x0": [0.0, 0.0, np.inf, 0.0]}, ModelError, r"x0 is not finite in \['s'\]"),
        ({"x0": [0.0, 0.0, 1.0]}, ModelError, r"x0 has 3 entries; system 'unicycle' has n_x = 4"),
        ({"dt": 0.0}, ConfigError, r"dt=0\.0 must be a finite number > 0"),
        ({"dt": -0.01}, ConfigError, r"dt=-0\.01 must be a finite number > 0"),
        ({"T": 0.0}, ConfigError, r"T=0\.0 must be a finite number > 0"),
        ({"T": -1.0}, ConfigError, r"T=-1\.0 must be a finite number > 0"),
        ({"T": float("nan")}, ConfigError, r"T=nan must be a finite number"),
        ({"T": "ten"}, ConfigError, r"T='ten' must be a number"),
        ({"T": 0.5, "dt": 1.0}, ConfigError, r"dt=1\.0 is larger than T=0\.5"),
        ({"T": 1.0, "dt": 0.3}, ConfigError, r"T=1\.0 is not a whole number of steps dt=0\.3"),
        ({"method": "rk45"}, ConfigError, r"method='rk45' must be 'euler' or 'rk4'"),
        ({"input_limits": ([1.0, 0.0], [0.0, 1.0])}, ConfigError, r"u_min \[1\.0, 0\.0\] exceeds u_max \[0\.0, 1\.0\]"),
        (
            {"input_limits": ([-1.0, -1.0, -1.0], 1.0)},
            ConfigError,
            r"u_min has shape \(3,\); give a number or 2 numbers.*\['a', 'omega'\]",
        ),
        ({"input_limits": (-1.0, [np.nan, 1.0])}, ConfigError, r"u_max=\[nan, 1\.0\] contains NaN"),
        ({"input_limits": 1.0}, ConfigError, r"input_limits must be a pair \(u_min, u_max\)"),
        ({"params": {"goal.kp": [1.0, 2.0, 3.0]}}, ConfigError, r"parameter 'goal\.kp' needs 1 value\(s\), got 3"),
        ({"seed": -1}, ConfigError, r"seed=-1 must be None or an integer >= 0"),
        ({"seed": "abc"}, ConfigError, r"seed='abc' must be None or an integer >= 0"),
        ({"seed": 1.5}, ConfigError, r"seed=1\.5 must be None or an integer"),
        ({"x0": [0.0, 0.0, "a", 0.0]}, ModelError, r"x0=\[0\.0, 0\.0, 'a', 0\.0\] must be 4 numbers, one per state"),
        ({"x0": [[0.0, 0.0], [1.0, 0.0]]}, ModelError, r"x0 has shape \(2, 2\); give a vector of n_x = 4 states"),
        ({"params": {"goal.goal": "x"}}, ConfigError, r"parameter 'goal\.goal' = 'x' must be 2 numbers"),
        ({"params": {"goal.kp": "x"}}, ConfigError, r"parameter 'goal\.kp' = 'x' must be a number \(default"),
        ({"T": 1e308}, ConfigError, r"T=1e\+308 s with dt=0\.01 s is inf steps, more than 1e\+08"),
        ({"T": 1e7}, ConfigError, r"is 1e\+09 steps, more than 1e\+08; shorten T or enlarge dt"),
        (
            {"params": {"goal.speed": 1.0}},
            ConfigError,
            r"unknown parameter\(s\) \['goal\.speed'\]; valid names: .*'goal\.goal'",
        ),
    ],
)
def test_bad_input_is_clear_error(kwargs, error, pattern):
    s = single_agent()
    args = {"x0": s.x0, "T": 1.0, "dt": 0.01, **kwargs}
    with pytest.raises(error, match=pattern):
        ns.simulate(s.hierarchy, **args)


def test_not_a_hierarchy():
    with pytest.raises(ConfigError, match="simulate\\(\\) needs a Hierarchy, got Setup"):
        ns.simulate(single_agent(), [0, 0, 1, 0], 1.0, 0.1)


def test_level_that_does_not_fit_is_clear_error():
    """Caught when the hierarchy is built, before any simulation: gains of the wrong shape for the
    task's dimension, or a task built on another system's symbols."""
    uni, other = ns.models.unicycle(), ns.models.unicycle()
    with pytest.raises(ConfigError, match=r"gain goal\.kp has shape \(3,\); the task has dimension 2"):
        ns.Hierarchy(uni, [(tasks.obstacle_distance(uni), ns.PD(3.0)), (tasks.position(uni), ns.PD([1.0, 1.0, 1.0]))])
    with pytest.raises(ModelError, match=r"level 1 \(task 'obstacle'\) does not fit system 'unicycle'"):
        ns.Hierarchy(uni, [(tasks.obstacle_distance(other), ns.PD(3.0))])
    # a system whose state is a different size: the same symbols cannot be found either
    arm = ns.models.planar_arm(2)
    with pytest.raises(ModelError, match=r"level 1 \(task 'end_effector'\) does not fit system 'unicycle'"):
        ns.Hierarchy(uni, [(tasks.frame_position(arm, name="end_effector"), ns.PD(1.0))])


def test_diverging_state_is_reported():
    uni = ns.models.unicycle()
    h = ns.Hierarchy(uni, [(tasks.position(uni), ns.PD(1e6, 0.0))], name="diverge")
    with pytest.raises(FloatingPointError, match=r"state became larger than 1e\+100 at step 36 \(t = 18 s\)"):
        ns.simulate(h, [0.0, 0.0, 1.0, 0.0], 200.0, 0.5)


def test_a_column_state_is_accepted_like_a_vector():
    s = single_agent()
    column = ns.simulate(s.hierarchy, np.asarray(s.x0).reshape(-1, 1), 0.05, 0.01)
    flat = ns.simulate(s.hierarchy, s.x0, 0.05, 0.01)
    np.testing.assert_array_equal(column.x, flat.x)


def test_check_run_checks_without_running_and_estimates_resources():
    s = single_agent()
    plan = check_run(s.hierarchy, s.x0, 10.0, 0.01)
    assert plan.n_steps == 1000 and plan.seed == 0
    # the recorded arrays: 1001 rows of (4 states + 2·2 levels + 1 clearance + 2 inputs + 1 time) float64
    assert plan.memory_bytes == pytest.approx(1001 * (4 + 4 + 1 + 2 + 1) * 8)
    assert 0 < plan.seconds < 1.0


def test_a_sampler_that_cannot_fit_in_memory_is_refused_before_it_starts(monkeypatch):
    """M = 10¹² rollouts need ≥ 8 TB for their costs alone: refused with the estimate, before any
    compilation or allocation; a run needing more than half the memory or > 1 h is warned about."""
    s = scenarios.get("single-agent").build("pi", {"pi.samples": 10})
    goal = s.hierarchy.level("goal").controller
    monkeypatch.setattr(goal, "samples", 10**12)
    with pytest.raises(ConfigError, match=r"needs about [\d.]+e\+04 GiB of memory .*this machine has .* GiB"):
        ns.simulate(s.hierarchy, s.x0, 10.0, 0.01)
    monkeypatch.setattr(goal, "samples", 10**6)  # fits (≈ 0.02 GiB) but ~days of rollouts
    with pytest.warns(ResourceUsageWarning, match=r"needs about .* GiB of memory and [\d.]+ (h|days) on \d core"):
        plan = check_run(s.hierarchy, s.x0, 10.0, 0.01)
    assert plan.seconds > 3600


def test_compile_cache_that_is_a_file_is_a_config_error(tmp_path, monkeypatch):
    blocker = tmp_path / "cache"
    blocker.write_text("not a directory")
    s = single_agent()
    monkeypatch.setenv("NSPI_SYM_CACHE", str(blocker))
    with pytest.raises(ConfigError, match=r"compile cache .*cache is not a usable directory.*NSPI_SYM_CACHE"):
        ns.simulate(s.hierarchy, s.x0, 0.05, 0.01)
    with pytest.raises(ConfigError, match=r"compile cache .* is not a usable directory"):
        scenarios.get("single-agent").build("pd")  # a campaign builds every set-up before its first trial


def test_a_state_growing_past_the_bound_is_divergence_even_where_terms_turn_undefined():
    # Joint rates overflow the task terms' products long before they overflow themselves; the
    # undefined levels are inactive there, so without the bound the state stays finite forever.
    from nspi_sym import scenarios

    setup = scenarios.get("planar-arm").build("pd", {"goal_kp": 1e6, "dt": 0.1, "T": 1.0})
    with pytest.raises(FloatingPointError, match=r"state became larger than 1e\+100 at step \d+"):
        ns.simulate(setup.hierarchy, setup.x0, setup.T, setup.dt, params=setup.params)
