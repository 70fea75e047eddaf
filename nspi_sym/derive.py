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

import warnings
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .errors import ConfigError, DerivationError, ModelError
from .params import ParameterSet
from .system import ControlAffineSystem

_REL_TOL = 1e-9  # an input term cancelled to this fraction of its parts counts as zero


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


def _rows_identically_zero(A: ca.SX, G: ca.SX, inputs: list[ca.SX], samples: list[list[np.ndarray]]) -> list[bool]:
    """For each row i of L = A G (A = ∂φ/∂x of some φ, so L = L_G φ): True if it is identically zero.

    Structure first: an entry that CasADi's simplification leaves structurally zero is zero.
    A structurally nonzero entry L_ik = Σ_j A_ij G_jk is zero only if at every sample it is
    below ``_REL_TOL`` times the size of its own terms, Σ_j |A_ij| |G_jk|: that is cancellation
    (sin²θ + cos²θ − 1, terms that cancel across the sum), whatever the scale of the map, so
    h = 10⁻¹³ x₁ or exp(−‖p − c‖²/8) far from c (values ~1e-22) keep their input terms. An
    entry whose terms are all exactly 0 at every sample (underflow) is taken as structure says:
    nonzero. Samples: states in [−2, 2] and at magnitudes 10⁻³..10³, parameters around their
    defaults (see :func:`_samples`).

    The samples are taken in order until every row is decided: a row all of whose entries are
    structurally zero needs none, a row with an entry that is not cancelled at some sample is
    nonzero whatever the others show (the verdicts only ever move one way), so a task whose
    input terms are structurally zero (L_G h of a configuration task) or plainly nonzero
    evaluates the probe once or not at all, with the verdict of all the samples.
    """
    L = ca.simplify(ca.mtimes(A, G))
    m, nu = L.size1(), L.size2()
    structural = [[L[i, k].is_zero() for k in range(nu)] for i in range(m)]
    free = ~np.array(structural, dtype=bool).reshape(m, nu)  # the entries the samples decide
    cancelled = np.ones((m, nu), dtype=bool)
    seen_scale = np.zeros((m, nu), dtype=bool)
    fun = ca.Function("zero_probe", inputs, [L, A, G]) if free.any() else None
    for point in samples if fun is not None else []:
        assert fun is not None  # the loop runs only then
        Lv, Av, Gv = (np.asarray(o.full(), dtype=float) for o in fun(*point))
        scale = np.abs(Av) @ np.abs(Gv)
        with np.errstate(invalid="ignore"):
            small = np.abs(Lv) <= _REL_TOL * scale
        seen_scale |= scale > 0
        cancelled &= small | ~np.isfinite(Lv)
        if np.all(~free.any(axis=1) | (free & ~cancelled).any(axis=1)):  # every row decided
            break
    rows = []
    for i in range(m):
        zero = True
        for k in range(nu):
            if structural[i][k]:
                continue
            if not (seen_scale[i, k] and cancelled[i, k]):
                zero = False
        rows.append(zero)
    return rows


def _samples(system: ControlAffineSystem, params: ParameterSet, count: int = 16) -> list[list[np.ndarray]]:
    """Probe points for :func:`_rows_identically_zero`: ``count`` states uniform in [−2, 2], as
    many with random signs and magnitudes log-uniform in [10⁻³, 10³]; parameters around their
    defaults (±0.5, then ±50 %)."""
    rng = np.random.default_rng(20240517)
    out = []
    for k in range(2 * count):
        if k < count:
            x = rng.uniform(-2.0, 2.0, system.nx)
        else:
            x = rng.choice([-1.0, 1.0], system.nx) * 10.0 ** rng.uniform(-3.0, 3.0, system.nx)
        point = [x]
        if params.size:
            base = params.vector()
            delta = rng.uniform(-0.5, 0.5, params.size) if k < count else base * rng.uniform(-0.5, 0.5, params.size)
            point.append(base + delta)
        out.append(point)
    return out


class SingularTermsWarning(RuntimeWarning):
    """A task's derived terms are undefined (NaN or ±inf) at a finite state: a singular point."""


class TermFunction:
    """One derived term as a callable ``term(x[, p])``: the ``casadi.Function`` with its inputs checked.

    Arguments of the wrong size raise a :class:`ModelError` naming the expected size, not CasADi's
    shape error. At a state where the term is undefined (a distance's gradient at its centre,
    say) the value is NaN, as CasADi computes it, and a :class:`SingularTermsWarning` names the
    term and the state; the convention the hierarchy follows there is in :mod:`nspi_sym.hierarchy`.
    Every other attribute (``call``, ``n_instructions``, ``serialize``...) is the Function's.
    """

    def __init__(self, function, system: ControlAffineSystem, params: ParameterSet):
        # the Function, or what builds it, (name, inputs, expression, input names, output name),
        # on first use: most terms are never called as functions, only their expressions used
        self._function = function
        self._system = system
        self._params = params

    @property
    def function(self) -> ca.Function:
        if not isinstance(self._function, ca.Function):
            name, inputs, value, names_in, key = self._function
            self._function = ca.Function(name, inputs, [value], names_in, [key])
        return self._function

    def __getattr__(self, name):
        if "_function" not in self.__dict__ or name.startswith("__"):  # e.g. while unpickling, before __init__ ran
            raise AttributeError(name)
        return getattr(self.function, name)

    def __repr__(self) -> str:
        return f"TermFunction({self.function.name()})"

    def __call__(self, *args):
        fn, nx, n_p = self.function, self._system.nx, self._params.size
        wanted = [("x", nx)] + ([("p", n_p)] if n_p else [])
        if len(args) != len(wanted):
            hint = f"(x, p) with p = terms.params.vector() ({self._params.names})" if n_p else "(x)"
            raise ModelError(f"{fn.name()} takes {hint}, got {len(args)} argument(s)")
        flat = []
        for arg, (what, size) in zip(args, wanted):
            try:
                arr = np.asarray(arg.full() if isinstance(arg, ca.DM) else arg, dtype=float)
            except (TypeError, ValueError):
                raise ModelError(f"{fn.name()}: {what}={arg!r} must be {size} numbers") from None
            if arr.size != size or (arr.ndim > 1 and 1 not in arr.shape):
                names = self._system.state_names if what == "x" else self._params.names
                raise ModelError(f"{fn.name()}: {what} has shape {arr.shape}; it needs {size} numbers {names}")
            flat.append(arr.reshape(-1))
        out = fn(*flat)
        if not np.all(np.isfinite(out.full())) and all(np.all(np.isfinite(a)) for a in flat):
            warnings.warn(
                f"{fn.name()} is undefined (non-finite) at x = {flat[0].tolist()}: the task map is not "
                f"differentiable there (a singular point, e.g. a distance at its centre)",
                SingularTermsWarning,
                stacklevel=2,
            )
        return out


@dataclass
class TaskTerms:
    """The derived terms of one task map on one system.

    ``J``, ``Jdot``, ``Lambda``, ``delta``, ``h``, ``hdot`` are :class:`TermFunction` objects
    (checked wrappers of ``casadi.Function``) taking the state ``x`` (and the parameter vector
    ``p`` when the task or system has parameters) and returning dense matrices: h, hdot, delta (m × 1), J, Jdot (m × n_q), Lambda (m × n_u).
    The same quantities as SX expressions are in ``expr``.
    """

    system: ControlAffineSystem
    relative_degree: int
    params: ParameterSet
    expr: dict[str, ca.SX]
    J: TermFunction = field(repr=False)
    Jdot: TermFunction = field(repr=False)
    Lambda: TermFunction = field(repr=False)
    delta: TermFunction = field(repr=False)
    h: TermFunction = field(repr=False)
    hdot: TermFunction = field(repr=False)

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


DERIVATIVE_FORMS = ("jacobian", "directional")


def check_derivative_form(derivatives) -> str:
    """``derivatives`` if it is one of :data:`DERIVATIVE_FORMS`, else a :class:`ConfigError`."""
    if derivatives not in DERIVATIVE_FORMS:
        raise ConfigError(f"derivatives={derivatives!r} must be one of {list(DERIVATIVE_FORMS)}")
    return derivatives


def derive(
    system: ControlAffineSystem,
    h,
    params: ParameterSet | None = None,
    name: str = "task",
    derivatives: str = "jacobian",
) -> TaskTerms:
    """Derive J, J̇, Λ, δ of the task map ``h`` (an SX expression of x) on ``system``.

    ``params`` declares the symbols other than states that ``h`` may use (a task's obstacle
    centre, goal...). Raises :class:`DerivationError` if h depends on u or if its relative
    degree is not 1 or 2 for every row alike.

    ``derivatives``: how the drift terms of a relative-degree-2 task are formed. "jacobian"
    (default): δ = (∂L_f h/∂x) f and J̇ = (∂vec J/∂x) f, full Jacobians times f. "directional":
    the same derivatives along f by one forward sweep (``jtimes``), without forming the Jacobian:
    for many rows on a large state (a robot's collision spheres) a fraction of the operations.
    The two agree to rounding (Λ is the same expression either way).
    """
    check_derivative_form(derivatives)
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
    samples = _samples(system, all_params)

    dh = ca.jacobian(h, x)
    Lg_h = ca.mtimes(dh, G)
    zero1 = _rows_identically_zero(dh, G, inputs, samples)
    Lf_h = ca.mtimes(dh, f)
    if not any(zero1):
        degree, delta, Lam = 1, Lf_h, Lg_h
    elif all(zero1):
        dLf_h = ca.jacobian(Lf_h, x)
        Lg_Lf_h = ca.mtimes(dLf_h, G)
        zero2 = _rows_identically_zero(dLf_h, G, inputs, samples)
        if any(zero2):
            bad = [i for i, z in enumerate(zero2) if z]
            raise DerivationError(
                f"task map {name!r}: rows {bad} have L_G h ≡ 0 and L_G L_f h ≡ 0 on system {system.name!r}, "
                f"so their relative degree is above 2 or undefined (the input never reaches them); "
                f"choose a task of the configuration that the inputs drive within two derivatives"
            )
        delta = ca.mtimes(ca.jacobian(Lf_h, x), f) if derivatives == "jacobian" else ca.jtimes(Lf_h, x, f)
        degree, Lam = 2, Lg_Lf_h
    else:
        first = [i for i, z in enumerate(zero1) if not z]
        rest = [i for i, z in enumerate(zero1) if z]
        zero_rest = _rows_identically_zero(ca.jacobian(Lf_h[rest], x), G, inputs, samples)
        unreached = [i for i, z in zip(rest, zero_rest) if z]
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
    vec_J = ca.vec(J)
    Jdot_vec = ca.mtimes(ca.jacobian(vec_J, x), f) if derivatives == "jacobian" else ca.jtimes(vec_J, x, f)
    Jdot = ca.reshape(Jdot_vec, J.size1(), J.size2())
    expr = {
        "h": ca.densify(h),
        "hdot": ca.densify(Lf_h),
        "J": ca.densify(J),
        "Jdot": ca.densify(Jdot),
        "Lambda": ca.densify(Lam),
        "delta": ca.densify(delta),
    }
    names_in = ["x"] + (["p"] if all_params.size else [])
    funcs = {
        key: TermFunction((f"{name}_{key}", inputs, value, names_in, key), system, all_params)
        for key, value in expr.items()
    }
    return TaskTerms(system=system, relative_degree=degree, params=all_params, expr=expr, **funcs)
