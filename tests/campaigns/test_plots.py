"""Figures and animations: every one a valid, non-empty PNG (or GIF) of a sensible size."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from nspi_sym.campaigns import plots, robot_plots, summary, trial
from nspi_sym.campaigns.animate import animate_trial
from nspi_sym.campaigns.spec import trial_seed

PNG = b"\x89PNG\r\n\x1a\n"


def assert_png(path, min_w=300, min_h=200):
    data = path.read_bytes()
    assert data[:8] == PNG, f"{path} is not a PNG"
    assert len(data) > 1000
    with Image.open(path) as im:
        assert im.format == "PNG"
        w, h = im.size
        assert w >= min_w and h >= min_h
        # not blank: a real figure has many distinct colours
        assert len(im.convert("RGB").getcolors(maxcolors=1 << 16) or range(1 << 16)) > 10


def _trials(scenario, controller="pd", n=2, overrides=None):
    out = []
    for i in range(n):
        task = {
            "scenario": scenario,
            "controller": controller,
            "overrides": overrides or {},
            "index": i,
            "trial_seed": trial_seed(0, i),
        }
        out.append(trial.run_trial(task)["arrays"])
    return out


@pytest.fixture(scope="module")
def two_agents():
    ov = {"T": 3.0}
    return trial.build_setup("two-agents", "pd", ov), {"pd": _trials("two-agents", overrides=ov)}


@pytest.mark.slow
def test_every_figure_of_a_multi_agent_run(two_agents, tmp_path):
    setup, trials = two_agents
    s = summary.summarize({"scenario": "two-agents", "seed": 0, "values": {}}, "pd", trials["pd"])
    figs = plots.figure_set(setup, trials, tmp_path, {"pd": s}, desired_spacing=4.0, scenario="two-agents")
    names = [n for n, _, _ in figs]
    assert names == ["paths", "goal_distance", "agent_distance", "activation", "task_errors"]
    for _, path, caption in figs:
        assert path.exists() and caption
        assert_png(path)


def test_pair_distances_are_the_agents_distance(two_agents):
    setup, trials = two_agents
    X = trials["pd"][0]["x"]
    d = plots.pair_distances(setup, X)
    manual = np.linalg.norm(X[:, [0, 1]] - X[:, [4, 5]], axis=1)
    np.testing.assert_allclose(d[:, 0], manual)
    assert d[0, 0] == pytest.approx(4.0)  # the scenario starts 4 m apart


@pytest.mark.slow
def test_single_agent_has_no_agent_distance_figure(tmp_path):
    ov = {"T": 1.0}
    setup = trial.build_setup("single-agent", "pd", ov)
    trials = {"pd": _trials("single-agent", n=1, overrides=ov)}
    figs = plots.figure_set(setup, trials, tmp_path)
    assert "agent_distance" not in [n for n, _, _ in figs]
    for _, path, _ in figs:
        assert_png(path)


def test_arm_figures_use_its_chain(tmp_path):
    ov = {"T": 1.0, "dt": 0.02}
    setup = trial.build_setup("planar-arm", "pd", ov)
    trials = {"pd": _trials("planar-arm", n=1, overrides=ov)}
    pts = plots.chain_points(setup, trials["pd"][0]["x"])
    assert pts.shape == (51, 4, 2)
    np.testing.assert_allclose(pts[:, 0], 0.0)  # the base
    np.testing.assert_allclose(np.linalg.norm(pts[:, 1], axis=1), 1.0)  # elbow on the unit circle
    assert_png(plots.paths(setup, trials, tmp_path / "arm_paths.png"))


def test_the_chain_tip_is_named_by_the_goal_task():
    setup = trial.build_setup("planar-arm", "pd", {"T": 1.0, "dt": 0.02})
    assert robot_plots.tip_label(setup) == setup.goal_level.replace("_", " ")
    setup.goal_level = "swing_foot"
    assert robot_plots.tip_label(setup) == "swing foot"


def test_animation_is_a_gif_with_frames(two_agents, tmp_path):
    setup, trials = two_agents
    path = animate_trial(setup, trials["pd"][0], tmp_path / "a.gif", title="t", fps=10, max_frames=20)
    assert path.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    with Image.open(path) as im:
        assert im.n_frames == 20 and im.size[0] >= 300
        im.seek(0)
        first = np.asarray(im.convert("RGB")).copy()
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"))
        assert np.any(first != last)  # the robots moved
