"""Closed-loop simulation of a hierarchy: explicit Euler (the paper's) or RK4.

At every step t_i = i·Δt each external controller (path integral, iLQR) is asked for its
level's input v_k from the current state, the hierarchy computes u = Σ N_k u_k, and the state
advances one step. With RK4 the external inputs are held over the step while the PD levels
are re-evaluated at every stage. PD finite-difference memory advances once per step.

Input limits: u is clipped elementwise to [u_min, u_max] *after* the projection, and the
clipped u is what drives the state and what ``SimulationResult.u`` records. Clipping is not a
projection onto the lower levels' null spaces: it can change the component of u that level 1
uses (Λ_1 clip(u) ≠ Λ_1 u), so with an active limit even level 1's acceleration deviates from
its PD law and strict priority no longer holds; leave the limits off (the default) for the exact
hierarchy. See docs/hierarchy.md.

T must be a whole number of steps Δt (T = N·Δt); the result has N + 1 states.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass, field, fields

import numpy as np

from . import checks
from .codegen.background import compile_later
from .codegen.compile import BufferedCall, cache_dir
from .controller import Controller, check_input_limits, check_seed, number, parameter_values
from .derive import SingularTermsWarning
from .errors import ConfigError
from .hierarchy import Hierarchy
from .plant import Plant

# A state entry beyond this magnitude counts as diverged, like a non-finite one: products in
# the task terms overflow there, the terms become undefined and their levels inactive, so the
# state would otherwise stay finite while it grows without bound.
DIVERGED_STATE = 1e100


@dataclass
class SimulationResult:
    """One closed-loop run. Arrays are indexed by step; ``x`` and diagnostics have N+1 rows."""

    t: np.ndarray  # (N+1,) s
    x: np.ndarray  # (N+1, n_x)
    u: np.ndarray  # (N, n_u)
    errors: np.ndarray  # (N+1, K): ‖σ_d − σ‖ per level
    activation: np.ndarray  # (N+1, K): activation per level (max over rows)
    clearance: np.ndarray  # (N+1, n_c): distance to obstacle surfaces (m), negative inside
    controller_ms: np.ndarray  # (N,): wall time of computing u at each step
    level_names: list[str]
    params: dict
    stats: dict = field(default_factory=dict)  # per-step controller statistics (e.g. PI ESS)

    @property
    def final_errors(self) -> np.ndarray:
        return self.errors[-1]

    @property
    def min_clearance(self) -> float:
        return float(np.min(self.clearance)) if self.clearance.size else float("inf")

    def to_npz_dict(self) -> dict:
        out = {k: getattr(self, k) for k in ("t", "x", "u", "errors", "activation", "clearance", "controller_ms")}
        for key, val in self.stats.items():
            out[f"stats_{key}"] = np.asarray(val)
        return out


@dataclass
class RunPlan:
    """A simulation's arguments, checked: what :func:`simulate` runs (see :func:`check_run`)."""

    hierarchy: Hierarchy
    x0: np.ndarray
    dt: float
    n_steps: int
    p: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    seed: int | None
    memory_bytes: float  # estimate: trajectory arrays and every sampler's buffers
    seconds: float  # rough estimate of the run's wall time on this machine


def check_steps(T, dt, method: str = "euler") -> tuple[float, float, int]:
    """``(T, dt, N)`` of a run of N steps of ``dt`` over ``T`` (s) by ``method``, checked: T and dt
    finite numbers > 0, dt <= T, T a whole number N of steps (to 1e-9 relative), N <= ``MAX_STEPS``;
    else a :class:`ConfigError` naming the value and the fix."""
    if method not in ("euler", "rk4"):
        raise ConfigError(f"method={method!r} must be 'euler' or 'rk4'")
    T = checks.positive(number(T, "T"), "T", hint=" (s)")
    dt = checks.positive(number(dt, "dt"), "dt", hint=" (s)")
    if dt > T:
        raise ConfigError(f"dt={dt} is larger than T={T}; choose dt <= T")
    steps = T / dt
    if steps > MAX_STEPS:
        raise ConfigError(
            f"T={T:g} s with dt={dt:g} s is {steps:.3g} steps, more than {MAX_STEPS:.0e}; shorten T or enlarge dt"
        )
    n_steps = int(round(steps))
    if abs(n_steps * dt - T) > 1e-9 * T:
        raise ConfigError(f"T={T!r} is not a whole number of steps dt={dt!r} ({steps:.4g} steps); choose T = N·dt")
    return T, dt, n_steps


def check_run(
    hierarchy: Hierarchy,
    x0,
    T: float,
    dt: float,
    method: str = "euler",
    params: dict | None = None,
    seed: int | None = 0,
    input_limits=None,
) -> RunPlan:
    """Check every argument of :func:`simulate` without running it; raise a :class:`ConfigError`
    (or :class:`ModelError` for the state) naming the offending one.

    Also estimates the memory and time of the run (:func:`resource_estimate`): a run that
    cannot fit in this machine's memory is refused, one that needs more than half of it or
    more than ``WARN_SECONDS`` draws a :class:`ResourceUsageWarning` with the estimate.
    """
    h = hierarchy
    if not isinstance(h, Hierarchy):
        raise ConfigError(f"simulate() needs a Hierarchy, got {type(h).__name__}")
    T, dt, n_steps = check_steps(T, dt, method)
    seed = check_seed(seed)
    x = h.system.check_state(x0, "x0")
    lo, hi = check_input_limits(input_limits, h.system)
    p = parameter_values(h, params, dt)
    _check_cache()
    memory, seconds = resource_estimate(h, n_steps)
    _check_resources(memory, seconds, f"simulating {h.name!r} for {n_steps} steps")
    return RunPlan(h, x, dt, n_steps, p, lo, hi, seed, memory, seconds)


class ResourceUsageWarning(UserWarning):
    """A run will need a large share of this machine's memory, or a long time (the message estimates both)."""


MAX_STEPS = 1e8  # longer trajectories (0.8 GB per recorded state variable) are typos, not experiments
WARN_SECONDS = 3600.0
SECONDS_PER_INSTRUCTION = 1e-9  # order of magnitude of one compiled SX instruction per sample on one core


def resource_estimate(h: Hierarchy, n_steps: int) -> tuple[float, float]:
    """(bytes, seconds): a rough estimate of what simulating ``h`` for ``n_steps`` steps needs.

    Memory: the recorded arrays, (N + 1)(n_x + 2K + n_c + n_u + 1) float64, plus, for each
    sampling controller (one with ``samples`` M), its per-sample buffers: costs and first-step
    noise, M (8 + 4 n_u) bytes, and the whole noise sequence M·H·n_u·4 bytes when it keeps it
    (importance sampling, ``keep_noise``). Time: every rollout step costs about one evaluation
    of the hierarchy's input, n_instr · ``SECONDS_PER_INSTRUCTION``, shared by the cores; a
    controller runs M rollouts of H̄ steps at each of the N steps (H̄ = N/2 for the shrinking
    horizon). Deliberately coarse: it exists to catch orders of magnitude, not to schedule.
    Checked on this 2-core machine: the paper's single-agent PI (M = 10⁴, shrinking horizon,
    1000 steps) is estimated at 375 s and takes 72 s (README, lane kernels); with M = 100 and
    H = 100 over 500 steps, 0.38 s estimated, 1.2–2.3 s measured (fixed costs per step dominate).
    """
    system = h.system
    K, nx, nu = len(h.levels), system.nx, system.nu
    n_c = sum(int(e.task.clearance.numel()) for e in h.levels if e.task.clearance is not None)
    memory = (n_steps + 1.0) * (nx + 2 * K + n_c + nu + 1) * 8
    n_instr = float(h.control_function().n_instructions())
    seconds = n_steps * n_instr * SECONDS_PER_INSTRUCTION
    cores = _cores()
    for e in h.external_levels:
        M = getattr(e.controller, "samples", None)
        if not isinstance(M, (int, np.integer)):
            continue
        horizon = getattr(e.controller, "horizon", None)
        H_max = float(n_steps if horizon is None else horizon)
        H_mean = n_steps / 2.0 if horizon is None else float(horizon)
        memory += float(M) * (8 + 4 * nu)
        if getattr(e.controller, "importance_sampling", False) or getattr(e.controller, "keep_noise", False):
            memory += float(M) * H_max * nu * 4
        threads = min(getattr(e.controller, "threads", None) or cores, cores)
        seconds += n_steps * float(M) * H_mean * n_instr * SECONDS_PER_INSTRUCTION / threads
    return memory, seconds


def _check_cache() -> None:
    """The compile cache must be a directory this process can create (``$NSPI_SYM_CACHE``)."""
    if os.environ.get("NSPI_SYM_NO_COMPILE") == "1":
        return
    try:
        cache_dir()
    except OSError as exc:
        where = os.environ.get("NSPI_SYM_CACHE") or "~/.cache/nspi_sym"
        raise ConfigError(
            f"the compile cache {where} is not a usable directory ({exc.strerror or exc}); point NSPI_SYM_CACHE "
            f"at a writable directory (or unset it for ~/.cache/nspi_sym)"
        ) from None


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def physical_memory() -> float:
    """Bytes of physical memory of this machine (inf if unknown)."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return float("inf")


def _check_resources(memory: float, seconds: float, what: str) -> None:
    ram = physical_memory()
    estimate = f"about {memory / 2**30:.3g} GiB of memory and {_duration(seconds)} on {_cores()} core(s)"
    if memory > ram:
        raise ConfigError(
            f"{what} needs {estimate}; this machine has {ram / 2**30:.3g} GiB. Reduce the samples, the horizon "
            f"or the number of steps (T/dt)"
        )
    if memory > 0.5 * ram or seconds > WARN_SECONDS:
        warnings.warn(
            f"{what} needs {estimate} (machine: {ram / 2**30:.3g} GiB); reduce the samples, the horizon or T/dt "
            f"if that is not intended",
            ResourceUsageWarning,
            stacklevel=3,
        )


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.2g} s"
    if seconds < 3 * 3600:
        return f"{seconds / 60:.3g} min"
    if seconds < 3 * 86400:
        return f"{seconds / 3600:.3g} h"
    return f"{seconds / 86400:.3g} days"


def _warn_singular(h: Hierarchy, defined: np.ndarray, warned: set[int], t: float, x: np.ndarray) -> None:
    """One :class:`SingularTermsWarning` per level and simulation where its terms are undefined."""
    for k in np.flatnonzero(defined == 0):
        if k in warned:
            continue
        warned.add(int(k))
        names = h.system.state_names
        state = ", ".join(f"{n}={v:.6g}" for n, v in zip(names, x))
        warnings.warn(
            f"level {k + 1} (task {h.levels[k].task.name!r}) is undefined at t = {t:g} s, state [{state}]: its Λ or "
            f"δ is not finite there (a singular point of its task map, e.g. a distance at its centre, or overflow); "
            f"with damping=0 the level drops out at such states, with damping its NaN reaches the input. Warned "
            f"once per simulation",
            SingularTermsWarning,
            stacklevel=3,
        )


class ModelPlant:
    """The design model as the controller itself predicts it: the default plant of :func:`simulate`.

    ``step(u, dt)`` returns ``controller.predicted``, the state its last step's compiled
    closed-loop function computed (explicit Euler, or RK4 with the external inputs held and the
    PD levels re-evaluated at every stage, so the loop converges at fourth order as Δt → 0). It
    is the closed loop of earlier releases to the last digit; for a plant that knows nothing of
    the controller use :class:`~nspi_sym.plant.DesignPlant`.
    """

    def __init__(self, controller: Controller):
        self.controller = controller
        self.system = controller.system
        self.info: dict = {}
        self.state = np.zeros(self.system.nx)

    def reset(self, x0) -> np.ndarray:
        self.state = self.system.check_state(x0, "x0").copy()
        return self.state.copy()

    def step(self, u, dt: float) -> np.ndarray:
        if dt != self.controller.dt:
            raise ConfigError(f"ModelPlant steps with its controller's dt={self.controller.dt}, not {dt}")
        self.state = self.controller.predicted.copy()
        return self.state.copy()

    def close(self) -> None:
        pass

    def identity(self) -> dict:
        return {"kind": "design", "method": self.controller.method}


def simulate(
    hierarchy: Hierarchy,
    x0,
    T: float,
    dt: float,
    method: str = "euler",
    params: dict | None = None,
    seed: int | None = 0,
    input_limits=None,
    progress=None,
    plant: Plant | None = None,
    input_filter=None,
) -> SimulationResult:
    """Simulate ``hierarchy`` from ``x0`` for ``T`` seconds with step ``dt`` (s).

    A loop of :meth:`Controller.step <nspi_sym.controller.Controller.step>` and the plant's
    step: ``plant`` is the design model by default (:class:`ModelPlant`: ``method``, explicit
    Euler or RK4; with RK4 the PD levels are re-evaluated at every stage), or any
    :class:`~nspi_sym.plant.Plant` (:class:`~nspi_sym.plant.DesignPlant`, MuJoCo, a disturbed plant).
    The recorded ``x`` is the plant's true state (``plant.state``); the controller sees what
    the plant measures.
    ``params`` overrides parameter values by name (see ``hierarchy.params.names``).
    ``seed`` seeds every stochastic controller (each external level gets its own stream).
    ``input_limits`` is ``(u_min, u_max)`` (each a number or an n_u vector) or None.
    ``progress`` is an optional callable ``progress(step, n_steps)``.
    ``input_filter`` changes each step's u last (:class:`~nspi_sym.controller.Controller`), e.g. a
    :class:`~nspi_sym.controllers.contact_forces.ContactForceFilter`; its statistics are ``input_filter.*``.
    Every argument is checked first (:func:`check_run`), before anything is compiled or
    allocated; a level whose terms are undefined at a visited state (a singular point of its
    task map) draws one :class:`~nspi_sym.derive.SingularTermsWarning` per simulation.
    """
    plan = check_run(hierarchy, x0, T, dt, method, params, seed, input_limits)
    h, p = plan.hierarchy, plan.p
    n_steps, dt = plan.n_steps, plan.dt
    ctrl = Controller(
        h, dt, params=params, seed=plan.seed, input_limits=input_limits, method=method, input_filter=input_filter
    )
    if plant is None:
        plant = ModelPlant(ctrl)
    elif plant.system.nx != h.system.nx or plant.system.nu != h.system.nu:
        raise ConfigError(
            f"plant of system {plant.system.name!r} ({plant.system.nx} states, {plant.system.nu} inputs) does not "
            f"match the hierarchy's system {h.system.name!r} ({h.system.nx} states, {h.system.nu} inputs)"
        )
    diag = BufferedCall(compile_later(h.diagnostics_function()))  # builds beside the controller's code
    try:
        loop = closed_loop(
            ctrl,
            plant,
            plan.x0,
            n_steps,
            dt,
            lambda x: diag(x, ctrl.memory, ctrl.v, p),
            h,
            progress,
            reset=lambda x: ctrl.reset(x, 0.0, n_steps * dt),
        )
    finally:
        ctrl.close()
    stats = ctrl.level_stats()
    for key, values in loop.info.items():
        stats[f"plant.{key}"] = np.asarray(values)
    return loop.result(h, h.params.unpack(p), stats)


@dataclass
class Loop:
    """The arrays of one closed loop (see :func:`closed_loop`)."""

    dt: float
    x: np.ndarray
    u: np.ndarray
    errors: np.ndarray
    activation: np.ndarray
    clearance: np.ndarray
    controller_ms: np.ndarray
    info: dict

    def result(self, h: Hierarchy, params: dict, stats: dict) -> SimulationResult:
        """The :class:`SimulationResult` of these arrays (each under its name) on a time grid of ``dt``."""
        arrays = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("dt", "info")}
        level_names = [e.task.name for e in h.levels]
        t = np.arange(len(self.x)) * self.dt
        return SimulationResult(t=t, level_names=level_names, params=params, stats=stats, **arrays)


def closed_loop(ctrl, plant, x0, n_steps: int, dt: float, diagnose, h: Hierarchy, progress=None, reset=None) -> Loop:
    """``n_steps`` steps of ``u = ctrl.step(t, x)`` and ``x = plant.step(u, dt)`` from ``x0``.

    ``diagnose(x)`` gives (errors, activation, clearance) of a true state; ``h`` names the
    levels (and, with ``ctrl.defined``, which were undefined on the way); ``reset(x)`` starts the
    controller from the first measurement (default ``ctrl.reset(x)``). A state that becomes
    non-finite or larger than ``DIVERGED_STATE`` raises ``FloatingPointError`` naming the step.
    """
    nx, K = h.system.nx, len(h.levels)
    n_c = h.diagnostics_function().nnz_out(2)
    X = np.empty((n_steps + 1, nx))
    U = np.empty((n_steps, h.system.nu))
    E, A, C = np.empty((n_steps + 1, K)), np.empty((n_steps + 1, K)), np.empty((n_steps + 1, n_c))
    ms = np.empty(n_steps)
    info: dict[str, list] = {}
    warned: set[int] = set()
    measured = plant.reset(x0)
    X[0] = getattr(plant, "state", measured)
    (reset or ctrl.reset)(measured)
    for i in range(n_steps + 1):
        E[i], A[i], C[i] = diagnose(X[i])
        if i == n_steps:
            break
        t0 = time.perf_counter()
        u = ctrl.step(i * dt, measured)
        ms[i] = (time.perf_counter() - t0) * 1e3
        defined = getattr(ctrl, "defined", None)
        if defined is not None and not defined.all():
            _warn_singular(h, defined, warned, i * dt, X[i])
        U[i] = u
        measured = plant.step(u, dt)
        x_next = getattr(plant, "state", measured)
        for key, val in plant.info.items():
            info.setdefault(key, []).append(val)
        if not np.all(np.abs(x_next) <= DIVERGED_STATE):
            what = "non-finite" if not np.all(np.isfinite(x_next)) else f"larger than {DIVERGED_STATE:g}"
            singular = [f"level {k + 1} ({h.levels[k].task.name!r})" for k in sorted(warned)]
            cause = (
                f"; {', '.join(singular)} had undefined terms on the way (see the SingularTermsWarning: a "
                f"singular point of its task map, which the damped pseudo-inverse cannot skip)"
                if singular
                else ""
            )
            raise FloatingPointError(
                f"state became {what} at step {i + 1} (t = {(i + 1) * dt:g} s): {np.asarray(x_next).tolist()}; "
                f"reduce dt or check the task gains{cause}"
            )
        X[i + 1] = x_next
        if progress is not None:
            progress(i + 1, n_steps)
    return Loop(dt, X, U, E, A, C, ms, info)
