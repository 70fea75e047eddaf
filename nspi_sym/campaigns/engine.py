"""The campaign engine: many trials of one or more controllers on one scenario, parallel and
resumable. :func:`run_campaign` checks the directory against the spec, schedules the missing
trials on an executor (:mod:`.executors`), stores each as it finishes (:mod:`.storage`),
then summarises the stored trials (:mod:`.summary`) and writes the report (:mod:`.report`).

An interrupted campaign (Ctrl-C, a killed worker, a lost Dask worker) is continued with
``resume=True``; since every trial's seed depends only on (seed, index) (:mod:`.spec`) and the
summary is computed from the stored arrays, the result equals that of an uninterrupted run.
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import CampaignError, ConfigError
from .executors import connect, execute_dask, execute_inline, execute_pool
from .json_output import clean_json, dumps
from .progress import Progress
from .provenance import machine, versions
from .report import write_report
from .spec import FORMAT, CampaignSpec, describe_difference, trial_seed
from .storage import (
    CAMPAIGN_FILE,
    LOCK_FILE,
    OUTPUT_NAMES,
    SUMMARY_FILE,
    TrialStore,
    atomic_write,
    directory_lock,
    read_record,
    remove_outputs,
)
from .summary import SUMMARY_FORMAT, summarize
from .trial import build_setup


def prepare_directory(root: Path, spec: CampaignSpec, resume: bool, force: bool) -> str:
    """Check ``root`` against ``spec``; returns "new", "resume" or "force". Raises before touching anything."""
    if resume and force:
        raise ConfigError("--resume and --force exclude each other: resume keeps finished trials, force deletes them")
    if root.exists() and not root.is_dir():
        raise ConfigError(f"--out {root} exists and is not a directory")
    old = read_record(root) if root.exists() else None
    if old is None:
        entries = [p.name for p in root.iterdir() if p.name != LOCK_FILE] if root.exists() else []
        if entries and not force:
            ours = [e for e in entries if e in OUTPUT_NAMES]
            what = (
                f"nspi output files {ours} without a {CAMPAIGN_FILE}"
                if ours
                else f"other files ({', '.join(sorted(entries)[:5])})"
            )
            raise ConfigError(
                f"--out {root} is not empty: it holds {what}; choose an empty or new directory, or pass --force "
                f"(which deletes only nspi's own files there: {', '.join(OUTPUT_NAMES)})"
            )
        return "force" if force else "new"
    same = old.get("key") == spec.key and old.get("kind") == spec.kind and old.get("format") == FORMAT
    if force:
        return "force"
    if resume:
        if not same:
            raise ConfigError(
                f"cannot resume: {root} holds a different campaign ({describe_difference(old, spec)}); "
                f"pass --force to replace it, or choose another --out"
            )
        return "resume"
    if same and old.get("controllers") == spec.controllers and old.get("trials") == spec.trials:
        raise ConfigError(
            f"{root} already holds this campaign; pass --resume to reuse its finished trials (only missing or "
            f"damaged ones are computed) or --force to recompute everything"
        )
    raise ConfigError(
        f"{root} holds a different campaign ({describe_difference(old, spec)}); nothing was changed. Pass --resume "
        f"to extend it (same scenario, parameters and seed), --force to replace it, or choose another --out"
    )


def _tasks(spec: CampaignSpec, todo: list[tuple[str, int]], threads: int | None) -> list[dict]:
    tasks = []
    for c, i in todo:
        overrides = dict(spec.overrides)
        if threads is not None and "threads" in spec.values and "threads" not in spec.overrides:
            overrides["threads"] = threads
        tasks.append(
            {
                "scenario": spec.scenario,
                "controller": c,
                "overrides": overrides,
                "index": i,
                "trial_seed": trial_seed(spec.seed, i),
            }
        )
    return tasks


@dataclass
class CampaignOutcome:
    """What :func:`run_campaign` did and where its outputs are."""

    out: Path
    spec: CampaignSpec
    summary: dict
    summaries: dict  # controller -> summary
    computed: int
    reused: int
    recomputed: dict  # "controller/index" -> reason (damaged trials found and recomputed)
    files: list[Path]


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def run_campaign(
    spec: CampaignSpec,
    out,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    force: bool = False,
    quiet: bool = False,
    outputs: bool = True,
    connect_timeout: float = 10.0,
    on_trial=None,
) -> CampaignOutcome:
    """Compute every missing trial of ``spec`` into ``out``, then its summary (and report).

    ``workers``: local worker processes (default: the CPUs available; 1 = this process).
    ``scheduler``: address of a Dask scheduler to run the trials on instead.
    ``resume``/``force``: reuse the finished trials of the same campaign / delete ``out``'s nspi files first.
    ``outputs``: also write figures and report.md/report.html. ``on_trial(result)`` is called
    in this process after each trial is stored (used by tests to interrupt a campaign).
    """
    root = Path(out)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"workers={workers!r} must be an integer >= 1")
    # Validate every controller's set-up in this process first: a bad parameter fails here,
    # before any directory is touched or worker started.
    for c in spec.controllers:
        build_setup(spec.scenario, c, spec.overrides)
    mode = prepare_directory(root, spec, resume, force)
    # Reach the scheduler before writing anything, so an unreachable one leaves DIR untouched.
    client = connect(scheduler, connect_timeout) if scheduler else None
    try:
        return _run(spec, root, mode, client, scheduler, workers, quiet, outputs, on_trial)
    finally:
        if client is not None:
            client.close()


def _run(spec, root, mode, client, scheduler, workers, quiet, outputs, on_trial) -> CampaignOutcome:
    log = Progress(0, quiet=quiet)
    with directory_lock(root):
        if mode == "force":
            remove_outputs(root)
        store = TrialStore(root)
        store.clean_temporaries()
        started = time.time()
        record = spec.to_json()
        record.update({"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "status": "running"})
        atomic_write(root / CAMPAIGN_FILE, dumps(record).encode())
        todo, reasons = [], {}
        for i in range(spec.trials):
            for c in spec.controllers:
                why = store.check(spec, c, i)
                if why is not None:
                    todo.append((c, i))
                    if why != "missing":
                        reasons[f"{c}/{i}"] = why
        reused = spec.trials * len(spec.controllers) - len(todo)
        for name, why in reasons.items():
            log.write(f"trial {name}: {why}; recomputing it")
        cpus = _cpu_count()
        if scheduler:
            where = f"Dask scheduler {scheduler}"
        else:
            n_workers = min(workers or cpus, len(todo)) if todo else 0
            where = "this process" if n_workers <= 1 else f"{n_workers} local worker processes"
        if todo:
            per = {c: sum(1 for cc, _ in todo if cc == c) for c in spec.controllers}
            log.write(
                f"{spec.scenario}: computing {len(todo)} trial(s) ({', '.join(f'{c}: {n}' for c, n in per.items())}) "
                f"in {where}" + (f"; reusing {reused} stored" if reused else "")
            )
        elif reused:
            log.write(f"{spec.scenario}: all {reused} trial(s) already stored in {root}; summarising")
        executor_info = {
            "mode": "dask" if scheduler else ("inline" if not todo or n_workers <= 1 else "processes"),
            "where": where,
        }
        progress = Progress(len(todo), desc=f"{spec.scenario} trials", quiet=quiet)
        computed = 0

        def on_result(result):
            nonlocal computed
            store.write(spec, result)
            computed += 1
            progress.update(1, last=f"{result['controller']}#{result['index']}")
            if on_trial is not None:
                on_trial(result)

        try:
            if todo:
                if scheduler:
                    # One sampler thread per trial: a Dask worker runs as many trials at once as it has threads.
                    tasks = _tasks(spec, todo, 1)
                    executor_info.update(execute_dask(tasks, client, on_result))
                elif n_workers <= 1:
                    execute_inline(_tasks(spec, todo, None), on_result)
                else:
                    execute_pool(_tasks(spec, todo, max(1, cpus // n_workers)), n_workers, on_result)
        except KeyboardInterrupt:
            progress.close()
            _note_interrupted(root, record, computed + reused, spec)
            print(
                f"interrupted: {computed + reused} of {spec.trials * len(spec.controllers)} trials are saved in {root}; "
                f"run the same command with --resume to compute the rest",
                flush=True,
            )
            raise
        except CampaignError as exc:
            progress.close()
            _note_interrupted(root, record, computed + reused, spec)
            raise CampaignError(
                f"{exc}. {computed + reused} of {spec.trials * len(spec.controllers)} trials are saved "
                f"in {root}; run the same command with --resume to compute the rest"
            ) from None
        finally:
            progress.close()
        summaries, trials = {}, {}
        info = {"scenario": spec.scenario, "seed": spec.seed, "values": spec.values, "overrides": spec.overrides}
        info["preset"] = spec.preset
        for c in spec.controllers:
            arrays = [store.load(spec, c, i) for i in range(spec.trials)]
            trials[c] = arrays
            summaries[c] = summarize(info, c, arrays)
        if spec.kind == "run":
            summary = summaries[spec.controllers[0]]
        else:
            summary = clean_json(
                {
                    "format": SUMMARY_FORMAT,
                    "scenario": spec.scenario,
                    "trials": spec.trials,
                    "seed": spec.seed,
                    "controllers": summaries,
                }
            )
        atomic_write(root / SUMMARY_FILE, dumps(summary).encode())
        record.update(
            {
                "status": "complete",
                "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "elapsed_s": round(time.time() - started, 3),
                "computed": computed,
                "reused": reused,
                "executor": executor_info,
                "versions": versions(),
                "machine": machine(),
            }
        )
        atomic_write(root / CAMPAIGN_FILE, dumps(record).encode())
        files = [root / SUMMARY_FILE]
        if outputs:
            files += write_report(root, spec, summaries, trials, record)
    return CampaignOutcome(root, spec, summary, summaries, computed, reused, reasons, files)


def _note_interrupted(root: Path, record: dict, saved: int, spec: CampaignSpec) -> None:
    record = dict(record, status="interrupted", saved=saved)
    with contextlib.suppress(OSError):
        atomic_write(root / CAMPAIGN_FILE, dumps(record).encode())
