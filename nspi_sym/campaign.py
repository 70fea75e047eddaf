"""Campaigns: many trials of one or more controllers on one scenario, parallel and resumable.

Layout of a campaign directory ``DIR``::

    DIR/campaign.json                        what was asked (scenario, controllers, seeds, parameters)
    DIR/trials/<controller>/trial-00007.npz  one trial's arrays (t, x, u, errors, activation, ...)
    DIR/trials/<controller>/trial-00007.json its manifest: campaign key, seed, size and SHA-256 of the .npz
    DIR/summary.json                         the metrics (see :mod:`nspi_sym.runner`)
    DIR/report.md, DIR/report.html, DIR/figures/*.png

Nothing lost: each trial is written as soon as it finishes, by the coordinating process, to a
temporary name and renamed into place (``os.replace``): first the ``.npz``, then its manifest
holding the ``.npz``'s SHA-256. A trial counts as done only when its manifest parses, belongs to
this campaign (same scenario, parameters and seed) and the ``.npz`` has the recorded size and
checksum, so a half-written, truncated or corrupted trial is detected and recomputed, never used.
An interrupted campaign (Ctrl-C, a killed worker, a lost Dask worker) is continued with
``resume=True``; since every trial's seed depends only on (seed, index) and the summary is
computed from the stored arrays, the result equals that of an uninterrupted run.

Execution: trials run in local worker processes (``concurrent.futures.ProcessPoolExecutor``,
"spawn" context) by default, in this process when one worker is asked for or one trial is left,
or on an existing Dask cluster (``scheduler="tcp://host:8786"``, ``dask.distributed``). Workers
build each trial's scenario themselves; compiled CasADi libraries come from
:mod:`nspi_sym.compile`'s on-disk cache (keyed by a hash of the function), so a library is
compiled at most once per machine (per cache directory) and loaded at most once per worker
process, never once per trial. Dask workers need nspi_sym (and any custom scenario) installed.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import multiprocessing
import os
import shutil
import signal
import time
import uuid
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import runner
from .errors import ConfigError, NspiError
from .progress import Progress

FORMAT = 1
CAMPAIGN_FILE = "campaign.json"
SUMMARY_FILE = "summary.json"
OUTPUT_NAMES = (CAMPAIGN_FILE, SUMMARY_FILE, "report.md", "report.html", "trials", "figures", "animations")
LOCK_FILE = ".nspi-lock"
# Scenario values that change how fast a trial runs but not its result (excluded from the key).
RESULT_NEUTRAL = ("threads",)


class CampaignError(NspiError, RuntimeError):
    """A campaign could not finish (a trial failed, a worker died); finished trials are kept."""


@dataclass
class CampaignSpec:
    """What a campaign computes. ``key`` identifies its results (scenario, parameters, seed, kind)."""

    kind: str  # "run" (one controller, flat summary) or "compare" (summary per controller)
    scenario: str
    controllers: list[str]
    trials: int
    seed: int
    overrides: dict = field(default_factory=dict)
    values: dict = field(default_factory=dict)
    key: str = ""

    def identity(self) -> dict:
        return {"kind": self.kind, "scenario": self.scenario, "seed": self.seed,
                "values": {k: v for k, v in self.values.items() if k not in RESULT_NEUTRAL}}

    def to_json(self) -> dict:
        return {"format": FORMAT, "kind": self.kind, "scenario": self.scenario, "controllers": self.controllers,
                "trials": self.trials, "seed": self.seed, "overrides": self.overrides, "values": self.values,
                "key": self.key}


def make_spec(kind: str, scenario: str, controllers, trials, seed, overrides: dict | None = None) -> CampaignSpec:
    """A validated :class:`CampaignSpec`; every mistake is a :class:`ConfigError` naming it."""
    from . import scenarios

    if kind not in ("run", "compare"):
        raise ConfigError(f"campaign kind {kind!r} must be 'run' or 'compare'")
    controllers = runner.parse_controllers(controllers)
    if kind == "run" and len(controllers) != 1:
        raise ConfigError(f"a run has one controller, got {controllers}; use compare for several")
    trials = runner.check_trials(trials)
    seed = runner.check_seed(seed)
    scen = scenarios.get(scenario)
    overrides = dict(overrides or {})
    values = runner.clean_json(scen.values(overrides))
    spec = CampaignSpec(kind, scenario, controllers, trials, seed, runner.clean_json(overrides), values)
    spec.key = hashlib.sha256(json.dumps(spec.identity(), sort_keys=True).encode()).hexdigest()[:20]
    return spec


def describe_difference(old: dict, spec: CampaignSpec) -> str:
    """What differs between a stored campaign.json and ``spec``, for error messages."""
    diffs = []
    for name in ("kind", "scenario", "seed"):
        if old.get(name) != getattr(spec, name):
            diffs.append(f"{name} {old.get(name)!r} (stored) vs {getattr(spec, name)!r} (asked)")
    old_values = {k: v for k, v in (old.get("values") or {}).items() if k not in RESULT_NEUTRAL}
    new_values = spec.identity()["values"]
    changed = sorted(k for k in set(old_values) | set(new_values) if old_values.get(k) != new_values.get(k))
    if changed:
        shown = ", ".join(f"{k}: {old_values.get(k)!r} vs {new_values.get(k)!r}" for k in changed[:6])
        diffs.append(f"parameters {shown}" + (" ..." if len(changed) > 6 else ""))
    if old.get("controllers") != spec.controllers:
        diffs.append(f"controllers {old.get('controllers')} vs {spec.controllers}")
    if old.get("trials") != spec.trials:
        diffs.append(f"trials {old.get('trials')} vs {spec.trials}")
    return "; ".join(diffs) if diffs else "nothing"


# --------------------------------------------------------------------------- storage
def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


class TrialStore:
    """The trial files of a campaign directory (see the module docstring)."""

    def __init__(self, root):
        self.root = Path(root)

    def trial_dir(self, controller: str) -> Path:
        return self.root / "trials" / controller

    def npz_path(self, controller: str, index: int) -> Path:
        return self.trial_dir(controller) / f"trial-{index:05d}.npz"

    def manifest_path(self, controller: str, index: int) -> Path:
        return self.trial_dir(controller) / f"trial-{index:05d}.json"

    def write(self, spec: CampaignSpec, result: dict) -> None:
        """Store one finished trial: the .npz, then its manifest with the checksum."""
        c, i = result["controller"], result["index"]
        directory = self.trial_dir(c)
        directory.mkdir(parents=True, exist_ok=True)
        meta = {"key": spec.key, "scenario": spec.scenario, "controller": c, "index": i,
                "trial_seed": result["trial_seed"]}
        buf = io.BytesIO()
        np.savez_compressed(buf, meta=np.asarray(json.dumps(meta)), **result["arrays"])
        data = buf.getvalue()
        _atomic_write(self.npz_path(c, i), data)
        manifest = dict(meta, file=self.npz_path(c, i).name, bytes=len(data), sha256=hashlib.sha256(data).hexdigest(),
                        worker=result.get("worker", {}))
        _atomic_write(self.manifest_path(c, i), (json.dumps(manifest, indent=1) + "\n").encode())

    def check(self, spec: CampaignSpec, controller: str, index: int) -> str | None:
        """``None`` if the trial is stored intact for this campaign, else why it must be computed."""
        npz, man = self.npz_path(controller, index), self.manifest_path(controller, index)
        if not man.exists():
            return "missing" if not npz.exists() else "half-written (data file without manifest)"
        try:
            manifest = json.loads(man.read_text(encoding="utf-8"))
            expected = (spec.key, controller, index, runner.trial_seed(spec.seed, index))
            found = (manifest["key"], manifest["controller"], manifest["index"], manifest["trial_seed"])
            size, digest = int(manifest["bytes"]), str(manifest["sha256"])
        except (OSError, ValueError, KeyError, TypeError):
            return "unreadable manifest"
        if found != expected:
            return "belongs to a different campaign"
        if not npz.exists():
            return "data file missing"
        data = npz.read_bytes()
        if len(data) != size:
            return f"truncated or altered data file ({len(data)} bytes, manifest says {size})"
        if hashlib.sha256(data).hexdigest() != digest:
            return "corrupted data file (SHA-256 mismatch)"
        return None

    def load(self, spec: CampaignSpec, controller: str, index: int) -> dict:
        """The arrays of a stored trial, verified; :class:`CampaignError` if it is not intact."""
        why = self.check(spec, controller, index)
        if why is not None:
            raise CampaignError(f"trial {index} of {controller!r} in {self.root}: {why}; run again with --resume to recompute it")
        with np.load(self.npz_path(controller, index), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files if k != "meta"}
        return arrays

    def clean_temporaries(self) -> int:
        """Delete temporary files left by a killed writer; returns how many."""
        n = 0
        base = self.root / "trials"
        if base.is_dir():
            for path in base.glob("*/.*.tmp-*"):
                with contextlib.suppress(OSError):
                    path.unlink()
                    n += 1
        for path in self.root.glob(".*.tmp-*"):
            with contextlib.suppress(OSError):
                path.unlink()
                n += 1
        return n


@contextlib.contextmanager
def _directory_lock(root: Path):
    """Exclusive lock on a campaign directory, so two processes never write one at once."""
    import fcntl

    root.mkdir(parents=True, exist_ok=True)
    fh = open(root / LOCK_FILE, "a+")
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise ConfigError(f"{root} is in use by another nspi process; wait for it or choose another --out") from None
        yield
    finally:
        fh.close()


def _read_campaign(root: Path) -> dict | None:
    path = root / CAMPAIGN_FILE
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path} is unreadable ({exc}); pass --force to replace the campaign in {root}") from None


def _remove_outputs(root: Path) -> None:
    for name in OUTPUT_NAMES:
        path = root / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()


def prepare_directory(root: Path, spec: CampaignSpec, resume: bool, force: bool) -> str:
    """Check ``root`` against ``spec``; returns "new", "resume" or "force". Raises before touching anything."""
    if resume and force:
        raise ConfigError("--resume and --force exclude each other: resume keeps finished trials, force deletes them")
    if root.exists() and not root.is_dir():
        raise ConfigError(f"--out {root} exists and is not a directory")
    old = _read_campaign(root) if root.exists() else None
    if old is None:
        entries = [p.name for p in root.iterdir() if p.name != LOCK_FILE] if root.exists() else []
        if entries and not force:
            ours = [e for e in entries if e in OUTPUT_NAMES]
            what = f"nspi output files {ours} without a {CAMPAIGN_FILE}" if ours else f"other files ({', '.join(sorted(entries)[:5])})"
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


# --------------------------------------------------------------------------- execution
def _ignore_sigint() -> None:
    # Workers leave Ctrl-C to the coordinating process, which stops them and keeps what is done.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _tasks(spec: CampaignSpec, todo: list[tuple[str, int]], threads: int | None) -> list[dict]:
    tasks = []
    for c, i in todo:
        overrides = dict(spec.overrides)
        if threads is not None and "threads" in spec.values and "threads" not in spec.overrides:
            overrides["threads"] = threads
        tasks.append({"scenario": spec.scenario, "controller": c, "overrides": overrides, "index": i,
                      "trial_seed": runner.trial_seed(spec.seed, i)})
    return tasks


def _trial_failed(task: dict, exc: BaseException) -> CampaignError:
    return CampaignError(
        f"trial {task['index']} of {task['controller']!r} (seed {task['trial_seed']}) failed: "
        f"{type(exc).__name__}: {exc}"
    )


def _execute_inline(tasks, on_result) -> None:
    for task in tasks:
        try:
            result = runner.run_trial(task)
        except (KeyboardInterrupt, NspiError):
            raise
        except Exception as exc:
            raise _trial_failed(task, exc) from exc
        on_result(result)


def _terminate(executor: ProcessPoolExecutor) -> None:
    terminate_workers = getattr(executor, "terminate_workers", None)  # Python ≥ 3.14
    if terminate_workers is not None:
        with contextlib.suppress(Exception):
            terminate_workers()
    else:  # older Pythons have no public way to stop running workers: terminate them directly
        for proc in list((getattr(executor, "_processes", None) or {}).values()):
            with contextlib.suppress(Exception):
                proc.terminate()
    executor.shutdown(wait=False, cancel_futures=True)


def _execute_pool(tasks, workers: int, on_result) -> None:
    ctx = multiprocessing.get_context("spawn")
    executor = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_ignore_sigint)
    pending = {}
    try:
        for task in tasks:
            pending[executor.submit(runner.run_trial, task)] = task
        while pending:
            done, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            for fut in done:
                task = pending.pop(fut)
                try:
                    result = fut.result()
                except BrokenProcessPool:
                    raise CampaignError(
                        f"a worker process died (killed, or out of memory) while trial {task['index']} of "
                        f"{task['controller']!r} was pending or running"
                    ) from None
                except Exception as exc:
                    raise _trial_failed(task, exc) from exc
                on_result(result)
    except BaseException:
        _terminate(executor)
        raise
    executor.shutdown(wait=True)


def _worker_probe() -> dict:
    import nspi_sym

    return {"nspi_sym": nspi_sym.__version__, "pid": os.getpid()}


def connect(address: str, timeout: float = 10.0):
    """A ``distributed.Client`` on the scheduler at ``address``, or a clear :class:`ConfigError`."""
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("--scheduler needs dask.distributed: pip install 'nspi_sym[distributed]'") from None
    try:
        client = Client(address, timeout=f"{timeout}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ConfigError(
            f"cannot reach a Dask scheduler at {address!r} ({type(exc).__name__}: {exc}); start one with "
            f"`dask scheduler` and workers with `dask worker {address}`, or omit --scheduler to use local processes"
        ) from None
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (TimeoutError, OSError) as exc:
        client.close()
        raise ConfigError(f"the Dask scheduler at {address!r} has no workers ({exc}); start some with `dask worker {address}`") from None
    try:
        info = client.run(_worker_probe)
    except Exception as exc:
        client.close()
        raise ConfigError(
            f"Dask workers at {address!r} cannot run nspi_sym ({type(exc).__name__}: {exc}); install nspi_sym on every worker"
        ) from None
    from . import __version__

    other = sorted({v["nspi_sym"] for v in info.values()} - {__version__})
    if other:
        client.close()
        raise ConfigError(f"Dask workers run nspi_sym {other}, this process {__version__}; install the same version everywhere")
    return client


def _execute_dask(tasks, client, on_result) -> dict:
    from distributed import as_completed

    workers = client.scheduler_info().get("workers", {})
    futures = {}
    try:
        for task in tasks:
            key = f"nspi-trial-{task['controller']}-{task['index']}-{uuid.uuid4().hex[:8]}"
            futures[client.submit(runner.run_trial, task, key=key, pure=False)] = task
        for fut in as_completed(list(futures), loop=client.loop):
            task = futures[fut]
            try:
                result = fut.result()
            except Exception as exc:
                raise _trial_failed(task, exc) from exc
            on_result(result)
            fut.release()
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(list(futures))
        raise
    return {"dask_workers": len(workers)}


# --------------------------------------------------------------------------- campaign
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


def run_campaign(spec: CampaignSpec, out, *, workers: int | None = None, scheduler: str | None = None,
                 resume: bool = False, force: bool = False, quiet: bool = False, outputs: bool = True,
                 connect_timeout: float = 10.0, on_trial=None) -> CampaignOutcome:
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
        runner.build_setup(spec.scenario, c, spec.overrides)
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
    with _directory_lock(root):
        if mode == "force":
            _remove_outputs(root)
        store = TrialStore(root)
        store.clean_temporaries()
        started = time.time()
        record = spec.to_json()
        record.update({"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "status": "running"})
        _atomic_write(root / CAMPAIGN_FILE, runner.dumps(record).encode())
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
            log.write(f"{spec.scenario}: computing {len(todo)} trial(s) ({', '.join(f'{c}: {n}' for c, n in per.items())}) "
                      f"in {where}" + (f"; reusing {reused} stored" if reused else ""))
        elif reused:
            log.write(f"{spec.scenario}: all {reused} trial(s) already stored in {root}; summarising")
        executor_info = {"mode": "dask" if scheduler else ("inline" if not todo or n_workers <= 1 else "processes"),
                         "where": where}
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
                    executor_info.update(_execute_dask(tasks, client, on_result))
                elif n_workers <= 1:
                    _execute_inline(_tasks(spec, todo, None), on_result)
                else:
                    _execute_pool(_tasks(spec, todo, max(1, cpus // n_workers)), n_workers, on_result)
        except KeyboardInterrupt:
            progress.close()
            _note_interrupted(root, record, computed + reused, spec)
            print(f"interrupted: {computed + reused} of {spec.trials * len(spec.controllers)} trials are saved in {root}; "
                  f"run the same command with --resume to compute the rest", flush=True)
            raise
        except CampaignError as exc:
            progress.close()
            _note_interrupted(root, record, computed + reused, spec)
            raise CampaignError(f"{exc}. {computed + reused} of {spec.trials * len(spec.controllers)} trials are saved "
                                f"in {root}; run the same command with --resume to compute the rest") from None
        finally:
            progress.close()
        summaries, trials = {}, {}
        info = {"scenario": spec.scenario, "seed": spec.seed, "values": spec.values, "overrides": spec.overrides}
        for c in spec.controllers:
            arrays = [store.load(spec, c, i) for i in range(spec.trials)]
            trials[c] = arrays
            summaries[c] = runner.summarize(info, c, arrays)
        if spec.kind == "run":
            summary = summaries[spec.controllers[0]]
        else:
            summary = runner.clean_json({
                "format": runner.SUMMARY_FORMAT, "scenario": spec.scenario, "trials": spec.trials, "seed": spec.seed,
                "controllers": summaries,
            })
        _atomic_write(root / SUMMARY_FILE, runner.dumps(summary).encode())
        record.update({"status": "complete", "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                       "elapsed_s": round(time.time() - started, 3), "computed": computed, "reused": reused,
                       "executor": executor_info, "versions": runner.versions(), "machine": runner.machine()})
        _atomic_write(root / CAMPAIGN_FILE, runner.dumps(record).encode())
        files = [root / SUMMARY_FILE]
        if outputs:
            from . import report

            files += report.write_report(root, spec, summaries, trials, record)
    return CampaignOutcome(root, spec, summary, summaries, computed, reused, reasons, files)


def _note_interrupted(root: Path, record: dict, saved: int, spec: CampaignSpec) -> None:
    record = dict(record, status="interrupted", saved=saved)
    with contextlib.suppress(OSError):
        _atomic_write(root / CAMPAIGN_FILE, runner.dumps(record).encode())


def load_campaign(root) -> tuple[CampaignSpec, dict]:
    """The spec and the campaign.json record of an existing campaign directory."""
    root = Path(root)
    old = _read_campaign(root) if root.is_dir() else None
    if old is None:
        raise ConfigError(f"{root} holds no campaign ({CAMPAIGN_FILE} is missing); give the --out of an nspi run or compare")
    spec = CampaignSpec(old["kind"], old["scenario"], list(old["controllers"]), int(old["trials"]), int(old["seed"]),
                        dict(old.get("overrides") or {}), dict(old.get("values") or {}), old.get("key", ""))
    return spec, old
