"""Task hierarchies composed by null-space projection (the paper's Section III).

Levels 1..K in decreasing priority, each a task and its controller. The input is

    u = Σ_k N_k u_k,   N_1 = I.

Projectors (built from each task's input matrix Λ, as in the paper's examples); F_k = I − Λ_k⁺Λ_k
(with Λ_k activation-scaled, see below) is an orthogonal projector with Λ_k F_k = 0:

* ``projector="successive"`` (the paper's): N_k = N_{k−1} F_{k−1} = F_1 F_2 ⋯ F_{k−1}. Level 1 is
  protected exactly from every lower level (Λ_1 N_k = 0 for k ≥ 2), but for k ≥ 3 N_k is in
  general not a projector (F_1 F_2 idempotent only if F_1, F_2 commute) and a level j ≥ 2 is
  not protected from a level k > j: Λ_2 N_3 = Λ_2 F_1 F_2 ≠ 0 whenever level 1 is active. In
  the paper's two-agent example the spacing task moves the centroid's acceleration
  (tests/core/test_hierarchy.py pins this; docs/hierarchy.md explains it).
* ``projector="augmented"``: N_k = I − Λ̄_{k−1}⁺ Λ̄_{k−1} with Λ̄_{k−1} = [Λ_1; ...; Λ_{k−1}]
  stacked, so Λ_j N_k = 0 for every j < k: strict priority at every level. For two levels
  both coincide.

Composition: ``composition="projected"`` (the paper's) is u = Σ_k N_k u_k with each u_k computed
from level k alone, so level k's task acceleration is δ_k + Λ_k u_k plus what the levels above
do to it, Λ_k Σ_{j<k} N_j u_j, which level k does not correct. ``composition="compensated"``
(the recursive form of prioritised control: Siciliano and Slotine, ICAR 1991; the dynamically
consistent form of whole-body control with ``metric``) adds each level in the null space of the
ones above as the correction of that remainder:

    u⁽¹⁾ = u_1,   u⁽ᵏ⁾ = u⁽ᵏ⁻¹⁾ + N_k (Λ_k N_k)⁺ Λ_k (u_k − u⁽ᵏ⁻¹⁾),   u = u⁽ᴷ⁾,

so where Λ_k N_k has full row rank, Λ_k u = Λ_k u_k: the level gets the task acceleration it asked
for (strict priority is unchanged: each term lies in the range of N_k; an external u_k is v_k).

Pseudo-inverses are rank-revealing (exact, ``damping=0``) or damped (``damping=μ>0``), see
:mod:`nspi_sym.linalg`. With damping, ‖Λ_j N_k‖ ≤ μ/2 (j = 1 with the successive projector,
every j < k with the augmented one), so changing the lower levels' inputs by Δu_k moves the
active rows of δ_j + Λ_j u by at most (μ/2) Σ_{k>j} ‖Δu_k‖.

Activation (set-based tasks): with a hard 0/1 activation a = diag(a_i), a level uses Λ_a =
diag(a)Λ, u_k = Λ_a⁺ diag(a)(…) and I − Λ_a⁺Λ_a, so an inactive row contributes no input and
no projection, exactly. With a smooth activation (``Task.smooth``) the level blends instead:
u_k = Λ⁺ diag(a)(…) and factor I − P_a with P_a the layer-cake blend of the projectors onto the
rows of Λ (:func:`nspi_sym.linalg.blended_projection`): symmetric, 0 ≼ P_a ≼ I, so the factor
never amplifies the lower levels (‖I − P_a‖ ≤ 1), continuous in the state (for gradient-based
controllers), and a projector where every a_i ∈ {0, 1}; for rows that share no input it is
I − Λ⁺ diag(a) Λ. In the transition band strict priority is approximate. The augmented projector cannot blend (I − Λ̄⁺Λ̄
does not change when a row is scaled), so a smooth level above the last is refused there.

Singular points: where a level's derived terms are undefined (Λ_k, δ_k, L_f h_k or its
activation not finite, e.g. a distance task at its centre, where ∂‖p − c‖/∂p = (p − c)/‖p − c‖
is 0/0), no number is made up for them. With the exact pseudo-inverse (``damping=0``) the
level's NaN rows count as zero rows, so the level drops out there (no input, no projection);
with the damped one its NaN reaches u, and :func:`nspi_sym.simulate` stops with a
``FloatingPointError`` that names the level. Either way simulate warns
(:class:`~nspi_sym.derive.SingularTermsWarning`) once per level and simulation, with the time
and the state. (Terms are not silently zeroed: a diverging closed loop also makes them
non-finite, and must still be reported as divergence.) ``Hierarchy.defined`` is the K × 1
indicator, 1 where a level's terms are finite.

Everything is one SX expression, so the whole hierarchy evaluates as one compiled call.
A level's controller takes part in one of two ways (the protocol of
:mod:`nspi_sym.controllers.base`; the hierarchy imports no controller):

* *inline* (PD): ``controller.level_law(level, inverse, system)`` returns a :class:`LevelLaw`,
  the level's input u_k as an SX expression of the state (and of the parameters and memory it
  declares), from the level's terms (``level.error``, ``level.delta``, ``level.activation``,
  ``level.terms``) and its pseudo-inverse ``inverse`` (``inverse.apply(w)`` = Λ_a⁺ w);
* *external* (path integral, iLQR; ``controller.external = True``): their level's input u_k is a
free input ``v_k`` (n_u numbers) of the hierarchy's functions, chosen at run time; with
``task_space=True`` on the controller, u_k = (I − F_k) v_k, the part of v_k that moves σ_k
(Λ_a⁺Λ_a v_k with a hard activation, Λ⁺ diag(a) Λ v_k with a smooth one).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .codegen.derived import attach_recipe
from .derive import TaskTerms, check_derivative_form, derive
from .errors import ConfigError, DerivationError, ModelError
from .linalg import PseudoInverse, blended_projection
from .params import ParameterSet
from .system import ControlAffineSystem, size_of
from .task import Task, stack

COMPOSITIONS = ("projected", "compensated")


@dataclass
class Level:
    """One level of a hierarchy: a task (or several of equal rank, stacked) and its controller."""

    task: Task  # or a sequence of Tasks, stacked into one by __post_init__
    controller: Any

    def __post_init__(self):
        if not isinstance(self.task, Task):
            tasks = list(self.task)
            if not all(isinstance(t, Task) for t in tasks):
                raise ConfigError("Level.task must be a Task or a list of Tasks")
            self.task = stack(tasks)


def _all_finite(parts: list[ca.SX]) -> ca.SX:
    """1 where every entry of ``parts`` is finite, else 0 (SX; NaN and ±inf fail |v| < inf)."""
    ok, entries = ca.SX(1), [e for e in ca.vertsplit(ca.vertcat(*map(ca.vec, parts))) if not e.is_constant()]
    for bounded in ca.vertsplit(ca.fabs(ca.vertcat(*entries)) < np.inf) if entries else []:  # in order
        ok = ca.logic_and(ok, bounded)
    return ok


def _as_level(value, index: int) -> Level:
    """A :class:`Level` from a Level or a ``(task, controller)`` pair, or a clear error."""
    if isinstance(value, Level):
        return value
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        got = (
            f"{len(value)} elements ({', '.join(type(v).__name__ for v in value)})"
            if isinstance(value, (tuple, list))
            else type(value).__name__
        )
        raise ConfigError(
            f"level {index + 1} must be a Level or a (task, controller) pair, got {got}; "
            f"give each level as (task, controller), e.g. (tasks.position(system, target=[1, 0]), PD(1.0, 2.0))"
        )
    return Level(*value)


def _check_external_controllers_distinct(levels: list[Level]) -> None:
    """One external controller (path integral, iLQR) instance per level: each keeps its own sampler state."""
    seen: dict[int, int] = {}
    for k, lv in enumerate(levels):
        if getattr(lv.controller, "external", False):
            first = seen.setdefault(id(lv.controller), k)
            if first != k:
                raise ConfigError(
                    f"levels {first + 1} and {k + 1} share one {type(lv.controller).__name__} instance "
                    f"({lv.controller!r}); an external controller plans for one level, so create one per level"
                )


@dataclass
class LevelLaw:
    """A level input written as part of the hierarchy's SX expression (a PD law, say).

    ``u``: the level's input u_k (n_u × 1) before projection. ``parameters``: named parameters
    it introduces (gains). ``memory``/``memory_next``: controller state carried between control
    steps (SX vectors, e.g. the previous error of a finite-difference rate) and its update.
    ``memory_initial``: the memory at the start as SX of (x, p), one per ``memory`` entry; empty
    means ``memory_next`` evaluated at the start state.
    """

    u: ca.SX
    parameters: list = field(default_factory=list)
    memory: list = field(default_factory=list)
    memory_next: list = field(default_factory=list)
    memory_initial: list = field(default_factory=list)


@dataclass
class LevelTerms:
    """SX expressions of one level inside a built hierarchy."""

    index: int
    task: Task
    controller: Any
    terms: TaskTerms
    activation: ca.SX  # m × 1, entries in [0, 1]
    Lambda: ca.SX  # m × n_u, rows scaled by activation (hard) or raw (smooth)
    delta: ca.SX  # m × 1
    sigma: ca.SX  # m × 1
    error: ca.SX  # m × 1, σ_d − σ
    u: Any = None  # SX n_u × 1, the level's own input (before projection)
    N: Any = None  # SX n_u × n_u, projector applied to u
    factor: Any = None  # SX, I − Λ⁺Λ (activated), used for the levels below
    apply_factor: Any = field(default=None, repr=False)  # w -> factor @ w without forming the matrix
    external_slice: slice | None = None  # where its v_k sits in v


def _check_metric(metric, system: ControlAffineSystem) -> ca.SX | None:
    """``metric`` as an SX n_u × n_u matrix of the state and parameters, or a :class:`ConfigError`."""
    if metric is None:
        return None
    if isinstance(metric, ca.MX):
        raise ConfigError(
            "metric is an MX expression; give an SX matrix of the system's state (e.g. robot.mass_matrix())"
        )
    try:
        W = ca.SX(metric)
    except Exception:
        raise ConfigError(f"metric must be an SX n_u × n_u matrix, got {type(metric).__name__}") from None
    if W.shape != (system.nu, system.nu):
        raise ConfigError(
            f"metric has shape {W.shape}; the system has n_u = {system.nu} inputs, give {system.nu}×{system.nu}"
        )
    if ca.depends_on(W, system.u):
        raise ConfigError("metric depends on the input u; it must be a function of the state (and parameters) only")
    return W


class Hierarchy:
    """A strict-priority task hierarchy on ``system``.

    Parameters
    ----------
    system : the control-affine system.
    levels : sequence of :class:`Level` (or ``(task, controller)`` pairs), highest priority first.
    projector : "successive" (the paper's) or "augmented"; see the module docstring.
    damping : μ ≥ 0 of the damped pseudo-inverse; 0 selects the exact rank-revealing one.
    rank_tol : relative threshold below which a row counts as dependent (rank-revealing form).
    metric : optional SX n_u × n_u matrix W(x), symmetric positive definite: every pseudo-inverse
        becomes W⁻¹-weighted, Λ⁺_W = W Λᵀ(Λ W Λᵀ)⁻¹, so each level's input is the one of least
        uᵀ W⁻¹ u (see :class:`~nspi_sym.linalg.PseudoInverse`). For a torque-controlled robot
        (Λ = J M⁻¹) pass ``metric=robot.mass_matrix()``: the levels then use Khatib's dynamically
        consistent inverse and null-space projectors. Without it the torque of least norm drives
        the light joints of a redundant arm hard (the Panda diverges). Strict priority holds
        either way.
    derivatives : "jacobian" (default) or "directional", how every task's drift terms δ and J̇
        are formed (see :func:`~nspi_sym.derive.derive`): the same values to rounding;
        "directional" needs far fewer operations for robot tasks with many rows.
    composition : "projected" (default, the paper's u = Σ N_k u_k) or "compensated" (each level
        corrects what the levels above do to its task; see the module docstring).
    """

    def __init__(
        self,
        system: ControlAffineSystem,
        levels,
        projector: str = "successive",
        damping: float = 0.0,
        rank_tol: float = 1e-9,
        name: str = "hierarchy",
        metric: ca.SX | None = None,
        derivatives: str = "jacobian",
        composition: str = "projected",
    ):
        if not isinstance(system, ControlAffineSystem):
            raise ConfigError(f"system must be a ControlAffineSystem, got {type(system).__name__}")
        if isinstance(levels, (str, bytes)) or not hasattr(levels, "__iter__"):
            raise ConfigError(f"levels={levels!r} must be a list of (task, controller) pairs, highest priority first")
        if projector not in ("successive", "augmented"):
            raise ConfigError(f"projector={projector!r} must be 'successive' or 'augmented'")
        if composition not in COMPOSITIONS:
            raise ConfigError(f"composition={composition!r} must be one of {list(COMPOSITIONS)}")
        self.composition = composition
        if not (np.isfinite(damping) and damping >= 0):
            raise ConfigError(f"damping={damping!r} must be a finite number >= 0")
        if not (0 < rank_tol < 1):
            raise ConfigError(f"rank_tol={rank_tol!r} must be in (0, 1)")
        self.derivatives = check_derivative_form(derivatives)
        self.metric = _check_metric(metric, system)
        levels = [_as_level(lv, i) for i, lv in enumerate(levels)]
        if not levels:
            raise ConfigError("a hierarchy needs at least one level")
        _check_external_controllers_distinct(levels)
        self.system = system
        self.name = name
        self.projector = projector
        self.damping = float(damping)
        self.rank_tol = float(rank_tol)
        self.params = ParameterSet()
        self.params.merge(system.params)
        names = [lv.task.name for lv in levels]
        if len(set(names)) != len(names):
            raise ConfigError(f"task names must be unique within a hierarchy, got {names}")
        for lv in levels:
            self.params.merge(lv.task.params)
        if self.metric is not None:
            known = {s.element_hash() for s in ca.symvar(system.x)} | {s.element_hash() for s in self.params.symbols()}
            foreign = [str(s) for s in ca.symvar(self.metric) if s.element_hash() not in known]
            if foreign:
                raise ConfigError(
                    f"metric uses symbols {foreign} that are neither the system's state nor a declared parameter; "
                    f"build it from the system's symbols (e.g. robot.mass_matrix() of the robot the system came from)"
                )
        self.levels: list[LevelTerms] = []
        self.recipe: bytes | None = None  # what determines the hierarchy (codegen.derived.build_recipe), if known
        self._build(levels)

    # ------------------------------------------------------------------ build
    def _pinv(self, A) -> PseudoInverse:
        return PseudoInverse(A, self.damping, self.rank_tol, self.metric)

    def _build(self, levels: list[Level]) -> None:
        system = self.system
        nu = system.nu
        I = ca.SX.eye(nu)
        mem_parts: list[ca.SX] = []
        mem_next_parts: list[ca.SX] = []
        mem_initial_parts: list[ca.SX] = []
        v_parts: list[ca.SX] = []
        defined_parts: list[ca.SX] = []
        gains = []
        n_ext = 0
        for k, lv in enumerate(levels):
            task, ctrl = lv.task, lv.controller
            assert isinstance(task, Task)  # Level.__post_init__ stacks a list of tasks into one
            try:
                terms = derive(system, task.h, task.params, name=task.name, derivatives=self.derivatives)
            except DerivationError as exc:
                raise DerivationError(f"level {k + 1} (task {task.name!r}): {exc}") from None
            except ModelError as exc:
                raise ModelError(
                    f"level {k + 1} (task {task.name!r}) does not fit system {system.name!r}: {exc}. "
                    f"Was the task built for another system? Build it from this system's symbols "
                    f"(e.g. tasks.position(system, ...))"
                ) from None
            m = task.dim
            a = task.activation if task.activation is not None else ca.SX.ones(m, 1)
            sigma = terms.expr["h"]
            err = task.target - sigma
            # 1 where the level's terms are finite (0 at a singular point of h, or after overflow)
            defined_parts.append(_all_finite([terms.expr["Lambda"], terms.expr["delta"], terms.expr["hdot"], a]))
            Lam = terms.expr["Lambda"]
            delta = terms.expr["delta"]
            Lam_used = ca.mtimes(ca.diag(a), Lam)
            # hard: Λ_a⁺ of the activated rows; smooth: Λ⁺ with the rows blended by a
            inv = self._pinv(Lam if task.smooth else Lam_used)
            if task.smooth:  # I − P_a, the layer-cake blend: symmetric, a contraction for every a
                try:
                    blend, blend_apply = blended_projection(Lam, a, self._pinv, terms.expr["Lambda"])
                except ConfigError as exc:
                    raise ConfigError(f"level {k + 1} (task {task.name!r}): {exc}") from None
                factor = I - blend
                apply = (lambda B: lambda w: w - B(w))(blend_apply)
            else:
                factor = I - ca.mtimes(inv.matrix, Lam_used)
                apply = (lambda P, Ls: lambda w: w - P.apply(ca.mtimes(Ls, w)))(inv, Lam_used)
            entry = LevelTerms(k, task, ctrl, terms, a, Lam_used, delta, sigma, err)
            if getattr(ctrl, "external", False):
                self.params.merge(getattr(ctrl, "params", ParameterSet()))
                v_k = ca.SX.sym(f"v_{task.name}", nu)
                v_parts.append(v_k)
                # task_space: keep only the part of v_k that moves σ_k (I − F_k) v_k: Λ_a⁺Λ_a v_k (hard),
                # Λ⁺ diag(a) Λ v_k (smooth); with damping Λ_μ⁺Λ v_k, not exactly a projector
                entry.u = v_k - apply(v_k) if getattr(ctrl, "task_space", False) else v_k
                entry.external_slice = slice(n_ext, n_ext + nu)
                n_ext += nu
            elif callable(getattr(ctrl, "level_law", None)):
                law = ctrl.level_law(entry, inv, system)
                gains += law.parameters
                mem_parts += law.memory
                mem_next_parts += law.memory_next
                mem_initial_parts += law.memory_initial or law.memory_next
                entry.u = law.u
            else:
                raise ConfigError(
                    f"level {k + 1} ({task.name}): controller {ctrl!r} is not a PD, PathIntegral or ILQR controller "
                    f"(a custom controller has `external = True` and `bind()`, or `level_law()`; see "
                    f"nspi_sym.controllers.base)"
                )
            entry.factor = factor
            entry.apply_factor = apply
            self.levels.append(entry)
        for par in gains:
            self.params.add(par)
        if self.projector == "augmented":
            smooth = [e.task.name for e in self.levels[:-1] if e.task.smooth]
            if smooth:
                raise ConfigError(
                    f"projector='augmented' cannot blend the smooth activation of level(s) {smooth}: the "
                    f"stacked projector I − Λ̄⁺Λ̄ does not change when a row is scaled by its activation, so "
                    f"a smooth task would project wherever its activation is numerically nonzero (far outside "
                    f"its threshold) and jump where it underflows; use projector='successive' (the paper's) "
                    f"or a hard activation"
                )
        # projectors
        N = I
        stacked = []
        self._stacked_inverses: list[PseudoInverse | None] = [None]  # augmented: Λ̄_{k−1}⁺ for each level k ≥ 2
        for k, entry in enumerate(self.levels):
            if k == 0:
                entry.N = I
            elif self.projector == "successive":
                N = ca.mtimes(N, self.levels[k - 1].factor)
                entry.N = N
            else:
                stacked.append(self.levels[k - 1].Lambda)
                Lbar = ca.vertcat(*stacked)
                inv = self._pinv(Lbar)
                self._stacked_inverses.append(inv)
                entry.N = I - ca.mtimes(inv.matrix, Lbar)
        self.defined: ca.SX = ca.vertcat(*defined_parts)  # K × 1: 1 where level k's terms are finite
        self.mem: ca.SX = ca.vertcat(*mem_parts) if mem_parts else ca.SX(0, 1)
        self.mem_next: ca.SX = ca.vertcat(*mem_next_parts) if mem_next_parts else ca.SX(0, 1)
        self._mem_initial: ca.SX = ca.vertcat(*mem_initial_parts) if mem_initial_parts else ca.SX(0, 1)
        self.v: ca.SX = ca.vertcat(*v_parts) if v_parts else ca.SX(0, 1)
        self.u = self._compose_input()
        self.p = self.params.symbol
        self.xdot = system.f + ca.mtimes(system.G, self.u)
        self._functions: dict[str, ca.Function] = {}

    def _compose_input(self) -> ca.SX:
        """u = Σ_k N_k u_k, evaluated with matrix-vector products only.

        Successive: u = u_1 + F_1(u_2 + F_2(u_3 + ...)) with F_k w = w − Λ_k⁺(Λ_k w), the paper's
        nested form, which never forms the n_u × n_u projectors (O(m_k n_u) per level instead of
        O(n_u²), so a platoon's cost grows linearly with its size). Augmented: each u_k minus
        Λ̄⁺(Λ̄ u_k) with the stacked Λ̄ of the levels above. The projector matrices ``N`` of each
        level are kept for inspection.
        """
        levels = self.levels
        if self.composition == "compensated":
            u = levels[0].u
            for e in levels[1:]:
                correction = self._pinv(ca.mtimes(e.Lambda, e.N)).apply(ca.mtimes(e.Lambda, e.u - u))
                u = u + ca.mtimes(e.N, correction)
            return u
        if self.projector == "successive":
            acc = levels[-1].u
            for e in reversed(levels[:-1]):
                acc = e.u + e.apply_factor(acc)
            return acc
        u = levels[0].u
        stacked = []
        for k in range(1, len(levels)):
            stacked.append(levels[k - 1].Lambda)
            Lbar = ca.vertcat(*stacked)
            inverse = self._stacked_inverses[k]
            assert inverse is not None  # one per level k ≥ 2
            u = u + levels[k].u - inverse.apply(ca.mtimes(Lbar, levels[k].u))
        return u

    # ------------------------------------------------------------------ sizes
    n_mem = size_of("mem")
    n_v = size_of("v")

    @property
    def external_levels(self) -> list[LevelTerms]:
        return [e for e in self.levels if e.external_slice is not None]

    def level(self, name_or_index) -> LevelTerms:
        if isinstance(name_or_index, int):
            return self.levels[name_or_index]
        for e in self.levels:
            if e.task.name == name_or_index:
                return e
        raise ConfigError(f"no level with task {name_or_index!r}; tasks are {[e.task.name for e in self.levels]}")

    def with_controllers(self, controllers) -> Hierarchy:
        """The same hierarchy (system, tasks, projector, damping, metric, ...) rebuilt with the
        controllers of some levels replaced; ``controllers`` maps a level's task name or index to
        its new controller, e.g. ``h.with_controllers({"goal": PD(2.0, 3.0)})``."""
        new = {}
        for key, controller in dict(controllers).items():
            level = self.level(key)
            new[next(k for k, e in enumerate(self.levels) if e is level)] = controller
        options = ("projector", "damping", "rank_tol", "name", "metric", "derivatives", "composition")
        levels = [(e.task, new.get(k, e.controller)) for k, e in enumerate(self.levels)]
        return Hierarchy(self.system, levels, **{name: getattr(self, name) for name in options})

    @property
    def inputs(self) -> list[ca.SX]:
        """The symbolic inputs of every hierarchy function: x, mem, v, p."""
        return [self.system.x, self.mem, self.v, self.p]

    def function(self, name: str, outputs: Sequence[ca.SX], out_names: Sequence[str] | None = None) -> ca.Function:
        """A casadi.Function of (x, mem, v, p) returning ``outputs`` (dense)."""
        outs = [ca.densify(o) for o in outputs]
        return ca.Function(
            f"{self.name}_{name}",
            self.inputs,
            outs,
            ["x", "mem", "v", "p"],
            list(out_names) if out_names else [f"o{i}" for i in range(len(outs))],
        )

    def control_function(self) -> ca.Function:
        """(x, mem, v, p) -> (u, mem_next): the hierarchy's input and the PD memory update."""
        if "control" not in self._functions:
            fn = self.function("control", [self.u, self.mem_next], ["u", "mem_next"])
            self._functions["control"] = fn if self.recipe is None else attach_recipe(fn, self.recipe + b"|control")
        return self._functions["control"]

    def diagnostics_function(self) -> ca.Function:
        """(x, mem, v, p) -> (error norms per level, activation per level (max over rows), clearance, goal error)."""
        if "diag" not in self._functions:
            errs = ca.vertcat(*(ca.norm_2(e.error) for e in self.levels))
            acts = ca.vertcat(
                *(ca.mmax(e.activation) if e.activation.numel() > 1 else e.activation for e in self.levels)
            )
            clear = [e.task.clearance for e in self.levels if e.task.clearance is not None]
            clearance = ca.vertcat(*clear) if clear else ca.SX(0, 1)
            fn = self.function("diagnostics", [errs, acts, clearance], ["errors", "activation", "clearance"])
            self._functions["diag"] = fn if self.recipe is None else attach_recipe(fn, self.recipe + b"|diagnostics")
        return self._functions["diag"]

    def task_acceleration(self, level) -> ca.SX:
        """δ_k + Λ_k u: the level's task acceleration (σ̇ for first-order tasks) under the full input.

        Uses the raw Λ_k (not activation-scaled), i.e. the physical task acceleration.
        """
        e = self.level(level)
        return e.delta + ca.mtimes(e.terms.expr["Lambda"], self.u)

    def parameter_vector(self, values=None) -> np.ndarray:
        return self.params.vector(values)

    def initial_memory(self, x0, p) -> np.ndarray:
        """PD memory at the start: the current errors, so finite-difference rates start at zero
        (or what a level law's ``memory_initial`` says, e.g. zero for the reference code's kick)."""
        if self.n_mem == 0:
            return np.zeros(0)
        f = ca.Function("mem0", [self.system.x, self.p], [self._mem_initial])
        return f(x0, p).full().ravel()

    def describe(self) -> str:
        lines = [
            f"hierarchy {self.name!r} on {self.system!r}, projector={self.projector}, composition={self.composition}, damping={self.damping}"
        ]
        for e in self.levels:
            lines.append(
                f"  level {e.index + 1}: task {e.task.name!r} (dim {e.task.dim}, relative degree "
                f"{e.terms.relative_degree}) controlled by {e.controller!r}"
            )
        return "\n".join(lines)
