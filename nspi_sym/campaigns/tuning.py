"""Tuning a controller's parameters with Optuna; every point is a seeded campaign on the engine.

A tuning run searches the parameters of one controller on one scenario (:data:`SEARCH_SPACE`,
one table per controller) for the point that succeeds most often and, among those, minimises
a named objective (:data:`OBJECTIVES`, e.g. the median controller wall time per step).

* A point is a campaign of ``trials_per_point`` trials with the tuning seed S
  (:func:`~nspi_sym.campaigns.engine.run_campaign`, local processes or a Dask cluster), stored
  in ``DIR/points/NNNN/``; every point sees the same trial seeds, so points differ only by
  their parameters. Its summary is that of ``nspi run SCENARIO --controller C --trials K
  --seed S --set ...`` with the point's values.
* Ranking is lexicographic: success rate first (higher is better), then the objective (lower is
  better), then the earlier point. Optuna minimises one number that orders the points the same
  way, ``score = failures + x/(1+x)`` with ``failures`` the point's failed trials (an integer)
  and x ≥ 0 the objective: x/(1+x) < 1, so one more success always outweighs any objective.
* Reproducible: point k is asked from ``TPESampler(seed=s_k, n_startup_trials=n0)`` with s_k
  drawn from ``SeedSequence(S, spawn_key=(k,))``, so its values depend only on S, k and the k
  finished points before it. With a deterministic objective (``final_error``,
  ``control_effort``, ``time_to_tolerance``) a run is reproduced exactly; a wall-time objective
  (``ms_per_step``, ...) is a measurement, so later points can differ between runs.
* Resumable: the study is ``DIR/study.sqlite3`` (Optuna's RDB storage); finished points are
  never recomputed. An interrupted point (Ctrl-C) is marked failed in the study and asked again
  on resume, with the same values, and its campaign reuses the trials it had finished.

The best point is written as a preset, ``DIR/best-preset.json``: ``{"scenario", "controller",
"values", "note", "measured"}``, ``values`` being every ``--set`` of its campaign, ``note`` the
command that found it and ``measured`` ``{controller: {"success_rate", <objective name>, "trials",
"seed", "point"}}`` (see :mod:`.presets`); ``nspi run SCENARIO --preset DIR/best-preset.json``
runs that point. Optuna is an optional extra (``pip install
'nspi_sym[tune]'``), imported only when a tuning run starts.
"""

from __future__ import annotations

import json
import math
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import checks
from ..codegen.lanes import PRECISIONS
from ..errors import ConfigError
from .json_output import clean_json, dumps
from .outdir import check_out_directory
from .parameter_names import canonical
from .progress import Progress
from .spec import check_seed, make_spec
from .storage import CAMPAIGN_FILE, LOCK_FILE, SUMMARY_FILE, atomic_write, directory_lock, load_campaign

TUNE_FILE = "tune.json"
STUDY_FILE = "study.sqlite3"
PRESET_FILE = "best-preset.json"
STUDY_NAME = "nspi-tune"
TUNE_FORMAT = 1


@dataclass(frozen=True)
class Dimension:
    """One searched parameter: a scenario parameter's name, its kind and range (or its choices)."""

    name: str
    kind: str  # "int", "float", "bool" or "choice" (one of ``choices``)
    low: float = 0.0
    high: float = 1.0
    log: bool = False
    choices: tuple = ()

    def bounded(self, low, high) -> Dimension:
        """This dimension with the range [low, high] (from ``--range``), checked."""
        if self.kind in ("bool", "choice"):
            what = "a True/False parameter" if self.kind == "bool" else f"a choice among {list(self.choices)}"
            raise ConfigError(f"--range {self.name}: {what} has no range; fix it with --set instead")
        low, high = float(low), float(high)
        if not (np.isfinite(low) and np.isfinite(high) and low < high):
            raise ConfigError(f"--range {self.name}={low:g}:{high:g}: need finite LOW < HIGH")
        if self.log and low <= 0:
            raise ConfigError(f"--range {self.name}: searched on a log scale, so LOW must be > 0, got {low:g}")
        if self.kind == "int" and not (low.is_integer() and high.is_integer()):
            raise ConfigError(f"--range {self.name}: an integer parameter needs integer bounds, got {low:g}:{high:g}")
        return Dimension(self.name, self.kind, low, high, self.log)

    def suggest(self, trial):
        if self.kind == "bool":
            return trial.suggest_categorical(self.name, [False, True])
        if self.kind == "choice":
            return trial.suggest_categorical(self.name, list(self.choices))
        if self.kind == "int":
            return trial.suggest_int(self.name, int(self.low), int(self.high), log=self.log)
        return trial.suggest_float(self.name, self.low, self.high, log=self.log)

    def describe(self) -> str:
        if self.kind == "bool":
            return f"{self.name} ∈ {{False, True}}"
        if self.kind == "choice":
            shown = (format(c, "g") if isinstance(c, (int, float)) else str(c) for c in self.choices)
            return f"{self.name} ∈ {{{', '.join(shown)}}}"
        return f"{self.name} ∈ [{self.low:g}, {self.high:g}]" + (" (log)" if self.log else "")


_COSTS = (
    Dimension("cost.weight", "float", 0.01, 1.0, log=True),
    Dimension("cost.terminal_weight", "float", 0.01, 10.0, log=True),
    Dimension("cost.clearance_weight", "float", 0.0, 200.0),
)
ESS_TARGETS = (0.0, 0.01, 0.03, 0.1, 0.3)
# Per controller, the scenario parameters searched (those a scenario does not have are skipped;
# those fixed with --set are not searched). Damping μ changes the compiled hierarchy, so every
# new value costs a compilation (seconds); fix it with --set damping=0.0 for quick runs.
SEARCH_SPACE: dict[str, tuple[Dimension, ...]] = {
    "pi": (
        Dimension("pi.samples", "int", 32, 4096, log=True),
        Dimension("pi.horizon", "int", 10, 200),
        Dimension("pi.noise_variance", "float", 0.01, 1.0, log=True),
        Dimension("cost.alpha", "float", 0.1, 100.0, log=True),  # λ = α ŝ²
        Dimension("pi.importance_sampling", "bool"),
        # adaptive temperature: ESS held at this fraction of M; 0 = off (λ = α ŝ²)
        Dimension("pi.ess_target", "choice", choices=ESS_TARGETS),
        # float32 rollouts: about half the step time, numbers nearby (not equal) to float64's
        Dimension("sampler.precision", "choice", choices=PRECISIONS),
        *_COSTS,
        Dimension("damping", "float", 0.0, 0.05),
    ),
    "ilqr": (
        Dimension("ilqr.horizon", "int", 10, 200),
        Dimension("ilqr.max_iterations", "int", 1, 30),
        Dimension("ilqr.initial_noise", "float", 0.0, 0.5),
        Dimension("cost.alpha", "float", 0.1, 100.0, log=True),
        *_COSTS,
        Dimension("damping", "float", 0.0, 0.05),
    ),
}


def _time_to_tolerance(s: dict):
    return s["time_to_tolerance"]["median"]


# name -> (value of a point's summary, lower is better; whether it is a wall-time measurement, meaning)
OBJECTIVES = {
    "ms_per_step": (lambda s: s["ms_per_step"]["median"], True, "median controller wall time per step (ms)"),
    "ms_per_step_p95": (lambda s: s["ms_per_step"]["p95"], True, "95th percentile of the step wall time (ms)"),
    "deadline_misses": (lambda s: s["deadline_misses"]["fraction"], True, "fraction of steps slower than Δt"),
    "final_error": (lambda s: s["final_error"]["mean"], False, "mean goal error at T (m)"),
    "control_effort": (lambda s: s["control_effort"]["mean"], False, "mean ∫‖u‖² dt"),
    "time_to_tolerance": (_time_to_tolerance, False, "median first time within the tolerance (s)"),
}


@dataclass
class TuneSpec:
    """What a tuning run searches; everything but ``budget`` must match to resume a study."""

    scenario: str
    controller: str
    budget: int
    trials_per_point: int
    objective: str
    seed: int
    fixed: dict = field(default_factory=dict)  # --set values, the same for every point
    ranges: dict = field(default_factory=dict)  # name -> [low, high] replacing the table's
    startup: int = 10  # points drawn at random before TPE models the results
    space: tuple[Dimension, ...] = ()

    def identity(self) -> dict:
        keep = ("scenario", "controller", "trials_per_point", "objective", "seed", "fixed", "ranges", "startup")
        return {k: getattr(self, k) for k in keep}

    def to_json(self) -> dict:
        return {
            "format": TUNE_FORMAT,
            **self.identity(),
            "budget": self.budget,
            "space": [d.describe() for d in self.space],
        }


def make_tune_spec(
    scenario,
    controller,
    budget,
    trials_per_point=4,
    objective="ms_per_step",
    seed=0,
    fixed=None,
    ranges=None,
    startup=10,
) -> TuneSpec:
    """A validated :class:`TuneSpec`; every mistake is a :class:`ConfigError` naming it."""
    from .. import scenarios

    scen = scenarios.get(scenario)
    if controller not in SEARCH_SPACE:
        raise ConfigError(f"--controller {controller!r} cannot be tuned; choose one of {list(SEARCH_SPACE)}")
    if objective not in OBJECTIVES:
        raise ConfigError(f"--objective {objective!r} is unknown; choose one of {list(OBJECTIVES)}")
    budget = checks.integer(budget, "--budget", 1, hint=" (the number of points to compute)")
    trials_per_point = checks.integer(
        trials_per_point, "--trials-per-point", 1, hint=" (the trials (seeds) of each point)"
    )
    startup = checks.integer(startup, "--startup-points", 0, hint=" (points drawn at random before TPE)")
    seed = check_seed(seed)
    fixed = clean_json(scen.canonical(fixed, what=f"scenario {scenario!r}: --set"))
    scen.values(fixed)  # unknown names and bad values fail here, naming them
    table = {d.name: d for d in SEARCH_SPACE[controller] if d.name in scen.parameters}
    ranges = {k: [float(lo), float(hi)] for k, (lo, hi) in canonical(ranges, what="--range").items()}
    for name in ranges:
        if name not in table:
            raise ConfigError(f"--range {name}: not a searched parameter of {controller!r}; searched: {sorted(table)}")
        if name in fixed:
            raise ConfigError(f"--range {name} and --set {name} exclude each other: --set fixes it for every point")
    space = tuple(
        (d.bounded(*ranges[d.name]) if d.name in ranges else d) for d in table.values() if d.name not in fixed
    )
    for d in space:  # every point's values must be allowed: a range is checked at both ends now, not per point
        if d.kind in ("int", "float"):
            for end in (d.low, d.high):
                try:
                    scen.parameters[d.name].check(d.name, int(end) if d.kind == "int" else float(end))
                except ConfigError as exc:
                    raise ConfigError(
                        f"--range {d.name}={d.low:g}:{d.high:g} leaves the parameter's allowed values: {exc}; "
                        f"choose a range inside them (nspi show {scenario})"
                    ) from None
    if not space:
        raise ConfigError(f"nothing to search: --set fixes every searched parameter of {controller!r}")
    return TuneSpec(scenario, controller, budget, trials_per_point, objective, seed, fixed, ranges, startup, space)


def objective_value(spec: TuneSpec, summary: dict) -> float | None:
    value = OBJECTIVES[spec.objective][0](summary)
    return None if value is None or not math.isfinite(value) else float(value)


def score(spec: TuneSpec, summary: dict) -> float:
    """The number Optuna minimises: failed trials + x/(1+x) (see the module docstring)."""
    failures = spec.trials_per_point - int(summary["successes"])
    x = objective_value(spec, summary)
    return float(failures) + (1.0 - 1e-9 if x is None else max(x, 0.0) / (1.0 + max(x, 0.0)))


def rank_key(point: dict) -> tuple:
    """Lexicographic order of points: success rate (max), objective (min, missing last), index."""
    obj = point["objective"]
    return (-point["success_rate"], math.inf if obj is None else obj, point["point"])


def point_seed(seed: int, index: int) -> int:
    """The sampler seed of point ``index`` (32 bits, as Optuna's samplers take)."""
    return int(np.random.SeedSequence(seed, spawn_key=(int(index),)).generate_state(1, dtype=np.uint32)[0])


def tune_command(spec: TuneSpec, out, workers=None, scheduler=None) -> str:
    """The ``nspi tune`` command that runs ``spec`` into ``out``."""
    parts = ["nspi", "tune", spec.scenario, "--controller", spec.controller, "--budget", str(spec.budget)]
    parts += ["--trials-per-point", str(spec.trials_per_point), "--objective", spec.objective]
    parts += ["--seed", str(spec.seed), "--startup-points", str(spec.startup)]
    for k, v in spec.fixed.items():
        parts += ["--set", f"{k}={v!r}" if isinstance(v, str) else f"{k}={v}"]
    for k, (lo, hi) in spec.ranges.items():
        parts += ["--range", f"{k}={lo:g}:{hi:g}"]
    if workers is not None:
        parts += ["--workers", str(workers)]
    if scheduler:
        parts += ["--scheduler", scheduler]
    parts += ["--out", str(out)]
    return " ".join(shlex.quote(p) for p in parts)


def default_workers(spec: TuneSpec) -> int | None:
    """Workers when none are given: 1 for a wall-time objective (trials sharing the cores would
    time each other's load), else every CPU (None)."""
    return 1 if OBJECTIVES[spec.objective][1] else None


def import_optuna():
    """Optuna, or a :class:`ConfigError` naming the extra that installs it."""
    try:
        import optuna
    except ImportError:
        raise ConfigError(
            "nspi tune needs Optuna, an optional extra: pip install 'nspi_sym[tune]' (or pip install 'optuna>=4')"
        ) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


@dataclass
class TuneOutcome:
    """What :func:`run_tuning` did: every finished point (sorted by index), the best, the preset."""

    out: Path
    spec: TuneSpec
    points: list[dict]
    best: dict
    preset: Path
    computed: int  # points computed by this invocation
    reused: int  # finished points found in the study


def _prepare(root: Path, spec: TuneSpec, resume: bool) -> None:
    check_out_directory(root)  # a file in the way, a read-only or unwritable folder: named, nothing written
    path = root / TUNE_FILE
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{path} is unreadable ({exc}); choose another --out") from None
        stored = {k: old.get(k) for k in spec.identity()}
        if stored != clean_json(spec.identity()):
            diff = [
                f"{k}: {stored[k]!r} (stored) vs {v!r}"
                for k, v in clean_json(spec.identity()).items()
                if stored[k] != v
            ]
            raise ConfigError(f"{root} holds another tuning run ({'; '.join(diff)}); choose another --out")
        if not resume:
            raise ConfigError(
                f"{root} already holds this tuning run; pass --resume to keep its finished points and "
                f"continue to --budget {spec.budget}"
            )
        return
    entries = [p.name for p in root.iterdir() if p.name != LOCK_FILE] if root.exists() else []
    if entries:
        raise ConfigError(f"--out {root} is not empty ({', '.join(sorted(entries)[:5])}); choose a new directory")


def _points(study, optuna) -> list[dict]:
    done = [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]
    points = [dict(t.user_attrs["point_info"], score=t.value) for t in done]
    return sorted(points, key=lambda p: p["point"])


def run_tuning(
    spec: TuneSpec,
    out,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    quiet: bool = False,
    on_point=None,
    on_trial=None,
) -> TuneOutcome:
    """Run ``spec.budget`` points (fewer when resuming), then write the best as a preset.

    ``on_point(point)`` is called after each point is stored, ``on_trial(result)`` after each trial
    of a point (both used by tests to interrupt a run).
    """
    optuna = import_optuna()
    root = Path(out)
    _prepare(root, spec, resume)
    command = tune_command(spec, root, workers, scheduler)
    with directory_lock(root):
        record = spec.to_json()
        record["command"] = command
        atomic_write(root / TUNE_FILE, dumps(record).encode())
        storage = optuna.storages.RDBStorage(f"sqlite:///{(root / STUDY_FILE).resolve()}")
        study = optuna.create_study(study_name=STUDY_NAME, storage=storage, direction="minimize", load_if_exists=True)
        for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
            study.tell(t.number, state=optuna.trial.TrialState.FAIL)  # left by a killed run (DIR is locked)
        points = _points(study, optuna)
        reused = len(points)
        progress = Progress(spec.budget, desc=f"tune {spec.scenario} {spec.controller}", unit="point", initial=reused)
        if not quiet and reused:
            progress.write(f"{root}: {reused} finished point(s) kept; {max(0, spec.budget - reused)} to compute")
        try:
            while len(points) < spec.budget:
                point = _run_point(spec, root, study, optuna, len(points), workers, scheduler, on_trial)
                points.append(point)
                best = min(points, key=rank_key)
                progress.update(1, best=f"{best['success_rate']:.0%} {_fmt(best['objective'])}")
                if on_point is not None:
                    on_point(point)
        except KeyboardInterrupt:
            progress.close()
            print(
                f"interrupted: {len(points)} finished point(s) are kept in {root / STUDY_FILE}; run the same "
                f"command with --resume to continue",
                flush=True,
            )
            raise
        finally:
            progress.close()
        best = min(points, key=rank_key)
        preset = write_preset(root, spec, best, command)
    return TuneOutcome(root, spec, points, best, preset, len(points) - reused, reused)


def _run_point(spec, root, study, optuna, index, workers, scheduler, on_trial) -> dict:
    from .engine import run_campaign

    study.sampler = optuna.samplers.TPESampler(seed=point_seed(spec.seed, index), n_startup_trials=spec.startup)
    trial = study.ask()
    try:
        values = {d.name: d.suggest(trial) for d in spec.space}
        campaign = make_spec(
            "run", spec.scenario, [spec.controller], spec.trials_per_point, spec.seed, {**spec.fixed, **values}
        )
        point_dir = root / "points" / f"{index:04d}"
        mode = {}
        if (point_dir / CAMPAIGN_FILE).exists():  # an interrupted attempt at this point
            old, _ = load_campaign(point_dir)
            mode = {"resume": True} if old.key == campaign.key else {"force": True}
        outcome = run_campaign(
            campaign,
            point_dir,
            workers=workers,
            scheduler=scheduler,
            quiet=True,
            outputs=False,
            on_trial=on_trial,
            **mode,
        )
    except BaseException:
        study.tell(trial, state=optuna.trial.TrialState.FAIL)
        raise
    summary = outcome.summary
    info = clean_json(
        {
            "point": index,
            "values": values,
            "success_rate": summary["success_rate"],
            "objective": objective_value(spec, summary),
            "summary": str((point_dir / SUMMARY_FILE).relative_to(root)),
            "trials_computed": outcome.computed,
            "trials_reused": outcome.reused,
        }
    )
    trial.set_user_attr("point_info", info)
    value = score(spec, summary)
    study.tell(trial, value)
    return dict(info, score=value)


def _fmt(v) -> str:
    if v is None:
        return "–"
    return format(v, ".4g") if isinstance(v, (int, float)) else str(v)


def write_preset(root: Path, spec: TuneSpec, best: dict, command: str) -> Path:
    """``DIR/best-preset.json`` for the best point (format in the module docstring)."""
    obj = OBJECTIVES[spec.objective][2]
    preset = {
        "scenario": spec.scenario,
        "controller": spec.controller,
        "values": clean_json({**spec.fixed, **best["values"]}),
        "note": (
            f"found by: {command}; point {best['point']}, success {best['success_rate']:.0%} over "
            f"{spec.trials_per_point} trials with seed {spec.seed}, {spec.objective} = {_fmt(best['objective'])} ({obj})"
        ),
        "measured": {
            spec.controller: {
                "success_rate": best["success_rate"],
                spec.objective: best["objective"],
                "trials": spec.trials_per_point,
                "seed": spec.seed,
                "point": best["point"],
            }
        },
    }
    path = root / PRESET_FILE
    atomic_write(path, dumps(preset).encode())
    return path


def load_preset(path) -> tuple[str, str, dict]:
    """(scenario, controller, values) of a preset file, checked; ``values`` are ``--set`` overrides."""
    from .. import scenarios
    from .presets import load_preset_file, read_preset_json

    path = Path(path)
    data = read_preset_json(path)
    missing = [k for k in ("scenario", "controller", "values") if k not in data]
    if missing or not isinstance(data["values"], dict) or not isinstance(data["scenario"], str):
        raise ConfigError(f"--preset {path}: needs 'scenario', 'controller' and a 'values' object; missing {missing}")
    preset = load_preset_file(path, data["scenario"])  # keys and controller checked
    scenarios.get(data["scenario"]).values(preset.values)  # names and types checked, naming the bad one
    return data["scenario"], preset.controller, dict(preset.values)


def best_table(spec: TuneSpec, points: list[dict], top: int = 5) -> str:
    """Plain-text table of the ``top`` best points (lexicographic order), one column per parameter."""
    ranked = sorted(points, key=rank_key)[:top]
    names = [d.name for d in spec.space]
    header = ["rank", "point", "success", spec.objective, *names]
    rows = []
    for r, p in enumerate(ranked, 1):
        cells = [str(r), str(p["point"]), f"{p['success_rate']:.0%}", _fmt(p["objective"])]
        cells += [_fmt(p["values"][n]) if not isinstance(p["values"][n], bool) else str(p["values"][n]) for n in names]
        rows.append(cells)
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    line = lambda row: "  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip()  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths]), *(line(r) for r in rows)])
