"""The paper's two scenarios with PD on every task (its negative result), and scenario parameters.

Numbers pinned below come from the closed loop with the numbers of the paper (arXiv:2503.22574)
(explicit Euler; analytic / finite-difference PD rates). The runs are deterministic, so their
results are pinned to rel 1e-6 (values of 2026-12, compiled code; rounding-level changes of the
generated code move them by ~1e-12): single agent: final goal error 34.5990 m / 34.6212 m, min
clearance 0.43390 / 0.43035 m, x never beyond 11.566 m; two agents: final centroid error
15.3785 / 15.4420 m, never below 13.693 m, min clearance 0.33970 / 0.30670 m.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.campaigns.scenario import parse_assignment
from nspi_sym.errors import ConfigError


def run(name, overrides=None):
    s = scenarios.get(name).build("pd", overrides)
    return s, ns.simulate(s.hierarchy, s.x0, s.T, s.dt, method=s.method, params=s.params)


# ----------------------------------------------------------------------------- single agent
PIN = 1e-6
SINGLE = {  # derivative: (final goal error, min clearance, max x), m
    "analytic": (34.59895165383441, 0.43389719929961323, 11.566102800700387),
    "finite_difference": (34.62122210878415, 0.430347191054576, 11.569652808945424),
}
TWO = {  # derivative: (final centroid error, min clearance, min centroid error), m
    "analytic": (15.378549186822543, 0.3396949808526344, 13.69315159379515),
    "finite_difference": (15.44204468209835, 0.3066957254427596, 13.70249288861938),
}


@pytest.mark.parametrize("derivative", ["analytic", "finite_difference"])
def test_single_agent_pd_stuck_in_front_of_obstacle(derivative):
    s, r = run("single-agent", {"derivative": derivative})
    k = r.level_names.index(s.goal_level)
    assert s.tolerance == 5.0
    final, clearance, reach = SINGLE[derivative]
    # never enters the obstacle ...
    assert r.min_clearance == pytest.approx(clearance, rel=PIN)
    # ... and ends far from the goal: stuck (the course is 40 m long)
    assert r.final_errors[k] == pytest.approx(final, rel=PIN)
    assert r.x[:, 0].max() == pytest.approx(reach, rel=PIN)
    assert r.errors[:, k].min() > 20.0  # not at any time near the goal either
    assert r.x[:, 0].max() < 20.0 - 8.0  # never gets past the obstacle's near side
    assert np.abs(r.x[:, 1]).max() < 1e-9  # head-on: the hierarchy has no way around (the local minimum)
    # the obstacle task switched on, braked the robot into reverse, and released it
    act = r.activation[:, 0]
    assert act.any() and np.sum(np.diff(act) > 0) >= 1
    assert np.sum(np.diff(np.sign(r.x[:, 2])) != 0) >= 2  # speed + → − → +


def test_single_agent_pd_keeps_oscillating():
    """Over a longer horizon the robot keeps bouncing between ~5 m and ~11 m: the paper's oscillation."""
    s, r = run("single-agent", {"T": 60.0})
    act = r.activation[:, 0]
    assert np.sum(np.diff(act) > 0) >= 5  # repeated activation episodes
    assert r.x[:, 0].max() == pytest.approx(SINGLE["analytic"][2], rel=PIN)
    assert r.min_clearance == pytest.approx(SINGLE["analytic"][1], rel=PIN)
    last = r.x[-2000:, 0]  # the last 20 s
    assert last.max() - last.min() > 3.0
    assert r.final_errors[1] == pytest.approx(32.41581431652335, rel=PIN)


# ----------------------------------------------------------------------------- two agents
@pytest.mark.parametrize("derivative", ["analytic", "finite_difference"])
def test_two_agents_pd_centroid_does_not_reach_goal(derivative):
    s, r = run("two-agents", {"derivative": derivative})
    k = r.level_names.index(s.goal_level)
    assert r.level_names == ["obstacle", "centroid", "spacing"] and s.tolerance == 5.0
    final, clearance, closest = TWO[derivative]
    assert r.min_clearance == pytest.approx(clearance, rel=PIN)  # neither agent enters the obstacle
    assert r.final_errors[k] == pytest.approx(final, rel=PIN)  # well outside the 5 m tolerance
    assert r.errors[:, k].min() == pytest.approx(closest, rel=PIN)  # and never within it
    # how it fails with these numbers: deflected below the obstacle, the lightly damped centroid
    # PD (K_p = 0.04, K_d = 0.05) carries it past the goal's x, 14–15 m south of the goal
    centroid = (r.x[:, 0:2] + r.x[:, 4:6]) / 2
    assert centroid[-1, 1] < -15.0 and centroid[-1, 0] > 40.0
    assert r.activation[:, 0].any()


def test_two_agents_pd_same_with_augmented_projector():
    """The negative result is the PD's, not the projector's: the augmented projector fails alike."""
    s = scenarios.get("two-agents").build("pd")
    h = ns.Hierarchy(
        s.hierarchy.system,
        [ns.Level(e.task, e.controller) for e in s.hierarchy.levels],
        projector="augmented",
        name="two_agents_augmented",
    )
    r = ns.simulate(h, s.x0, s.T, s.dt)
    assert r.min_clearance == pytest.approx(0.34007556750230883, rel=PIN)
    assert r.final_errors[1] == pytest.approx(15.192919895522682, rel=PIN)


# ----------------------------------------------------------------------------- scenario parameters
@pytest.mark.parametrize("name", ["single-agent", "two-agents"])
def test_defaults_are_the_reference_numbers(name):
    sc = scenarios.get(name)
    v = sc.values()
    assert v["obstacle_centre"] == [20.0, 0.0] and v["obstacle_radius"] == 8.0
    assert v["safe_distance"] == 12.0 and v["threshold"] == 10.0
    assert v["obstacle_kp"] == 3.0 and v["obstacle_kd"] == 0.0 and v["T"] == 10.0 and v["tolerance"] == 5.0
    assert v["pi.noise_variance"] == 0.1 and v["cost.alpha"] == 10.0 and v["pi.samples"] == 10_000
    if name == "single-agent":
        assert v["goal"] == [40.0, 0.0] and v["start"] == [0.0, 0.0, 1.0, 0.0] and v["dt"] == 0.01
        assert v["goal_kp"] == 0.04 and v["goal_kd"] == 0.05 and v["cost.weight"] == 0.07
    else:
        assert v["goal"] == [40.0, -5.0] and v["start"] == [0.0, -7.0, 1.0, 0.0, 0.0, -3.0, 1.0, 0.0]
        assert v["dt"] == 0.1 and v["spacing"] == 4.0 and v["spacing_kp"] == 1.0 and v["spacing_kd"] == 1.0
        assert v["cost.weight"] == 0.04


def test_overrides_reach_the_hierarchy():
    sc = scenarios.get("single-agent")
    v = sc.values({"goal": [30, 5], "goal_kp": 1, "pi.samples": 200.0})
    assert v["goal"] == [30.0, 5.0] and v["goal_kp"] == 1.0 and isinstance(v["goal_kp"], float)
    assert v["pi.samples"] == 200 and isinstance(v["pi.samples"], int)
    s = sc.build(
        "pd",
        {
            "goal": [30.0, 5.0],
            "goal_kp": 0.1,
            "obstacle_radius": 6.0,
            "start": [1.0, 2.0, 0.0, 0.5],
            "T": 4.0,
            "dt": 0.02,
        },
    )
    p = s.hierarchy.params
    assert p["goal.goal"].default.tolist() == [30.0, 5.0] and p["goal.kp"].default.tolist() == [0.1]
    assert p["obstacle.radius"].default.tolist() == [6.0]
    assert s.goal == (30.0, 5.0) and s.obstacles == [((20.0, 0.0), 6.0)]
    assert s.x0.tolist() == [1.0, 2.0, 0.0, 0.5] and s.T == 4.0 and s.dt == 0.02
    r = ns.simulate(s.hierarchy, s.x0, s.T, s.dt)
    assert r.t.size == 201 and r.errors[0, 1] == pytest.approx(np.hypot(29.0, 3.0))
    # the defaults are untouched by a build with overrides
    assert sc.values()["goal"] == [40.0, 0.0]


def test_smooth_activation_override_builds_a_smooth_level():
    s = scenarios.get("two-agents").build("pd", {"activation": "smooth"})
    assert s.hierarchy.levels[0].task.smooth


@pytest.mark.parametrize(
    "overrides, pattern",
    [
        ({"goal_position": [1, 2]}, r"no parameter\(s\) \['goal_position'\]; valid names: \[.*'goal'.*'goal_kp'"),
        ({"Kp": 1.0, "goal": [1, 2]}, r"no parameter\(s\) \['Kp'\]; valid names"),
        ({"goal": "far"}, r"parameter 'goal' must be a list of 2 numbers like \[40\.0, 0\.0\], got 'far'"),
        ({"goal": [1.0, 2.0, 3.0]}, r"parameter 'goal' must be a list of 2 numbers"),
        ({"goal": [1.0, "x"]}, r"parameter 'goal' must be a list of numbers"),
        ({"goal": [1.0, float("inf")]}, r"parameter 'goal' must be finite"),
        ({"goal_kp": "fast"}, r"parameter 'goal_kp' must be a finite number, got 'fast'"),
        ({"goal_kp": True}, r"parameter 'goal_kp' must be a finite number, got True"),
        ({"T": float("nan")}, r"parameter 'T' must be a finite number"),
        ({"pi.samples": 2.5}, r"parameter 'pi.samples' must be an integer, got 2\.5"),
        ({"pi.importance_sampling": 2}, r"parameter 'pi.importance_sampling' must be True or False"),
        ({"activation": "medium"}, r"parameter 'activation' = 'medium' must be one of \['hard', 'smooth'\]"),
        ({"derivative": 1}, r"parameter 'derivative' = 1 must be one of \['analytic', 'finite_difference'\]"),
        ({"goal_kp": -1}, r"parameter 'goal_kp' = -1 must be >= 0 1/s²"),
        ({"tolerance": -1}, r"parameter 'tolerance' = -1 must be > 0 m"),
        ({"pi.samples": 1e308}, r"parameter 'pi.samples' = 1e\+308 is above its limit 1e\+09"),
        ({"pi.samples": 0}, r"parameter 'pi.samples' = 0 must be >= 1"),
        ({"pi.horizon": 1e20}, r"parameter 'pi.horizon' = 1e\+20 is above its limit 1e\+07 steps"),
        ({"pi.noise_variance": 1e300}, r"parameter 'pi.noise_variance' = 1e\+300 is above its limit"),
        ({"pi.noise_variance": 0.0}, r"parameter 'pi.noise_variance' = 0\.0 must be > 0"),
        ({"cost.weight": 1e308}, r"parameter 'cost.weight' = 1e\+308 is above its limit 1e\+12"),
        ({"obstacle_radius": -8.0}, r"parameter 'obstacle_radius' = -8\.0 must be > 0 m"),
        ({"damping": -0.1}, r"parameter 'damping' = -0\.1 must be >= 0"),
    ],
)
def test_bad_overrides_are_clear_errors(overrides, pattern):
    sc = scenarios.get("single-agent")
    with pytest.raises(ConfigError, match=pattern):
        sc.values(overrides)
    with pytest.raises(ConfigError, match=pattern):
        sc.build("pd", overrides)


def test_unknown_scenario_and_controller():
    with pytest.raises(ConfigError, match=r"unknown scenario 'three-agents'; available: \[.*'single-agent'"):
        scenarios.get("three-agents")
    with pytest.raises(ConfigError, match=r"controller 'mpc' is not one of \['pd', 'pi', 'ilqr'\]"):
        scenarios.get("single-agent").build("mpc")


# ----------------------------------------------------------------------------- --set parsing
@pytest.mark.parametrize(
    "text, expected",
    [
        ("goal=[30, 5]", ("goal", [30, 5])),
        ("goal = (30.5, -2)", ("goal", (30.5, -2))),
        ("T=5", ("T", 5)),
        ("obstacle_kp=3e0", ("obstacle_kp", 3.0)),
        ("pi.importance_sampling=True", ("pi.importance_sampling", True)),
        ("activation=smooth", ("activation", "smooth")),
        ("derivative=finite_difference", ("derivative", "finite_difference")),
        ("activation='hard'", ("activation", "hard")),
        ("name=-3", ("name", -3)),
        ("tolerance=2.5", ("tolerance", 2.5)),
    ],
)
def test_parse_assignment_literals(text, expected):
    assert parse_assignment(text) == expected


@pytest.mark.parametrize(
    "text",
    [
        "x=__import__('os')",
        "x=__import__('os').system('touch /tmp/nspi_parse_pwned')",
        "x=open('/etc/passwd').read()",
        "x=(lambda: 1)()",
        "x=[i for i in range(3)]",
        "x=1+1",
        "x=2**100000",
        "x=goal[0]",
        "x=[1, 2",
        "x=a b",
    ],
)
def test_parse_assignment_never_evaluates_code(text):
    with pytest.raises(ConfigError, match=r"--set x: .* is not a literal"):
        parse_assignment(text)
    assert not os.path.exists("/tmp/nspi_parse_pwned")


@pytest.mark.parametrize("text, pattern", [("goal", r"expected NAME=VALUE"), ("=5", r"the name before '=' is empty")])
def test_parse_assignment_malformed(text, pattern):
    with pytest.raises(ConfigError, match=pattern):
        parse_assignment(text)


def test_parsed_assignment_is_type_checked_by_the_scenario():
    sc = scenarios.get("two-agents")
    name, value = parse_assignment("spacing=2")
    assert sc.values({name: value})["spacing"] == 2.0
    name, value = parse_assignment("spacing=[2, 3]")
    with pytest.raises(ConfigError, match=r"parameter 'spacing' must be a finite number, got \[2, 3\]"):
        sc.values({name: value})


@pytest.mark.parametrize(
    "name, overrides, pattern",
    [
        ("single-agent", {"T": 1e308}, r"T=1e\+308 s with dt=0\.01 s is inf steps"),
        ("planar-arm", {"sharpness": -5.0}, r"parameter 'sharpness' = -5\.0 must be > 0 1/m"),
        ("platoon", {"sharpness": -5.0}, r"parameter 'sharpness' = -5\.0 must be > 0 1/m"),
        ("platoon", {"agents": 100_000}, r"parameter 'agents' = 100000 is above its limit 2000"),
        ("two-agents", {"spacing_kd": -1.0}, r"parameter 'spacing_kd' = -1\.0 must be >= 0"),
        (
            "planar-arm",
            {"cost.terminal_weight": 1e300},
            r"parameter 'cost.terminal_weight' = 1e\+300 is above its limit",
        ),
    ],
)
def test_every_scenario_checks_its_ranges(name, overrides, pattern):
    with pytest.raises(ConfigError, match=pattern):
        scenarios.get(name).build("pd", overrides)


def test_a_large_platoon_is_warned_about_with_a_time_estimate(monkeypatch):
    """Building N agents costs ≈ N³; above WARN_AGENTS the estimate is printed before the build."""
    from nspi_sym.scenarios import platoon
    from nspi_sym.simulate import ResourceUsageWarning

    monkeypatch.setattr(platoon, "WARN_AGENTS", 2)
    with pytest.warns(ResourceUsageWarning, match=r"building the hierarchy of 3 agents symbolically takes about"):
        scenarios.get("platoon").build("pd", {"agents": 3, "T": 1.0})


def test_a_parameter_error_is_a_config_error_not_a_diverged_trial(tmp_path):
    """cost_weight = 1e308 used to overflow every rollout cost inside the first trial, which was
    stored as 'diverged'; now the campaign refuses it before it writes anything."""
    from nspi_sym.campaigns.engine import run_campaign
    from nspi_sym.campaigns.spec import make_spec

    out = tmp_path / "c"
    with pytest.raises(ConfigError, match=r"parameter 'cost.weight' = 1e\+308 is above its limit"):
        run_campaign(make_spec("run", "single-agent", ["pi"], 1, 0, {"cost.weight": 1e308}), out, quiet=True)
    assert not out.exists()
