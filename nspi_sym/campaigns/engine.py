"""The campaign engine: many trials of one or more controllers on one scenario, parallel and
resumable. :func:`run_campaign` checks the directory against the spec, schedules the missing
trials on an executor (:mod:`.executors`), stores each as it finishes (:mod:`.storage`),
then summarises the stored trials (:mod:`.summary`) and writes the report (:mod:`.report`).

An interrupted campaign (Ctrl-C, SIGTERM, a killed worker, a lost Dask worker) is continued with
``resume=True``; since every trial's seed depends only on (seed, index) (:mod:`.spec`) and the
summary is computed from the stored arrays, the result equals that of an uninterrupted run.

Never mixed: the campaign's identity (sampler backend, compiler flags, toolchain, CasADi and
NumPy versions: :mod:`.provenance`) is recorded in campaign.json and in every trial manifest; a
resume under another identity is refused, and a trial that ran under another identity or with
another seed than its index implies is never stored. Never deleted: ``force=True`` deletes only
the files the campaign listed as its own (:mod:`.record`). Interrupts: everything an interrupt
could cut (imports, trial writes, campaign.json) happens before the trials or with signals held.
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass
from pathlib import Path

from .. import checks
from ..errors import CampaignError, ConfigError
from .executors import connect, dask_identity, execute_dask, execute_inline, execute_pool
from .interrupts import Interrupts
from .json_output import clean_json, dumps
from .outdir import check_out_directory
from .plants import describe_plant
from .progress import Progress
from .provenance import campaign_identity, identity_differences, machine, source_revision, versions
from .record import FILES_FILE, FileList, owned_files, remove_owned
from .report import write_report
from .spec import FORMAT, CampaignSpec, describe_difference, trial_seed
from .storage import (
    CAMPAIGN_FILE,
    LOCK_FILE,
    SUMMARY_FILE,
    TrialStore,
    atomic_write,
    directory_lock,
    read_record,
)
from .summary import SUMMARY_FORMAT, summarize
from .trial import build_setup, sampler_hierarchy


def prepare_directory(root: Path, spec: CampaignSpec, resume: bool, force: bool, identity: dict | None = None) -> str:
    """Check ``root`` against ``spec``; returns "new", "resume" or "force". Raises before touching anything."""
    if resume and force:
        raise ConfigError("--resume and --force exclude each other: resume keeps finished trials, force deletes them")
    check_out_directory(root)
    if root.exists() and not root.is_dir():
        raise ConfigError(f"--out {root} exists and is not a directory")
    entries = sorted(p.name for p in root.iterdir() if p.name != LOCK_FILE) if root.exists() else []
    if not entries:
        return "new"
    if force:
        if owned_files(root) is None:
            raise ConfigError(
                f"--force refused: {root} holds no nspi campaign record ({CAMPAIGN_FILE} or {FILES_FILE}) but "
                f"other files ({', '.join(entries[:5])}); --force deletes only files a campaign listed as its own, "
                f"so nothing was deleted. Choose an empty or new directory"
            )
        return "force"
    old = read_record(root)
    if old is None:
        raise ConfigError(
            f"--out {root} is not empty and holds no nspi campaign: it holds {', '.join(entries[:5])}; "
            f"choose an empty or new directory"
        )
    same = old.get("key") == spec.key and old.get("kind") == spec.kind and old.get("format") == FORMAT
    if resume:
        if not same:
            raise ConfigError(
                f"cannot resume: {root} holds a different campaign ({describe_difference(old, spec)}); "
                f"pass --force to replace it, or choose another --out"
            )
        if identity is not None:
            stored = old.get("identity")
            diffs = (
                ["the stored trials record no identity (written by an older version)"]
                if not isinstance(stored, dict)
                else identity_differences(stored, identity, spec.controllers)
            )
            if diffs:
                raise ConfigError(
                    f"cannot resume: the trials in {root} were computed under another identity than this process "
                    f"would use ({'; '.join(diffs)}; stored vs now); mixing them would combine different numbers. "
                    f"Restore the stored setting (e.g. the NSPI_SYM_NO_LANES environment variable), pass --force "
                    f"to recompute every trial, or choose another --out"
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
        if threads is not None and "sampler.threads" in spec.values and "sampler.threads" not in spec.overrides:
            overrides["sampler.threads"] = threads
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
    checks.optional_integer(workers, "workers", none="the CPUs available")
    # Validate every controller's set-up in this process first: a bad parameter fails here,
    # before any directory is touched or worker started.
    setups = {c: build_setup(spec.scenario, c, spec.overrides) for c in spec.controllers}
    # Reach the scheduler before writing anything, so an unreachable one leaves DIR untouched.
    client = connect(scheduler, connect_timeout) if scheduler else None
    try:
        # The identity of where the trials run: this machine (local workers inherit its
        # environment) or a Dask worker.
        identity = (
            dask_identity(client, spec)
            if client is not None
            else campaign_identity({c: sampler_hierarchy(s, c) for c, s in setups.items()})
        )
        # the plant the trials run on (its engine's version, model hash, model-error options)
        identity["plant"] = {c: describe_plant(s) for c, s in setups.items()}
        mode = prepare_directory(root, spec, resume, force, identity)
        return _run(spec, root, mode, client, scheduler, workers, quiet, outputs, on_trial, identity)
    finally:
        if client is not None:
            client.close()


def _check_result(spec: CampaignSpec, identity: dict, result: dict) -> None:
    """Refuse a trial that ran with another seed than its index implies, or under another identity."""
    c, i = result["controller"], result["index"]
    want = trial_seed(spec.seed, i)
    if result["trial_seed"] != want:
        raise CampaignError(f"trial {i} of {c!r} ran with seed {result['trial_seed']}, not {want} (its index's seed)")
    got = result.get("identity")
    diffs = ["it recorded no identity"] if got is None else identity_differences(identity, got, [c])
    if diffs:
        raise CampaignError(
            f"trial {i} of {c!r} ran under another identity than the campaign ({'; '.join(diffs)}; campaign vs "
            f"trial), e.g. a worker whose lane kernel failed to load or with other library versions"
        )


def _run(spec, root, mode, client, scheduler, workers, quiet, outputs, on_trial, identity) -> CampaignOutcome:
    log = Progress(0, quiet=quiet)
    with directory_lock(root), Interrupts() as interrupts:
        if mode == "force":
            remove_owned(root)
        files = FileList(root)
        store = TrialStore(root, files)
        store.clean_temporaries()
        started = time.time()
        record = spec.to_json()
        # Provenance is gathered (its imports done) before any trial: an interrupt cannot hit an import later.
        record.update(
            {
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "status": "running",
                "identity": identity,
                "versions": versions(),
                "machine": machine(),
                "source": source_revision(),
            }
        )
        with interrupts.held():
            files.add(root / CAMPAIGN_FILE, root / SUMMARY_FILE)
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
        if todo and not scheduler:
            executor_info["workers"] = n_workers  # trials that ran at once, sharing the cores
        progress = Progress(len(todo), desc=f"{spec.scenario} trials", quiet=quiet)
        computed = 0

        def on_result(result):
            nonlocal computed
            _check_result(spec, identity, result)
            with interrupts.held():
                try:
                    store.write(spec, result, identity)
                except OSError as exc:  # a full disk, a quota, a folder made read-only meanwhile
                    raise CampaignError(
                        f"cannot store trial {result['index']} of {result['controller']!r} in {root} "
                        f"({type(exc).__name__}: {exc}); the trials stored before it are intact"
                    ) from None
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
            interrupts.check()  # one swallowed by a finaliser is raised here, never lost
        except BaseException as exc:
            progress.close()
            # An interrupt inside C code can surface as another error (e.g. a SystemError from NumPy):
            # whatever is raised after a request, it is the interrupt.
            if isinstance(exc, KeyboardInterrupt) or interrupts.requested is not None:
                _note_interrupted(root, record, computed + reused, interrupts)
                print(
                    f"interrupted: {computed + reused} of {spec.trials * len(spec.controllers)} trials are saved in "
                    f"{root}; run the same command with --resume to compute the rest",
                    flush=True,
                )
                raise KeyboardInterrupt from None
            if not isinstance(exc, CampaignError):
                raise
            _note_interrupted(root, record, computed + reused, interrupts)
            raise CampaignError(
                f"{exc}. {computed + reused} of {spec.trials * len(spec.controllers)} trials are saved "
                f"in {root}; run the same command with --resume to compute the rest"
            ) from None
        finally:
            progress.close()
        try:
            summary, summaries, files_out = _finish(
                spec, root, store, files, record, started, computed, reused, executor_info, outputs, interrupts
            )
        except BaseException as exc:
            if not isinstance(exc, KeyboardInterrupt) and interrupts.requested is None:
                raise
            _note_interrupted(root, record, spec.trials * len(spec.controllers), interrupts)
            print(
                f"interrupted while summarising: all trials are saved in {root}; run the same command with "
                f"--resume to write the summary and report",
                flush=True,
            )
            raise KeyboardInterrupt from None
    return CampaignOutcome(root, spec, summary, summaries, computed, reused, reasons, files_out)


def _finish(spec, root, store, files, record, started, computed, reused, executor_info, outputs, interrupts):
    """Summary, final campaign.json and report of a campaign whose trials are all stored."""
    summaries, trials = {}, {}
    info = {"scenario": spec.scenario, "seed": spec.seed, "values": spec.values, "overrides": spec.overrides}
    info["preset"] = spec.preset
    for c in spec.controllers:
        arrays = [store.load(spec, c, i) for i in range(spec.trials)]
        trials[c] = arrays
        summaries[c] = summarize(info, c, arrays)
        summaries[c]["trial_seeds"] = [store.seed(c, i) for i in range(spec.trials)]  # the seeds that ran
    for s in summaries.values():
        s["source"] = record.get("source")  # the commit the trials ran on (provenance, not a result)
    if spec.kind == "run":
        summary = summaries[spec.controllers[0]]
    else:
        summary = clean_json(
            {
                "format": SUMMARY_FORMAT,
                "scenario": spec.scenario,
                "trials": spec.trials,
                "seed": spec.seed,
                "source": record.get("source"),
                "controllers": summaries,
            }
        )
    record.update(
        {
            "status": "complete",
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "elapsed_s": round(time.time() - started, 3),
            "computed": computed,
            "reused": reused,
            "executor": executor_info,
            # the figures and report.md/.html: "pending" until written, "missing" if writing them failed
            # (a full disk: --resume writes them), "written", or "not requested" (--no-report)
            "report": "pending" if outputs else "not requested",
        }
    )
    interrupts.check()
    with interrupts.held():
        atomic_write(root / SUMMARY_FILE, dumps(summary).encode())
        atomic_write(root / CAMPAIGN_FILE, dumps(record).encode())
    out = [root / SUMMARY_FILE]
    if outputs:
        try:
            written = write_report(root, spec, summaries, trials, record)
        except OSError as exc:  # a full disk or a quota while the figures or the report are written
            record["report"] = "missing"
            with contextlib.suppress(OSError), interrupts.held(check=False):
                atomic_write(root / CAMPAIGN_FILE, dumps(record).encode())
            raise CampaignError(
                f"every trial and {SUMMARY_FILE} are stored in {root}, but writing the figures and report failed "
                f"({type(exc).__name__}: {exc}); {CAMPAIGN_FILE} marks the report missing. Free space, then run "
                f"the same command with --resume to write it"
            ) from None
        record["report"] = "written"
        with interrupts.held():
            files.add(*[p for p in written if Path(p).is_file()])
            atomic_write(root / CAMPAIGN_FILE, dumps(record).encode())
        out += written
    interrupts.check()
    return summary, summaries, out


def _note_interrupted(root: Path, record: dict, saved: int, interrupts: Interrupts) -> None:
    record = dict(record, status="interrupted", saved=saved)
    with contextlib.suppress(OSError), interrupts.held(check=False):
        atomic_write(root / CAMPAIGN_FILE, dumps(record).encode())
