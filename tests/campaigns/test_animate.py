"""Animating a stored trial on another plant: the trial run again there, the plant's trajectory drawn."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from nspi_sym import cli
from nspi_sym.campaigns.animate import plant_tag, trial_on_plant
from nspi_sym.campaigns.spec import trial_seed
from nspi_sym.campaigns.storage import TrialStore, load_campaign
from nspi_sym.campaigns.trial import build_setup, simulate_setup
from nspi_sym.errors import ConfigError


def campaign(tmp_path, capsys, scenario, *values):
    out = tmp_path / scenario
    argv = ["compare", scenario, "--controllers", "pd", "--trials", "2", "--seed", "3", "--workers", "1"]
    code = cli.main([*argv, "--quiet", "--no-report", "--out", str(out), *[a for v in values for a in ("--set", v)]])
    err = capsys.readouterr().err
    assert code == 0, err
    return out


def test_a_trial_on_another_plant_is_the_trial_run_there(tmp_path, capsys):
    root = campaign(tmp_path, capsys, "two-agents", "T=1.0")
    spec, _ = load_campaign(root)
    stored = TrialStore(root).load(spec, "pd", 1)
    setup, arrays, controller = trial_on_plant(root, spec, 1, None, {"plant.delay": 2})
    assert controller == "pd" and setup.values["plant.delay"] == 2 and setup.values["T"] == 1.0
    direct = simulate_setup(
        build_setup("two-agents", "pd", {**spec.overrides, "plant.delay": 2}), "pd", trial_seed(3, 1)
    )
    np.testing.assert_array_equal(arrays["x"], direct.x)
    assert np.abs(arrays["x"] - stored["x"]).max() > 1e-3  # not the stored design-model trajectory
    _, same, _ = trial_on_plant(root, spec, 1, None, {})
    np.testing.assert_array_equal(same["x"], stored["x"])
    with pytest.raises(ConfigError, match=r"takes only plant options .* not \['T'\]"):
        trial_on_plant(root, spec, 1, None, {"T": 2.0})
    # the command: --set plant.* and a file named by the plant options
    code = cli.main(["animate", str(root), "--trial", "1", "--max-frames", "5", "--set", "plant.delay=2"])
    out, err = capsys.readouterr()
    gif = root / "animations" / "pd-trial-00001-delay=2.gif"
    assert code == 0, err
    assert out.strip() == str(gif)
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 5
    code = cli.main(["animate", str(root), "--set", "pi.samples=10"])
    assert code == 2 and "takes only plant options" in capsys.readouterr().err


def test_plant_tags_name_the_options():
    assert plant_tag({"plant": "mujoco", "plant.delay": 1}) == "mujoco_delay=1"
    assert plant_tag({"plant.mass_scale": 1.2, "controller.delay_compensation": True}) == (
        "delay_compensation=True_mass_scale=1.2"
    )


@pytest.mark.slow
def test_a_design_trial_animated_in_mujoco_draws_mujocos_trajectory(tmp_path, capsys):
    pytest.importorskip("mujoco")
    root = campaign(tmp_path, capsys, "panda-reach", "T=0.4")
    spec, _ = load_campaign(root)
    stored = TrialStore(root).load(spec, "pd", 0)
    setup, arrays, _ = trial_on_plant(root, spec, 0, "pd", {"plant": "mujoco"})
    direct = simulate_setup(
        build_setup("panda-reach", "pd", {**spec.overrides, "plant": "mujoco"}), "pd", trial_seed(3, 0)
    )
    np.testing.assert_array_equal(arrays["x"], direct.x)  # the plant's true state, MuJoCo's joints
    assert "plant_contacts" in arrays and arrays["plant_contacts"].shape == (20,)
    assert np.abs(arrays["x"] - stored["x"]).max() > 1e-3  # Menagerie's drives: not the design model
    code = cli.main(["animate", str(root), "--plant", "mujoco", "--max-frames", "4"])
    out, err = capsys.readouterr()
    assert code == 0, err
    with Image.open(root / "animations" / "pd-trial-00000-mujoco.gif") as im:
        assert im.format == "GIF" and im.n_frames == 4
