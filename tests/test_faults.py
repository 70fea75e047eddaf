"""Fault injection: each fault of campaigns reproduced, then the fixed
behaviour asserted.

* SIGKILL of `nspi run --workers 2` leaves no worker or resource-tracker process behind, and
  SIGTERM is an interrupt (finished trials kept, exit 130);
* a resume under another sampler backend is refused, naming what differs;
* `--force` deletes only the files the campaign wrote, and refuses a folder that holds none;
* SIGINT at any moment leaves a valid campaign.json and intact trials;
* a damaged campaign.json is rebuilt from the trial manifests, or is a clear error;
* a full disk stops a campaign with its stored trials intact, and a cache write that fails is a
  CompileError.

Subprocess tests use a private cache (``NSPI_SYM_CACHE``) or the shared one, and small trials.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from nspi_sym.errors import ConfigError
from support.campaigns import nspi_run

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- campaigns

PI = {"T": 1.0, "pi.samples": 32, "pi.horizon": 5}  # stochastic and fast: well under a second per trial


def _spec(trials=3, seed=0, overrides=PI):
    from nspi_sym.campaigns.spec import make_spec

    return make_spec("run", "single-agent", ["pi"], trials, seed, dict(overrides))


def _group(pgid: int) -> dict[int, str]:
    """Live (not zombie) processes of process group ``pgid``: pid -> command line, from /proc."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            fields = stat[stat.rindex(")") + 2 :].split()
            if fields[0] != "Z" and int(fields[2]) == pgid:
                found[int(entry.name)] = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()[:120]
        except (OSError, ValueError):
            continue
    return found


def _wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.time() + timeout
    while not predicate():
        if time.time() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


@pytest.fixture
def pool_run():
    """Start `nspi run ... --workers 2` in its own session and process group and return once its
    workers are busy; whatever the test does, no process of the group outlives it."""
    started = []

    def start(out: Path) -> subprocess.Popen:
        proc = subprocess.Popen(
            nspi_run(out, "--no-report", trials=40, T=5.0, workers=2),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            start_new_session=True,
            cwd=ROOT,
        )
        started.append(proc)
        _wait_for(lambda: len(list(out.glob("trials/pi/*.json"))) >= 1 or proc.poll() is not None, 120, "a trial")
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        assert len(_group(proc.pid)) >= 3  # the coordinator, the resource tracker, the workers
        return proc

    yield start
    for proc in started:
        for pid in _group(proc.pid):
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        with contextlib.suppress(Exception):
            proc.kill()
            proc.wait(timeout=10)


@pytest.mark.slow
def test_sigkill_of_the_coordinator_leaves_no_orphan_process(tmp_path, pool_run):
    proc = pool_run(tmp_path / "k")
    before = _group(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    deadline = time.time() + 5
    while _group(proc.pid) and time.time() < deadline:
        time.sleep(0.05)
    left = _group(proc.pid)
    assert not left, f"orphans 5 s after SIGKILL of the coordinator (of {sorted(before)}): {left}"


@pytest.mark.slow
def test_sigterm_is_an_interrupt_that_keeps_the_finished_trials(tmp_path, pool_run):
    from nspi_sym.campaigns.storage import TrialStore

    out = tmp_path / "t"
    proc = pool_run(out)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr.decode()[-2000:]
    assert "Traceback" not in stderr.decode()
    record = json.loads((out / "campaign.json").read_text())
    assert record["status"] == "interrupted"
    sp = _spec(trials=40, overrides=dict(PI, T=5.0))
    stored = [i for i in range(40) if TrialStore(out).check(sp, "pi", i) is None]
    assert 1 <= len(stored) == record["saved"] < 40
    _wait_for(lambda: not _group(proc.pid), 5, "the workers to exit")


@pytest.mark.slow
def test_resume_under_another_sampler_backend_is_refused(tmp_path, monkeypatch):
    from nspi_sym.campaigns.engine import run_campaign

    out = tmp_path / "c"

    def stop(result):
        raise KeyboardInterrupt

    monkeypatch.delenv("NSPI_SYM_NO_LANES", raising=False)
    with pytest.raises(KeyboardInterrupt):
        run_campaign(_spec(), out, workers=1, quiet=True, outputs=False, on_trial=stop)
    record = json.loads((out / "campaign.json").read_text())
    assert record["identity"]["sampler"] == {"pi": "lanes"}
    assert {"compiler_flags", "toolchain", "casadi", "numpy"} <= set(record["identity"])
    manifest = json.loads((out / "trials/pi/trial-00000.json").read_text())
    assert manifest["identity"] == record["identity"]
    monkeypatch.setenv("NSPI_SYM_NO_LANES", "1")
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    with pytest.raises(
        ConfigError,
        match=r"cannot resume.*sampler backend of 'pi': 'lanes' vs 'casadi \(environment variable NSPI_SYM_NO_LANES=1\)'",
    ):
        run_campaign(_spec(), out, workers=1, quiet=True, outputs=False, resume=True)
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    monkeypatch.delenv("NSPI_SYM_NO_LANES")
    done = run_campaign(_spec(), out, workers=1, quiet=True, outputs=False, resume=True)
    assert (done.computed, done.reused) == (2, 1)


def test_a_trial_under_another_identity_than_the_campaign_is_not_stored(tmp_path, monkeypatch):
    """A worker whose environment differs (here: the lane kernel disabled after the campaign chose it)."""
    from nspi_sym.campaigns import engine
    from nspi_sym.errors import CampaignError

    real = engine.campaign_identity

    def then_switch(setups):
        identity = real(setups)
        monkeypatch.setenv("NSPI_SYM_NO_LANES", "1")
        return identity

    monkeypatch.delenv("NSPI_SYM_NO_LANES", raising=False)
    monkeypatch.setattr(engine, "campaign_identity", then_switch)
    with pytest.raises(CampaignError, match=r"trial 0 of 'pi' ran under another identity.*'lanes' vs 'casadi"):
        engine.run_campaign(_spec(), tmp_path / "c", workers=1, quiet=True, outputs=False)
    assert not list((tmp_path / "c").glob("trials/pi/*.json"))


def _snapshot(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def test_force_on_a_folder_without_a_campaign_deletes_nothing(tmp_path):
    from nspi_sym.campaigns.engine import run_campaign

    root = tmp_path / "mine"
    for rel in ("figures/plot.png", "trials/pi/trial-00000.npz", "report.md", "summary.json", "notes.txt"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(f"the user's {rel}")
    before = _snapshot(root)
    with pytest.raises(ConfigError, match=r"--force refused.*holds no nspi campaign record.*nothing was deleted"):
        run_campaign(_spec(trials=1), root, workers=1, quiet=True, outputs=False, force=True)
    assert _snapshot(root) == before


@pytest.mark.slow
def test_force_deletes_only_the_files_the_campaign_listed(tmp_path):
    from nspi_sym.campaigns.engine import run_campaign
    from nspi_sym.campaigns.record import read_file_list

    root = tmp_path / "c"
    run_campaign(_spec(trials=2), root, workers=1, quiet=True, outputs=True)
    listed = set(read_file_list(root))
    written = {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}
    assert written - listed == {"nspi-files.txt", ".nspi-lock"}, written - listed  # every file it wrote is listed
    assert {"campaign.json", "summary.json", "report.md", "trials/pi/trial-00001.npz"} <= listed
    mine = ["figures/my-plot.png", "trials/pi/my-notes.txt", "trials/extra/data.npz", "notes.md"]
    for rel in mine:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("the user's")
    old_figures = [rel for rel in listed if rel.startswith("figures/")]
    assert old_figures
    again = run_campaign(_spec(trials=1, seed=4), root, workers=1, quiet=True, outputs=False, force=True)
    assert again.computed == 1
    assert all((root / rel).read_text() == "the user's" for rel in mine)
    assert not any((root / rel).exists() for rel in old_figures)  # the old campaign's own figures are gone
    assert not (root / "trials/pi/trial-00001.npz").exists() and not (root / "report.md").exists()


def _reference_summary(tmp_path_factory, trials=3):
    from nspi_sym.campaigns.engine import run_campaign

    out = tmp_path_factory.mktemp("ref") / "ref"
    return run_campaign(_spec(trials=trials), out, workers=1, quiet=True, outputs=False).summary


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    return _reference_summary(tmp_path_factory)


def test_ctrl_c_while_summarising_keeps_a_valid_record(tmp_path, monkeypatch, reference):
    from nspi_sym.campaigns import engine
    from nspi_sym.campaigns.summary import deterministic_view

    def interrupted(*args):
        raise KeyboardInterrupt

    out = tmp_path / "c"
    monkeypatch.setattr(engine, "summarize", interrupted)
    with pytest.raises(KeyboardInterrupt):
        engine.run_campaign(_spec(), out, workers=1, quiet=True, outputs=False)
    record = json.loads((out / "campaign.json").read_text())
    assert (record["status"], record["saved"]) == ("interrupted", 3)
    monkeypatch.undo()
    done = engine.run_campaign(_spec(), out, workers=1, quiet=True, outputs=False, resume=True)
    assert (done.computed, done.reused) == (0, 3)
    assert deterministic_view(done.summary) == deterministic_view(reference)


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.2, 0.5, 1.2, 2.5])
def test_sigint_at_any_moment_leaves_valid_results(tmp_path, delay, reference):
    """SIGINT `delay` s after campaign.json appears: during the trials, the summary, the report or
    the final provenance. The run exits 0 or 130 (never killed by a signal), campaign.json parses,
    every stored trial is intact, and resuming gives the uninterrupted numbers."""
    from nspi_sym.campaigns.engine import run_campaign
    from nspi_sym.campaigns.storage import read_record
    from nspi_sym.campaigns.summary import deterministic_view

    out = tmp_path / "c"
    proc = subprocess.Popen(nspi_run(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    _wait_for(lambda: (out / "campaign.json").exists() or proc.poll() is not None, 120, "campaign.json")
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode in (0, 130), (proc.returncode, stderr[-2000:])
    assert "Traceback" not in stderr, stderr[-2000:]
    record = read_record(out)
    assert record["status"] in ("interrupted", "complete")
    resumed = run_campaign(_spec(), out, workers=1, quiet=True, outputs=False, resume=True)
    assert resumed.reused >= (3 if record["status"] == "complete" else 0)
    assert deterministic_view(resumed.summary) == deterministic_view(reference)


@pytest.mark.parametrize("damage", ["truncated", "a list", "missing"])
def test_a_damaged_campaign_json_is_rebuilt_from_the_trial_manifests(tmp_path, damage, reference):
    from nspi_sym.campaigns.engine import run_campaign
    from nspi_sym.campaigns.storage import load_campaign
    from nspi_sym.campaigns.summary import deterministic_view

    out = tmp_path / "c"
    run_campaign(_spec(), out, workers=1, quiet=True, outputs=False)
    path = out / "campaign.json"
    if damage == "truncated":
        path.write_bytes(path.read_bytes()[:57])
    elif damage == "a list":
        path.write_text("[1, 2]")
    else:
        path.unlink()
    with pytest.warns(RuntimeWarning, match=r"campaign.json is .*; rebuilt from 3 trial manifest\(s\)"):
        spec, record = load_campaign(out)
    assert (spec.key, spec.trials, spec.seed, spec.controllers) == (_spec().key, 3, 0, ["pi"])
    with pytest.warns(RuntimeWarning, match="rebuilt"):
        done = run_campaign(_spec(), out, workers=1, quiet=True, outputs=False, resume=True)
    assert (done.computed, done.reused) == (0, 3)
    assert deterministic_view(done.summary) == deterministic_view(reference)
    assert json.loads(path.read_text())["status"] == "complete"


@pytest.mark.slow
def test_a_damaged_campaign_json_that_cannot_be_rebuilt_is_a_clear_error(tmp_path):
    from nspi_sym.campaigns.engine import run_campaign
    from nspi_sym.campaigns.storage import load_campaign

    empty = tmp_path / "list"
    empty.mkdir()
    (empty / "campaign.json").write_text("[1, 2]")
    with pytest.raises(ConfigError, match=r"campaign.json is a JSON list, not an object.*no trial manifests.*--force"):
        load_campaign(empty)
    out = tmp_path / "c"
    run_campaign(_spec(), out, workers=1, quiet=True, outputs=False)
    manifest = out / "trials/pi/trial-00001.json"
    data = json.loads(manifest.read_text())
    data["campaign"]["seed"] = 9  # the manifests disagree: which campaign this was is unknown
    manifest.write_text(json.dumps(data))
    (out / "campaign.json").write_text('{"kind": "run", "scen')
    for call in (
        lambda: load_campaign(out),
        lambda: run_campaign(_spec(), out, workers=1, quiet=True, outputs=False, resume=True),
    ):
        with pytest.raises(ConfigError, match=r"campaign.json is unreadable.*disagree on the campaign's seed.*--force"):
            call()
    forced = run_campaign(_spec(), out, workers=1, quiet=True, outputs=False, force=True)
    assert forced.computed == 3


def test_a_full_disk_stops_the_campaign_with_the_stored_trials_intact(tmp_path, monkeypatch, reference):
    import errno

    from nspi_sym.campaigns import storage
    from nspi_sym.campaigns.engine import run_campaign
    from nspi_sym.campaigns.summary import deterministic_view
    from nspi_sym.errors import CampaignError

    real = storage.atomic_write

    def full_at_trial_2(path, data):
        if "trial-00002" in path.name:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(path, data)

    out = tmp_path / "c"
    monkeypatch.setattr(storage, "atomic_write", full_at_trial_2)
    with pytest.raises(
        CampaignError, match=r"cannot store trial 2 of 'pi'.*No space left.*2 of 3 trials are saved.*--resume"
    ):
        run_campaign(_spec(), out, workers=1, quiet=True, outputs=False)
    assert json.loads((out / "campaign.json").read_text())["status"] == "interrupted"
    monkeypatch.undo()
    done = run_campaign(_spec(), out, workers=1, quiet=True, outputs=False, resume=True)
    assert (done.computed, done.reused) == (1, 2)
    assert deterministic_view(done.summary) == deterministic_view(reference)


def test_a_full_disk_while_caching_a_library_is_a_clear_error(tmp_path, monkeypatch):
    import errno

    import casadi as ca

    from nspi_sym.codegen import cache
    from nspi_sym.codegen import compile as compile_mod
    from nspi_sym.errors import CompileError

    monkeypatch.setenv("NSPI_SYM_CACHE", str(tmp_path / "cache"))

    def full(built, lib):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(lib))

    monkeypatch.setattr(cache, "publish", full)
    x = ca.SX.sym("x")
    with pytest.raises(CompileError, match=r"writing the cached library .*No space left.*NSPI_SYM_CACHE"):
        compile_mod.compile_function(ca.Function("full_disk_fn", [x], [x * 7.125]))
    assert not list((tmp_path / "cache").glob("*.so"))


def test_resume_names_every_part_of_the_identity_that_differs(tmp_path):
    from nspi_sym.campaigns.engine import run_campaign

    out = tmp_path / "c"
    run_campaign(_spec(trials=1), out, workers=1, quiet=True, outputs=False)
    path = out / "campaign.json"
    record = json.loads(path.read_text())
    record["identity"].update(casadi="3.0.0", compiler_flags={"functions": ["-O0"], "lanes": []})
    path.write_text(json.dumps(record))
    with pytest.raises(ConfigError, match=r"cannot resume.*compiler_flags: .*'-O0'.*casadi: '3.0.0' vs '3\."):
        run_campaign(_spec(trials=2), out, workers=1, quiet=True, outputs=False, resume=True)
    del record["identity"]
    path.write_text(json.dumps(record))
    with pytest.raises(ConfigError, match=r"cannot resume.*record no identity \(written by an older version\)"):
        run_campaign(_spec(trials=2), out, workers=1, quiet=True, outputs=False, resume=True)
