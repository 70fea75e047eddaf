"""Plants: what a controller's input drives, and what it measures.

A plant is stepped by a closed loop (:func:`nspi_sym.simulate`, a user's own loop, a robot's
control cycle)::

    x = plant.reset(x0)             # the first measurement of the system's state x (n_x)
    for i in range(N):
        u = controller.step(t, x)   # the input to apply over [t, t + Δt)
        x = plant.step(u, dt)       # held over Δt; returns the next measurement

The protocol is :class:`Plant`: ``reset(x0) -> x``, ``step(u, dt) -> x``, ``close()``, the
``system`` whose state it measures and whose input it takes, ``info`` (what the last step
observed beyond the state, e.g. contacts), and ``identity()`` (everything that changes its
numbers, recorded with a campaign's results).

:class:`DesignPlant` is the controller's own model ẋ = f(x) + G(x)u, integrated by explicit
Euler or RK4 with the input held over the step, the default of :func:`nspi_sym.simulate`.
The MuJoCo plant lives in :mod:`nspi_sym.plants`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from . import checks
from .codegen.compile import BufferedCall, compile_function
from .errors import ConfigError, ModelError
from .system import ControlAffineSystem

METHODS = ("euler", "rk4")


@runtime_checkable
class Plant(Protocol):
    """What a closed loop steps. ``x`` and ``u`` are the ``system``'s state (n_x) and input (n_u)."""

    system: ControlAffineSystem
    info: dict[str, Any]  # what the last step observed beyond the state (contacts, ...)
    state: np.ndarray  # the true state (n_x), what metrics use; the measurement may differ

    def reset(self, x0) -> np.ndarray:
        """Put the plant in state ``x0`` and return the first measurement (n_x)."""
        ...

    def step(self, u, dt: float) -> np.ndarray:
        """Apply ``u`` (n_u) held over ``dt`` seconds; return the next measurement (n_x)."""
        ...

    def close(self) -> None:
        """Release what the plant holds (files, threads, simulators)."""
        ...

    def identity(self) -> dict[str, Any]:
        """Everything that changes this plant's numbers (kind, integrator, model options)."""
        ...


def explicit_step(rhs, x, dt, method: str, system: ControlAffineSystem | None = None):
    """x⁺ = x + Δt·ẋ (``"euler"``) or the classical RK4 step, for ``rhs(x) -> ẋ`` (SX or MX).

    On a system with a configuration manifold (a floating base: ``system.retract`` and
    ``system.project``, :mod:`nspi_sym.robots.floating`) Euler is x ⊕ Δt·ẋ = retract(x, Δt·ẋ),
    exactly (q ⊕ vΔt, v + Δt v̇), and RK4 is the classical step followed by ``project`` (which
    keeps its fourth order); every other system integrates in R^{n_x}.
    """
    retract = getattr(system, "retract", None) if system is not None else None
    project = getattr(system, "project", None) if system is not None else None
    if method == "euler":
        return x + dt * rhs(x) if retract is None else retract(x, dt * rhs(x))
    if method == "rk4":
        k1 = rhs(x)
        k2 = rhs(x + dt / 2 * k1)
        k3 = rhs(x + dt / 2 * k2)
        k4 = rhs(x + dt * k3)
        x_next = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x_next if project is None else project(x_next)
    raise ConfigError(f"method={method!r} must be 'euler' or 'rk4'")


def check_vector(values, size: int, names, what: str, owner: str, finite: bool = True) -> np.ndarray:
    """``values`` as a float vector of ``size`` entries (finite unless ``finite=False``), or a
    clear :class:`ModelError` naming ``what`` and the expected entries; ``names()`` lists them
    (called only to word an error, so the check costs microseconds); ``owner`` says whose they
    are ("system 'unicycle' has 4 states")."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{what}={values!r} must be {size} numbers {names()}") from None
    if arr.ndim != 1:
        arr = arr.reshape(-1)
    if arr.size != size:
        raise ModelError(f"{what} has {arr.size} entries; {owner} {names()}")
    if finite and not np.isfinite(arr).all():
        bad = [n for n, v in zip(names(), arr) if not np.isfinite(v)]
        raise ModelError(f"{what} is not finite in {bad}: {arr.tolist()}")
    return arr


def check_input(system: ControlAffineSystem, u, what: str = "u", finite: bool = True) -> np.ndarray:
    """``u`` as a float vector of the system's n_u inputs (finite unless ``finite=False``), or a
    clear :class:`ModelError`."""
    owner = f"system {system.name!r} takes {system.nu} inputs"
    return check_vector(u, system.nu, lambda: system.input_names, what, owner, finite)


class DesignPlant:
    """The controller's own model as the plant: x⁺ = step(x, u, Δt) of ẋ = f(x) + G(x)u.

    ``method`` is ``"euler"`` (the paper's) or ``"rk4"``, with u held over the step, in
    ``substeps`` equal integration steps per ``step(u, dt)``. The state
    it returns is exact (no noise, no delay); wrap it in :class:`Disturbed` for
    measurement noise, delay and saturation. A system with parameters (``system.params``, e.g. the
    anchors of contact-consistent dynamics) steps with them fixed: their defaults, with ``params``
    (name -> value) overriding.
    """

    def __init__(
        self, system: ControlAffineSystem, method: str = "euler", substeps: int = 1, params: Mapping | None = None
    ):
        if not isinstance(system, ControlAffineSystem):
            raise ConfigError(f"DesignPlant needs a ControlAffineSystem, got {type(system).__name__}")
        if method not in METHODS:
            raise ConfigError(f"method={method!r} must be one of {list(METHODS)}")
        substeps = checks.integer(substeps, "substeps", hint=" (integration steps per step(u, dt))")
        self.system, self.method, self.substeps = system, method, substeps
        self.info: dict[str, Any] = {}
        x, u, dt = system.x, system.u, ca.SX.sym("dt")
        ode = system.f + ca.mtimes(system.G, u)
        self.params = dict(params or {})
        if system.params.size:
            ode = ca.substitute(ode, system.params.symbol, ca.DM(system.params.vector(self.params)))
        elif self.params:
            raise ConfigError(f"params={sorted(self.params)}: system {system.name!r} has no parameters")
        rhs = ca.Function("rhs", [x, u], [ode])
        x_next = explicit_step(lambda xx: rhs(xx, u), x, dt, method, system)
        fn = ca.Function(f"{system.name}_plant_{method}", [x, u, dt], [x_next], ["x", "u", "dt"], ["x_next"])
        self._step = BufferedCall(compile_function(fn))
        self.state = np.full(system.nx, np.nan)
        self._started = False
        self._dt = np.zeros(1)

    def reset(self, x0) -> np.ndarray:
        self.state = self.system.check_state(x0, "x0").copy()
        self._started = True
        return self.state.copy()

    def step(self, u, dt: float) -> np.ndarray:
        if not self._started:
            raise ConfigError("DesignPlant.step() before reset(x0); call reset first")
        self._dt[0] = dt / self.substeps
        u = check_input(self.system, u, finite=False)
        x = self.state
        for _ in range(self.substeps):
            (x,) = self._step(x, u, self._dt)
        self.state = np.array(x, dtype=float)
        return self.state.copy()

    def close(self) -> None:
        self._started = False

    def identity(self) -> dict[str, Any]:
        out = {"kind": "design", "method": self.method, "substeps": self.substeps}
        return {**out, "params": {k: np.asarray(v).tolist() for k, v in self.params.items()}} if self.params else out


def noise_vector(system: ControlAffineSystem, noise) -> np.ndarray:
    """Standard deviations (n_x) from ``noise``: None (0), a number (every state), n_x numbers, or
    ``{group: std}`` with the system's state groups (a bare group name, e.g. ``"position"``,
    covers every agent's group of that name in a composed system) or state names."""
    nx = system.nx
    if noise is None:
        return np.zeros(nx)
    if isinstance(noise, dict):
        std = np.zeros(nx)
        for key, value in noise.items():
            idx = _state_indices(system, key)
            std[idx] = checks.non_negative(value, f"noise[{key!r}]")
        return std
    try:
        arr = np.asarray(noise, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"noise={noise!r} must be a number, {nx} numbers or a dict {{group: std}}") from None
    if arr.size not in (1, nx):
        raise ConfigError(f"noise has {arr.size} entries; give one number or {nx}, one per state {system.state_names}")
    for v in arr:
        checks.non_negative(v, "noise")
    return np.broadcast_to(arr, (nx,)).copy()


def _state_indices(system: ControlAffineSystem, key: str) -> list[int]:
    if key in system.groups:
        return list(system.groups[key])
    suffix = [idx for name, idx in system.groups.items() if name.rsplit(".", 1)[-1] == key]
    if suffix:
        return [i for idx in suffix for i in idx]
    if key in system.state_names:
        return [system.state_names.index(key)]
    raise ConfigError(
        f"noise: {key!r} is neither a state group {sorted(system.groups)} nor a state {system.state_names} of "
        f"system {system.name!r}"
    )


class Wrapped:
    """A plant in a loop that changes what passes between it and the controller: the wrapped
    ``plant``'s ``system``, true ``state`` and ``info``, closed with it."""

    def __init__(self, plant: Plant):
        self.plant = plant
        self.system = plant.system

    @property
    def state(self) -> np.ndarray:
        return self.plant.state

    @property
    def info(self) -> dict[str, Any]:
        return self.plant.info

    def close(self) -> None:
        self.plant.close()


class Disturbed(Wrapped):
    """A plant seen through an imperfect loop: measurement noise, a delay, actuator saturation.

    * ``noise``: the measurement is y = x + s ⊙ n, n ~ N(0, I) drawn from ``seed`` (s: see
      :func:`noise_vector`; the state's units per group, e.g. m for ``"position"``);
    * ``delay``: k ≥ 0 whole control periods between measurement and actuation: the input
      applied over [t_i, t_i + Δt) is the one computed k steps earlier (zero before the first
      k commands arrive);
    * ``saturation``: (u_min, u_max) clipping at the actuator (numbers or n_u vectors), which
      the controller does not know of (its own ``input_limits`` it does).

    ``seed``: an integer, a :class:`numpy.random.SeedSequence` or None (fresh entropy).

    ``state`` is the true state of the wrapped plant, what the metrics use.
    """

    def __init__(self, plant: Plant, *, noise=None, delay: int = 0, saturation=None, seed=0):
        super().__init__(plant)
        self.std = noise_vector(self.system, noise)
        self.delay = checks.integer(delay, "delay", minimum=0, hint=" (whole control periods)")
        self.saturation = None if saturation is None else _saturation(self.system, saturation)
        self.seed = seed
        self._queue: list[np.ndarray] = []
        self._rng = np.random.default_rng(seed)

    def _measure(self, x: np.ndarray) -> np.ndarray:
        if not self.std.any():
            return x
        return x + self.std * self._rng.standard_normal(x.size)

    def reset(self, x0) -> np.ndarray:
        self._rng = np.random.default_rng(self.seed)
        self._queue = [np.zeros(self.system.nu) for _ in range(self.delay)]
        return self._measure(self.plant.reset(x0))

    def step(self, u, dt: float) -> np.ndarray:
        self._queue.append(check_input(self.system, u, finite=False))
        applied = self._queue.pop(0)
        if self.saturation is not None:
            applied = np.clip(applied, *self.saturation)
        x = self.plant.step(applied, dt)
        return self._measure(x)

    def identity(self) -> dict[str, Any]:
        return {
            **self.plant.identity(),
            "noise_std": self.std.tolist(),
            "delay_steps": self.delay,
            "saturation": None if self.saturation is None else [s.tolist() for s in self.saturation],
        }


class Predicted(Wrapped):
    """A delayed loop with the delay compensated: the controller is handed the design model's
    prediction of the state at the time its next input will act (a Smith predictor).

    With k control periods between measurement and actuation (``Disturbed(..., delay=k)``, or
    a robot's own latency), the input computed at t_i acts over [t_{i+k}, t_{i+k+1}). The
    inputs u_{i−k}, …, u_{i−1} that act before it are already sent; ``Predicted`` keeps them
    and returns, instead of the measurement y_i,

        x̂_{i+k} = F(… F(F(y_i, u_{i−k}), u_{i−k+1}) …, u_{i−1}),

    F the design model's step over Δt (``model``: a :class:`DesignPlant` of the plant's system
    by default, ``method`` its integrator), so the controller plans from the state its input
    will meet. Before the first k commands the actuator holds zero, as :class:`Disturbed`'s
    does, so the prediction at reset rolls y_0 through k zero inputs. On the design model with
    the same integrator the prediction is exact and the loop is the undelayed one started at
    x_k, shifted by k periods; off it, the prediction error of k periods is what the
    controller cannot see.

    ``plant``: the delayed plant; ``delay``: k ≥ 0 control periods; ``dt``: the control period
    (s), which every ``step(u, dt)`` must use; ``state``/``info``: the plant's.
    """

    def __init__(self, plant: Plant, delay: int, dt: float, *, model: Plant | None = None, method: str = "euler"):
        super().__init__(plant)
        self.delay = checks.integer(delay, "delay", minimum=0, hint=" (whole control periods to predict over)")
        self.dt = checks.positive(dt, "dt")
        self.model = DesignPlant(self.system, method) if model is None else model
        if (self.model.system.nx, self.model.system.nu) != (self.system.nx, self.system.nu):
            raise ConfigError(
                f"Predicted: the model's system {self.model.system.name!r} ({self.model.system.nx} states, "
                f"{self.model.system.nu} inputs) does not match the plant's {self.system.name!r} ({self.system.nx} "
                f"states, {self.system.nu} inputs); give a model of the same system"
            )
        self._sent: list[np.ndarray] = []

    def _predict(self, y: np.ndarray) -> np.ndarray:
        if not self.delay or not np.isfinite(y).all():
            return y  # nothing to predict over; a non-finite state is the loop's to report
        self.model.reset(y)
        for u in self._sent:
            x = self.model.step(u, self.dt)
        if not np.isfinite(x).all():
            raise FloatingPointError(
                f"the state predicted over the delay of {self.delay} period(s) became non-finite: {x.tolist()} "
                f"(from the measurement {y.tolist()})"
            )
        return x

    def reset(self, x0) -> np.ndarray:
        self._sent = [np.zeros(self.system.nu) for _ in range(self.delay)]
        return self._predict(self.plant.reset(x0))

    def step(self, u, dt: float) -> np.ndarray:
        if dt != self.dt:
            raise ConfigError(f"Predicted steps with the control period dt={self.dt} it predicts over, not {dt}")
        u = check_input(self.system, u, finite=False)
        y = self.plant.step(u, dt)
        if self.delay:
            self._sent = [*self._sent[1:], u]
        return self._predict(y)

    def identity(self) -> dict[str, Any]:
        return {**self.plant.identity(), "predicted_steps": self.delay, "predictor": self.model.identity()}


def _saturation(system: ControlAffineSystem, value) -> tuple[np.ndarray, np.ndarray]:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ConfigError(f"saturation={value!r} must be a pair (u_min, u_max)") from None
    out = []
    for side, what in ((lo, "u_min"), (hi, "u_max")):
        try:
            arr = np.broadcast_to(np.asarray(side, dtype=float).reshape(-1), (system.nu,)).copy()
        except (TypeError, ValueError):
            raise ConfigError(
                f"saturation: {what}={side!r} must be a number or {system.nu} numbers {system.input_names}"
            ) from None
        if np.any(np.isnan(arr)):
            raise ConfigError(f"saturation: {what} contains NaN; use ±inf for an unlimited input")
        out.append(arr)
    if np.any(out[0] > out[1]):
        raise ConfigError(f"saturation: u_min {out[0].tolist()} exceeds u_max {out[1].tolist()}")
    return out[0], out[1]
