"""Presets: resolution (defaults < preset < --set), recording, files, errors, labels, the paper's PD."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nspi_sym import cli, scenarios
from nspi_sym.campaigns.engine import run_campaign
from nspi_sym.campaigns.parameter_names import canonical
from nspi_sym.campaigns.presets import apply_preset, load_preset_file, resolve_preset
from nspi_sym.campaigns.report import controller_label, reproduce_command
from nspi_sym.campaigns.spec import make_spec
from nspi_sym.errors import ConfigError
from nspi_sym.simulate import simulate
from support import ROOT


def nspi(capsys, *argv):
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("name", scenarios.names())
def test_every_scenario_has_a_recommended_preset_with_valid_values(name):
    scen = scenarios.get(name)
    preset = resolve_preset(scen, "recommended")
    values = scen.values(preset.values)
    for k, v in preset.values.items():
        assert values[k] == v
    if name in ("single-agent", "two-agents"):
        assert "paper" in scen.presets


def test_recommended_preset_resolves_and_is_recorded_in_the_spec():
    spec = make_spec("run", "two-agents", ["pd"], 1, 0, preset="recommended")
    assert spec.values["pi.task_space"] is True and spec.values["pi.importance_sampling"] is True
    assert spec.values["damping"] == 0.1
    assert spec.preset["name"] == "recommended" and spec.preset["values"]["pi.task_space"] is True
    assert spec.assignments == {}
    plain = make_spec("run", "two-agents", ["pd"], 1, 0)
    assert plain.values["pi.task_space"] is False and plain.preset["name"] == "defaults"
    assert plain.key != spec.key  # other values, another campaign


def test_set_beats_the_preset():
    spec = make_spec("run", "two-agents", ["pd"], 1, 0, {"damping": 0.0, "pi.samples": 64}, preset="recommended")
    assert spec.values["damping"] == 0.0  # --set over the preset's 0.1
    assert spec.values["pi.task_space"] is True  # the rest of the preset stays
    assert spec.assignments == {"damping": 0.0, "pi.samples": 64}
    cmd = reproduce_command(spec)
    assert "--preset recommended" in cmd and "--set damping=0.0" in cmd and "pi.task_space" not in cmd


def test_unknown_preset_is_a_clear_error_listing_the_known_ones():
    with pytest.raises(
        ConfigError, match=r"no preset 'fast'; known presets: \['defaults', 'paper', 'realtime', 'recommended'\]"
    ):
        make_spec("run", "single-agent", ["pd"], 1, 0, preset="fast")


def test_a_preset_file_loads_and_is_checked(tmp_path):
    path = tmp_path / "tuned.json"
    path.write_text(
        json.dumps(
            {
                "scenario": "two-agents",
                "controller": "pi",
                "values": {"pi.samples": 500, "cost.alpha": 5.0},
                "note": "tuner",
            }
        )
    )
    scen = scenarios.get("two-agents")
    merged, preset = apply_preset(scen, str(path), {"cost.alpha": 7.0})
    assert merged == {"pi.samples": 500, "cost.alpha": 7.0}
    assert preset.controller == "pi" and preset.note == "tuner" and preset.source == str(path)
    spec = make_spec("run", "two-agents", ["pi"], 1, 0, preset=str(path))
    assert spec.values["pi.samples"] == 500 and spec.preset["source"] == str(path)
    assert f"--preset {path}" in reproduce_command(spec)
    with pytest.raises(ConfigError, match="is for scenario 'two-agents', not 'single-agent'"):
        load_preset_file(path, "single-agent")
    path.write_text(json.dumps({"scenario": "two-agents", "values": {"no_such": 1}}))
    with pytest.raises(ConfigError, match="no parameter"):
        resolve_preset(scen, str(path))
    path.write_text(json.dumps({"scenario": "two-agents", "values": {}, "controller": "magic"}))
    with pytest.raises(ConfigError, match="controller 'magic'"):
        resolve_preset(scen, str(path))
    with pytest.raises(ConfigError, match="does not exist"):
        resolve_preset(scen, str(tmp_path / "missing.json"))


@pytest.mark.slow
def test_campaign_summary_and_report_record_the_preset(tmp_path):
    spec = make_spec("run", "single-agent", ["pd"], 1, 0, {"T": 0.2}, preset="recommended")
    outcome = run_campaign(spec, tmp_path / "c", workers=1, quiet=True)
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert summary["preset"]["name"] == "recommended"
    assert summary["parameters"]["cost.clearance_weight"] == 100.0 and summary["parameters"]["T"] == 0.2
    report = (tmp_path / "c" / "report.md").read_text()
    assert "Preset: recommended" in report and "--set on top of it: T=0.2" in report
    assert "clearance_weight (preset)" in report and "T (set)" in report
    assert "paper's method" not in report
    assert outcome.summary["preset"]["values"]["damping"] == 0.1


def test_labels_say_paper_only_when_the_paper_preset_ran_unchanged():
    paper = make_spec("compare", "two-agents", ["pd", "pi"], 1, 0, preset="paper")
    assert "the paper's method (preset paper)" in controller_label("pi", paper)
    changed = make_spec("compare", "two-agents", ["pd", "pi"], 1, 0, {"pi.samples": 10}, preset="paper")
    assert "paper's method" not in controller_label("pi", changed)
    recommended = make_spec("compare", "two-agents", ["pd", "pi"], 1, 0, preset="recommended")
    label = controller_label("pi", recommended)
    assert "paper" not in label and "preset recommended" in label and "pi.task_space=True" in label


def test_cli_defaults_to_recommended_and_show_lists_presets(capsys):
    code, out, _ = nspi(capsys, "show", "two-agents", "--json")
    info = json.loads(out)
    assert code == 0 and set(info["presets"]) == {"paper", "realtime", "recommended"}
    assert info["presets"]["recommended"]["values"]["pi.task_space"] is True
    assert info["preset"]["name"] == "defaults" and info["parameters"]["pi.task_space"]["value"] is False
    code, out, _ = nspi(capsys, "show", "two-agents", "--preset", "recommended", "--set", "damping=0.2", "--json")
    info = json.loads(out)
    assert info["parameters"]["pi.task_space"]["value"] is True and info["parameters"]["damping"]["value"] == 0.2
    code, out, _ = nspi(capsys, "show", "single-agent")
    assert "paper:" in out and "recommended:" in out and "measured, pd" in out
    parser = cli.build_parser()
    for argv in (["run", "two-agents", "--out", "x"], ["compare", "two-agents", "--out", "x"], ["demo"]):
        assert parser.parse_args(argv).preset == "recommended"
    assert parser.parse_args(["bench", "pi-step", "--preset", "paper"]).preset == "paper"


def _pd_final_distance(overrides):
    s = scenarios.get("single-agent").build("pd", overrides)
    r = simulate(s.hierarchy, s.x0, s.T, s.dt, params=s.params)
    return float(np.linalg.norm(r.x[-1, :2] - np.array([40.0, 0.0]))), r.min_clearance


def test_paper_preset_reproduces_the_reference_code_with_its_first_step_kick():
    """The authors' MATLAB PD run in Octave: 34.329 m, 0.086 m clearance with their kick;
    34.621222108784 m (finite difference) and 34.598951653834 m (analytic) without it."""
    paper = resolve_preset(scenarios.get("single-agent"), "paper").values
    assert paper["fd_kick"] is True
    dist, clearance = _pd_final_distance(paper)
    assert round(dist, 3) == 34.329 and round(clearance, 3) == 0.086
    dist, _ = _pd_final_distance({"derivative": "finite_difference"})
    assert abs(dist - 34.621222108784) < 5e-12
    dist, _ = _pd_final_distance({})
    assert abs(dist - 34.598951653834) < 5e-12
    with pytest.raises(ConfigError, match="fd_kick=True needs derivative='finite_difference'"):
        scenarios.get("single-agent").build("pd", {"fd_kick": True})


@pytest.mark.parametrize("name", ["single-agent", "two-agents"])
def test_recommended_keeps_inputs_bounded_near_a_singular_lambda(name):
    """At a near-tangential standstill inside the activation zone Λ₁ = [n·h, s (n × h)] ≈ 0: the
    paper's exact inverse commands ~10⁶ m/s², the recommended damped inverse stays bounded."""
    scen = scenarios.get(name)
    # 9.5 m from the centre (within the 10 m threshold), heading 1e-6 rad into the obstacle from
    # tangential, s = 1e-6 m/s
    agent = [20.0, -9.5, 1e-6, 1e-6]
    x = agent if name == "single-agent" else agent + [0.0, -30.0, 1.0, 0.0]
    peaks = {}
    for preset in ("paper", "recommended"):
        setup = scen.build("pd", resolve_preset(scen, preset).values)
        h = setup.hierarchy
        p = h.parameter_vector({k: setup.dt for k in h.params.names if k.endswith(".fd_dt")})
        u, _ = h.control_function()(x, h.initial_memory(x, p), np.zeros(h.n_v), p)
        peaks[preset] = float(np.max(np.abs(u.full())))
    assert peaks["paper"] > 1e5
    assert peaks["recommended"] < 100


@pytest.mark.parametrize("scenario", ["single-agent", "platoon"])
def test_the_single_agent_and_platoon_realtime_presets_are_the_tuners_points(scenario):
    stored = json.loads((ROOT / f"benchmarks/results/tuned/{scenario}-ms.json").read_text())
    assert stored["scenario"] == scenario
    preset = resolve_preset(scenarios.get(scenario), "realtime")
    tuned = canonical(stored["values"], warn=False)  # the tuner wrote the names of its day
    assert {k: preset.values[k] for k in tuned} == tuned
    assert preset.values["pi.ess_target"] > 0


def test_the_realtime_preset_is_the_tuners_point():
    # the two-agent realtime preset is nspi tune's stored best point, plus the recommended MPPI values
    stored = json.loads((ROOT / "benchmarks/results/tuned/two-agents-ms.json").read_text())
    preset = resolve_preset(scenarios.get("two-agents"), "realtime")
    tuned = canonical(stored["values"], warn=False)
    assert {k: preset.values[k] for k in tuned} == tuned
    assert (
        resolve_preset(scenarios.get("two-agents"), "recommended").values["mppi.alpha"] == preset.values["mppi.alpha"]
    )


TUNED = ROOT / "benchmarks/results/tuned"


@pytest.mark.parametrize("scenario", ["single-agent", "two-agents", "platoon"])
@pytest.mark.filterwarnings("ignore:.*is deprecated; it is now:FutureWarning")  # written before the prefixes
def test_the_stored_tuned_files_are_presets(scenario, capsys):
    """``nspi show SCENARIO --preset benchmarks/results/tuned/SCENARIO-ms.json`` (what nspi tune wrote)."""
    path = TUNED / f"{scenario}-ms.json"
    code, out, err = nspi(capsys, "show", scenario, "--preset", str(path))
    assert code == 0, err
    assert "measured, pi: success_rate 1.0, ms_per_step" in out
    preset = load_preset_file(path, scenario)
    assert preset.measured["pi"]["success_rate"] == 1.0 and "ms_per_step" in preset.measured["pi"]


def test_an_older_tuner_file_keeps_its_numbers_under_measured(tmp_path):
    path = tmp_path / "old.json"
    old = {"scenario": "single-agent", "controller": "pi", "values": {"pi.samples": 64}, "note": "tuned"}
    path.write_text(json.dumps({**old, "success_rate": 0.5, "objective": 1.25}))
    preset = load_preset_file(path, "single-agent")
    assert preset.values == {"pi.samples": 64} and preset.measured == {"pi": {"success_rate": 0.5, "objective": 1.25}}


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ('{"scenario": "single-agent", "values": {}, "note": "caf\xe9"}'.encode("latin-1"), "is not UTF-8 text"),
        (json.dumps({"scenario": "single-agent", "values": {}, "controller": ["pi"]}).encode(), "controller ['pi']"),
        (json.dumps({"scenario": "single-agent", "values": {}, "controller": 3}).encode(), "controller 3 must be"),
        (json.dumps({"scenario": "single-agent", "values": {}, "note": ["x"]}).encode(), "'note' must be a text"),
        (json.dumps({"scenario": "single-agent", "values": {}, "measured": 3}).encode(), "'measured' must be"),
        (json.dumps({"scenario": "single-agent", "values": {}, "speed": 3}).encode(), "unknown key(s) ['speed']"),
    ],
)
def test_a_malformed_preset_file_is_named(tmp_path, capsys, content, message):
    path = tmp_path / "bad.json"
    path.write_bytes(content)
    with pytest.raises(ConfigError) as info:
        load_preset_file(path, "single-agent")
    assert message in str(info.value) and "bad.json" in str(info.value)
    code, _, err = nspi(capsys, "show", "single-agent", "--preset", str(path))
    assert code == 2 and message in err and "Traceback" not in err
