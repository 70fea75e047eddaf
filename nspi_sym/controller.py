"""A hierarchy as a controller you step: state in, input out, from any loop.

::

    with ns.Controller(hierarchy, dt=0.02, seed=0) as ctrl:
        x = plant.reset(x0)
        ctrl.reset(x, t0=0.0, T=4.0)
        for i in range(200):
            u = ctrl.step(i * 0.02, x)     # the input to apply over [t, t + Δt)
            x = plant.step(u, 0.02)        # measured, not predicted

At every step the external levels (path integral, iLQR) choose their free inputs v_k from the
measured state x, the hierarchy composes u = Σ N_k u_k (PD levels inline), u is clipped to the
input limits, and the PD memory (finite-difference rates) advances once. The controller carries
the PD memory and every external level's warm start between steps. It predicts the next state
with its design model (``predicted``) but acts only on what it is given: the measured state.

Step index: the i of ``step(t, x)`` is round((t − t₀)/Δt), which the shrinking-horizon levels
need (H = N − i with N = (T − t₀)/Δt). Give ``T`` to :meth:`Controller.reset` when a level has
a shrinking horizon (``horizon=None``); receding-horizon levels need no T.

Input limits are applied after the projection, as in :func:`nspi_sym.simulate`: an active limit
breaks strict priority (see docs/hierarchy.md).

``input_filter`` (e.g. :class:`~nspi_sym.controllers.contact_forces.ContactForceFilter`) changes
the clipped u last, from the measured state: ``u = input_filter.filter(x, u)`` (it is reset with
the parameters and the input limits). Where it returns u itself the step is unchanged; where it
changes u, the predicted state is the design model's step with that u held over Δt.
"""

from __future__ import annotations

import inspect
import time
from typing import Any

import casadi as ca
import numpy as np

from . import checks
from .codegen.background import compile_later
from .codegen.compile import BufferedCall
from .codegen.derived import attach_recipe
from .errors import ConfigError
from .hierarchy import Hierarchy
from .plant import check_vector, explicit_step


def number(value, what: str, unit: str = "s") -> float:
    """``value`` as a float, or a :class:`ConfigError` naming ``what``."""
    if isinstance(value, bool):
        raise ConfigError(f"{what}={value!r} must be a number ({unit})")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{what}={value!r} must be a number ({unit})") from None


def check_seed(value) -> int | None:
    """``seed`` as the controllers accept it: None (fresh entropy) or an integer >= 0."""
    return checks.optional_integer(value, "seed", minimum=0, hint=" (it seeds every stochastic controller)")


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


def check_input_limits(input_limits, system) -> tuple[np.ndarray, np.ndarray]:
    """``(u_min, u_max)`` as two n_u vectors (None: unlimited), or a clear :class:`ConfigError`."""
    nu = system.nu
    if input_limits is None:
        return np.full(nu, -np.inf), np.full(nu, np.inf)
    try:
        lo_, hi_ = input_limits
    except (TypeError, ValueError):
        raise ConfigError("input_limits must be a pair (u_min, u_max)") from None
    lo = _limit_vector(lo_, nu, "u_min", system.input_names)
    hi = _limit_vector(hi_, nu, "u_max", system.input_names)
    if np.any(lo > hi):
        raise ConfigError(f"input_limits: u_min {lo.tolist()} exceeds u_max {hi.tolist()}")
    return lo, hi


def parameter_values(h: Hierarchy, params: dict | None, dt: float) -> np.ndarray:
    """The hierarchy's parameter vector with ``params`` overriding by name; ``<task>.fd_dt`` = Δt."""
    values = dict(params or {})
    for e in h.levels:
        name = f"{e.task.name}.fd_dt"
        if name in h.params and name not in values:
            values[name] = dt
    return h.parameter_vector(values)


def closed_loop_step_function(h: Hierarchy, method: str = "euler", with_defined: bool = True) -> ca.Function:
    """(x, mem, v, p, dt, u_min, u_max) -> (x_next, u, mem_next[, defined]): one control step.

    ``u`` is the clipped input at x; ``mem_next`` the PD memory update; ``x_next`` the design
    model's prediction of the state after Δt: explicit Euler, or RK4 with the external inputs v
    held and the PD levels re-evaluated at every stage; ``defined`` (K numbers, see
    ``Hierarchy.defined``) flags the levels whose terms are finite at x.
    """
    x, mem, v, p = h.inputs
    dt = ca.SX.sym("dt")
    lo = ca.SX.sym("u_min", h.system.nu)
    hi = ca.SX.sym("u_max", h.system.nu)
    clipped = ca.fmin(ca.fmax(h.u, lo), hi)
    rhs = h.system.f + ca.mtimes(h.system.G, clipped)
    F = ca.Function("rhs", [x, mem, v, p, lo, hi], [rhs])
    x_next = explicit_step(lambda xx: F(xx, mem, v, p, lo, hi), x, dt, method, h.system)
    fn = ca.Function(
        f"{h.name}_step_{method}" + ("_checked" if with_defined else ""),
        [x, mem, v, p, dt, lo, hi],
        [x_next, clipped, h.mem_next] + ([h.defined] if with_defined else []),
        ["x", "mem", "v", "p", "dt", "u_min", "u_max"],
        ["x_next", "u", "mem_next"] + (["defined"] if with_defined else []),
    )
    # found in the cache by the hierarchy's recipe, when it has one (Hierarchy.recipe), unserialised
    recipe = getattr(h, "recipe", None)
    return fn if recipe is None else attach_recipe(fn, recipe + f"|step {method} {with_defined}".encode())


def held_step_function(h: Hierarchy, method: str = "euler") -> ca.Function:
    """(x, u, p, dt) -> x_next: the design model's step with the input u held over Δt."""
    x, _, _, p = h.inputs
    u, dt = ca.SX.sym("u", h.system.nu), ca.SX.sym("dt")
    F = ca.Function("rhs", [x, u, p], [h.system.f + ca.mtimes(h.system.G, u)])
    x_next = explicit_step(lambda xx: F(xx, u, p), x, dt, method, h.system)
    return ca.Function(f"{h.name}_held_{method}", [x, u, p, dt], [x_next], ["x", "u", "p", "dt"], ["x_next"])


class Controller:
    """A hierarchy's control law, stepped from outside: ``u = step(t, x)`` every Δt seconds.

    ``dt`` (s) is the control period (the rollouts' and iLQR's step); ``params`` overrides the
    hierarchy's parameters by name; ``seed`` seeds every stochastic level (each external level
    gets its own stream, as :func:`nspi_sym.simulate` does); ``input_limits`` is
    ``(u_min, u_max)`` (numbers or n_u vectors) or None; ``method`` is the integrator of the
    controllers' internal models (``"euler"``: the paper's; iLQR also takes ``"rk4"``);
    ``input_filter`` changes u last (module docstring), e.g. a ContactForceFilter.
    """

    def __init__(
        self,
        hierarchy: Hierarchy,
        dt: float,
        *,
        params: dict | None = None,
        seed: int | None = 0,
        input_limits=None,
        method: str = "euler",
        input_filter=None,
    ):
        if not isinstance(hierarchy, Hierarchy):
            raise ConfigError(f"Controller needs a Hierarchy, got {type(hierarchy).__name__}")
        if method not in ("euler", "rk4"):
            raise ConfigError(f"method={method!r} must be 'euler' or 'rk4'")
        dt = number(dt, "dt")
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt={dt!r} must be a finite number > 0 (s)")
        self.hierarchy, self.dt, self.method = hierarchy, dt, method
        self.seed = check_seed(seed)
        self.system = hierarchy.system
        self._nx, self._owner = self.system.nx, f"system {self.system.name!r} has {self.system.nx} states"
        self.u_min, self.u_max = check_input_limits(input_limits, self.system)
        self.p = parameter_values(hierarchy, params, dt)
        # built in the background: the levels' own code (bound at reset) compiles beside it
        self._step = BufferedCall(compile_later(closed_loop_step_function(hierarchy, method)))
        if input_filter is not None and not callable(getattr(input_filter, "filter", None)):
            raise ConfigError(f"input_filter={input_filter!r} needs filter(x, u) and reset(params, input_limits)")
        self.input_filter = input_filter
        self._held = (
            None if input_filter is None else BufferedCall(compile_later(held_step_function(hierarchy, method)))
        )
        self._dt = np.array([dt])
        self._policies: list[tuple[Any, Any, bool]] = []
        self.memory = np.zeros(hierarchy.n_mem)  # PD memory for the next step
        self.v = np.zeros(hierarchy.n_v)  # the external levels' inputs of the last step
        self.defined = np.ones(len(hierarchy.levels))  # per level: terms finite at the last step
        self.predicted = np.zeros(self.system.nx)  # the design model's state after the last step
        self.t0: float = 0.0
        self.T: float | None = None
        self._started = False
        self.stats: dict[str, list] = {}

    # ------------------------------------------------------------------ life cycle
    def reset(self, x0, t0: float = 0.0, T: float | None = None) -> None:
        """Start from the measured state ``x0`` at time ``t0`` (s); ``T`` (s) is the final time of
        shrinking-horizon levels (None: every external level must have a fixed horizon)."""
        h = self.hierarchy
        x = self.system.check_state(x0, "x0")
        t0 = number(t0, "t0")
        if T is not None:
            T = number(T, "T")
            if not (np.isfinite(T) and T > t0):
                raise ConfigError(f"T={T!r} must be a finite time after t0={t0!r} (s)")
        shrinking = [e.task.name for e in h.external_levels if getattr(e.controller, "horizon", 0) is None]
        if T is None and shrinking:
            raise ConfigError(
                f"level(s) {shrinking} have a shrinking horizon (horizon=None) and need the final time: "
                f"reset(x0, t0, T=...), or give them a fixed horizon"
            )
        self.close()
        self.t0, self.T = t0, T
        self.memory = h.initial_memory(x, self.p)
        self.v = np.zeros(h.n_v)
        self.defined = np.ones(len(h.levels))
        streams = np.random.SeedSequence(self.seed).spawn(max(1, len(h.external_levels)))
        T_policy = T if T is not None else t0 + self.dt  # fixed-horizon levels do not read T
        self._policies = []
        for e, stream in zip(h.external_levels, streams):
            pol = e.controller.bind(h, e.index)
            pol.reset(
                x0=x,
                mem=self.memory,
                t0=t0,
                T=T_policy,
                dt=self.dt,
                p=self.p,
                rng=np.random.default_rng(stream),
                method=self.method,
                input_limits=(self.u_min, self.u_max),
            )
            takes_v = "v" in inspect.signature(pol.command).parameters
            self._policies.append((e, pol, takes_v))
        if self.input_filter is not None:
            self.input_filter.reset(h.params.unpack(self.p), (self.u_min, self.u_max))
        self.stats = {"step_ms": []}
        self._started = True

    def close(self) -> None:
        """Stop the external levels' worker threads (a later :meth:`reset` starts them again)."""
        for _, pol, _ in self._policies:
            if hasattr(pol, "close"):
                pol.close()

    def __enter__(self) -> Controller:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ stepping
    def step_index(self, t: float) -> int:
        """i = round((t − t₀)/Δt), the step the time ``t`` (s) falls on."""
        return int(round((number(t, "t") - self.t0) / self.dt))

    def step(self, t: float, x) -> np.ndarray:
        """The input u (n_u) to apply over [t, t + Δt), from the measured state ``x`` (n_x)."""
        if not self._started:
            raise ConfigError("Controller.step() before reset(x0); call reset first")
        x = self.measured(x)
        i = self.step_index(t)
        if i < 0:
            raise ConfigError(f"t={t!r} is before t0={self.t0!r}; steps go forward from reset()")
        start = time.perf_counter()
        u = self._command(i, t, x)
        self.stats["step_ms"].append((time.perf_counter() - start) * 1e3)
        return u

    def measured(self, x) -> np.ndarray:
        """``x`` as a finite state vector, or a :class:`ModelError` naming the bad entries."""
        system = self.system
        return check_vector(x, self._nx, lambda: system.state_names, "the measured state", self._owner)

    def _command(self, i: int, t: float, x: np.ndarray) -> np.ndarray:
        v = self.v
        for e, pol, takes_v in self._policies:
            if takes_v:
                v[e.external_slice] = pol.command(i, t, x, self.memory, v=v)
            else:
                v[e.external_slice] = pol.command(i, t, x, self.memory)
        x_next, u, mem_next, defined = self._step(x, self.memory, v, self.p, self._dt, self.u_min, self.u_max)
        if self.input_filter is not None and self._held is not None:  # the held step exists with the filter
            filtered = self.input_filter.filter(x, u)
            if filtered is not u:
                u = np.asarray(filtered, dtype=float)
                (x_next,) = self._held(x, u, self.p, self._dt)
        self.memory = mem_next.copy()
        self.defined = defined.copy()
        self.predicted = x_next.copy()
        return u.copy()

    def level_stats(self) -> dict[str, np.ndarray]:
        """Every external level's per-step statistics, as ``{"<task>.<name>": array}``."""
        out = {}
        for e, pol, _ in self._policies:
            for key, val in getattr(pol, "stats", {}).items():
                out[f"{e.task.name}.{key}"] = np.asarray(val)
        for key, val in getattr(self.input_filter, "stats", {}).items():
            out[f"input_filter.{key}"] = np.asarray(val)
        return out
