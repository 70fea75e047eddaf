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

Modules, along the data's path:

* :mod:`.problem`: the problem's definition and the solver's options (regularisation
  schedule, line search, bounds);
* :mod:`.passes`: the generated backward and forward passes (CasADi SX functions over the
  whole horizon);
* :mod:`.solver`: :class:`ILQRSolver`, the iteration loop around the compiled passes;
* :mod:`.level`: :class:`ILQR`, the hierarchy level controller on a receding horizon.
"""

from .level import ILQR, ILQRPolicy, hierarchy_model
from .passes import objective_function
from .problem import BOUNDS_MODES, STOP_REASONS, LineSearch, OptimalControlProblem, Regularisation, check_bounds
from .solver import STAT_KEYS, ILQRResult, ILQRSolver, record_stats

__all__ = [
    "BOUNDS_MODES",
    "ILQR",
    "ILQRPolicy",
    "ILQRResult",
    "ILQRSolver",
    "LineSearch",
    "OptimalControlProblem",
    "Regularisation",
    "STAT_KEYS",
    "STOP_REASONS",
    "check_bounds",
    "hierarchy_model",
    "objective_function",
    "record_stats",
]
