"""A contact-force level: the composed input changed as little as possible to keep the contact
forces inside their linearised friction cones, solved as a quadratic programme.

On contact-consistent dynamics (:class:`~nspi_sym.robots.contact.ContactDynamics`, x = (q, v),
u the joint torques, N·m) the contact forces are affine in the input, λ(x, u) = λ₀(x) + Λ_λ(x) u
(with ``torque_offset`` τ₀(x): τ = u + τ₀, as a hierarchy with gravity fed forward has it). The
linearised cones (:mod:`.contact_forces_cone`: each point contact's inscribed pyramid, each flat
contact's wrench cone, every row in N) are rows A(x) λ ≥ 0; with the normal rows f_z (N):

    u* = argmin_u ½ (u − u_h)ᵀ W (u − u_h)
         s.t.  A(x) λ(x, u) ≥ m   (friction rows, ``margin`` m, N),
               f_z(x, u) ≥ f_min  (one normal row per contact, ``min_normal``, N),
               u_min ≤ u ≤ u_max  (the controller's input limits),

where u_h is the input the hierarchy composes (clipped to its limits). In the rows' terms,
C(x) u ≥ d(x) with C = A Λ_λ and d = (m; f_min) − A (λ₀ + Λ_λ τ₀). It is the standard minimum-change
safety filter (the form of the whole-body QP controllers' force constraints): where u_h already
meets every row, u* = u_h exactly (the same array, not a solve's round-off) and the hierarchy is
unchanged; where rows are active, u* is the input nearest u_h (in W, default the identity: N·m)
that meets them, so the lower levels' effect is kept as far as the cone allows. The contacts
above it stay exact at any u (J_c G_c = 0 in the dynamics: the filter changes τ, the dynamics
hold the contacts); the task levels below lose strict priority where a row is active, as they
do at an active input limit.

The objective: W (``weight``, default I) alone makes the change the smallest in torque, which
lets any level give way first: on a standing Solo12 asked to shift its CoM faster than friction
allows, the base then pitches away and the loop diverges within 0.1 s. With ``hierarchy`` (the
levels whose input is filtered) the change is chosen in priority order instead
(:mod:`.contact_forces_priority`): first the change of level 1's task acceleration is made as
small as the cone allows, then level 2's with level 1's kept, and so on, and last ½ ΔᵀWΔ in
what is left, one QP per level that has to give way. The torques no level sees (the internal
forces of a robot on several feet) are used first, then the lowest levels. A weighted sum of the
levels' task errors (one QP) needs weights that differ by about 10³ per level for the same
effect; with five levels its Hessian's condition number is 10¹² and qpOASES fails.

The QP is CasADi's ``conic`` interface (``solver="qpoases"``, the default: qpOASES, an
active-set solver with hot starts, shipped with CasADi; ``"osqp"`` and ``"proxqp"`` also ship
with it). qpOASES is hot-started from the previous step's working set (its own memory between
calls) and given the previous solution and multipliers. Degenerate active sets, more active rows
than their rank (on a standing Solo12: both front feet at the apexes of their margin-shifted
pyramids, all faces active, 12 rows of rank 10), are where a hand-written primal–dual iteration
cycles; qpOASES handles them with its
linear-independence tests (``enableFullLITests``, on here) and, as a strictly convex QP, has a
unique u* whatever the multipliers.

Infeasible rows (more than friction and the input limits allow; ``infeasible="raise"``, the
default): a :class:`~nspi_sym.errors.ModelError` naming the state's worst row and what to change.
``infeasible="soften"``: the rows get slacks s ≥ 0, C u + s ≥ d, and the QP minimises
½ (u − u_h)ᵀ W (u − u_h) + ½ ρ ‖s‖² (ρ = ``soften_weight`` times W's largest entry): as ρ grows
this tends to the input of least violation (the smallest ‖s‖) nearest u_h; it is always feasible,
so the input is finite; ``stats["violation"]`` records ‖s‖_∞ (N).

Use: ``Controller(h, dt, input_filter=ContactForceFilter(h.system, mu=0.7, hierarchy=h))`` or
``simulate(h, ..., input_filter=...)``: the filter runs after the hierarchy at every step, on
the measured state, and the controller's recorded u and predicted state are the filtered ones.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..checks import choice, non_negative, positive
from ..codegen.background import compile_later
from ..codegen.compile import BufferedCall
from ..errors import ConfigError, ModelError
from .contact_forces_cone import cone_rows
from .contact_forces_priority import lexicographic_change

SOLVERS = ("qpoases", "osqp", "proxqp")
ACTIVE_TOL = 1e-7  # N: a row within this of its bound counts as active in the statistics
FEASIBLE_TOL = 1e-6  # N: a solution whose rows miss their bounds by more is not accepted
QPOASES_OPTIONS = {"printLevel": "none", "enableFullLITests": True, "terminationTolerance": 1e-12, "nWSR": 2000}


def contact_dynamics(system):
    """The :class:`~nspi_sym.robots.contact.ContactDynamics` of ``system`` (a ContactDynamics or a
    system with ``system.contacts``), or a clear ConfigError."""
    from ..robots.contact import ContactDynamics

    if isinstance(system, ContactDynamics):
        return system
    dyn = getattr(system, "contacts", None)
    if not isinstance(dyn, ContactDynamics):
        raise ConfigError(
            f"ContactForceFilter needs contact-consistent dynamics: a ContactDynamics or its system "
            f"(system.contacts), got {type(system).__name__} {getattr(system, 'name', '')!r}"
        )
    return dyn


class ContactForceFilter:
    """The contact-force level (module docstring) for the system of ``system`` (its ContactDynamics
    or a system with ``system.contacts`` whose x and u are the dynamics' symbols).

    Parameters
    ----------
    mu : the friction coefficient.
    margin : N, what each friction row keeps in reserve (m ≥ 0).
    min_normal : N, the least normal force of each contact (f_min ≥ 0; default: ``margin``).
    faces : the faces of each point contact's inscribed pyramid (≥ 3).
    soles : ``{frame: (forward, back, half_width)}`` (m) for the flat contacts' rectangles.
    weight : W, a number, n_u numbers (diagonal) or an n_u × n_u positive definite matrix (default I).
    torque_offset : SX of the state (n_u, N·m) when the input is u = τ − τ₀(x), else None.
    hierarchy : the hierarchy whose u is filtered: the change then goes in its levels' priority
        order (module docstring); None: the smallest change in W.
    solver : ``"qpoases"`` (default), ``"osqp"`` or ``"proxqp"`` (CasADi's conic plugins).
    infeasible : ``"raise"`` or ``"soften"`` (module docstring); ``soften_weight``: ρ / max W.
    compiled : evaluate C(x), d(x) as compiled C code (built in the background, cached on disk).

    Per call (:meth:`filter`) ``stats`` gets ``active`` (1 if the QP ran), ``active_rows``,
    ``solve_ms``, ``change`` (‖u* − u_h‖, N·m), ``min_row`` (min of C u* − d, N), ``violation`` (N)
    ``iterations`` (the solver's; 0 for a hot start whose working set still holds) and ``solver_ms``
    (the solver's own wall time, without CasADi's call from Python, which ``solve_ms`` includes).
    """

    def __init__(
        self,
        system,
        mu: float,
        *,
        margin: float = 1.0,
        min_normal: float | None = None,
        faces: int = 4,
        soles: dict | None = None,
        weight=None,
        torque_offset=None,
        hierarchy=None,
        solver: str = "qpoases",
        infeasible: str = "raise",
        soften_weight: float = 1e6,
        compiled: bool = True,
    ):
        self.dyn = dyn = contact_dynamics(system)
        s = dyn.system
        if not isinstance(system, type(dyn)) and (
            not ca.is_equal(ca.SX(system.x), s.x) or not ca.is_equal(ca.SX(system.u), s.u)
        ):
            raise ConfigError(f"system {system.name!r}: its x and u must be its contact dynamics' symbols")
        self.mu = positive(mu, "mu", hint=" (the friction coefficient)")
        self.margin = non_negative(margin, "margin", hint=" (N kept in reserve by each friction row)")
        f_min = self.margin if min_normal is None else min_normal
        self.min_normal = non_negative(f_min, "min_normal", hint=" (N, the least normal force)")
        self.solver = choice(solver, "solver", SOLVERS, hint=" (CasADi conic plugins)")
        self.infeasible = choice(infeasible, "infeasible", ("raise", "soften"))
        self.soften_weight = positive(soften_weight, "soften_weight")
        self.nu = s.nu
        self.W = weight_matrix(weight, s.nu, s.input_names)
        self.hierarchy = hierarchy
        if hierarchy is not None and hierarchy.system.nu != s.nu:
            raise ConfigError(f"hierarchy {hierarchy.name!r} has {hierarchy.system.nu} inputs; the system has {s.nu}")
        forces = dyn.forces
        if torque_offset is not None:
            offset = ca.SX(torque_offset)
            if offset.shape != (s.nu, 1):
                raise ConfigError(f"torque_offset has shape {offset.shape}; give {s.nu} joint torques (N·m) of x")
            forces = ca.substitute(forces, s.u, s.u + offset)
        cones = cone_rows(dyn, forces, self.mu, faces, soles)
        self.row_names = cones.friction_names + cones.normal_names
        rows = ca.vertcat(cones.friction, cones.normal)
        bounds = np.concatenate([np.full(cones.friction.numel(), self.margin), np.full(cones.normal.numel(), f_min)])
        self.n_rows = rows.numel()
        C = ca.jacobian(rows, s.u)
        d = ca.DM(bounds) - ca.substitute(rows, s.u, ca.SX.zeros(s.nu))
        p = s.params.symbol if hierarchy is None else hierarchy.p
        # activated, by priority; last the accelerations v̇ themselves: what no level watches moves last
        levels = [] if hierarchy is None else [e.Lambda for e in hierarchy.levels] + [s.G[dyn.robot.nq :, :]]
        self.level_dims = [int(L.size1()) for L in levels]
        try:
            fn = ca.Function(
                f"{s.name}_cone_rows",
                [s.x, p],
                [ca.densify(C), ca.densify(d), *(ca.densify(L) for L in levels)],
                ["x", "p"],
                ["C", "d", *(f"Lambda_{k + 1}" for k in range(len(levels)))],
            )
        except RuntimeError as exc:
            raise ConfigError(
                f"ContactForceFilter: the cone rows or the levels' weights depend on more than the state and the "
                f"parameters ({exc}); give the hierarchy whose system is this one"
            ) from None
        self.terms_function = fn
        self._terms = BufferedCall(compile_later(fn) if compiled else fn)
        self.reset()

    # ------------------------------------------------------------------ set-up
    def _new_solver(self) -> None:
        """A new QP solver (no working set), called through a buffer (:class:`QPBuffer`): a call
        from Python without converting its arguments, a third of the time of a call by keywords."""
        self._qp = QPBuffer(self._conic(self.nu))
        self._solver_total = 0.0
        self._uba, self._lam_x0, self._none = np.full(self.n_rows, np.inf), np.zeros(self.nu), np.zeros(0)

    def _conic(self, n: int, rows: int | None = None) -> ca.Function:
        opts = {"error_on_fail": False}
        if self.solver == "qpoases":
            opts.update(QPOASES_OPTIONS)
        elif self.solver == "osqp":
            opts["osqp"] = {"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10, "polish": True, "max_iter": 20000}
            opts["warm_start_primal"] = opts["warm_start_dual"] = True
        else:
            opts["proxqp"] = {"eps_abs": 1e-10}
            opts["warm_start_primal"] = opts["warm_start_dual"] = True
        rows = self.n_rows if rows is None else rows
        shape = {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(rows, n)}
        return ca.conic(f"contact_force_qp_{n}_{rows}", self.solver, shape, opts)

    def reset(self, params: dict | None = None, input_limits=None) -> None:
        """Start a run: the system's parameters from ``params`` (name → value; others at their
        defaults), the input limits ``(u_min, u_max)`` (None: unlimited); forgets the warm start."""
        sp = self.dyn.system.params if self.hierarchy is None else self.hierarchy.params
        self.p = sp.vector({k: v for k, v in (params or {}).items() if k in sp})
        lo, hi = (np.full(self.nu, -np.inf), np.full(self.nu, np.inf)) if input_limits is None else input_limits
        self.u_min = np.broadcast_to(np.asarray(lo, dtype=float), (self.nu,)).copy()
        self.u_max = np.broadcast_to(np.asarray(hi, dtype=float), (self.nu,)).copy()
        self._x0, self._lam0 = np.zeros(self.nu), np.zeros(self.n_rows)
        self._new_solver()  # a fresh solver: no working set from an earlier run
        self._soft = None
        self._stages: dict = {}
        keys = ("active", "active_rows", "solve_ms", "change", "min_row", "violation", "iterations", "solver_ms")
        self.stats: dict[str, list] = {k: [] for k in keys}
        self._iterations, self._solver_ms = 0, 0.0
        self.active = False

    # ------------------------------------------------------------------ per step
    def terms(self, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, d, W) at state ``x``: the rows C u ≥ d (N) on the input and the QP's weight W."""
        return self._evaluate(x)[:3]

    def levels(self, x) -> list[np.ndarray]:
        """The hierarchy's activated Λ_k at state ``x``, highest priority first (``hierarchy=``)."""
        return self._evaluate(x)[3]

    def _evaluate(self, x):
        C, d, *levels = self._terms(np.ascontiguousarray(x, dtype=float), self.p)
        Ls = [L.reshape(self.nu, m).T.copy() for L, m in zip(levels, self.level_dims)]
        return C.reshape(self.nu, self.n_rows).T.copy(), d.copy(), self.W, Ls

    def filter(self, x, u) -> np.ndarray:
        """u* (n_u) at the measured state ``x`` for the composed input ``u`` (``u`` itself, the same
        array, when every row holds; module docstring)."""
        C, d, W, levels = self._evaluate(x)
        u = np.asarray(u, dtype=float)
        slack = C @ u - d
        if np.all(slack >= 0) and np.all(u >= self.u_min) and np.all(u <= self.u_max):
            self.active = False
            self._record(0, 0, 0.0, 0.0, float(slack.min()), 0.0, 0, 0.0)
            return u
        start = time.perf_counter()
        self._iterations, self._solver_ms = 0, 0.0
        if self.hierarchy is None:
            sol = self._solve(C, d, W, u)
        else:
            sol = lexicographic_change(self._stage, C, d, W, levels, u, self.u_min, self.u_max)
            if sol is None:  # a hot start gone wrong, or infeasible: once more from cold starts
                self._stages = {}
                sol = lexicographic_change(self._stage, C, d, W, levels, u, self.u_min, self.u_max)
        violation = 0.0
        if sol is None:
            if self.infeasible == "raise":
                worst = int(np.argmin(slack))
                raise ModelError(
                    f"ContactForceFilter: no input keeps the contact forces in their cones at this state "
                    f"(the QP is infeasible; the composed input misses row {self.row_names[worst]!r} by "
                    f"{-slack[worst]:.4g} N, {int((slack < 0).sum())} rows missed); lower margin={self.margin} or "
                    f"min_normal={self.min_normal}, widen the input limits, or use infeasible='soften'"
                )
            sol, violation = self._soften(C, d, W, u)
        ms = (time.perf_counter() - start) * 1e3
        rows = C @ sol - d
        self.active = True
        change = float(np.linalg.norm(sol - u))
        self._record(
            1,
            int((rows <= ACTIVE_TOL).sum()),
            ms,
            change,
            float(rows.min()),
            violation,
            self._iterations,
            self._solver_ms,
        )
        return sol

    __call__ = filter

    def _record(self, *values) -> None:
        for key, val in zip(self.stats, values):
            self.stats[key].append(val)

    def _stage(self, key, H, g, A, lba, uba) -> np.ndarray | None:
        """One stage of :func:`.contact_forces_priority.lexicographic_change`, its solver kept per key."""
        n, rows = A.shape[1], A.shape[0]
        if key not in self._stages:
            self._stages[key] = [QPBuffer(self._conic(n, rows)), 0.0]
        qp, total = self._stages[key]
        none, zeros = np.zeros(0), np.zeros(n)
        z, _ = qp(H, g, np.ascontiguousarray(A.T), lba, uba, np.full(n, -np.inf), np.full(n, np.inf),
                  zeros, zeros, np.zeros(rows), none, none)  # fmt: skip
        stats = qp.stats()
        now = float(stats.get("t_wall_solver", np.nan))
        self._stages[key][1] = now
        self._iterations += int(stats.get("iter_count", -1))
        self._solver_ms += 1e3 * (now - total)
        return z.copy() if stats.get("success", False) and np.all(np.isfinite(z)) else None

    def _solve(self, C, d, W, u) -> np.ndarray | None:
        sol = self._solve_once(C, d, W, u)
        if sol is None:  # a hot start gone wrong, or infeasible: once more from a cold start
            self._new_solver()
            self._x0, self._lam0 = np.zeros(self.nu), np.zeros(self.n_rows)
            sol = self._solve_once(C, d, W, u)
        return sol

    def _solve_once(self, C, d, W, u) -> np.ndarray | None:
        # the conic's inputs in order: h, g, a (column-major), lba, uba, lbx, ubx, x0, lam_x0, lam_a0, q, p
        x, lam_a = self._qp(
            W, -W @ u, np.ascontiguousarray(C.T), d, self._uba, self.u_min, self.u_max,
            self._x0, self._lam_x0, self._lam0, self._none, self._none,
        )  # fmt: skip
        sol = x.copy()
        stats = self._qp.stats()
        self._iterations = int(stats.get("iter_count", -1))
        total = float(stats.get("t_wall_solver", np.nan))  # the buffer's memory sums it over its calls
        self._solver_ms, self._solver_total = 1e3 * (total - self._solver_total), total
        ok = bool(stats.get("success", False)) and np.all(np.isfinite(sol))
        if not ok or np.min(C @ sol - d) < -FEASIBLE_TOL:
            return None
        self._x0, self._lam0 = sol, lam_a.copy()
        return sol

    def _soften(self, C, d, W, u) -> tuple[np.ndarray, float]:
        n, r = self.nu, self.n_rows
        rho = self.soften_weight * float(np.abs(W).max())
        H = np.block([[W, np.zeros((n, r))], [np.zeros((r, n)), rho * np.eye(r)]])
        if self._soft is None:
            self._soft = self._conic(n + r)
        out = self._soft(
            h=H,
            g=np.concatenate([-W @ u, np.zeros(r)]),
            a=np.hstack([C, np.eye(r)]),
            lba=d,
            uba=np.inf,
            lbx=np.concatenate([self.u_min, np.zeros(r)]),
            ubx=np.concatenate([self.u_max, np.full(r, np.inf)]),
        )
        z = np.asarray(out["x"], dtype=float).ravel()
        self._iterations = int(self._soft.stats().get("iter_count", -1))
        self._solver_ms = 1e3 * float(self._soft.stats().get("t_wall_solver", np.nan))
        if not (self._soft.stats().get("success", False) and np.all(np.isfinite(z))):
            raise ModelError(
                f"ContactForceFilter: the softened QP failed at this state ({self._soft.stats().get('return_status')}); "
                f"check that the input limits are finite numbers with u_min ≤ u_max"
            )
        return z[:n], float(np.max(z[n:], initial=0.0))

    def __repr__(self) -> str:
        return (
            f"ContactForceFilter({self.dyn.system.name!r}, mu={self.mu}, margin={self.margin}, "
            f"min_normal={self.min_normal}, rows={self.n_rows}, solver={self.solver!r})"
        )


class QPBuffer:
    """A CasADi conic called through one buffer (``Function.buffer``): its inputs in order (h, g, a
    column-major, lba, uba, lbx, ubx, x0, lam_x0, lam_a0, q, p), the outputs x and lam_a; the
    buffer keeps one solver memory, so qpOASES's working set carries from one call to the next."""

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self._buf, self._trigger = fn.buffer()
        self.x, self.lam_a = np.zeros(fn.nnz_out("x")), np.zeros(fn.nnz_out("lam_a"))
        self._outs = [self.x, np.zeros(1), self.lam_a, np.zeros(fn.nnz_out("lam_x"))]
        for i, arr in enumerate(self._outs):
            self._buf.set_res(i, memoryview(arr))

    def __call__(self, *args) -> tuple[np.ndarray, np.ndarray]:
        keep = [np.ascontiguousarray(a, dtype=float).reshape(-1) for a in args]
        for i, arr in enumerate(keep):
            self._buf.set_arg(i, memoryview(arr))
        self._trigger()
        return self.x, self.lam_a

    def stats(self) -> dict:
        return self._buf.stats()


def weight_matrix(weight, n: int, names) -> np.ndarray:
    """W (n × n, symmetric positive definite) from a number, n numbers (diagonal) or a matrix."""
    if weight is None:
        return np.eye(n)
    try:
        W = np.asarray(weight, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"weight={weight!r} must be a number, {n} numbers or an {n} × {n} matrix") from None
    if W.ndim == 0 or W.size == 1:
        W = float(W.reshape(-1)[0]) * np.eye(n)
    elif W.shape == (n,):
        W = np.diag(W)
    if W.shape != (n, n) or not np.all(np.isfinite(W)) or not np.allclose(W, W.T):
        raise ConfigError(
            f"weight has shape {W.shape}; give a number, {n} numbers {list(names)} or a symmetric {n} × {n}"
        )
    if np.linalg.eigvalsh(W).min() <= 0:
        raise ConfigError("weight must be positive definite (the QP's objective ½ (u − u_h)ᵀ W (u − u_h))")
    return W
