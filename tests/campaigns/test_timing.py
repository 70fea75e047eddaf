"""Real-time metrics: equal to a hand computation on stored trials, left out of the deterministic
view, and reported with the number of trials that shared the cores."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nspi_sym.campaigns.engine import run_campaign
from nspi_sym.campaigns.spec import make_spec
from nspi_sym.campaigns.storage import TrialStore
from nspi_sym.campaigns.summary import deterministic_view, summarize
from nspi_sym.campaigns.timing import concurrency_note, realtime_summary, trial_timing

# Δt = 2 ms and a small path integral: some control steps take longer than Δt, some do not.
TINY_PI = {"T": 0.1, "dt": 0.002, "pi.samples": 64, "pi.horizon": 10, "sampler.threads": 1}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("timing") / "pi"
    spec = make_spec("run", "single-agent", ["pi"], 3, 4, TINY_PI)
    outcome = run_campaign(spec, out, workers=1, quiet=True)
    return out, spec, outcome


def hand_timing(ms: list[float], dt: float) -> tuple[float, int]:
    """Real-time factor and deadline misses of one trial, in plain Python."""
    wall = 0.0
    misses = 0
    for m in ms:
        wall += m / 1000.0
        if m > dt * 1000.0:
            misses += 1
    return len(ms) * dt / wall, misses


@pytest.mark.slow
def test_metrics_of_a_stored_trial_equal_a_hand_computation(campaign):
    out, spec, outcome = campaign
    factors, misses, steps = [], 0, 0
    for i in range(3):
        with np.load(out / "trials" / "pi" / f"trial-{i:05d}.npz") as z:
            ms = [float(v) for v in z["controller_ms"]]
            dt = float(z["dt"])
        assert dt == 0.002 and len(ms) == 50
        factor, miss = hand_timing(ms, dt)
        got = trial_timing(TrialStore(out).load(spec, "pi", i))
        assert got["realtime_factor"] == pytest.approx(factor, rel=1e-12)
        assert got["deadline_misses"] == miss and got["steps"] == 50
        factors.append(factor)
        misses += miss
        steps += len(ms)
    s = json.loads((out / "summary.json").read_text())
    rf, dm = s["realtime_factor"], s["deadline_misses"]
    assert rf["median_trial"] == pytest.approx(sorted(factors)[1], rel=1e-12)
    assert rf["worst_trial"] == pytest.approx(min(factors), rel=1e-12)
    assert rf["worst_trial_index"] == int(np.argmin(factors))
    assert dm["count"] == misses and dm["steps"] == steps == 150
    assert dm["fraction"] == pytest.approx(misses / steps)


def test_known_step_times_give_the_known_factor_and_misses():
    # Δt = 10 ms; steps of 5, 12, 8, 30 ms: 40 ms simulated in 55 ms of controller time, 2 misses.
    # A step of exactly Δt is on time.
    a = {"controller_ms": np.array([5.0, 12.0, 8.0, 30.0]), "dt": np.asarray(0.01)}
    b = {"controller_ms": np.array([10.0, 10.0]), "dt": np.asarray(0.01)}
    diverged = {"failed": np.asarray(1), "dt": np.asarray(0.01)}
    ta = trial_timing(a)
    assert ta["realtime_factor"] == pytest.approx(0.04 / 0.055) and ta["deadline_misses"] == 2
    assert trial_timing(diverged) is None
    s = realtime_summary([a, diverged, b])
    assert s["realtime_factor"]["median_trial"] == pytest.approx((0.04 / 0.055 + 1.0) / 2)
    assert s["realtime_factor"]["worst_trial"] == pytest.approx(0.04 / 0.055)
    assert s["realtime_factor"]["worst_trial_index"] == 0
    assert s["realtime_factor"]["per_trial"] == [pytest.approx(0.04 / 0.055), None, pytest.approx(1.0)]
    assert s["deadline_misses"] == {"count": 2, "steps": 6, "fraction": 2 / 6, "worst_trial_fraction": 0.5}


@pytest.mark.slow
def test_timing_is_not_part_of_the_deterministic_view(campaign):
    out, spec, _ = campaign
    s = json.loads((out / "summary.json").read_text())
    view = deterministic_view(s)
    assert "realtime_factor" in s and "deadline_misses" in s
    assert "realtime_factor" not in view and "deadline_misses" not in view
    # Rebuilt from the stored arrays with other step times, the deterministic view is unchanged.
    arrays = [TrialStore(out).load(spec, "pi", i) for i in range(3)]
    for a in arrays:
        a["controller_ms"] = a["controller_ms"] * 7.0
    info = {"scenario": spec.scenario, "seed": spec.seed, "values": spec.values, "overrides": spec.overrides}
    info["preset"] = spec.preset
    slower = summarize(info, "pi", arrays)
    assert slower["realtime_factor"]["median_trial"] == pytest.approx(s["realtime_factor"]["median_trial"] / 7)
    assert deterministic_view(slower) == view


@pytest.mark.slow
def test_report_shows_the_real_time_table_and_who_shared_the_cores(campaign):
    out, _, _ = campaign
    md = (out / "report.md").read_text()
    assert "## Real time" in md and "real-time factor: median trial (worst)" in md
    assert "Timed one trial at a time" in md
    s = json.loads((out / "summary.json").read_text())
    ms = s["ms_per_step"]
    row = f"| pi | 2 | {ms['median']:.3g} / {ms['p95']:.3g} / {ms['max']:.3g} | {s['realtime_factor']['median_trial']:.3g} ("
    assert row in md
    record = json.loads((out / "campaign.json").read_text())
    assert record["executor"]["workers"] == 1
    shared = concurrency_note({"executor": {"mode": "processes", "workers": 2}, "machine": {"cpu_count": 2}})
    assert shared.startswith("2 trials ran at once and shared the cores on 2 logical CPUs")


def test_the_command_line_prints_the_real_time_line(tmp_path, capsys):
    from nspi_sym import cli

    argv = ["run", "single-agent", "--controller", "pi", "--trials", "2", "--workers", "1", "--quiet", "--no-report"]
    argv += ["--out", str(tmp_path / "run")] + [f"--set={k}={v}" for k, v in TINY_PI.items()]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    dm = s["deadline_misses"]
    assert f"pi: real-time factor {s['realtime_factor']['median_trial']:.3g} (median trial)" in printed
    assert f"{dm['count']} of 100 steps slower than Δt = 2 ms" in printed
