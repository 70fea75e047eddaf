"""The ``ILQR`` hierarchy level: iLQR on the level's free input over a receding horizon,
with the rest of the hierarchy as the model (f̃, G̃). See :mod:`nspi_sym.controllers.ilqr`.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ... import checks
from ...errors import ConfigError
from ...hierarchy import Hierarchy
from ...params import Parameter, ParameterSet
from ...plant import explicit_step
from ..base import ExternalController, Policy, scalar_cost
from .problem import (
    LineSearch,
    OptimalControlProblem,
    Regularisation,
    check_bounds,
    check_solver_options,
    flat_symbols,
)
from .solver import STAT_KEYS, ILQRResult, ILQRSolver, record_stats


def _parameter_list(params) -> list[Parameter]:
    if params is None:
        return []
    if isinstance(params, Parameter):
        return [params]
    items = list(params)
    for par in items:
        if not isinstance(par, Parameter):
            raise ConfigError(f"params must be nspi_sym.Parameter objects (nspi_sym.parameter(...)), got {par!r}")
    return items


def _residual(value, what: str) -> ca.SX:
    """An optional residual as an SX column (empty when None)."""
    if value is None:
        return ca.SX(0, 1)
    if isinstance(value, ca.MX) or not isinstance(value, (ca.SX, ca.DM, float, int, np.ndarray)):
        raise ConfigError(f"{what} must be an SX column of the system's state, got {type(value).__name__}")
    value = ca.SX(value)
    if value.size2() != 1:
        raise ConfigError(f"{what} has shape {value.shape}; it must be a column")
    return value


def _with_residual(cost: ca.SX, residual: ca.SX) -> ca.SX:
    return cost + 0.5 * ca.sumsqr(residual) if residual.numel() else cost


def hierarchy_model(hierarchy, level_index: int, method: str = "euler"):
    """The rest of the hierarchy seen from an external level, one simulation step.

    Returns (ũ, x_next, q) with ũ the level's input symbols, ``x_next`` the state after one
    step of the closed loop (explicit Euler, or RK4 with the PD levels re-evaluated at every
    stage and ũ held, as :func:`nspi_sym.simulate` steps it), and ``q`` the SX column of the
    extra symbols it uses: [mem; v; u_min; u_max; dt]. ``v`` is the hierarchy's full vector of
    free inputs: this level's slice is ignored (ũ takes its place), the other external levels'
    entries are held at the values given. The applied input is clipped to [u_min, u_max]
    after the projection, exactly like the simulation does.
    """
    h = hierarchy
    e = h.levels[level_index]
    if e.external_slice is None:
        raise ConfigError(f"level {level_index + 1} ({e.task.name}) is not an external level")
    sys = h.system
    nu = sys.nu
    sl = e.external_slice
    ut = ca.SX.sym(f"u_{e.task.name}", nu)
    mem = ca.SX.sym("mem", h.n_mem)
    v = ca.SX.sym("v_hold", h.n_v)
    lo = ca.SX.sym("u_min", nu)
    hi = ca.SX.sym("u_max", nu)
    dt = ca.SX.sym("dt")
    v_full = ca.vertcat(v[: sl.start], ut, v[sl.stop :])
    control = h.control_function()
    fG = ca.Function("fG", [sys.x, h.p], [sys.f, sys.G])

    def rhs(xx):
        u = control(xx, mem, v_full, h.p)[0]
        f, G = fG(xx, h.p)
        return f + ca.mtimes(G, ca.fmin(ca.fmax(u, lo), hi))

    x = sys.x
    x_next = explicit_step(rhs, x, dt, method, sys)
    return ut, x_next, ca.vertcat(mem, v, lo, hi, dt)


class ILQR(ExternalController):
    """iLQR level controller: the deterministic version of the paper's Problem 1 for its level.

    Over a receding horizon of H steps it minimises

        φ(x_H) + Σ_{t<H} (L(x_t) + α/2 ‖ũ_t‖²) Δt,
        x_{t+1} = one simulation step of the hierarchy with this level's input ũ_t

    and applies ũ_0; the next control step starts from the solution shifted by one step
    (the last input repeated). PD memory is held at its current value over the horizon and
    other external levels' inputs at zero.

    Parameters
    ----------
    horizon : H ≥ 1 (steps of the simulation's Δt).
    alpha : α > 0, weight of the input cost, [cost]/([input]² s).
    running_cost : SX scalar L(x) in the system's state symbols and parameters, [cost]/s;
        None for zero when ``running_residual`` is given.
    terminal_cost : SX scalar φ(x), [cost]; None for zero.
    running_residual, terminal_residual : optional SX columns r(x), r_H(x) of a least-squares
        part of the costs: L + ½‖r‖² and φ + ½‖r_H‖². The solver takes their Gauss–Newton
        Hessian (see :class:`OptimalControlProblem`); costs and optimum are those of the sums.
        ``running_cost`` and ``terminal_cost`` of the controller hold the totals.
    max_iterations : iterations per control step (≥ 1).
    params : the :class:`~nspi_sym.Parameter` objects of the costs that are not the
        hierarchy's (its own are known); their defaults are used.
    regularisation, line_search, cost_tolerance, gradient_tolerance, bounds, bounds_mode :
        as for :class:`ILQRSolver`; ``bounds`` limit ũ (the level's input, before projection).
    warm_start : start each control step from the previous solution shifted (True) or from
        zeros (False).
    initial_noise : standard deviation of Gaussian noise added to the first control step's
        initial guess, drawn from the policy's ``rng`` (0 = deterministic zeros). A
        deterministic solver started exactly on a symmetry axis (robot, obstacle and goal
        aligned) stays on it; a little noise lets it choose a side.
    compile : compile the generated code (True) or use CasADi's virtual machine.
    """

    def __init__(
        self,
        horizon: int = 100,
        alpha: float = 10.0,
        running_cost=None,
        terminal_cost=None,
        max_iterations: int = 20,
        params=(),
        *,
        regularisation: Regularisation | None = None,
        line_search: LineSearch | None = None,
        cost_tolerance: float = 1e-9,
        gradient_tolerance: float = 1e-6,
        bounds=None,
        bounds_mode: str = "box",
        warm_start: bool = True,
        initial_noise: float = 0.0,
        compile: bool = True,
        running_residual=None,
        terminal_residual=None,
    ):
        self.horizon = checks.integer(horizon, "horizon")
        self.max_iterations = checks.integer(max_iterations, "max_iterations")
        if (
            isinstance(alpha, bool)
            or not isinstance(alpha, (int, float, np.number))
            or not (alpha > 0)
            or not math.isfinite(alpha)
        ):
            raise ConfigError(f"alpha={alpha!r} must be a finite number > 0 (weight of α/2‖ũ‖²)")
        self.alpha = float(alpha)
        if running_cost is None and running_residual is None:
            raise ConfigError("running_cost is required: an SX scalar L(x) of the system's state (or running_residual)")
        self.running_residual = _residual(running_residual, "running_residual")
        self.terminal_residual = _residual(terminal_residual, "terminal_residual")
        self.running_cost_plain = ca.SX(0) if running_cost is None else scalar_cost(running_cost, "running_cost")
        self.terminal_cost_plain = ca.SX(0) if terminal_cost is None else scalar_cost(terminal_cost, "terminal_cost")
        self.running_cost = _with_residual(self.running_cost_plain, self.running_residual)
        self.terminal_cost = _with_residual(self.terminal_cost_plain, self.terminal_residual)
        self.params = ParameterSet(_parameter_list(params))
        self.regularisation, self.line_search, self.cost_tolerance, self.gradient_tolerance = check_solver_options(
            regularisation, line_search, cost_tolerance, gradient_tolerance, bounds_mode
        )
        if bounds is not None:
            # order and NaN are checked now, the length against n_u when the level is bound
            try:
                n = max(np.size(bounds[0]), np.size(bounds[1]))
            except (TypeError, IndexError, KeyError):
                raise ConfigError(f"bounds={bounds!r} must be a pair (lower, upper) of numbers or vectors") from None
            check_bounds(bounds, n, "bounds")
        self.bounds = bounds
        self.bounds_mode = bounds_mode
        self.warm_start = bool(warm_start)
        self.initial_noise = checks.non_negative(initial_noise, "initial_noise")
        self.compile = bool(compile)

    def replace(self, **changes) -> ILQR:
        """A new ILQR with the constructor arguments in ``changes`` and this one's for the rest.

        ``running_cost`` and ``terminal_cost`` carry over without their residual parts, which carry
        over as ``running_residual`` and ``terminal_residual``; e.g.
        ``ilqr.replace(running_cost=None, running_residual=r)`` gives the same level with L = ½‖r‖².
        """
        current = {
            "horizon": self.horizon,
            "alpha": self.alpha,
            "running_cost": self.running_cost_plain,
            "terminal_cost": self.terminal_cost_plain,
            "max_iterations": self.max_iterations,
            "params": list(self.params),
            "regularisation": self.regularisation,
            "line_search": self.line_search,
            "cost_tolerance": self.cost_tolerance,
            "gradient_tolerance": self.gradient_tolerance,
            "bounds": self.bounds,
            "bounds_mode": self.bounds_mode,
            "warm_start": self.warm_start,
            "initial_noise": self.initial_noise,
            "compile": self.compile,
            "running_residual": self.running_residual if self.running_residual.numel() else None,
            "terminal_residual": self.terminal_residual if self.terminal_residual.numel() else None,
        }
        unknown = sorted(set(changes) - set(current))
        if unknown:
            raise ConfigError(f"ILQR.replace got unknown argument(s) {unknown}; ILQR takes {sorted(current)}")
        return ILQR(**{**current, **changes})

    def bind(self, hierarchy, level_index: int) -> ILQRPolicy:
        return ILQRPolicy(self, hierarchy, level_index)

    def __repr__(self) -> str:
        return (
            f"ILQR(horizon={self.horizon}, alpha={self.alpha}, max_iterations={self.max_iterations}, "
            f"bounds_mode={self.bounds_mode!r})"
        )


class ILQRPolicy(Policy):
    """Run-time state of :class:`ILQR` on one level: the compiled solver and the warm start.

    ``stats`` (one number per control step): ``iterations``, ``cost`` (J at the end of the
    solve), ``solve_ms``, ``gradient_norm``, ``regularisation`` (μ at the end), ``converged``
    (1/0) and ``stop`` (the index of the stop reason in :data:`STOP_REASONS`; the names are
    in ``policy.reasons``). ``policy.last`` is the last :class:`ILQRResult`.
    """

    def __init__(self, controller: ILQR, hierarchy, level_index: int):
        if not isinstance(hierarchy, Hierarchy):
            raise ConfigError(f"ILQR.bind needs a Hierarchy, got {type(hierarchy).__name__}")
        if not 0 <= level_index < len(hierarchy.levels):
            raise ConfigError(
                f"level_index={level_index} out of range; the hierarchy has {len(hierarchy.levels)} levels"
            )
        entry = hierarchy.levels[level_index]
        if entry.external_slice is None:
            raise ConfigError(
                f"level {level_index + 1} ({entry.task.name}) is not external; its controller is {entry.controller!r}"
            )
        self.controller = controller
        self.hierarchy = hierarchy
        self.level_index = level_index
        self.entry = entry
        sys = hierarchy.system
        self.nu = sys.nu
        known = {s.element_hash() for s in hierarchy.params.symbols()}
        self.cost_params = ParameterSet([par for par in controller.params if par.symbol[0].element_hash() not in known])
        allowed = set(flat_symbols(sys.x)) | known | {s.element_hash() for s in self.cost_params.symbols()}
        for expr, what in (
            (controller.running_cost, "running_cost"),
            (controller.terminal_cost, "terminal_cost"),
        ):
            free = [str(s) for s in ca.symvar(expr) if s.element_hash() not in allowed]
            if free:
                raise ConfigError(
                    f"ILQR {what} of level {entry.task.name!r} uses symbol(s) {free} that are neither states of "
                    f"{sys.name!r} nor parameters of the hierarchy; pass their Parameters with params=[...]"
                )
        self.bounds = check_bounds(controller.bounds, self.nu, "bounds")
        self._solvers: dict[str, ILQRSolver] = {}
        self.stats = {}
        self.solver: ILQRSolver | None = None

    def problem(self, method: str = "euler") -> OptimalControlProblem:
        """The optimal control problem this level solves, with p = [mem; v; u_min; u_max; dt; p_h; p_cost]."""
        c, h = self.controller, self.hierarchy
        ut, x_next, q = hierarchy_model(h, self.level_index, method)
        dt = q[q.numel() - 1]
        running = (c.running_cost_plain + 0.5 * c.alpha * ca.sumsqr(ut)) * dt
        residuals = {}
        if c.running_residual.numel():
            residuals["running_residual"] = ca.sqrt(dt) * c.running_residual
        if c.terminal_residual.numel():
            residuals["terminal_residual"] = c.terminal_residual
        return OptimalControlProblem(
            h.system.x,
            ut,
            x_next,
            running,
            c.terminal_cost_plain,
            p=ca.vertcat(q, h.p, self.cost_params.symbol),
            name=f"{h.name}_{self.entry.task.name}_ilqr{'_gn' if residuals else ''}",
            **residuals,
        )

    def _solver(self, method: str) -> ILQRSolver:
        if method not in self._solvers:
            c = self.controller
            self._solvers[method] = ILQRSolver(
                self.problem(method),
                c.horizon,
                max_iterations=c.max_iterations,
                regularisation=c.regularisation,
                line_search=c.line_search,
                cost_tolerance=c.cost_tolerance,
                gradient_tolerance=c.gradient_tolerance,
                bounds=self.bounds,
                bounds_mode=c.bounds_mode,
                compile=c.compile,
            )
        return self._solvers[method]

    def parameter_vector(self, mem, p, dt, input_limits=None, v=None) -> np.ndarray:
        """The problem's parameter vector for PD memory ``mem``, hierarchy parameters ``p``, step ``dt``."""
        h, nu = self.hierarchy, self.nu
        if input_limits is None:
            lo, hi = np.full(nu, -np.inf), np.full(nu, np.inf)
        else:
            lo, hi = check_bounds(input_limits, nu, "input_limits")
        v = np.zeros(h.n_v) if v is None else np.asarray(v, dtype=float).ravel()
        mem = np.asarray(mem, dtype=float).ravel()
        if mem.size != h.n_mem:
            raise ConfigError(f"mem has {mem.size} entries; the hierarchy's PD memory has {h.n_mem}")
        p = np.asarray(p, dtype=float).ravel()
        if p.size != h.params.size:
            raise ConfigError(f"p has {p.size} entries; the hierarchy has {h.params.size} parameter values")
        return np.concatenate([mem, v, lo, hi, [float(dt)], p, self.cost_params.vector()])

    def reset(self, *, x0, mem, t0, T, dt, p, rng, method="euler", input_limits=None) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt={dt!r} must be a finite number > 0 (s)")
        self.solver = self._solver(method)
        self.dt = float(dt)
        self.P = self.parameter_vector(mem, p, dt, input_limits)
        self._mem_slice = slice(0, self.hierarchy.n_mem)
        self._v_slice = slice(self.hierarchy.n_mem, self.hierarchy.n_mem + self.hierarchy.n_v)
        H = self.controller.horizon
        self.U = np.zeros((H, self.nu))
        if self.controller.initial_noise > 0:
            self.U += self.controller.initial_noise * rng.standard_normal(self.U.shape)
        self.last: ILQRResult | None = None
        self.reasons = []
        self.stats = {k: [] for k in STAT_KEYS}

    def command(self, step: int, t: float, x, mem, v=None) -> np.ndarray:
        """ũ_0 of the receding-horizon problem from state ``x``.

        ``mem`` is the current PD memory (held over the horizon); ``v``, when given, the
        current inputs of all external levels: the other levels' entries are held at these
        values over the horizon (zero otherwise); this level's own entry is ignored.
        """
        if self.solver is None:
            raise ConfigError("ILQR policy: call reset(...) before command(...)")
        self.P[self._mem_slice] = np.asarray(mem, dtype=float).ravel()
        if v is not None:
            self.P[self._v_slice] = np.asarray(v, dtype=float).ravel()
        res = self.solver.solve(x, self.U, self.P)
        self.last = res
        if self.controller.warm_start:
            self.U[:-1] = res.U[1:]
            self.U[-1] = res.U[-1]
        record_stats(self.stats, res)
        self.reasons.append(res.reason)
        return res.U[0].copy()
