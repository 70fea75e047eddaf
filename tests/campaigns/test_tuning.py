"""``nspi tune``: finds a better point than its worst, writes a preset that reproduces that point,
is reproducible for a seed, and an interrupted run resumed keeps (and does not recompute) its
finished points."""

from __future__ import annotations

import json
import re
import sys

import pytest

from nspi_sym import cli
from nspi_sym.campaigns.engine import run_campaign
from nspi_sym.campaigns.spec import make_spec
from nspi_sym.campaigns.summary import deterministic_view
from nspi_sym.campaigns.tuning import (
    PRESET_FILE,
    default_workers,
    import_optuna,
    load_preset,
    make_tune_spec,
    rank_key,
    run_tuning,
    score,
)
from nspi_sym.errors import ConfigError

# single-agent, 1 s of a tiny path integral (about 0.1 s per trial); the tolerance is set so
# that some points succeed and others do not. Damping is fixed: every new value recompiles.
FIXED = {"T": 1.0, "tolerance": 38.8, "damping": 0.0, "sampler.threads": 1}
RANGES = {"pi.samples": (16, 64), "pi.horizon": (5, 20)}
BUDGET, K = 6, 2


def tiny_spec(budget=BUDGET):
    return make_tune_spec("single-agent", "pi", budget, K, "final_error", 3, FIXED, RANGES, startup=3)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    pytest.importorskip("optuna")
    out = tmp_path_factory.mktemp("tune") / "ref"
    return run_tuning(tiny_spec(), out, workers=1, quiet=True)


def comparable(points):
    return [(p["point"], p["values"], p["success_rate"], p["objective"], p["score"]) for p in points]


@pytest.mark.slow
def test_finds_a_better_point_than_its_worst_and_ranks_success_first(reference):
    points = reference.points
    assert len(points) == BUDGET and reference.computed == BUDGET and reference.reused == 0
    best, worst = reference.best, max(points, key=rank_key)
    assert best["score"] < worst["score"]
    assert rank_key(best) < rank_key(worst)
    top = max(p["success_rate"] for p in points)
    assert best["success_rate"] == top
    assert best["objective"] == min(p["objective"] for p in points if p["success_rate"] == top)
    assert {p["point"] for p in points} == set(range(BUDGET))
    for p in points:  # every point is a stored campaign with the tuned values
        campaign = json.loads((reference.out / "points" / f"{p['point']:04d}" / "campaign.json").read_text())
        assert campaign["overrides"] == {**FIXED, **p["values"]} and campaign["trials"] == K


@pytest.mark.slow
def test_the_preset_reproduces_the_best_point_exactly(reference, tmp_path):
    preset = json.loads((reference.out / PRESET_FILE).read_text())
    assert set(preset) == {"scenario", "controller", "values", "note", "measured"}
    assert preset["note"].startswith("found by: nspi tune single-agent --controller pi --budget 6")
    measured = preset["measured"]["pi"]
    assert measured == {
        "success_rate": reference.best["success_rate"],
        "final_error": reference.best["objective"],
        "trials": K,
        "seed": 3,
        "point": reference.best["point"],
    }
    scenario, controller, values = load_preset(reference.out / PRESET_FILE)
    spec = make_spec("run", scenario, [controller], K, 3, values)
    again = run_campaign(spec, tmp_path / "again", workers=1, quiet=True, outputs=False)
    stored = json.loads((reference.out / reference.best["summary"]).read_text())
    assert deterministic_view(again.summary) == deterministic_view(stored)
    assert again.summary["success_rate"] == measured["success_rate"]
    assert again.summary["final_error"]["mean"] == measured["final_error"]


@pytest.mark.slow
def test_run_with_the_tuners_file_as_preset_equals_run_with_its_values_set(reference, tmp_path, capsys):
    """tune -> ``nspi run --preset DIR/best-preset.json`` -> the same numbers as ``--set`` of its values."""
    path = reference.out / PRESET_FILE
    values = json.loads(path.read_text())["values"]
    common = ["run", "single-agent", "--controller", "pi", "--trials", str(K), "--seed", "3", "--workers", "1"]
    common += ["--quiet", "--no-report"]
    assert cli.main([*common, "--preset", str(path), "--out", str(tmp_path / "preset")]) == 0
    assigned = [a for k, v in values.items() for a in ("--set", f"{k}={v!r}" if isinstance(v, str) else f"{k}={v}")]
    assert cli.main([*common, "--preset", "defaults", *assigned, "--out", str(tmp_path / "set")]) == 0
    by_preset, by_set = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("preset", "set"))
    assert by_preset["preset"]["name"] == "best-preset" and by_preset["preset"]["measured"]["pi"]["trials"] == K
    drop = ("preset", "assignments", "overrides")
    view = lambda s: {k: v for k, v in deterministic_view(s).items() if k not in drop}  # noqa: E731
    assert view(by_preset) == view(by_set)
    assert by_preset["final_error"] == by_set["final_error"]
    capsys.readouterr()
    assert cli.main(["show", "single-agent", "--preset", str(path)]) == 0
    assert "(preset)" in capsys.readouterr().out


@pytest.mark.slow
def test_the_same_seed_gives_the_same_points(reference, tmp_path):
    again = run_tuning(tiny_spec(), tmp_path / "again", workers=1, quiet=True)
    assert comparable(again.points) == comparable(reference.points)


@pytest.mark.slow
def test_interrupted_then_resumed_keeps_its_finished_points(reference, tmp_path):
    out = tmp_path / "cut"

    def stop_after_two(point):
        if point["point"] == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_tuning(tiny_spec(), out, workers=1, quiet=True, on_point=stop_after_two)
    first = (out / "points" / "0000" / "summary.json").stat().st_mtime_ns

    trials_seen = []

    def stop_inside_point_three(result):  # Ctrl-C after the first trial of point 3
        trials_seen.append(result["index"])
        if len(trials_seen) == K + 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_tuning(tiny_spec(), out, workers=1, quiet=True, resume=True, on_trial=stop_inside_point_three)
    optuna = import_optuna()  # a killed run leaves its point RUNNING in the study
    study = optuna.load_study(study_name="nspi-tune", storage=f"sqlite:///{out / 'study.sqlite3'}")
    study.ask()
    resumed = run_tuning(tiny_spec(), out, workers=1, quiet=True, resume=True)
    states = [t.state.name for t in study.get_trials(deepcopy=False)]
    assert states.count("RUNNING") == 0 and states.count("COMPLETE") == BUDGET
    assert resumed.reused == 3 and resumed.computed == BUDGET - 3
    assert comparable(resumed.points) == comparable(reference.points)
    point3 = next(p for p in resumed.points if p["point"] == 3)
    assert point3["trials_reused"] == 1 and point3["trials_computed"] == K - 1
    assert (out / "points" / "0000" / "summary.json").stat().st_mtime_ns == first
    # A larger budget extends the study; the same budget again computes nothing.
    assert run_tuning(tiny_spec(), out, workers=1, quiet=True, resume=True).computed == 0
    extended = run_tuning(tiny_spec(BUDGET + 1), out, workers=1, quiet=True, resume=True)
    assert extended.reused == BUDGET and extended.computed == 1


@pytest.mark.slow
def test_the_command_line_prints_the_best_points_and_writes_the_preset(tmp_path, capsys):
    pytest.importorskip("optuna")
    out = tmp_path / "cli"
    argv = ["tune", "single-agent", "--controller", "pi", "--budget", "2", "--trials-per-point", "1"]
    argv += ["--objective", "control_effort", "--startup-points", "2", "--workers", "1", "--quiet", "--out", str(out)]
    for k, v in FIXED.items():
        argv += ["--set", f"{k}={v}"]
    argv += ["--range", "pi.samples=16:32", "--range", "pi.horizon=5:10"]
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    assert "rank  point  success  control_effort  pi.samples  pi.horizon" in printed
    assert str(out / PRESET_FILE) in printed
    assert load_preset(out / PRESET_FILE)[:2] == ("single-agent", "pi")
    assert cli.main(argv) == 2  # the same directory again without --resume
    assert "pass --resume" in capsys.readouterr().err
    assert cli.main([*argv, "--resume"]) == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"controller": "pd"}, "cannot be tuned; choose one of"),
        ({"objective": "speed"}, "--objective 'speed' is unknown"),
        ({"budget": 0}, "--budget=0 must be an integer >= 1 (the number of points to compute)"),
        ({"startup": 1.5}, "--startup-points=1.5 must be an integer >= 0 (points drawn at random before TPE)"),
        ({"ranges": {"damping": (0, 1)}}, "--range damping and --set damping exclude each other"),
        ({"ranges": {"pi.samples": (64, 16)}}, "need finite LOW < HIGH"),
        ({"ranges": {"pi.importance_sampling": (0, 1)}}, "has no range; fix it with --set"),
        ({"ranges": {"goal": (0, 1)}}, "--range goal: not a searched parameter"),
        ({"fixed": {"sample": 10}}, "has no parameter(s) ['sample']"),
    ],
)
def test_bad_arguments_are_clear_errors(kwargs, message):
    args = {"controller": "pi", "objective": "final_error", "budget": 2, "fixed": FIXED, "ranges": {}, "startup": 10}
    args.update(kwargs)
    with pytest.raises(ConfigError, match=re.escape(message)):
        make_tune_spec(
            "single-agent",
            args["controller"],
            args["budget"],
            2,
            args["objective"],
            0,
            args["fixed"],
            args["ranges"],
            startup=args["startup"],
        )


def test_score_orders_points_by_success_then_objective():
    spec = tiny_spec()  # K = 2 trials per point
    one_success_slow = {"successes": 1, "final_error": {"mean": 1e6}}
    no_success_fast = {"successes": 0, "final_error": {"mean": 0.0}}
    one_success_fast = {"successes": 1, "final_error": {"mean": 0.5}}
    assert score(spec, one_success_fast) < score(spec, one_success_slow) < score(spec, no_success_fast)
    points = [
        {"point": 0, "success_rate": 0.5, "objective": 3.0},
        {"point": 1, "success_rate": 1.0, "objective": 9.0},
        {"point": 2, "success_rate": 1.0, "objective": None},
        {"point": 3, "success_rate": 1.0, "objective": 9.0},
    ]
    assert [p["point"] for p in sorted(points, key=rank_key)] == [1, 3, 2, 0]


def test_without_optuna_the_error_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "optuna", None)
    with pytest.raises(ConfigError, match=r"pip install 'nspi_sym\[tune\]'"):
        import_optuna()


def test_a_bad_preset_is_a_clear_error(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"scenario": "single-agent", "values": {}}))
    with pytest.raises(ConfigError, match=r"missing \['controller'\]"):
        load_preset(path)
    path.write_text(json.dumps({"scenario": "single-agent", "controller": "pi", "values": {"pi.samples": "many"}}))
    with pytest.raises(ConfigError, match="parameter 'pi.samples' must be an integer"):
        load_preset(path)


def test_a_wall_time_objective_runs_one_trial_at_a_time_by_default():
    timed = make_tune_spec("single-agent", "pi", 2, 2, "ms_per_step", 0, FIXED)
    assert default_workers(timed) == 1
    assert default_workers(tiny_spec()) is None  # final_error: every CPU
