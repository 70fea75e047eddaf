"""Campaigns: parallel and Dask execution give the same numbers; nothing is lost or silently reused.

The campaigns run the path-integral controller with few samples (stochastic: every seed gives
other numbers), so a trial run with the wrong seed, or a stored trial reused for another
index, changes the summary and fails the comparison with the uninterrupted reference.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from nspi_sym.campaigns import engine
from nspi_sym.campaigns.engine import run_campaign
from nspi_sym.campaigns.spec import make_spec, trial_seed
from nspi_sym.campaigns.storage import TrialStore
from nspi_sym.campaigns.summary import deterministic_view
from nspi_sym.errors import CampaignError, ConfigError
from support import ROOT
from support.campaigns import nspi_run

TINY = {"T": 1.0, "pi.samples": 32, "pi.horizon": 5}  # single-agent, PI: well under a second per trial
N = 6


def pi(**more) -> dict:
    return dict(TINY, **more)


def spec(seed=0, trials=N, overrides=TINY, controllers=("pi",), kind="run"):
    return make_spec(kind, "single-agent", list(controllers), trials, seed, dict(overrides))


def summary(path) -> dict:
    return json.loads((Path(path) / "summary.json").read_text())


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted campaign computed in this process (no worker pool)."""
    out = tmp_path_factory.mktemp("ref") / "ref"
    outcome = run_campaign(spec(), out, workers=1, quiet=True, outputs=False)
    assert outcome.computed == N and outcome.reused == 0
    return out


def test_trials_are_stochastic_and_record_the_seed_they_ran_with(reference):
    """Every seed gives other numbers (so a seed mix-up would show), and the summary's and the
    manifests' seeds are those the trials ran with."""
    s = summary(reference)
    assert len(set(s["final_errors"])) == N
    store = TrialStore(reference)
    assert s["trial_seeds"] == [store.seed("pi", i) for i in range(N)] == [trial_seed(0, i) for i in range(N)]
    assert len(set(s["trial_seeds"])) == N


def test_a_trial_run_with_a_swapped_seed_is_refused(tmp_path, monkeypatch):
    """A scheduling bug that hands trial 1 the seed of trial 2 stops the campaign; nothing wrong is stored."""
    real = engine._tasks

    def swapped(sp, todo, threads):
        tasks = real(sp, todo, threads)
        tasks[1]["trial_seed"], tasks[2]["trial_seed"] = tasks[2]["trial_seed"], tasks[1]["trial_seed"]
        return tasks

    monkeypatch.setattr(engine, "_tasks", swapped)
    out = tmp_path / "swap"
    with pytest.raises(
        CampaignError, match=rf"trial 1 of 'pi' ran with seed {trial_seed(0, 2)}, not {trial_seed(0, 1)}"
    ):
        run_campaign(spec(), out, workers=1, quiet=True, outputs=False)
    store = TrialStore(out)
    assert [store.check(spec(), "pi", i) for i in range(3)] == [None, "missing", "missing"]


@pytest.mark.slow
def test_worker_pool_gives_the_same_numbers_as_one_process(reference, tmp_path):
    outcome = run_campaign(spec(), tmp_path / "pool", workers=2, quiet=True, outputs=False)
    assert outcome.computed == N
    pids = {json.loads(p.read_text())["worker"]["pid"] for p in (tmp_path / "pool/trials/pi").glob("*.json")}
    assert os.getpid() not in pids and len(pids) >= 1  # trials ran in worker processes
    assert deterministic_view(summary(tmp_path / "pool")) == deterministic_view(summary(reference))


@pytest.mark.slow
def test_interrupted_then_resumed_equals_uninterrupted(reference, tmp_path):
    out = tmp_path / "c"
    seen = []

    def stop_after_two(result):
        seen.append(result["index"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(spec(), out, workers=1, quiet=True, outputs=False, on_trial=stop_after_two)
    assert not (out / "summary.json").exists()
    assert len(list((out / "trials/pi").glob("*.npz"))) == 2
    assert json.loads((out / "campaign.json").read_text())["status"] == "interrupted"
    with pytest.raises(ConfigError, match="--resume"):
        run_campaign(spec(), out, workers=1, quiet=True, outputs=False)  # neither resume nor force
    outcome = run_campaign(spec(), out, workers=2, quiet=True, outputs=False, resume=True)
    assert (outcome.computed, outcome.reused) == (N - 2, 2)
    assert deterministic_view(summary(out)) == deterministic_view(summary(reference))
    again = run_campaign(spec(), out, workers=2, quiet=True, outputs=False, resume=True)
    assert (again.computed, again.reused) == (0, N)


@pytest.mark.slow
def test_corrupted_truncated_and_half_written_trials_are_recomputed(reference, tmp_path):
    out = tmp_path / "c"
    run_campaign(spec(), out, workers=1, quiet=True, outputs=False)
    store, sp = TrialStore(out), spec()
    flipped = store.npz_path("pi", 1)
    data = bytearray(flipped.read_bytes())
    data[len(data) // 2] ^= 0xFF
    flipped.write_bytes(bytes(data))
    truncated = store.npz_path("pi", 3)
    truncated.write_bytes(truncated.read_bytes()[:100])
    store.manifest_path("pi", 4).unlink()  # killed between writing the data and its manifest
    (store.trial_dir("pi") / ".trial-00005.npz.tmp-1-abcd").write_bytes(b"partial")
    assert "SHA-256" in store.check(sp, "pi", 1)
    assert "truncated" in store.check(sp, "pi", 3)
    assert "half-written" in store.check(sp, "pi", 4)
    with pytest.raises(CampaignError, match="corrupted"):
        store.load(sp, "pi", 1)
    outcome = run_campaign(sp, out, workers=1, quiet=True, outputs=False, resume=True)
    assert outcome.computed == 3 and sorted(outcome.recomputed) == ["pi/1", "pi/3", "pi/4"]
    assert not list(store.trial_dir("pi").glob(".*tmp*"))
    assert all(store.check(sp, "pi", i) is None for i in range(N))
    assert deterministic_view(summary(out)) == deterministic_view(summary(reference))


def test_a_trial_of_another_campaign_is_not_used(tmp_path):
    out = tmp_path / "c"
    run_campaign(spec(trials=2), out, workers=1, quiet=True, outputs=False)
    other = spec(seed=5, trials=2)
    assert TrialStore(out).check(other, "pi", 0) == "belongs to a different campaign"


@pytest.mark.slow
def test_a_different_campaign_is_refused_and_left_untouched(tmp_path):
    out = tmp_path / "c"
    run_campaign(spec(trials=2), out, workers=1, quiet=True, outputs=False)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    for other, flags, pattern in [
        (spec(seed=1, trials=2), {}, r"different campaign \(seed 0 \(stored\) vs 1"),
        (spec(trials=2, overrides=pi(T=1.5)), {}, r"parameters T: 1.0 vs 1.5"),
        (spec(seed=1, trials=2), {"resume": True}, "cannot resume"),
        (make_spec("run", "two-agents", ["pd"], 2, 0, {"T": 1.0}), {}, "scenario 'single-agent'"),
    ]:
        with pytest.raises(ConfigError, match=pattern):
            run_campaign(other, out, workers=1, quiet=True, outputs=False, **flags)
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    with pytest.raises(ConfigError, match="exclude each other"):
        run_campaign(spec(trials=2), out, resume=True, force=True, quiet=True, outputs=False)
    # --force replaces it; more trials with --resume extend it
    replaced = run_campaign(spec(seed=1, trials=2), out, workers=1, quiet=True, outputs=False, force=True)
    assert replaced.computed == 2 and summary(out)["seed"] == 1
    extended = run_campaign(spec(seed=1, trials=3), out, workers=1, quiet=True, outputs=False, resume=True)
    assert (extended.computed, extended.reused) == (1, 2) and summary(out)["trials"] == 3


def test_a_directory_with_other_files_is_refused(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="not empty.*notes.txt"):
        run_campaign(spec(trials=1), tmp_path, workers=1, quiet=True, outputs=False)
    with pytest.raises(ConfigError, match="--force refused.*notes.txt.*nothing was deleted"):
        run_campaign(spec(trials=1), tmp_path, workers=1, quiet=True, outputs=False, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_bad_arguments_are_clear_errors(tmp_path):
    with pytest.raises(ConfigError, match="trials=0 must be an integer >= 1"):
        spec(trials=0)
    with pytest.raises(ConfigError, match=r"unknown controller\(s\) \['lqr'\]"):
        spec(controllers=("lqr",))
    with pytest.raises(ConfigError, match="no parameter.*'Tf'.*valid names"):
        spec(overrides={"Tf": 3.0})
    with pytest.raises(ConfigError, match="workers=0"):
        run_campaign(spec(trials=1), tmp_path / "w", workers=0, quiet=True)
    assert not (tmp_path / "w").exists()


def test_unreachable_scheduler_is_a_clear_error_and_writes_nothing(tmp_path):
    t0 = time.time()
    with pytest.raises(ConfigError, match=r"cannot reach a Dask scheduler at 'tcp://127.0.0.1:9'.*dask scheduler"):
        run_campaign(spec(trials=1), tmp_path / "d", scheduler="tcp://127.0.0.1:9", connect_timeout=1.0, quiet=True)
    assert time.time() - t0 < 30
    assert not (tmp_path / "d").exists() or not any((tmp_path / "d").iterdir())


@pytest.mark.slow
def test_local_dask_cluster_gives_the_same_numbers_even_when_a_worker_is_lost(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    killed = []

    def kill_a_worker(result):  # a lost Dask worker: its nanny restarts it, the scheduler reruns its tasks
        if not killed:
            killed.append(result["worker"]["pid"])
            os.kill(result["worker"]["pid"], signal.SIGKILL)

    with distributed.LocalCluster(
        processes=True, n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None
    ) as cluster:
        outcome = run_campaign(
            spec(),
            tmp_path / "dask",
            scheduler=cluster.scheduler_address,
            quiet=True,
            outputs=False,
            on_trial=kill_a_worker,
        )
    assert killed and outcome.computed == N
    workers = {json.loads(p.read_text())["worker"]["pid"] for p in (tmp_path / "dask/trials/pi").glob("*.json")}
    assert os.getpid() not in workers
    assert json.loads((tmp_path / "dask/campaign.json").read_text())["executor"]["mode"] == "dask"
    assert deterministic_view(summary(tmp_path / "dask")) == deterministic_view(summary(reference))


@pytest.mark.slow
def test_a_killed_worker_loses_nothing(reference, tmp_path):
    out = tmp_path / "k"
    killed = []

    def kill_a_worker(result):
        if not killed:
            killed.append(result["worker"]["pid"])
            os.kill(result["worker"]["pid"], signal.SIGKILL)

    with pytest.raises(CampaignError, match="worker process died.*--resume"):
        run_campaign(
            spec(trials=12, overrides=pi(T=3.0)), out, workers=2, quiet=True, outputs=False, on_trial=kill_a_worker
        )
    saved = [i for i in range(12) if TrialStore(out).check(spec(trials=12, overrides=pi(T=3.0)), "pi", i) is None]
    assert 1 <= len(saved) < 12
    outcome = run_campaign(spec(trials=12, overrides=pi(T=3.0)), out, workers=2, quiet=True, outputs=False, resume=True)
    assert outcome.computed == 12 - len(saved)
    ref = run_campaign(spec(trials=12, overrides=pi(T=3.0)), tmp_path / "ref12", workers=1, quiet=True, outputs=False)
    assert deterministic_view(summary(out)) == deterministic_view(ref.summary)


@pytest.mark.slow
def test_ctrl_c_on_the_command_line_then_resume(reference, tmp_path):
    """A real SIGINT to `nspi run` with worker processes: exit 130, trials kept, resume completes."""
    out = tmp_path / "cli"
    args = nspi_run(out, "--seed", "0", "--no-report", trials=10, T=5.0, workers=2, quiet=False)
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and len(list(out.glob("trials/pi/*.json"))) < 2:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, (stdout, stderr)
    assert "--resume" in stdout and "Traceback" not in stderr
    done = len(list(out.glob("trials/pi/*.json")))
    assert 2 <= done < 10
    resumed = subprocess.run(args + ["--resume", "--quiet"], capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{10 - done} trial(s) computed, {done} reused" in resumed.stdout
    ref = run_campaign(spec(trials=10, overrides=pi(T=5.0)), tmp_path / "ref10", workers=1, quiet=True, outputs=False)
    got, want = deterministic_view(summary(out)), deterministic_view(ref.summary)
    assert got == want, {k: (got.get(k), want.get(k)) for k in set(got) | set(want) if got.get(k) != want.get(k)}


@pytest.mark.slow
def test_workers_load_compiled_libraries_instead_of_recompiling(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    monkeypatch.setenv("NSPI_SYM_CACHE", str(cache))
    overrides = pi(dt=0.02)  # a step size no other test uses: its libraries are new here
    run_campaign(spec(trials=2, overrides=overrides), tmp_path / "a", workers=2, quiet=True, outputs=False)
    libs = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in cache.glob("*.so")}
    assert libs  # the first campaign's workers compiled into the fresh cache
    run_campaign(spec(seed=1, trials=4, overrides=overrides), tmp_path / "b", workers=2, quiet=True, outputs=False)
    after = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in cache.glob("*.so")}
    assert after == libs  # new worker processes loaded every library; none was rebuilt


def test_a_diverging_trial_is_a_stored_failure_not_an_endless_crash(tmp_path):
    """A closed loop whose state becomes non-finite is an outcome: stored, counted, reported."""
    diverging = make_spec("compare", "planar-arm", ["pd"], 2, 0, {"goal_kp": 1e6, "dt": 0.1, "T": 1.0})
    out = run_campaign(diverging, tmp_path / "div", workers=1, quiet=True)
    s = out.summaries["pd"]
    assert (s["success_rate"], s["diverged"], s["final_errors"]) == (0.0, 2, [None, None])
    assert "state became larger than 1e+100" in s["diverged_trials"][0]["error"]
    assert "diverged (FloatingPointError" in (tmp_path / "div/report.md").read_text()
    again = run_campaign(diverging, tmp_path / "div", workers=1, quiet=True, resume=True)
    assert again.computed == 0  # stored as done: resuming does not rerun a deterministic divergence


def test_the_summary_names_the_commit_it_ran_on(tmp_path):
    import subprocess

    root = ROOT
    head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True)
    out = run_campaign(spec(trials=1), tmp_path / "s", workers=1, quiet=True, outputs=False)
    stored = summary(tmp_path / "s")
    if head.returncode != 0:
        pytest.skip("not a git checkout")
    assert stored["source"]["commit"] == head.stdout.strip() == out.summary["source"]["commit"]
    assert isinstance(stored["source"]["dirty"], bool)
    assert json.loads((tmp_path / "s" / "campaign.json").read_text())["source"] == stored["source"]
    assert "source" not in deterministic_view(stored)
