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

import inspect
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .codegen.compile import BufferedCall, compile_function
from .errors import ConfigError
from .hierarchy import Hierarchy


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


def _number(value, what: str) -> float:
    if isinstance(value, bool):
        raise ConfigError(f"{what}={value!r} must be a number (s)")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{what}={value!r} must be a number (s)") from None


def _limit_vector(value, nu: int, what: str, names: list[str]) -> np.ndarray:
    """One side of ``input_limits`` as an n_u vector (a number is broadcast), or a clear error."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"input_limits: {what}={value!r} must be a number or {nu} numbers {names}") from None
    if arr.ndim > 1 or arr.size not in (1, nu):
        raise ConfigError(
            f"input_limits: {what} has shape {arr.shape}; give a number or {nu} numbers, one per input {names}"
        )
    if np.any(np.isnan(arr)):
        raise ConfigError(f"input_limits: {what}={arr.tolist()} contains NaN; use ±inf for an unlimited input")
    return np.broadcast_to(arr.reshape(-1), (nu,)).copy()


def explicit_step(rhs, x, dt, method: str):
    """x⁺ = x + Δt·ẋ (``"euler"``) or the classical RK4 step, for ``rhs(x) -> ẋ`` (SX or MX)."""
    if method == "euler":
        return x + dt * rhs(x)
    if method == "rk4":
        k1 = rhs(x)
        k2 = rhs(x + dt / 2 * k1)
        k3 = rhs(x + dt / 2 * k2)
        k4 = rhs(x + dt * k3)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    raise ConfigError(f"method={method!r} must be 'euler' or 'rk4'")


def _step_function(h: Hierarchy, method: str) -> ca.Function:
    x, mem, v, p = h.inputs
    dt = ca.SX.sym("dt")
    lo = ca.SX.sym("u_min", h.system.nu)
    hi = ca.SX.sym("u_max", h.system.nu)
    clipped = ca.fmin(ca.fmax(h.u, lo), hi)
    rhs = h.system.f + ca.mtimes(h.system.G, clipped)
    F = ca.Function("rhs", [x, mem, v, p, lo, hi], [rhs])
    x_next = explicit_step(lambda xx: F(xx, mem, v, p, lo, hi), x, dt, method)
    u = clipped  # the input applied over the step: the one at its start state
    return ca.Function(
        f"{h.name}_step_{method}",
        [x, mem, v, p, dt, lo, hi],
        [x_next, u, h.mem_next],
        ["x", "mem", "v", "p", "dt", "u_min", "u_max"],
        ["x_next", "u", "mem_next"],
    )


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
) -> SimulationResult:
    """Simulate ``hierarchy`` from ``x0`` for ``T`` seconds with step ``dt`` (s).

    ``params`` overrides parameter values by name (see ``hierarchy.params.names``).
    ``seed`` seeds every stochastic controller (each external level gets its own stream).
    ``input_limits`` is ``(u_min, u_max)`` (each a number or an n_u vector) or None.
    ``progress`` is an optional callable ``progress(step, n_steps)``.
    """
    h = hierarchy
    if not isinstance(h, Hierarchy):
        raise ConfigError(f"simulate() needs a Hierarchy, got {type(h).__name__}")
    T, dt = _number(T, "T"), _number(dt, "dt")
    if not (np.isfinite(T) and T > 0):
        raise ConfigError(f"T={T!r} must be a finite number > 0 (s)")
    if not (np.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt={dt!r} must be a finite number > 0 (s)")
    if dt > T:
        raise ConfigError(f"dt={dt} is larger than T={T}; choose dt <= T")
    x = h.system.check_state(x0, "x0")
    nu = h.system.nu
    if input_limits is None:
        lo, hi = np.full(nu, -np.inf), np.full(nu, np.inf)
    else:
        try:
            lo_, hi_ = input_limits
        except (TypeError, ValueError):
            raise ConfigError("input_limits must be a pair (u_min, u_max)") from None
        lo = _limit_vector(lo_, nu, "u_min", h.system.input_names)
        hi = _limit_vector(hi_, nu, "u_max", h.system.input_names)
        if np.any(lo > hi):
            raise ConfigError(f"input_limits: u_min {lo.tolist()} exceeds u_max {hi.tolist()}")
    values = dict(params or {})
    for e in h.levels:
        name = f"{e.task.name}.fd_dt"
        if name in h.params and name not in values:
            values[name] = dt
    p = h.parameter_vector(values)
    n_steps = int(round(T / dt))
    if abs(n_steps * dt - T) > 1e-9 * T:
        raise ConfigError(f"T={T!r} is not a whole number of steps dt={dt!r} ({T / dt:.4g} steps); choose T = N·dt")
    step = BufferedCall(compile_function(_step_function(h, method)))
    diag = BufferedCall(compile_function(h.diagnostics_function()))
    mem = h.initial_memory(x, p)
    v = np.zeros(h.n_v)
    ss = np.random.SeedSequence(seed)
    streams = ss.spawn(max(1, len(h.external_levels)))
    policies = []
    for e, stream in zip(h.external_levels, streams):
        pol = e.controller.bind(h, e.index)
        pol.reset(
            x0=x,
            mem=mem,
            t0=0.0,
            T=n_steps * dt,
            dt=dt,
            p=p,
            rng=np.random.default_rng(stream),
            method=method,
            input_limits=(lo, hi),
        )
        takes_v = "v" in inspect.signature(pol.command).parameters
        policies.append((e, pol, takes_v))
    K = len(h.levels)
    X = np.empty((n_steps + 1, h.system.nx))
    U = np.empty((n_steps, nu))
    E = np.empty((n_steps + 1, K))
    A = np.empty((n_steps + 1, K))
    n_c = h.diagnostics_function().nnz_out(2)
    C = np.empty((n_steps + 1, n_c))
    ms = np.empty(n_steps)
    X[0] = x
    dt_arr = np.array([dt])
    try:
        for i in range(n_steps + 1):
            err, act, clear = diag(X[i], mem, v, p)
            E[i], A[i], C[i] = err, act, clear
            if i == n_steps:
                break
            t0 = time.perf_counter()
            for e, pol, takes_v in policies:
                if takes_v:
                    v[e.external_slice] = pol.command(i, i * dt, X[i], mem, v=v)
                else:
                    v[e.external_slice] = pol.command(i, i * dt, X[i], mem)
            x_next, u, mem_next = step(X[i], mem, v, p, dt_arr, lo, hi)
            ms[i] = (time.perf_counter() - t0) * 1e3
            U[i] = u
            if not np.all(np.isfinite(x_next)):
                raise FloatingPointError(
                    f"state became non-finite at step {i + 1} (t = {(i + 1) * dt:g} s): {x_next.tolist()}; "
                    f"reduce dt or check the task gains"
                )
            X[i + 1] = x_next
            mem = mem_next.copy()
            if progress is not None:
                progress(i + 1, n_steps)
    finally:
        for _, pol, _ in policies:
            if hasattr(pol, "close"):
                pol.close()
    stats = {}
    for e, pol, _ in policies:
        for key, val in getattr(pol, "stats", {}).items():
            stats[f"{e.task.name}.{key}"] = np.asarray(val)
    return SimulationResult(
        t=np.arange(n_steps + 1) * dt,
        x=X,
        u=U,
        errors=E,
        activation=A,
        clearance=C,
        controller_ms=ms,
        level_names=[e.task.name for e in h.levels],
        params=h.params.unpack(p),
        stats=stats,
    )
