"""The PD task controller, the paper's eq. (q ddot PD).

Relative degree 2:  u_k = Λ_k⁺ (σ̈_d + K_p σ̃ + K_d dσ̃/dt − δ_k),   σ̃ = σ_d − σ.
Relative degree 1:  u_k = Λ_k⁺ (σ̇_d + K_p σ̃ − δ_k).

Targets are constant, so σ̈_d = σ̇_d = 0. dσ̃/dt is either analytic, −L_f h (exact, since
L_G h ≡ 0 for a second-order task), or the backward difference (σ̃_t − σ̃_{t−Δt})/Δt that the
authors' reference code uses (``derivative="finite_difference"``), which keeps the previous
error σ̃ as controller memory (Δt is the parameter ``{task}.fd_dt``, set to the step by
:func:`nspi_sym.simulate`). Gains are scalars, vectors (diagonal) or m × m matrices, in
1/s² (K_p) and 1/s (K_d) for second-order tasks, 1/s (K_p) for first-order ones. They become
named parameters ``{task}.kp`` / ``{task}.kd`` (a matrix stored row-major, so overriding it by
name with a nested list gives that matrix). A first-order task has no ``{task}.kd``: a nonzero
``kd`` on it is an error rather than silently ignored.

First step of the finite difference (``fd_start``): "current" (default) starts the previous
error at the current one, so the first rate is 0; "zero" starts it at 0, as the authors'
reference code does, so the first step carries a kick of K_d σ̃₀/Δt (single agent: 0.05 · 40 /
0.01 = 200 m/s² of demanded acceleration; it ends 34.329 m from the goal instead of 34.621 m).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import ConfigError
from ..hierarchy import LevelLaw
from ..params import Parameter, parameter


class PD:
    """PD task controller with gains ``kp``, ``kd``; see the module docstring."""

    external = False

    def __init__(self, kp, kd=0.0, derivative: str = "analytic", fd_start: str = "current"):
        if derivative not in ("analytic", "finite_difference"):
            raise ConfigError(f"derivative={derivative!r} must be 'analytic' or 'finite_difference'")
        if fd_start not in ("current", "zero"):
            raise ConfigError(
                f"fd_start={fd_start!r} must be 'current' (no first-step kick) or 'zero' (the reference code's kick)"
            )
        if fd_start == "zero" and derivative != "finite_difference":
            raise ConfigError("fd_start='zero' only applies to derivative='finite_difference'; give both or neither")
        self.kp = _gain_value(kp, "kp")
        self.kd = _gain_value(kd, "kd")
        self.derivative = derivative
        self.fd_start = fd_start

    def gain_parameters(self, task_name: str, dim: int) -> tuple[Parameter, Parameter]:
        """Gains as named parameters ``{task}.kp`` / ``{task}.kd``, validated against the task dimension."""
        return (_gain_parameter(self.kp, f"{task_name}.kp", dim), _gain_parameter(self.kd, f"{task_name}.kd", dim))

    def level_law(self, level, inverse, system) -> LevelLaw:
        """The PD law of ``level`` as SX (the inline-controller protocol of the hierarchy).

        u_k = Λ_a⁺ (a ⊙ (K_p σ̃ + K_d dσ̃/dt − δ)) for relative degree 2, Λ_a⁺ (a ⊙ (K_p σ̃ − δ))
        for relative degree 1, with Λ_a⁺ applied by ``inverse`` and a the level's activation.
        """
        task, terms, m = level.task, level.terms, level.task.dim
        kp_par, kd_par = self.gain_parameters(task.name, m)
        if terms.relative_degree == 1 and np.any(self.kd != 0):
            raise ConfigError(
                f"level {level.index + 1} ({task.name}): the task has relative degree 1 on system {system.name!r}, "
                f"so its PD law is first order, u = Λ⁺(K_p σ̃ − δ), with no derivative term; "
                f"kd={self.kd.tolist()} would be ignored, give kd=0"
            )
        Kp = gain_matrix(kp_par, m)
        err = level.error
        if terms.relative_degree == 1:
            return LevelLaw(inverse.apply(level.activation * (ca.mtimes(Kp, err) - level.delta)), [kp_par])
        Kd = gain_matrix(kd_par, m)
        law = LevelLaw(None, [kp_par, kd_par])
        if self.derivative == "analytic":
            err_rate = -terms.expr["hdot"]
        else:
            prev = ca.SX.sym(f"prev_err_{task.name}", m)
            fd_dt = parameter(f"{task.name}.fd_dt", 0.01)
            law.parameters.append(fd_dt)
            law.memory.append(prev)
            law.memory_next.append(err)
            law.memory_initial.append(ca.SX.zeros(m) if self.fd_start == "zero" else err)
            err_rate = (err - prev) / fd_dt.symbol
        rhs = ca.mtimes(Kp, err) + ca.mtimes(Kd, err_rate) - level.delta
        law.u = inverse.apply(level.activation * rhs)
        return law

    def __repr__(self) -> str:
        start = ", fd_start='zero'" if self.fd_start == "zero" else ""
        return f"PD(kp={self.kp.tolist()}, kd={self.kd.tolist()}, derivative={self.derivative!r}{start})"


def _gain_value(value, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{what}={value!r} must be a number, a vector or a square matrix") from None
    if arr.ndim > 2:
        raise ConfigError(f"{what} has shape {arr.shape}; give a number, a vector or a square matrix")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{what}={arr.tolist()} must be finite")
    if arr.ndim < 2 and np.any(arr < 0):
        raise ConfigError(
            f"{what}={arr.tolist()} must be >= 0: a negative gain drives the task away from its target "
            f"(units: 1/s² for K_p, 1/s for K_d of a second-order task)"
        )
    if arr.ndim == 2 and arr.shape[0] == arr.shape[1]:
        lowest = float(np.min(np.linalg.eigvalsh((arr + arr.T) / 2)))
        if lowest < -1e-12 * max(1.0, float(np.max(np.abs(arr)))):
            raise ConfigError(
                f"{what} matrix has a symmetric part with eigenvalue {lowest:.3g} < 0; a gain matrix must be "
                f"positive semidefinite (it would drive the task away from its target along that direction)"
            )
    return arr


def _gain_parameter(value: np.ndarray, name: str, dim: int) -> Parameter:
    if value.ndim == 0 or value.size == 1:
        return parameter(name, float(value.reshape(-1)[0]))
    if value.ndim == 1 and value.size == dim:
        return parameter(name, value)
    if value.ndim == 2 and value.shape == (dim, dim):
        # Row-major, like numpy's ravel(): overriding ``{name}`` with a matrix by name
        # (ParameterSet.vector ravels in C order) then gives that matrix, not its transpose.
        return parameter(name, value.reshape(-1))
    raise ConfigError(
        f"gain {name} has shape {value.shape}; the task has dimension {dim}, so give a scalar, "
        f"a vector of {dim} or a {dim}×{dim} matrix"
    )


def gain_matrix(par: Parameter, dim: int) -> ca.SX:
    """The SX gain matrix (dim × dim) of a gain parameter made by :meth:`PD.gain_parameters`."""
    if par.size == 1:
        return par.symbol * ca.SX.eye(dim)
    if par.size == dim:
        return ca.diag(par.symbol)
    return ca.reshape(par.symbol, dim, dim).T  # stored row-major: K[i, j] = p[i·dim + j]
