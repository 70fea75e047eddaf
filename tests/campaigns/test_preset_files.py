"""The scenarios' presets are data files shipped with the package, backed by result files."""

from __future__ import annotations

import json

import pytest

from nspi_sym import scenarios
from nspi_sym.campaigns.presets import PACKAGED, REPOSITORY, load_presets, measured_text


@pytest.mark.parametrize("name", scenarios.names())
def test_every_preset_is_a_file_of_its_scenario(name):
    files = sorted((PACKAGED / name).glob("*.json"))
    assert files, f"no preset files for {name}"
    table = scenarios.get(name).presets
    assert list(table) == [f.stem for f in files]
    for f in files:
        data = json.loads(f.read_text(encoding="utf-8"))
        assert data["scenario"] == name and data["name"] == f.stem
        assert table[f.stem].values == data["values"] and table[f.stem].source == "table"


@pytest.mark.parametrize("name", scenarios.names())
def test_what_a_preset_measured_is_a_stored_result_file(name):
    for preset in scenarios.get(name).presets.values():
        assert preset.command, f"{name} {preset.name}: no command"
        for controller, path in preset.measured.items():
            assert isinstance(path, str) and (REPOSITORY / path).is_file(), (name, preset.name, path)
            if path.endswith("summary.json"):
                summary = json.loads((REPOSITORY / path).read_text(encoding="utf-8"))
                per = summary.get("controllers") or {summary.get("controller"): summary}
                assert controller in per, (name, preset.name, controller, path)


def test_measured_text_reads_the_success_counts():
    text = measured_text("results/two-agents/summary.json", "pi")
    assert text.startswith("9/100, 57 collided") and text.endswith("(results/two-agents/summary.json)")
    assert measured_text("results/none/summary.json", "pi") == "results/none/summary.json"
    assert measured_text({"success_rate": 1.0, "trials": 3}) == "success_rate 1.0, trials 3"


def test_a_folder_of_preset_files_is_a_table(tmp_path):
    (tmp_path / "fast.json").write_text(json.dumps({"scenario": "single-agent", "values": {"pi.samples": 64}}))
    table = load_presets("single-agent", tmp_path)
    assert list(table) == ["fast"] and table["fast"].values == {"pi.samples": 64} and table["fast"].source == "table"
