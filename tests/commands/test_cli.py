"""The run / compare / animate / demo subcommands, end to end through nspi_sym.cli.main."""

from __future__ import annotations

import json

import pytest
from PIL import Image

from nspi_sym import cli
from nspi_sym.campaigns import trial
from nspi_sym.commands import demo

TINY = ["--set", "T=1.0"]


def nspi(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.slow
def test_run_writes_summary_trajectories_and_prints_a_table(tmp_path, capsys):
    out = tmp_path / "run"
    argv = "run single-agent --controller pd --trials 3 --seed 4 --workers 1".split()
    code, stdout, stderr = nspi(capsys, *argv, "--out", str(out), *TINY)
    assert code == 0, stderr
    assert "controller" in stdout and "success" in stdout and "\npd " in stdout
    assert "3 trial(s) computed, 0 reused" in stdout
    s = json.loads((out / "summary.json").read_text())
    assert (s["scenario"], s["controller"], s["trials"], s["seed"]) == ("single-agent", "pd", 3, 4)
    assert s["parameters"]["T"] == 1.0 and s["overrides"]["T"] == 1.0
    assert s["preset"]["name"] == "recommended"  # the CLI's default preset, under --set
    assert s["overrides"] == {**s["preset"]["values"], "T": 1.0}
    assert len(s["final_errors"]) == 3 and s["final_error"]["min"] <= s["final_error"]["max"]
    assert sorted(p.name for p in (out / "trials/pd").glob("*.npz")) == [f"trial-0000{i}.npz" for i in range(3)]
    assert "\r" not in stderr and "trial/s" not in stderr  # no progress bar when not on a terminal


@pytest.mark.slow
def test_progress_bar_on_a_terminal_unless_quiet(tmp_path, capsys, monkeypatch):
    from nspi_sym.campaigns import progress

    monkeypatch.setattr(progress, "is_terminal", lambda stream=None: True)
    code, _, stderr = nspi(
        capsys, "run", "single-agent", "--trials", "2", "--out", str(tmp_path / "a"), "--workers", "1", *TINY
    )
    assert code == 0 and "single-agent trials: 100%" in stderr and "2/2" in stderr
    code, stdout, stderr = nspi(
        capsys, "run", "single-agent", "--trials", "2", "--out", str(tmp_path / "b"), "--workers", "1", "--quiet", *TINY
    )
    assert code == 0 and "trials:" not in stderr and "computing" not in stdout


@pytest.mark.slow
def test_samples_and_horizon_are_scenario_parameters(tmp_path, capsys):
    out = tmp_path / "r"
    one_trial = ["run", "two-agents", "--trials", "1", "--workers", "1", "--quiet"]
    code, _, err = nspi(capsys, *one_trial, "--out", str(out), "--samples", "77", "--horizon", "9", *TINY)
    assert code == 0, err
    p = json.loads((out / "summary.json").read_text())["parameters"]
    assert (p["pi.samples"], p["pi.horizon"]) == (77, 9)
    code, _, err = nspi(capsys, *one_trial, "--out", str(tmp_path / "x"), "--samples", "5", "--set", "pi.samples=6")
    assert code == 2 and "--samples 5 contradicts --set pi.samples=6" in err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["run", "single-agent", "--controller", "pid", "--trials", "1"], "unknown controller(s) ['pid']"),
        (["compare", "single-agent", "--controllers", "pd,foo", "--trials", "1"], "unknown controller(s) ['foo']"),
        (["run", "single-agent", "--trials", "0"], "trials=0 must be an integer >= 1"),
        (["run", "single-agent", "--trials", "1", "--set", "radius=3"], "no parameter(s) ['radius']"),
        (["run", "single-agent", "--trials", "1", "--set", "T=fast"], "must be a finite number"),
        (["run", "nowhere", "--trials", "1"], "unknown scenario 'nowhere'"),
        (
            ["run", "single-agent", "--trials", "1", "--scheduler", "tcp://127.0.0.1:9", "--timeout", "1"],
            "cannot reach a Dask scheduler",
        ),
    ],
)
def test_bad_input_is_a_clear_error_and_writes_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "o"
    code, _, err = nspi(capsys, *argv, "--out", str(out))
    assert code == 2
    assert message in err
    assert not out.exists()


@pytest.mark.slow
def test_compare_then_animate(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = "compare two-agents --controllers pd --trials 2 --workers 2 --quiet --set T=2.0".split()
    code, stdout, err = nspi(capsys, *argv, "--out", str(out))
    assert code == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert list(s["controllers"]) == ["pd"] and (out / "report.html").exists() and (out / "report.md").exists()
    code, again, err = nspi(
        capsys, "compare", "two-agents", "--controllers", "pd", "--trials", "2", "--out", str(out), "--set", "T=2.0"
    )
    assert code == 2 and "already holds this campaign" in err and "--resume" in err
    code, stdout, err = nspi(capsys, "animate", str(out), "--trial", "1", "--max-frames", "10")
    assert code == 0, err
    gif = out / "animations" / "pd-trial-00001.gif"
    assert stdout.strip() == str(gif)
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 10
    code, _, err = nspi(capsys, "animate", str(out), "--trial", "5")
    assert code == 2 and "from 0 to 1" in err
    code, _, err = nspi(capsys, "animate", str(out), "--controller", "pi")
    assert code == 2 and "no trials of controller 'pi'" in err
    code, _, err = nspi(capsys, "animate", str(tmp_path))
    assert code == 2 and "holds no campaign" in err


def test_animate_takes_the_plant_options_and_only_those(tmp_path, capsys):
    code, _, err = nspi(capsys, "animate", str(tmp_path), "--plant", "mujoco", "--set", "plant.delay=1")
    assert code == 2 and "holds no campaign" in err  # parsed; no campaign to run again
    code, _, err = nspi(capsys, "animate", str(tmp_path), "--set", "T=2.0")
    assert code == 2 and "takes only plant options" in err and "['T']" in err


@pytest.mark.slow
def test_demo_runs_the_available_controllers_and_names_the_skipped_ones(tmp_path, capsys, monkeypatch):
    tiny = {"T": 1.0, "pi.samples": 32, "pi.horizon": 5}
    monkeypatch.setattr(demo, "DEMO", {"two-agents": (2, tiny), "single-agent": (1, dict(tiny, T=0.3))})
    monkeypatch.setattr(demo, "CONTROLLERS", ("pd", "ilqr-whole"))
    real = trial.controller_available
    monkeypatch.setattr(
        trial, "controller_available", lambda c: (False, "not built here") if c == "ilqr-whole" else real(c)
    )
    code, stdout, err = nspi(capsys, "demo", "--out", str(tmp_path / "d"), "--workers", "1", "--quiet")
    assert code == 0, err
    assert "nspi demo: controllers pd; skipped ilqr-whole (not built here)" in stdout
    for scenario in ("two-agents", "single-agent"):
        assert str(tmp_path / "d" / scenario / "report.html") in stdout
        assert (tmp_path / "d" / scenario / "report.md").exists()
        assert list(json.loads((tmp_path / "d" / scenario / "summary.json").read_text())["controllers"]) == ["pd"]
    # a second demo reuses the finished trials
    code, stdout, err = nspi(capsys, "demo", "--out", str(tmp_path / "d"), "--workers", "1", "--quiet")
    assert code == 0, err
    record = json.loads((tmp_path / "d" / "two-agents" / "campaign.json").read_text())
    assert record["computed"] == 0 and record["reused"] == 2
    # other demo settings replace the old demo instead of failing
    monkeypatch.setattr(demo, "DEMO", {"two-agents": (1, tiny), "single-agent": (1, dict(tiny, T=0.2))})
    code, stdout, err = nspi(capsys, "demo", "--out", str(tmp_path / "d"), "--workers", "1", "--quiet")
    assert code == 0, err
    assert "holds an earlier demo with other settings; replacing it" in stdout
    assert json.loads((tmp_path / "d" / "single-agent" / "summary.json").read_text())["controllers"]["pd"]["T"] == 0.2
