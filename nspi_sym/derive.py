"""Automatic derivation of a task's terms on a control-affine system.

For a task map σ = h(x) on ẋ = f(x) + G(x)u (h usually depends on the configuration q only):

* relative degree 1 (L_G h ≢ 0):  σ̇ = δ + Λu with δ = L_f h = (∂h/∂x) f and Λ = L_G h = (∂h/∂x) G;
* relative degree 2 (L_G h ≡ 0, L_G L_f h ≢ 0):  σ̈ = δ + Λu with δ = L_f² h and Λ = L_G L_f h.

Relation to the paper's Section II (σ̇ = J q̇, σ̈ = J q̈ + J̇ q̇): ``J`` = ∂h/∂q (m × n_q);
``Jdot`` = dJ/dt along the drift, Σ_i (∂J/∂x_i) f_i(x); for a second-order task on a system
whose q̇ does not depend on u, δ = J̇ q̇ + J (∂q̇/∂x) f and Λ = J (∂q̇/∂x) G, i.e. δ collects the
velocity-product terms (the paper's −J̇q̇ moved to the other side) and Λ maps inputs to
task accelerations. ``hdot`` = L_f h, which is σ̇ itself for relative degree 2.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .errors import DerivationError, ModelError
from .params import ParameterSet
from .system import ControlAffineSystem

_ZERO_TOL = 1e-12


def _free_symbols_check(system: ControlAffineSystem, expr: ca.SX, params: ParameterSet, what: str) -> None:
    if ca.depends_on(expr, system.u):
        used = [str(system.u[i]) for i in range(system.nu) if ca.depends_on(expr, system.u[i])]
        raise DerivationError(
            f"{what} depends on the input(s) {used}; a task map must be a function of the state (usually of q only)"
        )
    allowed = {system.x[i].element_hash() for i in range(system.nx)}
    allowed |= {s.element_hash() for s in params.symbols()}
    allowed |= {s.element_hash() for s in system.params.symbols()}
    free = [str(s) for s in ca.symvar(expr) if s.element_hash() not in allowed]
    if free:
        raise ModelError(
            f"{what} uses symbol(s) {free} that are neither states of system {system.name!r} nor declared "
            f"parameters; pass them as params or replace them by numbers"
        )


def _rows_identically_zero(expr: ca.SX, inputs: list[ca.SX], samples: list[list[np.ndarray]]) -> list[bool]:
    """For each row of ``expr``: True if it is zero structurally or at every sampled point."""
    expr = ca.simplify(expr)
    rows = []
    fun = ca.Function("zero_probe", inputs, [expr])
    values = [np.abs(fun(*point).full()) for point in samples]
    for i in range(expr.size1()):
        structural = all(expr[i, j].is_zero() for j in range(expr.size2()))
        numeric = all(float(np.max(v[i, :])) <= _ZERO_TOL for v in values) if expr.size2() else True
        rows.append(structural or numeric)
    return rows


@dataclass
class TaskTerms:
    """The derived terms of one task map on one system.

    ``J``, ``Jdot``, ``Lambda``, ``delta``, ``h``, ``hdot`` are ``casadi.Function`` objects taking
    the state ``x`` (and the parameter vector ``p`` when the task or system has parameters)
    and returning dense matrices: h, hdot, delta (m × 1), J, Jdot (m × n_q), Lambda (m × n_u).
    The same quantities as SX expressions are in ``expr``.
    """

    system: ControlAffineSystem
    relative_degree: int
    params: ParameterSet
    expr: dict[str, ca.SX]
    J: ca.Function = field(repr=False)
    Jdot: ca.Function = field(repr=False)
    Lambda: ca.Function = field(repr=False)
    delta: ca.Function = field(repr=False)
    h: ca.Function = field(repr=False)
    hdot: ca.Function = field(repr=False)

    @property
    def dim(self) -> int:
        return int(self.expr["h"].size1())

    def describe(self) -> str:
        """Readable listing of the derived expressions (simplified SX)."""
        lines = [f"relative degree {self.relative_degree}, dimension {self.dim}"]
        for key in ("h", "J", "Jdot", "delta", "Lambda"):
            lines.append(f"{key} = {_pretty(self.expr[key])}")
        return "\n".join(lines)


def _pretty(expr: ca.SX) -> str:
    expr = ca.simplify(expr)
    if expr.numel() == 1:
        return str(expr)
    rows = []
    for i in range(expr.size1()):
        rows.append("[" + ", ".join(str(expr[i, j]) for j in range(expr.size2())) + "]")
    return "[" + ",\n     ".join(rows) + "]"


def derive(system: ControlAffineSystem, h, params: ParameterSet | None = None, name: str = "task") -> TaskTerms:
    """Derive J, J̇, Λ, δ of the task map ``h`` (an SX expression of x) on ``system``.

    ``params`` declares the symbols other than states that ``h`` may use (a task's obstacle
    centre, goal...). Raises :class:`DerivationError` if h depends on u or if its relative
    degree is not 1 or 2 for every row alike.
    """
    if not isinstance(system, ControlAffineSystem):
        raise ModelError(f"system must be a ControlAffineSystem, got {type(system).__name__}")
    params = params if params is not None else ParameterSet()
    if isinstance(h, ca.MX):
        raise ModelError("h is an MX expression; build task maps from the system's SX symbols")
    try:
        h = ca.SX(h)
    except Exception as exc:
        raise ModelError(f"h must be an SX expression of the state, got {type(h).__name__}") from exc
    if h.size2() != 1:
        if h.size1() == 1:
            h = h.T
        else:
            raise ModelError(f"h has shape {h.shape}; a task map must be a column vector (m × 1)")
    if h.numel() == 0:
        raise ModelError("h is empty; a task map needs at least one component")
    _free_symbols_check(system, h, params, f"task map {name!r}")

    all_params = ParameterSet()
    all_params.merge(system.params)
    all_params.merge(params)
    x, f, G = system.x, system.f, system.G
    inputs = [x] + ([all_params.symbol] if all_params.size else [])
    rng = np.random.default_rng(20240517)
    samples = []
    for _ in range(16):
        point = [rng.uniform(-2.0, 2.0, system.nx)]
        if all_params.size:
            point.append(all_params.vector() + rng.uniform(-0.5, 0.5, all_params.size))
        samples.append(point)

    dh = ca.jacobian(h, x)
    Lg_h = ca.mtimes(dh, G)
    zero1 = _rows_identically_zero(Lg_h, inputs, samples)
    Lf_h = ca.mtimes(dh, f)
    if not any(zero1):
        degree, delta, Lam = 1, Lf_h, Lg_h
    elif all(zero1):
        Lg_Lf_h = ca.mtimes(ca.jacobian(Lf_h, x), G)
        zero2 = _rows_identically_zero(Lg_Lf_h, inputs, samples)
        if any(zero2):
            bad = [i for i, z in enumerate(zero2) if z]
            raise DerivationError(
                f"task map {name!r}: rows {bad} have L_G h ≡ 0 and L_G L_f h ≡ 0 on system {system.name!r}, "
                f"so their relative degree is above 2 or undefined (the input never reaches them); "
                f"choose a task of the configuration that the inputs drive within two derivatives"
            )
        degree, delta, Lam = 2, ca.mtimes(ca.jacobian(Lf_h, x), f), Lg_Lf_h
    else:
        first = [i for i, z in enumerate(zero1) if not z]
        rest = [i for i, z in enumerate(zero1) if z]
        Lg_Lf_rest = ca.mtimes(ca.jacobian(Lf_h[rest], x), G)
        unreached = [i for i, z in zip(rest, _rows_identically_zero(Lg_Lf_rest, inputs, samples)) if z]
        if unreached:
            raise DerivationError(
                f"task map {name!r}: rows {unreached} have L_G h ≡ 0 and L_G L_f h ≡ 0 on system "
                f"{system.name!r}, so their relative degree is above 2 or undefined (the input never reaches "
                f"them); rows {first} have relative degree 1"
            )
        raise DerivationError(
            f"task map {name!r}: rows {first} have relative degree 1 and the others 2 on system "
            f"{system.name!r}; split them into separate tasks of one relative degree each"
        )

    J = ca.jacobian(h, system.q)
    Jdot = ca.reshape(ca.mtimes(ca.jacobian(ca.vec(J), x), f), J.size1(), J.size2())
    expr = {
        "h": ca.densify(h),
        "hdot": ca.densify(Lf_h),
        "J": ca.densify(J),
        "Jdot": ca.densify(Jdot),
        "Lambda": ca.densify(Lam),
        "delta": ca.densify(delta),
    }
    names_in = ["x"] + (["p"] if all_params.size else [])
    funcs = {key: ca.Function(f"{name}_{key}", inputs, [value], names_in, [key]) for key, value in expr.items()}
    return TaskTerms(system=system, relative_degree=degree, params=all_params, expr=expr, **funcs)
