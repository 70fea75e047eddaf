"""The panda-reach scenario, reduced: it builds, derives, simulates; PD stalls; metrics and figures.

Short horizons and few samples, evaluated by CasADi's interpreter (``NSPI_SYM_NO_COMPILE``):
compiling the 4-level torque hierarchy's C takes longer than the whole file runs without it.
The full campaign (20 trials) is ``nspi compare panda-reach --controllers pd,pi,ilqr --trials 20``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from nspi_sym import derive, simulate
from nspi_sym.campaigns import robot_plots
from nspi_sym.campaigns.summary import summarize, trial_metrics
from nspi_sym.campaigns.trial import build_setup, run_trial, simulate_setup, trial_arrays
from nspi_sym.errors import ConfigError
from nspi_sym.scenarios import panda_reach

# example-robot-data ≥ 6 installs only its share folder (no Python module): look for the URDF itself
try:
    panda_reach.robots_directory()
except ConfigError as exc:
    pytest.skip(f"{exc}", allow_module_level=True)

LEVELS = ["joint_limits", "collision", "end_effector", "posture"]


pytestmark = pytest.mark.usefixtures("interpreted")  # tests/conftest.py: CasADi's interpreter


@pytest.fixture(scope="module")
def pd_setup():
    return build_setup("panda-reach", "pd", {"T": 3.0})


@pytest.fixture(scope="module")
def pd_run(pd_setup):
    return simulate_setup(pd_setup, "pd", seed=0)


def ee_path(setup, X):
    return robot_plots.chain_points(setup, X)[:, -1, :]


def test_hierarchy_levels_and_derived_terms(pd_setup):
    h = pd_setup.hierarchy
    assert [lv.task.name for lv in h.levels] == LEVELS
    system = h.system
    assert system.nx == 14 and system.nu == 7 and system.control == "torque"
    # the end-effector level: Λ = J M⁻¹ L₀ (τ = L₀ u) at the start, δ = J̇v − J M⁻¹ b
    robot = system.robot
    task = h.levels[2].task
    terms = derive(system, task.h, task.params)
    x0 = pd_setup.x0
    Lam = np.asarray(terms.Lambda(x0, task.params.vector()), dtype=float)
    J = robot.frame_jacobian(panda_reach.END_EFFECTOR)[:3, :]
    fn = ca.Function("ref", [robot.q, robot.v], [ca.mtimes(J, robot.solve_mass_matrix(ca.SX(system.input_matrix)))])
    ref = np.asarray(fn(x0[:7], x0[7:]), dtype=float)
    np.testing.assert_allclose(Lam, ref, rtol=1e-9, atol=1e-9)
    assert terms.relative_degree == 2


@pytest.mark.slow
def test_directional_derivatives_give_the_jacobian_forms_closed_loop(pd_setup):
    """panda-reach forms δ, J̇ along f (jtimes); the closed loop equals the Jacobian form's to rounding."""
    assert pd_setup.hierarchy.derivatives == "directional"
    other = build_setup("panda-reach", "pd", {"T": 3.0, "derivatives": "jacobian"}).hierarchy
    h = pd_setup.hierarchy
    rng = np.random.default_rng(5)
    lo, hi, _ = pd_setup.joint_limits
    p = h.params.vector(pd_setup.params)
    xdot = [ca.Function("xdot", hh.inputs, [hh.xdot]) for hh in (h, other)]
    for _ in range(5):  # random joint positions within the limits, random velocities
        x = np.r_[rng.uniform(lo, hi), rng.normal(0.0, 1.0, 7)]
        a, b = (np.asarray(f(x, np.zeros(hh.n_mem), np.zeros(hh.n_v), p)).ravel() for f, hh in zip(xdot, (h, other)))
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-9)


def test_start_is_clear_and_the_chain_ends_at_the_tool_centre_point(pd_setup):
    chain = robot_plots.chain_points(pd_setup, pd_setup.x0[None, :])[0]
    assert chain.shape == (len(panda_reach.CHAIN_LINKS), 3)
    np.testing.assert_allclose(chain[-1], [0.307, 0.0, 0.487], atol=2e-3)
    np.testing.assert_allclose(chain[0], 0.0)


def test_pd_stalls_in_front_of_the_wall(pd_setup, pd_run):
    ee = ee_path(pd_setup, pd_run.x)
    target = np.asarray(pd_setup.goal)
    centre, half = (np.asarray(v) for v in pd_setup.boxes[0])
    dist = np.linalg.norm(ee - target, axis=1)
    assert dist[0] == pytest.approx(0.3, abs=1e-3)
    assert dist[-1] >= 0.10  # stopped well short of the target
    assert np.all(ee[:, 0] < centre[0] - half[0])  # and on the start's side of the wall
    assert np.min(pd_run.clearance) > 0  # never inside the wall
    # it has come to rest: the last 0.2 s move the end effector by less than 1 cm
    assert np.linalg.norm(ee[-1] - ee[-11]) < 0.01


def test_metrics_report_clearance_and_joint_margins(pd_setup, pd_run):
    arrays = trial_arrays(pd_setup, pd_run)
    margin = arrays[f"margin_{panda_reach.JOINT_MARGIN_METRIC}"]
    assert margin.shape == (len(pd_run.t), 7)
    lo, hi, _ = pd_setup.joint_limits
    q = pd_run.x[:, :7]
    np.testing.assert_allclose(margin, np.minimum(q - lo, hi - q), atol=1e-12)
    m = trial_metrics(arrays)
    assert m[f"min_{panda_reach.JOINT_MARGIN_METRIC}"] == pytest.approx(float(margin.min()))
    assert m[f"{panda_reach.JOINT_MARGIN_METRIC}_violated"] is False
    assert m["min_clearance"] == pytest.approx(float(pd_run.clearance.min()))
    assert m["success"] is False  # PD does not reach the target
    # a violated joint limit is a failure, and summaries count it
    bad = dict(arrays)
    bad[f"margin_{panda_reach.JOINT_MARGIN_METRIC}"] = margin - (margin.min() + 0.01)
    bad["tolerance"] = np.asarray(10.0)  # would succeed on distance alone
    assert trial_metrics(bad)["success"] is False
    assert trial_metrics({**bad, f"margin_{panda_reach.JOINT_MARGIN_METRIC}": margin})["success"] is True
    info = {"scenario": "panda-reach", "seed": 0, "values": {}}
    s = summarize(info, "pd", [arrays, bad])
    assert s[f"{panda_reach.JOINT_MARGIN_METRIC}_violations"] == 1
    assert s[f"min_{panda_reach.JOINT_MARGIN_METRIC}"] < 0


@pytest.mark.slow
def test_pi_and_ilqr_build_and_run_a_few_steps():
    small = {
        "T": 0.1,
        "pi.samples": 16,
        "pi.horizon": 5,
        "ilqr.horizon": 5,
        "ilqr.max_iterations": 2,
        "sampler.threads": 1,
    }
    for kind in ("pi", "ilqr"):
        out = run_trial(
            {"scenario": "panda-reach", "controller": kind, "overrides": small, "index": 0, "trial_seed": 3}
        )
        arrays = out["arrays"]
        assert arrays["x"].shape == (6, 14) and np.all(np.isfinite(arrays["x"]))
        assert f"margin_{panda_reach.JOINT_MARGIN_METRIC}" in arrays


@pytest.mark.slow
def test_velocity_and_acceleration_levels_build_and_simulate():
    for control in ("velocity", "acceleration"):
        setup = build_setup("panda-reach", "pd", {"control": control, "T": 0.1})
        n = 7 if control == "velocity" else 14
        assert setup.hierarchy.system.nx == n
        r = simulate(setup.hierarchy, setup.x0, setup.T, setup.dt)
        assert np.all(np.isfinite(r.x))


@pytest.mark.slow
def test_figures_and_animation(tmp_path, pd_setup, pd_run):
    arrays = trial_arrays(pd_setup, pd_run)
    trials = {"pd": [arrays, arrays]}
    from nspi_sym.campaigns.plots import figure_set

    figs = figure_set(pd_setup, trials, tmp_path, summaries=None, scenario="panda-reach")
    names = [f[0] for f in figs]
    assert names[:2] == ["paths", "joint_positions"] and "task_errors" in names
    for _, path, _ in figs:
        assert path.stat().st_size > 5_000
    from nspi_sym.campaigns.animate import animate_trial

    gif = animate_trial(pd_setup, arrays, tmp_path / "arm.gif", max_frames=4)
    assert gif.stat().st_size > 5_000
    faces = robot_plots.box_faces((0, 0, 0), (1, 2, 3))
    assert len(faces) == 6 and all(np.all(np.abs(np.abs(f) - [1, 2, 3]) < 1e-12) for f in faces)


def test_bad_parameters_are_named():
    with pytest.raises(ConfigError, match="start"):
        build_setup("panda-reach", "pd", {"start": [0.0, 0.0, 0.0]})
    with pytest.raises(ConfigError, match="outside the joint limits"):
        panda_reach.SCENARIO.build("pd", {"start": [0.0, -0.785, 0.0, 0.5, 0.0, 1.571, 0.785]})
    with pytest.raises(ConfigError, match="wall_half_extents"):
        panda_reach.SCENARIO.build("pd", {"wall_half_extents": [0.0, 0.1, 0.1]})
