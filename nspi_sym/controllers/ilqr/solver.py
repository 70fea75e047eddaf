"""The iLQR solver loop: backward pass, forward pass with line search, regularisation
schedule and stopping rules, around the compiled passes with NumPy buffers bound once.
See :mod:`nspi_sym.controllers.ilqr` for the algorithm.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ... import checks
from ...codegen.compile import Compiling
from ...codegen.derived import compile_derived, module_source
from ...errors import ConfigError
from . import passes
from .passes import backward_function, forward_function
from .problem import (
    STOP_REASONS,
    LineSearch,
    OptimalControlProblem,
    Regularisation,
    check_bounds,
    check_solver_options,
)


class _Bound:
    """A compiled function whose inputs and outputs are bound once to fixed NumPy arrays.

    ``Function.buffer()`` evaluates with zero copies; the arrays' memory is read and written
    in place at every ``()`` call, so callers update the arrays' contents, never rebind them.
    ``fn`` may still be compiling (:class:`~nspi_sym.codegen.compile.Compiling`): the arrays are
    checked at once against its symbolic function and bound at the first call, which waits.
    """

    def __init__(self, fn: ca.Function | Compiling, inputs: Sequence[np.ndarray], outputs: Sequence[np.ndarray]):
        symbolic = fn.symbolic if isinstance(fn, Compiling) else fn
        self._fn, self._inputs, self._outputs = fn, list(inputs), list(outputs)
        for i, arr in enumerate(inputs):
            self._check(symbolic, arr, symbolic.nnz_in(i), f"input {symbolic.name_in(i)}")
        for i, arr in enumerate(outputs):
            self._check(symbolic, arr, symbolic.nnz_out(i), f"output {symbolic.name_out(i)}")
        self._trigger = self._first_call

    @staticmethod
    def _check(fn, arr, size, what):
        if arr.dtype != np.float64 or not arr.flags.c_contiguous or arr.size != size:
            raise ConfigError(f"{fn.name()}: {what} needs a contiguous float64 array of {size} numbers")

    def _first_call(self) -> None:
        fn = self._fn.result() if isinstance(self._fn, Compiling) else self._fn
        self._buf, trigger = fn.buffer()
        for i, arr in enumerate(self._inputs):
            self._buf.set_arg(i, memoryview(arr.reshape(-1)))
        for i, arr in enumerate(self._outputs):
            self._buf.set_res(i, memoryview(arr.reshape(-1)))
        self._trigger = trigger
        trigger()

    def __call__(self) -> None:
        self._trigger()


def problem_recipe(problem: OptimalControlProblem) -> bytes:
    """What the generated passes of ``problem`` are derived from (:mod:`nspi_sym.codegen.derived`):
    its expressions of (x, u, p) serialised (exact), its name, and the source of :mod:`.passes`,
    which derives them; the caller appends the horizon and options."""
    expressions = ca.Function(
        "ocp",
        [problem.x, problem.u, problem.p],
        [
            problem.x_next,
            problem.running_cost,
            problem.running_cost_plain,
            problem.running_residual,
            problem.terminal_cost,
            problem.terminal_cost_plain,
            problem.terminal_residual,
        ],
    )
    parts = [expressions.serialize().encode(), problem.name.encode(), module_source(passes)]
    return b"".join(len(part).to_bytes(8, "little") + part for part in parts)


# ---------------------------------------------------------------------------------------- result
@dataclass
class ILQRResult:
    """Outcome of :meth:`ILQRSolver.solve`.

    ``X`` (H+1, n_x) and ``U`` (H, n_u): the final trajectory; ``K`` (H, n_u, n_x) and
    ``k`` (H, n_u): the last backward pass's gains; ``costs``: J before the first iteration
    and after every accepted one (non-increasing); ``gradient_norm``: ‖∂J/∂U‖_∞ (projected
    on the bounds) at the last backward pass; ``reason``: one of :data:`STOP_REASONS`.
    """

    X: np.ndarray
    U: np.ndarray
    k: np.ndarray
    K: np.ndarray
    cost: float
    costs: list
    iterations: int
    reason: str
    converged: bool
    time_s: float
    gradient_norm: float
    regularisation: float
    steps: list  # accepted step length per iteration, 0.0 for a rejected one


# ---------------------------------------------------------------------------------------- solver
class ILQRSolver:
    """iLQR over a fixed horizon for an :class:`OptimalControlProblem`; see the module docstring.

    Parameters
    ----------
    problem : the problem.
    horizon : H ≥ 1, the number of steps (inputs u_0..u_{H−1}).
    max_iterations : default cap of iterations per :meth:`solve` (≥ 1).
    regularisation : :class:`Regularisation` (crocoddyl's schedule by default).
    line_search : :class:`LineSearch` (steps 2⁻ⁿ, n = 0..9, accept ratio 0.1 by default).
    cost_tolerance : stop when an accepted (or predicted full-step) decrease is at most
        cost_tolerance·max(1, |J|).
    gradient_tolerance : stop when ‖∂J/∂U‖_∞ (projected on the bounds) is at most this.
    bounds : (lower, upper) on u, numbers or n_u vectors (±inf allowed), or None.
    bounds_mode : "box" (box-QP backward pass, the default) or "clamp" (clamp in the
        forward pass only).
    compile : generate and compile C (True) or evaluate with CasADi's virtual machine.

    The solver owns its arrays (bound to the compiled code), so one instance serves one
    thread at a time; results are copies.
    """

    def __init__(
        self,
        problem: OptimalControlProblem,
        horizon: int,
        *,
        max_iterations: int = 100,
        regularisation: Regularisation | None = None,
        line_search: LineSearch | None = None,
        cost_tolerance: float = 1e-9,
        gradient_tolerance: float = 1e-6,
        bounds=None,
        bounds_mode: str = "box",
        compile: bool = True,
    ):
        if not isinstance(problem, OptimalControlProblem):
            raise ConfigError(f"problem must be an OptimalControlProblem, got {type(problem).__name__}")
        self.problem = problem
        self.horizon = H = checks.integer(horizon, "horizon")
        self.max_iterations = checks.integer(max_iterations, "max_iterations")
        self.regularisation, self.line_search, self.cost_tolerance, self.gradient_tolerance = check_solver_options(
            regularisation, line_search, cost_tolerance, gradient_tolerance, bounds_mode
        )
        nx, nu, n_p = problem.nx, problem.nu, problem.n_p
        checked = check_bounds(bounds, nu)
        self.bounds = checked
        self.bounds_mode = bounds_mode
        box = checked is not None and bounds_mode == "box"
        if compile:  # found by the problem before deriving them, else built in the background, side by side
            recipe = problem_recipe(problem)
            self._bwd_fn = compile_derived(
                recipe + repr(("backward", H, box)).encode(), lambda: backward_function(problem, H, box)
            )
            self._fwd_fn = compile_derived(recipe + repr(("forward", H)).encode(), lambda: forward_function(problem, H))
        else:
            self._bwd_fn = backward_function(problem, H, box)
            self._fwd_fn = forward_function(problem, H)
        # state, bound to the compiled code once
        self.x0 = np.zeros(nx)
        self.p = np.zeros(n_p)
        self.lo = np.full(nu, -np.inf) if checked is None else checked[0].copy()
        self.hi = np.full(nu, np.inf) if checked is None else checked[1].copy()
        self.X = np.zeros((H + 1, nx))
        self.U = np.zeros((H, nu))
        self.k = np.zeros((H, nu))
        self.K = np.zeros((H, nu * nx))
        self.grad = np.zeros((H, nu))
        self.pgrad = np.zeros((H, nu))
        self._dv = np.zeros(2)
        self._status = np.zeros(4)
        self._mu = np.zeros(1)
        self._a = np.zeros(1)
        self._X_try = np.zeros((H + 1, nx))
        self._U_try = np.zeros((H, nu))
        self._cost_try = np.zeros(2)
        self._zero_k = np.zeros((H, nu))
        self._zero_K = np.zeros((H, nu * nx))
        self._zero_a = np.zeros(1)
        self._U_init = np.zeros((H, nu))
        self._backward = _Bound(
            self._bwd_fn,
            [self.X, self.U, self.p, self._mu, self.lo, self.hi],
            [self.k, self.K, self.grad, self.pgrad, self._dv, self._status],
        )
        self._forward = _Bound(
            self._fwd_fn,
            [self.x0, self.X, self.U, self.k, self.K, self._a, self.p, self.lo, self.hi],
            [self._X_try, self._U_try, self._cost_try],
        )
        self._rollout = _Bound(
            self._fwd_fn,
            [self.x0, self.X, self._U_init, self._zero_k, self._zero_K, self._zero_a, self.p, self.lo, self.hi],
            [self._X_try, self._U_try, self._cost_try],
        )
        self.cost = math.nan
        self.mu = self.regularisation.initial
        self.gradient_norm = math.inf

    # ------------------------------------------------------------------ helpers
    def _set(self, x0, p) -> None:
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.size != self.problem.nx or not np.all(np.isfinite(x0)):
            raise ConfigError(f"x0 must be {self.problem.nx} finite numbers, got {x0.tolist()}")
        self.x0[:] = x0
        if p is not None:
            p = np.asarray(p, dtype=float).ravel()
            if p.size != self.problem.n_p:
                raise ConfigError(f"p needs {self.problem.n_p} numbers, got {p.size}")
            self.p[:] = p

    def _initial_controls(self, U0) -> None:
        H, nu = self.horizon, self.problem.nu
        if U0 is None:
            self._U_init[:] = 0.0
            return
        U0 = np.asarray(U0, dtype=float)
        if U0.shape != (H, nu):
            raise ConfigError(f"U0 has shape {U0.shape}; it must be (horizon, n_u) = ({H}, {nu})")
        if not np.all(np.isfinite(U0)):
            raise ConfigError("U0 contains non-finite values")
        self._U_init[:] = U0

    def start(self, x0, U0=None, p=None) -> float:
        """Set x0, p and the initial controls (clamped to the bounds), roll out, return J."""
        self._set(x0, p)
        self._initial_controls(U0)
        self._rollout()
        if not math.isfinite(self._cost_try[0] + self._cost_try[1]):
            raise FloatingPointError(
                f"the initial rollout is not finite (cost {self._cost_try[0]}); check x0, U0 and the parameters"
            )
        self.X[:] = self._X_try
        self.U[:] = self._U_try
        self.cost = float(self._cost_try[0])
        self.mu = self.regularisation.initial
        self.gradient_norm = math.inf
        return self.cost

    def _backward_pass(self) -> bool:
        """Run the backward pass, growing μ until it succeeds; False if μ exceeds its maximum."""
        reg = self.regularisation
        while True:
            self._mu[0] = self.mu
            self._backward()
            if self._status[0] == 0 and math.isfinite(self._status[1]):
                self.gradient_norm = float(self._status[2])
                return True
            self.mu = max(self.mu * reg.factor, reg.minimum)
            if self.mu > reg.maximum:
                return False

    def iterate(self) -> tuple[str | None, float, bool]:
        """One iteration from the current trajectory: backward pass, then (unless a stop test
        holds already) forward passes of the line search.

        Returns (stop reason or None, accepted step length or 0.0, whether a line search ran).
        """
        reg, ls = self.regularisation, self.line_search
        if not self._backward_pass():
            return "regularisation_limit", 0.0, False
        if self.gradient_norm <= self.gradient_tolerance:
            return "gradient", 0.0, False
        d1, d2 = float(self._dv[0]), float(self._dv[1])
        scale = max(1.0, abs(self.cost))
        if -(d1 + d2) <= self.cost_tolerance * scale:
            return self._small_decrease(), 0.0, False
        J = self.cost
        for a in ls.steps:
            self._a[0] = a
            self._forward()
            J_new = float(self._cost_try[0])
            if not math.isfinite(J_new + self._cost_try[1]):
                continue
            expected = -(a * d1 + a * a * d2)
            if J_new < J and J - J_new >= ls.accept_ratio * expected:
                self.X[:] = self._X_try
                self.U[:] = self._U_try
                self.cost = J_new
                if a >= reg.decrease_step:
                    self.mu = max(self.mu / reg.factor, reg.minimum)
                elif a <= reg.increase_step:
                    self.mu = self.mu * reg.factor
                    if self.mu > reg.maximum:
                        return "regularisation_limit", a, True
                if J - J_new <= self.cost_tolerance * scale:
                    return self._small_decrease(), a, True
                return None, a, True
        self.mu = self.mu * reg.factor
        if self.mu > reg.maximum:
            return "line_search", 0.0, True
        return None, 0.0, True

    def _small_decrease(self) -> str:
        """ "cost" when the decrease is small by itself, "stalled" when μ made it small."""
        return "stalled" if self.mu > self._status[3] else "cost"

    # ------------------------------------------------------------------ public
    def solve(self, x0, U0=None, p=None, max_iterations: int | None = None) -> ILQRResult:
        """Minimise J from x0, starting from controls U0 (H × n_u, default zeros).

        ``iterations`` counts the iterations that ran a line search; a stop test that holds
        right after a backward pass ends the solve without one.
        """
        n_max = self.max_iterations if max_iterations is None else checks.integer(max_iterations, "max_iterations")
        t0 = time.perf_counter()
        costs = [self.start(x0, U0, p)]
        steps = []
        reason = "max_iterations"
        iterations = 0
        while iterations < n_max:
            stop, a, searched = self.iterate()
            if searched:
                iterations += 1
                steps.append(a)
                if a > 0:
                    costs.append(self.cost)
            if stop is not None:
                reason = stop
                break
        return self._result(costs, iterations, reason, steps, time.perf_counter() - t0)

    def _result(self, costs, iterations, reason, steps, elapsed) -> ILQRResult:
        H, nu, nx = self.horizon, self.problem.nu, self.problem.nx
        return ILQRResult(
            X=self.X.copy(),
            U=self.U.copy(),
            k=self.k.copy(),
            K=self.K.reshape(H, nx, nu).transpose(0, 2, 1).copy(),
            cost=self.cost,
            costs=costs,
            iterations=iterations,
            reason=reason,
            converged=reason in ("gradient", "cost"),
            time_s=elapsed,
            gradient_norm=self.gradient_norm,
            regularisation=self.mu,
            steps=steps,
        )

    def rollout(self, x0, U, p=None) -> tuple[np.ndarray, float]:
        """(X, J) of controls U (clamped to the bounds) from x0. Resets the solver's trajectory."""
        J = self.start(x0, U, p)
        return self.X.copy(), J

    def gradient(self, x0, U, p=None, projected: bool = False) -> np.ndarray:
        """∂J/∂U (H × n_u) at controls U from the backward pass's adjoint recursion."""
        self.start(x0, U, p)
        self._mu[0] = self.regularisation.maximum  # the gradient does not depend on μ; keep Q_uu + μI definite
        self._backward()
        return (self.pgrad if projected else self.grad).copy()


# ---------------------------------------------------------------------------------------- hierarchy level
STAT_KEYS = ("iterations", "cost", "solve_ms", "gradient_norm", "regularisation", "converged", "stop")


def record_stats(stats: dict, res: ILQRResult) -> None:
    """Append one solve's numbers to ``stats`` (keys :data:`STAT_KEYS`, numbers only)."""
    stats["iterations"].append(res.iterations)
    stats["cost"].append(res.cost)
    stats["solve_ms"].append(res.time_s * 1e3)
    stats["gradient_norm"].append(res.gradient_norm)
    stats["regularisation"].append(res.regularisation)
    stats["converged"].append(int(res.converged))
    stats["stop"].append(STOP_REASONS.index(res.reason))
