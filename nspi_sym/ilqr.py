"""Iterative LQR: a discrete-time solver and the ``ILQR`` level controller.

The problem (:class:`OptimalControlProblem`) is

    min_U  J(U) = Σ_{t=0}^{H−1} l(x_t, u_t, p) + φ(x_H, p)
    s.t.   x_{t+1} = F(x_t, u_t, p),   x_0 given,   u_min ≤ u_t ≤ u_max (optional),

with F, l, φ CasADi SX expressions. Each iteration (Li & Todorov 2004, Tassa et al. 2012):

1. **Backward pass** (one compiled call over the whole horizon). Along the current
   trajectory, F_x, F_u, l_x, l_u, l_xx, l_uu, l_ux come from CasADi's AD; the Riccati
   recursion, Gauss–Newton (second derivatives of F dropped),

       Q_x = l_x + F_xᵀV'_x,  Q_u = l_u + F_uᵀV'_x,
       Q_xx = l_xx + F_xᵀV'_xx F_x,  Q_uu = l_uu + F_uᵀV'_xx F_u,  Q_ux = l_ux + F_uᵀV'_xx F_x,
       k = −(Q_uu + μI)⁻¹Q_u,  K = −(Q_uu + μI)⁻¹Q_ux,
       V_x = Q_x + KᵀQ_uu k + KᵀQ_u + Q_uxᵀk,  V_xx = Q_xx + KᵀQ_uu K + KᵀQ_ux + Q_uxᵀK,

   runs backwards from V_x = φ_x, V_xx = φ_xx. A Cholesky pivot ≤ 0 of Q_uu + μI marks the
   pass as failed (μ grows and the pass is repeated). Alongside, the adjoint recursion
   λ_t = l_x + F_xᵀλ_{t+1}, λ_H = φ_x gives the exact gradient ∂J/∂u_t = l_u + F_uᵀλ_{t+1},
   used for the convergence test (projected onto the bounds when there are bounds).
   With bounds and ``bounds_mode="box"`` each step solves the box-constrained QP
   min ½kᵀ(Q_uu+μI)k + Q_uᵀk s.t. u_min − u_t ≤ k ≤ u_max − u_t by projected Newton
   (a fixed, unrolled number of active-set iterations, monotone in the QP objective), and
   the feedback K acts on the free inputs only (Tassa, Mansard & Todorov 2014).
   ``bounds_mode="clamp"`` ignores the bounds in the backward pass.
2. **Forward pass with backtracking line search** (one compiled call per trial step).
   u_t = clamp(ū_t + a k_t + K_t (x_t − x̄_t)), x_{t+1} = F(x_t, u_t) for a in
   ``line_search.steps`` (2⁰, 2⁻¹, ..., 2⁻⁹ by default); the first a whose actual decrease
   is at least ``accept_ratio`` × the predicted one, −(a Σ k·Q_u + a²/2 Σ k·Q_uu k), and
   which lowers the cost, is accepted. The cost therefore never increases.
3. **Levenberg–Marquardt schedule** (crocoddyl's numbers by default): μ starts at 1e-9;
   after an accepted step with a ≥ 0.5 it shrinks by the factor 10 (not below the
   minimum 1e-9), after a step with a ≤ 0.01 or a failed backward pass or line search
   it grows by 10; beyond the maximum 1e9 the solver stops.

Stops: ``"gradient"`` (‖∂J/∂U‖_∞ ≤ gradient_tolerance, projected with bounds), ``"cost"``
(accepted decrease, or the predicted decrease of a full step, ≤ cost_tolerance·max(1, |J|)),
``"stalled"`` (the same cost test, but with μ larger than the largest diagonal entry of Q_uu
along the horizon: the regularisation, not optimality, made the step small; typical at a
jump of the cost such as a hard activation switch), ``"max_iterations"``,
``"regularisation_limit"`` (μ would exceed its maximum) and ``"line_search"`` (no step
accepted and μ at its maximum). Only ``"gradient"`` and ``"cost"`` count as converged.

Every function is generated and compiled with :func:`nspi_sym.compile.compile_function`;
a solver binds its NumPy arrays to the compiled functions' buffers once, so an iteration
costs one backward call and one forward call per trial step, with no copies.

:class:`ILQR` is an external level controller (:mod:`nspi_sym.controller`): for level k it
solves the deterministic version of the paper's Problem 1 over a receding horizon,
min φ(x_H) + Σ (L(x_t) + α/2‖ũ_t‖²)Δt s.t. x_{t+1} = one step of the hierarchy's closed loop
with the level's free input v_k = ũ_t (f̃ and G̃ are the rest of the hierarchy, exactly as
the simulation steps it), warm-started from the previous step's solution shifted by one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .compile import compile_function
from .controller import ExternalController, Policy, scalar_cost
from .errors import ConfigError, ModelError
from .params import Parameter, ParameterSet
from .simulate import explicit_step

STOP_REASONS = ("gradient", "cost", "stalled", "max_iterations", "regularisation_limit", "line_search")
BOUNDS_MODES = ("box", "clamp")
_BOX_ITERATIONS = 3  # active-set iterations of the per-step box QP (unrolled in the generated code)


# ---------------------------------------------------------------------------------------- options
@dataclass(frozen=True)
class Regularisation:
    """Levenberg–Marquardt schedule of μ in Q_uu + μI.

    ``initial``: μ at the start of a solve; ``factor`` (> 1): growth and shrink factor;
    ``minimum`` / ``maximum``: bounds of μ (the solver stops when μ would exceed the maximum);
    ``decrease_step``: shrink μ after an accepted step of length ≥ this; ``increase_step``:
    grow μ after an accepted step of length ≤ this. Defaults are crocoddyl's.
    """

    initial: float = 1e-9
    factor: float = 10.0
    minimum: float = 1e-9
    maximum: float = 1e9
    decrease_step: float = 0.5
    increase_step: float = 0.01

    def __post_init__(self):
        for name in ("initial", "factor", "minimum", "maximum", "decrease_step", "increase_step"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.number)) or isinstance(value, bool) or not math.isfinite(value):
                raise ConfigError(f"regularisation.{name}={value!r} must be a finite number")
        if self.minimum <= 0:
            raise ConfigError(f"regularisation.minimum={self.minimum!r} must be > 0 (μ is multiplied by the factor)")
        if self.maximum < self.minimum:
            raise ConfigError(
                f"regularisation.maximum={self.maximum!r} is below regularisation.minimum={self.minimum!r}; "
                f"the schedule could never grow: choose maximum >= minimum"
            )
        if self.factor <= 1:
            raise ConfigError(
                f"regularisation.factor={self.factor!r} must be > 1: a schedule that cannot grow never recovers "
                f"from an indefinite Q_uu or a failed line search"
            )
        if not self.minimum <= self.initial <= self.maximum:
            raise ConfigError(
                f"regularisation.initial={self.initial!r} must lie in [minimum, maximum] = "
                f"[{self.minimum!r}, {self.maximum!r}]"
            )
        if not 0 < self.increase_step < self.decrease_step <= 1:
            raise ConfigError(
                f"regularisation.increase_step={self.increase_step!r} and decrease_step={self.decrease_step!r} "
                f"must satisfy 0 < increase_step < decrease_step <= 1"
            )


def _default_steps() -> tuple:
    return tuple(2.0 ** -n for n in range(10))


@dataclass(frozen=True)
class LineSearch:
    """Backtracking line search: try ``steps`` in order (default 2⁰ ... 2⁻⁹) and accept the
    first whose actual cost decrease is ≥ ``accept_ratio`` × the predicted decrease."""

    steps: tuple = field(default_factory=_default_steps)
    accept_ratio: float = 0.1

    def __post_init__(self):
        steps = tuple(float(a) for a in np.atleast_1d(np.asarray(self.steps, dtype=float)))
        if not steps:
            raise ConfigError("line_search.steps is empty; give at least one step length in (0, 1]")
        if not all(0 < a <= 1 for a in steps):
            raise ConfigError(f"line_search.steps={list(steps)} must all lie in (0, 1]")
        if any(b >= a for a, b in zip(steps, steps[1:])):
            raise ConfigError(f"line_search.steps={list(steps)} must be strictly decreasing")
        if not (isinstance(self.accept_ratio, (int, float)) and 0 <= self.accept_ratio < 1):
            raise ConfigError(f"line_search.accept_ratio={self.accept_ratio!r} must be in [0, 1)")
        object.__setattr__(self, "steps", steps)


def check_bounds(bounds, nu: int, what: str = "bounds") -> tuple[np.ndarray, np.ndarray] | None:
    """``(lower, upper)`` (numbers or n_u vectors, ±inf allowed) as two arrays, or None."""
    if bounds is None:
        return None
    try:
        lo_, hi_ = bounds
    except (TypeError, ValueError):
        raise ConfigError(f"{what}={bounds!r} must be a pair (lower, upper), each a number or {nu} numbers") from None
    try:
        lo = np.broadcast_to(np.asarray(lo_, dtype=float), (nu,)).copy()
        hi = np.broadcast_to(np.asarray(hi_, dtype=float), (nu,)).copy()
    except (TypeError, ValueError):
        raise ConfigError(f"{what}={bounds!r}: lower and upper must each be a number or {nu} numbers") from None
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
        raise ConfigError(f"{what}: lower {lo.tolist()} / upper {hi.tolist()} contain NaN")
    if np.any(lo > hi):
        bad = np.flatnonzero(lo > hi).tolist()
        raise ConfigError(f"{what}: lower {lo.tolist()} exceeds upper {hi.tolist()} at input(s) {bad}")
    return lo, hi


def _check_int(value, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ConfigError(f"{name}={value!r} must be an integer >= {minimum}")
    return int(value)


def _check_tolerance(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or not (value >= 0) or not math.isfinite(value):
        raise ConfigError(f"{name}={value!r} must be a finite number >= 0")
    return float(value)


# ---------------------------------------------------------------------------------------- problem
def _symbols(expr: ca.SX) -> set:
    return {s.element_hash() for s in ca.symvar(expr)}


def _flat_symbols(vec: ca.SX) -> list[int]:
    return [vec[i].element_hash() for i in range(vec.numel())]


class OptimalControlProblem:
    """A discrete-time optimal control problem for :class:`ILQRSolver`.

    Parameters
    ----------
    x, u : SX column vectors of symbols (state n_x, input n_u).
    x_next : SX (n_x × 1), the discrete dynamics F(x, u, p).
    running_cost : SX scalar, l(x, u, p), the cost of one step (already multiplied by Δt
        where it approximates an integral).
    terminal_cost : SX scalar φ(x, p), or None for zero.
    p : SX column of parameter symbols every expression may use (values given at solve time).
    """

    def __init__(self, x, u, x_next, running_cost, terminal_cost=None, p=None, name: str = "ocp"):
        for value, what in ((x, "x"), (u, "u")):
            if not isinstance(value, ca.SX) or value.size2() != 1 or value.numel() == 0:
                raise ModelError(f"{what} must be a non-empty SX column of symbols")
            if not all(value[i].is_symbolic() for i in range(value.numel())):
                raise ModelError(f"{what} must consist of plain SX.sym symbols")
        p = ca.SX(0, 1) if p is None else p
        if not isinstance(p, ca.SX) or (p.numel() and p.size2() != 1):
            raise ModelError("p must be an SX column of parameter symbols (or None)")
        if not all(p[i].is_symbolic() for i in range(p.numel())):
            raise ModelError("p must consist of plain SX.sym symbols")
        if not name.isidentifier():
            raise ModelError(f"name={name!r} must be an identifier")
        terminal_cost = ca.SX(0) if terminal_cost is None else terminal_cost
        for value, what in ((x_next, "x_next"), (running_cost, "running_cost"), (terminal_cost, "terminal_cost")):
            if isinstance(value, ca.MX) or not isinstance(value, (ca.SX, float, int)):
                raise ModelError(f"{what} must be an SX expression, got {type(value).__name__}")
        x_next, running_cost, terminal_cost = ca.SX(x_next), ca.SX(running_cost), ca.SX(terminal_cost)
        if x_next.shape != (x.numel(), 1):
            raise ModelError(f"x_next has shape {x_next.shape}; it must be ({x.numel()}, 1)")
        if running_cost.shape != (1, 1) or terminal_cost.shape != (1, 1):
            raise ModelError(
                f"running_cost {running_cost.shape} and terminal_cost {terminal_cost.shape} must be scalars (1, 1)"
            )
        xs, us, ps = set(_flat_symbols(x)), set(_flat_symbols(u)), set(_flat_symbols(p))
        for expr, allowed, what, hint in (
            (x_next, xs | us | ps, "x_next", "x, u or p"),
            (running_cost, xs | us | ps, "running_cost", "x, u or p"),
            (terminal_cost, xs | ps, "terminal_cost", "x or p"),
        ):
            free = [str(s) for s in ca.symvar(expr) if s.element_hash() not in allowed]
            if free:
                raise ModelError(f"{what} uses symbol(s) {free} that are not in {hint}; add them to p")
        self.x, self.u, self.p = x, u, p
        self.x_next = x_next
        self.running_cost = running_cost
        self.terminal_cost = terminal_cost
        self.name = name

    @property
    def nx(self) -> int:
        return int(self.x.numel())

    @property
    def nu(self) -> int:
        return int(self.u.numel())

    @property
    def n_p(self) -> int:
        return int(self.p.numel())

    def dynamics_function(self) -> ca.Function:
        """casadi.Function F(x, u, p) -> x_next."""
        return ca.Function(f"{self.name}_F", [self.x, self.u, self.p], [self.x_next], ["x", "u", "p"], ["x_next"])

    def cost_functions(self) -> tuple[ca.Function, ca.Function]:
        """(l(x, u, p), φ(x, p)) as casadi.Functions."""
        return (ca.Function(f"{self.name}_l", [self.x, self.u, self.p], [self.running_cost]),
                ca.Function(f"{self.name}_phi", [self.x, self.p], [self.terminal_cost]))


# ---------------------------------------------------------------------------------------- generated code
def _cholesky_solve(M: ca.SX, B: ca.SX) -> tuple[ca.SX, ca.SX]:
    """X = M⁻¹B by an unrolled Cholesky factorisation, and ok = 1 if every pivot is positive.

    A pivot counts as positive when it exceeds 1e-13 × its diagonal entry (and 1e-300); a
    failed pivot is replaced by a tiny positive number so the expression stays finite.
    """
    n = M.size1()
    L = [[None] * n for _ in range(n)]
    ok = ca.SX(1)
    for j in range(n):
        s = M[j, j]
        for q in range(j):
            s = s - L[j][q] * L[j][q]
        good = ca.logic_and(s > 1e-13 * ca.fabs(M[j, j]), s > 1e-300)
        ok = ca.logic_and(ok, good)
        d = ca.sqrt(ca.if_else(good, s, 1e-300))
        L[j][j] = d
        for i in range(j + 1, n):
            s_ij = M[i, j]
            for q in range(j):
                s_ij = s_ij - L[i][q] * L[j][q]
            L[i][j] = s_ij / d
    m = B.size2()
    Y = [[None] * m for _ in range(n)]
    for c in range(m):
        for i in range(n):
            s = B[i, c]
            for q in range(i):
                s = s - L[i][q] * Y[q][c]
            Y[i][c] = s / L[i][i]
    X = [[None] * m for _ in range(n)]
    for c in range(m):
        for i in reversed(range(n)):
            s = Y[i][c]
            for q in range(i + 1, n):
                s = s - L[q][i] * X[q][c]
            X[i][c] = s / L[i][i]
    out = ca.vertcat(*(ca.horzcat(*row) for row in X)) if m else ca.SX(n, 0)
    return out, ok


def _box_qp(Q: ca.SX, g: ca.SX, Qux: ca.SX, lo: ca.SX, hi: ca.SX):
    """Box QP min ½kᵀQk + gᵀk, lo ≤ k ≤ hi (lo ≤ 0 ≤ hi) by projected Newton; returns k, K, ok.

    Start from the clamped unconstrained minimiser; each iteration fixes the inputs at a bound
    whose gradient points outward and solves the Newton system on the others; a candidate is
    kept only if it lowers the QP objective. K is the free-subspace gain, zero on clamped rows.
    """
    n = Q.size1()
    I = ca.SX.eye(n)

    def clamp(v):
        return ca.fmin(ca.fmax(v, lo), hi)

    def objective(v):
        return ca.dot(g, v) + 0.5 * ca.dot(v, ca.mtimes(Q, v))

    def clamped_mask(v):
        grad = g + ca.mtimes(Q, v)
        eps = 1e-12
        at_lo = ca.logic_and(v <= lo + eps * (1 + ca.fabs(lo)), grad > 0)
        at_hi = ca.logic_and(v >= hi - eps * (1 + ca.fabs(hi)), grad < 0)
        return ca.logic_or(at_lo, at_hi)

    k0, ok = _cholesky_solve(Q, -g)
    k = clamp(k0)
    for _ in range(_BOX_ITERATIONS):
        free = 1 - clamped_mask(k)
        D = ca.diag(free)
        M = ca.mtimes([D, Q, D]) + I - D
        rhs = -ca.mtimes(D, g + ca.mtimes([Q, I - D, k])) + ca.mtimes(I - D, k)
        cand, ok_i = _cholesky_solve(M, rhs)
        ok = ca.logic_and(ok, ok_i)
        cand = clamp(cand)
        k = ca.if_else(objective(cand) <= objective(k), cand, k)
    free = 1 - clamped_mask(k)
    D = ca.diag(free)
    M = ca.mtimes([D, Q, D]) + I - D
    K, ok_k = _cholesky_solve(M, -ca.mtimes(D, Qux))
    return k, K, ca.logic_and(ok, ok_k)


def _backward_function(prob: OptimalControlProblem, H: int, box: bool) -> ca.Function:
    """(X, U, p, mu, lo, hi) -> (k, K, grad, pgrad, dv, status) over the whole horizon, one call."""
    nx, nu, n_p = prob.nx, prob.nu, prob.n_p
    x, u, p = prob.x, prob.u, prob.p
    Vx = ca.SX.sym("Vx", nx)
    Vxx_flat = ca.SX.sym("Vxx", nx * nx)
    lam = ca.SX.sym("lam", nx)
    mu = ca.SX.sym("mu")
    lo = ca.SX.sym("lo", nu)
    hi = ca.SX.sym("hi", nu)
    Vxx = ca.reshape(Vxx_flat, nx, nx)
    F = prob.x_next
    l = prob.running_cost
    fx = ca.jacobian(F, x)
    fu = ca.jacobian(F, u)
    lx = ca.gradient(l, x)
    lu = ca.gradient(l, u)
    Hl, _ = ca.hessian(l, ca.vertcat(x, u))
    lxx, lux, luu = Hl[:nx, :nx], Hl[nx:, :nx], Hl[nx:, nx:]
    Qx = lx + ca.mtimes(fx.T, Vx)
    Qu = lu + ca.mtimes(fu.T, Vx)
    VF = ca.mtimes(Vxx, fx)
    Qxx = lxx + ca.mtimes(fx.T, VF)
    Quu = luu + ca.mtimes([fu.T, Vxx, fu])
    Qux = lux + ca.mtimes(fu.T, VF)
    Quu_sym = 0.5 * (Quu + Quu.T)
    Quu_reg = Quu_sym + mu * ca.SX.eye(nu)
    if box:
        k, K, ok = _box_qp(Quu_reg, Qu, Qux, lo - u, hi - u)
    else:
        kK, ok = _cholesky_solve(Quu_reg, -ca.horzcat(Qu, Qux))
        k, K = kK[:, 0], kK[:, 1:]
    Vx_new = Qx + ca.mtimes([K.T, Quu_sym, k]) + ca.mtimes(K.T, Qu) + ca.mtimes(Qux.T, k)
    Vxx_new = Qxx + ca.mtimes([K.T, Quu_sym, K]) + ca.mtimes(K.T, Qux) + ca.mtimes(Qux.T, K)
    Vxx_new = 0.5 * (Vxx_new + Vxx_new.T)
    lam_new = lx + ca.mtimes(fx.T, lam)
    grad = lu + ca.mtimes(fu.T, lam)
    eps = 1e-10
    at_lo = ca.logic_and(u <= lo + eps * (1 + ca.fabs(lo)), grad > 0)
    at_hi = ca.logic_and(u >= hi - eps * (1 + ca.fabs(hi)), grad < 0)
    pgrad = ca.if_else(ca.logic_or(at_lo, at_hi), 0, grad)
    dv = ca.vertcat(ca.dot(k, Qu), 0.5 * ca.dot(k, ca.mtimes(Quu_sym, k)))
    curvature = ca.mmax(ca.diag(Quu_sym))
    shared = ca.SX.sym("shared", n_p + 1 + 2 * nu)
    sub_from = ca.vertcat(p, mu, lo, hi)
    xu = ca.SX.sym("xu", nx + nu)
    outs = [Vx_new, ca.reshape(Vxx_new, nx * nx, 1), lam_new, k, ca.reshape(K, nu * nx, 1), grad, pgrad, dv, 1 - ok,
            curvature]
    outs = ca.substitute(outs, [ca.vertcat(x, u), sub_from], [xu, shared])
    step = ca.Function(f"{prob.name}_bwd_step", [Vx, Vxx_flat, lam, xu, shared], [ca.densify(o) for o in outs])

    phi = prob.terminal_cost
    phi_x = ca.gradient(phi, x)
    phi_xx, _ = ca.hessian(phi, x)
    term = ca.Function(f"{prob.name}_phi_derivs", [x, p], [ca.densify(phi_x), ca.densify(ca.reshape(phi_xx, nx * nx, 1))])

    Xm = ca.MX.sym("X", nx, H + 1)
    Um = ca.MX.sym("U", nu, H)
    pm = ca.MX.sym("p", n_p)
    mum = ca.MX.sym("mu")
    lom = ca.MX.sym("lo", nu)
    him = ca.MX.sym("hi", nu)
    vx0, vxx0 = term(Xm[:, H], pm)
    rev = list(range(H - 1, -1, -1))
    XU = ca.vertcat(Xm[:, rev], Um[:, rev])
    S = ca.repmat(ca.vertcat(pm, mum, lom, him), 1, H)
    acc = step.mapaccum(f"{prob.name}_bwd_scan", H, 3, {})
    res = acc(vx0, vxx0, vx0, XU, S)
    k_r, K_r, g_r, pg_r, dv_r, fail_r, curv_r = res[3:]
    k_out, K_out, g_out, pg_out = (m[:, rev] for m in (k_r, K_r, g_r, pg_r))
    dv_sum = ca.sum2(dv_r)
    gnorm = ca.mmax(ca.fabs(pg_out))
    check = ca.sum1(ca.sum2(k_out)) + ca.sum1(ca.sum2(K_out)) + ca.sum1(dv_sum) + gnorm
    status = ca.vertcat(ca.mmax(fail_r), check, gnorm, ca.mmax(curv_r))
    return ca.Function(
        f"{prob.name}_backward_H{H}_{'box' if box else 'free'}",
        [Xm, Um, pm, mum, lom, him],
        [k_out, K_out, g_out, pg_out, dv_sum, status],
        ["X", "U", "p", "mu", "lo", "hi"],
        ["k", "K", "grad", "pgrad", "dv", "status"],
    )


def _forward_function(prob: OptimalControlProblem, H: int) -> ca.Function:
    """(x0, Xref, Uref, k, K, a, p, lo, hi) -> (X, U, cost, check) over the whole horizon, one call."""
    nx, nu, n_p = prob.nx, prob.nu, prob.n_p
    x, u, p = prob.x, prob.u, prob.p
    xs = ca.SX.sym("x", nx)
    ref = ca.SX.sym("ref", nx + nu + nu + nu * nx)
    shared = ca.SX.sym("shared", 1 + n_p + 2 * nu)
    x_ref, u_ref = ref[:nx], ref[nx:nx + nu]
    k = ref[nx + nu:nx + 2 * nu]
    K = ca.reshape(ref[nx + 2 * nu:], nu, nx)
    a = shared[0]
    ps = shared[1:1 + n_p]
    lo, hi = shared[1 + n_p:1 + n_p + nu], shared[1 + n_p + nu:]
    u_new = ca.fmin(ca.fmax(u_ref + a * k + ca.mtimes(K, xs - x_ref), lo), hi)
    F = ca.substitute(prob.x_next, ca.vertcat(x, u, p), ca.vertcat(xs, u_new, ps))
    l = ca.substitute(prob.running_cost, ca.vertcat(x, u, p), ca.vertcat(xs, u_new, ps))
    step = ca.Function(f"{prob.name}_fwd_step", [xs, ref, shared], [ca.densify(F), u_new, ca.densify(l)])
    phi = ca.Function(f"{prob.name}_phi", [x, p], [ca.densify(prob.terminal_cost)])

    x0 = ca.MX.sym("x0", nx)
    Xr = ca.MX.sym("Xref", nx, H + 1)
    Ur = ca.MX.sym("Uref", nu, H)
    km = ca.MX.sym("k", nu, H)
    Km = ca.MX.sym("K", nu * nx, H)
    am = ca.MX.sym("a")
    pm = ca.MX.sym("p", n_p)
    lom = ca.MX.sym("lo", nu)
    him = ca.MX.sym("hi", nu)
    REF = ca.vertcat(Xr[:, :H], Ur, km, Km)
    S = ca.repmat(ca.vertcat(am, pm, lom, him), 1, H)
    acc = step.mapaccum(f"{prob.name}_fwd_scan", H, 1, {})
    Xn, Un, ln = acc(x0, REF, S)
    X = ca.horzcat(x0, Xn)
    cost = ca.sum2(ln) + phi(Xn[:, H - 1], pm)
    check = ca.sum1(ca.sum2(X)) + ca.sum1(ca.sum2(Un)) + cost
    return ca.Function(
        f"{prob.name}_forward_H{H}",
        [x0, Xr, Ur, km, Km, am, pm, lom, him],
        [X, Un, ca.vertcat(cost, check)],
        ["x0", "Xref", "Uref", "k", "K", "a", "p", "lo", "hi"],
        ["X", "U", "cost"],
    )


def objective_function(problem: OptimalControlProblem, horizon: int) -> ca.Function:
    """(x0, U, p) -> (J, ∂J/∂U) by CasADi's reverse-mode AD through the rollout.

    Independent of the iLQR backward pass: for other optimisers (e.g. scipy's L-BFGS-B) and
    for checking the solver. ``U`` is n_u × H (the memory of an (H, n_u) C-ordered array).
    No bounds are applied.
    """
    H = _check_int(horizon, "horizon")
    nx, nu, n_p = problem.nx, problem.nu, problem.n_p
    x, u, p = problem.x, problem.u, problem.p
    step = ca.Function(f"{problem.name}_obj_step", [x, ca.vertcat(u, p)],
                       [ca.densify(problem.x_next), ca.densify(problem.running_cost)])
    phi = ca.Function(f"{problem.name}_obj_phi", [x, p], [ca.densify(problem.terminal_cost)])
    x0 = ca.MX.sym("x0", nx)
    Um = ca.MX.sym("U", nu, H)
    pm = ca.MX.sym("p", n_p)
    Xn, ln = step.mapaccum(f"{problem.name}_obj_scan", H, 1, {})(x0, ca.vertcat(Um, ca.repmat(pm, 1, H)))
    J = ca.sum2(ln) + phi(Xn[:, H - 1], pm)
    return ca.Function(f"{problem.name}_objective_H{H}", [x0, Um, pm], [J, ca.gradient(J, Um)],
                       ["x0", "U", "p"], ["J", "dJ_dU"])


class _Bound:
    """A compiled function whose inputs and outputs are bound once to fixed NumPy arrays.

    ``Function.buffer()`` evaluates with zero copies; the arrays' memory is read and written
    in place at every ``()`` call, so callers update the arrays' contents, never rebind them.
    """

    def __init__(self, fn: ca.Function, inputs: Sequence[np.ndarray], outputs: Sequence[np.ndarray]):
        self._buf, self._trigger = fn.buffer()
        self._keep = []
        for i, arr in enumerate(inputs):
            self._bind(fn, arr, fn.nnz_in(i), f"input {fn.name_in(i)}")
            self._buf.set_arg(i, memoryview(arr.reshape(-1)))
        for i, arr in enumerate(outputs):
            self._bind(fn, arr, fn.nnz_out(i), f"output {fn.name_out(i)}")
            self._buf.set_res(i, memoryview(arr.reshape(-1)))

    def _bind(self, fn, arr, size, what):
        if arr.dtype != np.float64 or not arr.flags.c_contiguous or arr.size != size:
            raise ConfigError(f"{fn.name()}: {what} needs a contiguous float64 array of {size} numbers")
        self._keep.append(arr)

    def __call__(self) -> None:
        self._trigger()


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

    def __init__(self, problem: OptimalControlProblem, horizon: int, *, max_iterations: int = 100,
                 regularisation: Regularisation | None = None, line_search: LineSearch | None = None,
                 cost_tolerance: float = 1e-9, gradient_tolerance: float = 1e-6, bounds=None,
                 bounds_mode: str = "box", compile: bool = True):
        if not isinstance(problem, OptimalControlProblem):
            raise ConfigError(f"problem must be an OptimalControlProblem, got {type(problem).__name__}")
        self.problem = problem
        self.horizon = H = _check_int(horizon, "horizon")
        self.max_iterations = _check_int(max_iterations, "max_iterations")
        if regularisation is not None and not isinstance(regularisation, Regularisation):
            raise ConfigError(f"regularisation must be a Regularisation, got {type(regularisation).__name__}")
        if line_search is not None and not isinstance(line_search, LineSearch):
            raise ConfigError(f"line_search must be a LineSearch, got {type(line_search).__name__}")
        self.regularisation = regularisation or Regularisation()
        self.line_search = line_search or LineSearch()
        self.cost_tolerance = _check_tolerance(cost_tolerance, "cost_tolerance")
        self.gradient_tolerance = _check_tolerance(gradient_tolerance, "gradient_tolerance")
        if bounds_mode not in BOUNDS_MODES:
            raise ConfigError(f"bounds_mode={bounds_mode!r} must be one of {list(BOUNDS_MODES)}")
        nx, nu, n_p = problem.nx, problem.nu, problem.n_p
        checked = check_bounds(bounds, nu)
        self.bounds = checked
        self.bounds_mode = bounds_mode
        box = checked is not None and bounds_mode == "box"
        build = compile_function if compile else (lambda f: f)
        self._bwd_fn = build(_backward_function(problem, H, box))
        self._fwd_fn = build(_forward_function(problem, H))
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
        self._backward = _Bound(self._bwd_fn, [self.X, self.U, self.p, self._mu, self.lo, self.hi],
                                [self.k, self.K, self.grad, self.pgrad, self._dv, self._status])
        self._forward = _Bound(self._fwd_fn, [self.x0, self.X, self.U, self.k, self.K, self._a, self.p, self.lo, self.hi],
                               [self._X_try, self._U_try, self._cost_try])
        self._rollout = _Bound(self._fwd_fn, [self.x0, self.X, self._U_init, self._zero_k, self._zero_K, self._zero_a,
                                              self.p, self.lo, self.hi],
                               [self._X_try, self._U_try, self._cost_try])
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
        """"cost" when the decrease is small by itself, "stalled" when μ made it small."""
        return "stalled" if self.mu > self._status[3] else "cost"

    # ------------------------------------------------------------------ public
    def solve(self, x0, U0=None, p=None, max_iterations: int | None = None) -> ILQRResult:
        """Minimise J from x0, starting from controls U0 (H × n_u, default zeros).

        ``iterations`` counts the iterations that ran a line search; a stop test that holds
        right after a backward pass ends the solve without one.
        """
        n_max = self.max_iterations if max_iterations is None else _check_int(max_iterations, "max_iterations")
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
            X=self.X.copy(), U=self.U.copy(), k=self.k.copy(),
            K=self.K.reshape(H, nx, nu).transpose(0, 2, 1).copy(),
            cost=self.cost, costs=costs, iterations=iterations, reason=reason,
            converged=reason in ("gradient", "cost"), time_s=elapsed,
            gradient_norm=self.gradient_norm, regularisation=self.mu, steps=steps,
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
    v_full = ca.vertcat(v[:sl.start], ut, v[sl.stop:])
    control = h.control_function()
    fG = ca.Function("fG", [sys.x, h.p], [sys.f, sys.G])

    def rhs(xx):
        u = control(xx, mem, v_full, h.p)[0]
        f, G = fG(xx, h.p)
        return f + ca.mtimes(G, ca.fmin(ca.fmax(u, lo), hi))

    x = sys.x
    x_next = explicit_step(rhs, x, dt, method)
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
    running_cost : SX scalar L(x) in the system's state symbols and parameters, [cost]/s.
    terminal_cost : SX scalar φ(x), [cost]; None for zero.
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

    def __init__(self, horizon: int = 100, alpha: float = 10.0, running_cost=None, terminal_cost=None,
                 max_iterations: int = 20, params=(), *, regularisation: Regularisation | None = None,
                 line_search: LineSearch | None = None, cost_tolerance: float = 1e-9,
                 gradient_tolerance: float = 1e-6, bounds=None, bounds_mode: str = "box",
                 warm_start: bool = True, initial_noise: float = 0.0, compile: bool = True):
        self.horizon = _check_int(horizon, "horizon")
        self.max_iterations = _check_int(max_iterations, "max_iterations")
        if isinstance(alpha, bool) or not isinstance(alpha, (int, float, np.number)) or not (alpha > 0) \
                or not math.isfinite(alpha):
            raise ConfigError(f"alpha={alpha!r} must be a finite number > 0 (weight of α/2‖ũ‖²)")
        self.alpha = float(alpha)
        if running_cost is None:
            raise ConfigError("running_cost is required: an SX scalar L(x) of the system's state")
        self.running_cost = scalar_cost(running_cost, "running_cost")
        self.terminal_cost = ca.SX(0) if terminal_cost is None else scalar_cost(terminal_cost, "terminal_cost")
        self.params = ParameterSet(_parameter_list(params))
        if regularisation is not None and not isinstance(regularisation, Regularisation):
            raise ConfigError(f"regularisation must be a Regularisation, got {type(regularisation).__name__}")
        if line_search is not None and not isinstance(line_search, LineSearch):
            raise ConfigError(f"line_search must be a LineSearch, got {type(line_search).__name__}")
        self.regularisation = regularisation or Regularisation()
        self.line_search = line_search or LineSearch()
        self.cost_tolerance = _check_tolerance(cost_tolerance, "cost_tolerance")
        self.gradient_tolerance = _check_tolerance(gradient_tolerance, "gradient_tolerance")
        if bounds_mode not in BOUNDS_MODES:
            raise ConfigError(f"bounds_mode={bounds_mode!r} must be one of {list(BOUNDS_MODES)}")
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
        self.initial_noise = _check_tolerance(initial_noise, "initial_noise")
        self.compile = bool(compile)

    def bind(self, hierarchy, level_index: int) -> "ILQRPolicy":
        return ILQRPolicy(self, hierarchy, level_index)

    def __repr__(self) -> str:
        return (f"ILQR(horizon={self.horizon}, alpha={self.alpha}, max_iterations={self.max_iterations}, "
                f"bounds_mode={self.bounds_mode!r})")


class ILQRPolicy(Policy):
    """Run-time state of :class:`ILQR` on one level: the compiled solver and the warm start.

    ``stats`` (one number per control step): ``iterations``, ``cost`` (J at the end of the
    solve), ``solve_ms``, ``gradient_norm``, ``regularisation`` (μ at the end), ``converged``
    (1/0) and ``stop`` (the index of the stop reason in :data:`STOP_REASONS`; the names are
    in ``policy.reasons``). ``policy.last`` is the last :class:`ILQRResult`.
    """

    def __init__(self, controller: ILQR, hierarchy, level_index: int):
        from .hierarchy import Hierarchy

        if not isinstance(hierarchy, Hierarchy):
            raise ConfigError(f"ILQR.bind needs a Hierarchy, got {type(hierarchy).__name__}")
        if not 0 <= level_index < len(hierarchy.levels):
            raise ConfigError(f"level_index={level_index} out of range; the hierarchy has {len(hierarchy.levels)} levels")
        entry = hierarchy.levels[level_index]
        if entry.external_slice is None:
            raise ConfigError(f"level {level_index + 1} ({entry.task.name}) is not external; its controller is {entry.controller!r}")
        self.controller = controller
        self.hierarchy = hierarchy
        self.level_index = level_index
        self.entry = entry
        sys = hierarchy.system
        self.nu = sys.nu
        known = {s.element_hash() for s in hierarchy.params.symbols()}
        self.cost_params = ParameterSet([par for par in controller.params if par.symbol[0].element_hash() not in known])
        allowed = set(_flat_symbols(sys.x)) | known | {s.element_hash() for s in self.cost_params.symbols()}
        for expr, what in ((controller.running_cost, "running_cost"), (controller.terminal_cost, "terminal_cost")):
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
        running = (c.running_cost + 0.5 * c.alpha * ca.sumsqr(ut)) * dt
        return OptimalControlProblem(
            h.system.x, ut, x_next, running, c.terminal_cost,
            p=ca.vertcat(q, h.p, self.cost_params.symbol), name=f"{h.name}_{self.entry.task.name}_ilqr",
        )

    def _solver(self, method: str) -> ILQRSolver:
        if method not in self._solvers:
            c = self.controller
            self._solvers[method] = ILQRSolver(
                self.problem(method), c.horizon, max_iterations=c.max_iterations,
                regularisation=c.regularisation, line_search=c.line_search, cost_tolerance=c.cost_tolerance,
                gradient_tolerance=c.gradient_tolerance, bounds=self.bounds, bounds_mode=c.bounds_mode,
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


# ---------------------------------------------------------------------------------------- benchmark
def _ilqr_level(hierarchy) -> int:
    for e in hierarchy.levels:
        if isinstance(e.controller, ILQR):
            return e.index
    raise ConfigError(f"hierarchy {hierarchy.name!r} has no ILQR level")


def bind_setup(setup, state=None, method: str | None = None) -> tuple[ILQRPolicy, np.ndarray]:
    """Bind and reset the ILQR level of a scenario ``Setup`` at its start (or ``state``).

    Returns the policy and the start state. Parameter values are the setup's, with PD
    finite-difference steps set to the setup's Δt as in :func:`nspi_sym.simulate`.
    """
    h = setup.hierarchy
    index = _ilqr_level(h)
    x0 = h.system.check_state(setup.x0 if state is None else state, "state")
    values = dict(setup.params or {})
    for e in h.levels:
        name = f"{e.task.name}.fd_dt"
        if name in h.params and name not in values:
            values[name] = setup.dt
    p = h.parameter_vector(values)
    mem = h.initial_memory(x0, p)
    policy = h.levels[index].controller.bind(h, index)
    policy.reset(x0=x0, mem=mem, t0=0.0, T=setup.T, dt=setup.dt, p=p, rng=np.random.default_rng(0),
                 method=method or setup.method, input_limits=None)
    return policy, x0


def bench_ilqr_iter(scenario: str, horizon: int = 100, repeat: int = 20, state=None, overrides=None) -> dict:
    """Time one iLQR iteration (backward pass + forward pass with line search) of the
    receding-horizon problem at the start of ``scenario``.

    Every timed iteration starts from the same trajectory (zero inputs rolled out from the
    start state), so the numbers are comparable. Returns ``median_ms`` (of ``repeat``
    iterations), ``iterations`` and ``final_cost`` of a full solve from the same start
    (up to the scenario's ``ilqr_max_iterations``), and a few details.
    """
    from . import scenarios

    horizon = _check_int(horizon, "horizon")
    repeat = _check_int(repeat, "repeat")
    sc = scenarios.get(scenario)
    values = dict(overrides or {})
    if "ilqr_horizon" in sc.parameters:
        values["ilqr_horizon"] = horizon
    setup = sc.build("ilqr", values)
    policy, x0 = bind_setup(setup, state)
    solver = policy.solver
    P = policy.P
    U0 = np.zeros((horizon, policy.nu))
    solver.start(x0, U0, P)
    solver.iterate()  # warm-up: first call pays page faults and lazy loading
    times = []
    for _ in range(repeat):
        solver.start(x0, U0, P)
        t0 = time.perf_counter()
        solver.iterate()
        times.append((time.perf_counter() - t0) * 1e3)
    res = solver.solve(x0, U0, P)
    return {
        "median_ms": float(np.median(times)),
        "iterations": int(res.iterations),
        "final_cost": float(res.cost),
        "min_ms": float(np.min(times)),
        "solve_ms": res.time_s * 1e3,
        "reason": res.reason,
        "scenario": scenario,
        "horizon": horizon,
        "repeat": repeat,
    }


# ---------------------------------------------------------------------------------------- whole problem
def simulate_whole_problem(setup, seed: int | None = 0, **options):
    """Whole-problem iLQR in closed loop (no hierarchy); see :mod:`nspi_sym.whole_problem`."""
    from .whole_problem import simulate_whole_problem as run

    return run(setup, seed=seed, **options)
