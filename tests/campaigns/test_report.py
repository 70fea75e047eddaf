"""Comparison reports: files exist, figures are valid PNGs (linked in .md, inline in .html),
and the report states parameters, seeds, versions and machine."""

from __future__ import annotations

import base64
import io
import json
import platform
import re

import casadi
import numpy as np
import pytest
from PIL import Image

import nspi_sym
from nspi_sym.campaigns import summary, trial
from nspi_sym.campaigns.engine import run_campaign
from nspi_sym.campaigns.spec import make_spec, trial_seed

PNG = b"\x89PNG\r\n\x1a\n"
REQUIRED = (
    "scenario",
    "controller",
    "trials",
    "seed",
    "success_rate",
    "final_error",
    "final_errors",
    "min_clearance",
    "ms_per_step",
    "parameters",
    "time_to_tolerance",
    "control_effort",
)


def _controllers():
    return ["pd", "pi"] if trial.controller_available("pi")[0] else ["pd"]


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "cmp"
    controllers = _controllers()
    overrides = {"T": 2.0, "pi.samples": 64, "pi.horizon": 5, "sampler.threads": 1}
    spec = make_spec("compare", "two-agents", controllers, 2, 11, overrides)
    outcome = run_campaign(spec, out, workers=1, quiet=True)
    return out, outcome, controllers


@pytest.mark.slow
def test_summary_has_one_entry_per_controller_with_the_run_fields(compared):
    out, outcome, controllers = compared
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario"] == "two-agents" and s["trials"] == 2 and s["seed"] == 11
    assert list(s["controllers"]) == controllers
    for name in controllers:
        entry = s["controllers"][name]
        for key in REQUIRED:
            assert key in entry, key
        assert entry["controller"] == name and len(entry["final_errors"]) == 2
        assert entry["parameters"]["pi.samples"] == 64 and entry["parameters"]["T"] == 2.0
        assert entry["parameters"]["samples"] == 64  # the old name, for one release
        assert entry["ms_per_step"]["median"] > 0 and entry["ms_per_step"]["p95"] >= entry["ms_per_step"]["median"]
    # every controller saw the same seeds
    seeds = {tuple(s["controllers"][c]["trial_seeds"]) for c in controllers}
    assert seeds == {(trial_seed(11, 0), trial_seed(11, 1))}


@pytest.mark.slow
def test_markdown_report_links_valid_figures_and_states_its_provenance(compared):
    out, outcome, controllers = compared
    md = (out / "report.md").read_text()
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert {l.split("/")[-1] for l in links} >= {
        "paths.png",
        "goal_distance.png",
        "agent_distance.png",
        "activation.png",
        "task_errors.png",
    }
    for link in links:
        data = (out / link).read_bytes()
        assert data[:8] == PNG and len(data) > 1000
        with Image.open(out / link) as im:
            assert im.size[0] >= 300 and im.size[1] >= 200
    for fact in (
        f"numpy {np.__version__}",
        f"casadi {casadi.__version__}",
        f"nspi_sym {nspi_sym.__version__}",
        f"python {platform.python_version()}",
        "logical CPUs",
        platform.platform(),
        "campaign seed 11",
        str(trial_seed(11, 1)),
        "| cost.weight |",
        "| pi.samples (set) | 64 |",
        "nspi compare two-agents --controllers " + ",".join(controllers),
    ):
        assert fact in md, fact
    for name in controllers:
        assert re.search(rf"^\| {re.escape(name)} \| 2 \| \d/2", md, re.M), name


@pytest.mark.slow
def test_html_report_has_every_figure_inline(compared):
    out, outcome, controllers = compared
    html = (out / "report.html").read_text()
    images = re.findall(r'<img[^>]*src="([^"]+)"', html)
    pngs = sorted((out / "figures").glob("*.png"))
    assert len(images) == len(pngs) >= 5
    for src in images:
        assert src.startswith("data:image/png;base64,")  # nothing external
        data = base64.b64decode(src.split(",", 1)[1])
        assert data[:8] == PNG
        Image.open(io.BytesIO(data)).verify()
    assert f"casadi {casadi.__version__}" in html and "<table>" in html


@pytest.mark.slow
def test_report_is_rewritten_on_resume_without_recomputing(compared, tmp_path):
    out, outcome, controllers = compared
    before = json.loads((out / "summary.json").read_text())
    (out / "report.html").unlink()
    spec = make_spec(
        "compare", "two-agents", controllers, 2, 11, {"T": 2.0, "pi.samples": 64, "pi.horizon": 5, "sampler.threads": 1}
    )
    again = run_campaign(spec, out, workers=1, quiet=True, resume=True)
    assert again.computed == 0 and (out / "report.html").exists()
    assert summary.deterministic_view(json.loads((out / "summary.json").read_text())) == summary.deterministic_view(
        before
    )
