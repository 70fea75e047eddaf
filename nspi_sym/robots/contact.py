"""Contact-consistent dynamics of a floating-base robot held by some of its frames.

A :class:`~nspi_sym.robots.floating.FloatingBaseRobot` (q = (p, ξ, q_joints), v = (ν, ω, q̇_joints),
see :mod:`.floating`) touches the world at the frames of ``contacts``:

* a *point* contact (``"point"``, 3 rows) holds the frame's origin: ṗ = J_p v = 0, force
  f = (f_x, f_y, f_z) (N) in world axes at the origin;
* a *flat* contact (``"flat"``, 6 rows) holds the whole frame: (ṗ; ω) = J v = 0, wrench
  (f; m) (N; N·m), world axes, torque about the frame's origin.

J_c (n_c × n_v) stacks the rows of the frames' Jacobians (:meth:`~.robot.Robot.frame_jacobian`,
LOCAL_WORLD_ALIGNED) and J̇_c v (:meth:`~.robot.Robot.frame_acceleration_bias`) their classical
accelerations at v̇ = 0. With S = (0 I) selecting the joints (the base is not actuated), the
dynamics and the contact constraints are

    M v̇ + b = Sᵀ τ + J_cᵀ λ,    J_c v̇ + J̇_c v = a_c*,

a_c* = 0, or with Baumgarte stabilisation of the frames' drift (gains ``baumgarte = (K_p, K_d)``,
1/s² and 1/s): a_c* = −K_d J_c v − K_p e, e = (p − p*) for the position rows and
e = ½ vee(R R*ᵀ − R* Rᵀ) (world axes; sin θ times the axis, the rotation vector to first order)
for the orientation rows, p*, R* the anchors (parameters ``contact.<frame>.position`` (m) and
``contact.<frame>.orientation``, R*'s 9 entries row by row; default: the frame at ``q0``). Critical damping
of the drift is K_d = 2 ω_c, K_p = ω_c². Eliminating v̇ (Delassus matrix A = J_c M⁻¹ J_cᵀ,
symmetric positive definite when J_c has full row rank, factored by :func:`.dynamics.ltdl`):

    λ(x, τ) = −A⁻¹ (γ + J_c M⁻¹ (Sᵀ τ − b)),   γ = J̇_c v − a_c*,
    v̇       = M⁻¹ (Sᵀ τ − b) + M⁻¹ J_cᵀ λ,

affine in τ: ``ContactDynamics.system`` is ẋ = f_c(x) + G_c(x) τ with x = (q, v), f_c = (T(q) v,
v̇|_{τ=0}) and G_c = (0; (I − M⁻¹ J_cᵀ A⁻¹ J_c) M⁻¹ Sᵀ), and J_c G_c = 0: no torque changes the
contact accelerations. Contacts are bilateral here; :meth:`ContactDynamics.metrics` reports
whether the forces stay unilateral (f_n ≥ 0) and inside the friction cone (μ f_n ≥ ‖f_t‖) for a
horizontal ground (normal: the world z axis), and the CoM's margin inside the support polygon.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

import casadi as ca
import numpy as np

from nspi_sym.checks import non_negative, positive, vector
from nspi_sym.codegen.compile import compile_function
from nspi_sym.errors import ConfigError, ModelError
from nspi_sym.params import ParameterSet, parameter
from nspi_sym.system import ControlAffineSystem

from . import dynamics
from .floating import FloatingBaseRobot

CONTACT_ROWS = {"point": 3, "flat": 6}
_ROW_NAMES = ("fx", "fy", "fz", "mx", "my", "mz")
_RANK_TOL = 1e-9  # singular values below this times the largest count as zero


@dataclass(frozen=True)
class Contact:
    """The frame ``frame`` (a link of the robot) in contact: ``kind`` "point" (3 rows) or "flat" (6)."""

    frame: str
    kind: str = "point"

    @property
    def rows(self) -> int:
        return CONTACT_ROWS[self.kind]

    @property
    def row_names(self) -> list[str]:
        return [f"{self.frame}.{r}" for r in _ROW_NAMES[: self.rows]]


def close_links(robot, name: str) -> list[str]:
    """Up to five link names of ``robot`` that resemble ``name`` (for error messages)."""
    links = robot.links
    close = difflib.get_close_matches(name, links, n=5, cutoff=0.5)
    return close or [k for k in links if name.lower() in k.lower() or k.lower() in name.lower()][:5]


def contact_list(robot, contacts, who: str = "contacts") -> list[Contact]:
    """``contacts`` as :class:`Contact` s: each a frame name (a point contact), a ``(frame, kind)``
    pair or a Contact; frames must be links of ``robot``, each named once."""
    if isinstance(contacts, (str, Contact)) or (
        isinstance(contacts, tuple) and len(contacts) == 2 and contacts[1] in CONTACT_ROWS
    ):
        contacts = [contacts]
    if not isinstance(contacts, (list, tuple)) or not contacts:
        raise ConfigError(
            f"{who}={contacts!r} must be a non-empty list of frame names or (frame, kind) pairs, "
            f"e.g. ['FL_FOOT', 'FR_FOOT'] or [('left_sole_link', 'flat')]"
        )
    out = []
    for entry in contacts:
        if isinstance(entry, Contact):
            item = entry
        elif isinstance(entry, str):
            item = Contact(entry)
        elif isinstance(entry, (tuple, list)) and len(entry) == 2 and isinstance(entry[0], str):
            item = Contact(entry[0], entry[1])
        else:
            raise ConfigError(f"{who}: entry {entry!r} must be a frame name or a (frame, kind) pair")
        if item.kind not in CONTACT_ROWS:
            raise ConfigError(
                f"{who}: contact {item.frame!r} has kind={item.kind!r}; it must be one of {list(CONTACT_ROWS)} "
                f"(point: 3 force rows, flat: 6 wrench rows)"
            )
        if item.frame not in robot.links:
            raise ModelError(
                f"{who}: robot {robot.name!r} has no frame {item.frame!r}; close frame names: "
                f"{close_links(robot, item.frame)} (every link of the URDF is a frame)"
            )
        out.append(item)
    frames = [c.frame for c in out]
    repeated = sorted({f for f in frames if frames.count(f) > 1})
    if repeated:
        raise ConfigError(f"{who}: frame(s) {repeated} given more than once; name each contact frame once")
    return out


def contact_jacobian(robot, contacts: list[Contact]) -> tuple[ca.SX, ca.SX]:
    """(J_c, J̇_c v): the contacts' rows of the frame Jacobians (n_c × n_v) and classical accelerations."""
    J = [robot.frame_jacobian(c.frame)[0 : c.rows, :] for c in contacts]
    a = [robot.frame_acceleration_bias(c.frame)[0 : c.rows, :] for c in contacts]
    return ca.vertcat(*J), ca.vertcat(*a)


def dependent_rows(J: np.ndarray, names: list[str], tol: float = _RANK_TOL) -> list[str]:
    """Names of the rows of ``J`` that are (numerically) combinations of the rows before them."""
    scale = max(float(np.abs(J).max(initial=0.0)), 1.0)
    out, kept = [], np.zeros((0, J.shape[1]))
    for i, name in enumerate(names):
        trial = np.vstack([kept, J[i]])
        s = np.linalg.svd(trial, compute_uv=False)
        if s.size and s[-1] <= tol * scale:
            out.append(name)
        else:
            kept = trial
    return out


def _vee_antisymmetric(W: ca.SX) -> ca.SX:
    """vee(W − Wᵀ)/2, i.e. w with [w]× the skew part of W."""
    return 0.5 * ca.vertcat(W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1])


class ContactDynamics:
    """The contact-consistent dynamics of ``robot`` with ``contacts`` (see the module docstring).

    Parameters
    ----------
    robot : a :class:`~nspi_sym.robots.floating.FloatingBaseRobot` with inertials.
    contacts : frame names (point contacts) or ``(frame, "point" | "flat")`` pairs.
    q0 : the start configuration (n_q): J_c must have full row rank there; the Baumgarte
        anchors default to the frames' placements there. Default: ``robot.neutral()``.
    baumgarte : ``(K_p, K_d)`` (1/s², 1/s) to pull the frames back to their anchors, or None
        (a_c* = 0: the contact accelerations are zero and drift is left uncorrected).
    name : the system's name.

    Attributes: ``system`` (the control-affine system in τ, ``system.contacts`` is this object),
    ``Jc``, ``drift`` (J̇_c v), ``forces`` (λ, SX of x, τ and the anchors; :meth:`force_function` compiles it), ``contact_acceleration``
    (J_c v̇ + J̇_c v, SX), ``params`` (the anchors with Baumgarte, else empty).
    """

    def __init__(self, robot, contacts, q0=None, baumgarte=None, name: str | None = None):
        if not isinstance(robot, FloatingBaseRobot):
            raise ModelError(
                f"ContactDynamics needs a floating-base robot, got {robot!r}; build it with "
                f"Robot.from_urdf(path, floating_base=True) (a fixed base is already held by the world)"
            )
        self.robot = robot
        self.contacts = contact_list(robot, contacts)
        self.q0 = robot.neutral() if q0 is None else vector(q0, robot.nq, "q0", hint=f" ({robot.coordinate_names})")
        self.rows = sum(c.rows for c in self.contacts)
        self.row_names = [r for c in self.contacts for r in c.row_names]
        self.Jc, self.drift = contact_jacobian(robot, self.contacts)
        self._check_rank()
        try:
            torque = robot.system("torque", name=name or f"{robot.name}_contact")
        except ModelError as exc:
            raise ModelError(f"contact dynamics need the robot's masses and inertias: {exc}") from exc
        self.params = ParameterSet()
        self.gains, self.target_acceleration = self._stabilisation(baumgarte)
        self.system, self.forces = self._eliminate(torque)
        self.vdot = self.system.f[robot.nq :] + ca.mtimes(self.system.G[robot.nq :, :], self.system.u)
        self.contact_acceleration = ca.mtimes(self.Jc, self.vdot) + self.drift
        self._functions: dict = {}

    # ------------------------------------------------------------------ construction
    def _check_rank(self) -> None:
        if self.rows > self.robot.nv:
            raise ModelError(
                f"contacts {[c.frame for c in self.contacts]} have {self.rows} rows but the robot has only "
                f"n_v = {self.robot.nv} rates; use point contacts or fewer frames"
            )
        J = np.asarray(ca.Function("Jc", [self.robot.q], [self.Jc])(self.q0), dtype=float)
        bad = dependent_rows(J, self.row_names)
        if bad:
            raise ModelError(
                f"the contacts over-constrain {self.robot.name!r}: J_c has rank {self.rows - len(bad)} < {self.rows} "
                f"rows at the start state; rows {bad} depend on the rows before them (two contacts on one "
                f"rigid body, or a chain that cannot move them apart); drop those contacts or use point contacts"
            )

    def _stabilisation(self, baumgarte):
        """a_c* (SX, n_c × 1): zero, or −K_d J_c v − K_p e with anchors at the frames' placements at q0."""
        if baumgarte is None:
            return None, None
        if not isinstance(baumgarte, (tuple, list)) or len(baumgarte) != 2:
            raise ConfigError(f"baumgarte={baumgarte!r} must be None or a pair (K_p, K_d) in 1/s² and 1/s")
        kp = non_negative(baumgarte[0], "baumgarte[0]", hint=" (K_p, 1/s²)")
        kd = non_negative(baumgarte[1], "baumgarte[1]", hint=" (K_d, 1/s)")
        robot = self.robot
        frames = [robot.frame_position(c.frame) for c in self.contacts] + [
            robot.frame_rotation(c.frame) for c in self.contacts
        ]
        at_q0 = [np.asarray(v, dtype=float) for v in ca.Function("anchors", [robot.q], frames)(self.q0)]
        n = len(self.contacts)
        errors = []
        for k, c in enumerate(self.contacts):
            anchor = parameter(f"contact.{c.frame}.position", at_q0[k].ravel())
            self.params.add(anchor)
            errors.append(robot.frame_position(c.frame) - anchor.symbol)
            if c.kind == "flat":
                turn = parameter(f"contact.{c.frame}.orientation", at_q0[n + k].ravel())  # row by row
                self.params.add(turn)
                R_star = ca.reshape(turn.symbol, 3, 3).T
                errors.append(_vee_antisymmetric(ca.mtimes(robot.frame_rotation(c.frame), R_star.T)))
        return (kp, kd), -kd * ca.mtimes(self.Jc, robot.v) - kp * ca.vertcat(*errors)

    def _eliminate(self, torque: ControlAffineSystem) -> tuple[ControlAffineSystem, ca.SX]:
        robot, nq = self.robot, self.robot.nq
        a_free, B_free = torque.f[nq:], torque.G[nq:, :]
        gamma = self.drift if self.gains is None else self.drift - self.target_acceleration
        Y = robot.solve_mass_matrix(self.Jc.T)  # M⁻¹ J_cᵀ
        A = ca.mtimes(self.Jc, Y)
        chain = list(range(-1, self.rows - 1))
        L, d = dynamics.ltdl(A, chain)
        rhs = ca.horzcat(gamma + ca.mtimes(self.Jc, a_free), ca.mtimes(self.Jc, B_free))
        sol = -dynamics.ltdl_solve(L, d, chain, rhs)
        lam0, lam_tau = sol[:, 0], sol[:, 1:]
        f = ca.vertcat(torque.f[:nq], a_free + ca.mtimes(Y, lam0))
        G = ca.vertcat(torque.G[:nq, :], B_free + ca.mtimes(Y, lam_tau))
        params = ParameterSet()
        params.merge(torque.params)
        params.merge(self.params)
        system = ControlAffineSystem(
            x=torque.x, u=torque.u, f=f, G=G, q=robot.q, name=torque.name, params=params, groups=torque.groups
        )
        system.retract, system.project = torque.retract, torque.project
        system.robot, system.control, system.contacts = robot, "torque", self
        return system, lam0 + ca.mtimes(lam_tau, torque.u)

    # ------------------------------------------------------------------ evaluation
    def _function(self, key: str, outputs: list[ca.SX], names: list[str]) -> ca.Function:
        if key not in self._functions:
            s = self.system
            self._functions[key] = ca.Function(
                f"{s.name}_{key}", [s.x, s.u, s.params.symbol], outputs, ["x", "u", "p"], names
            )
        return self._functions[key]

    def force_function(self, compiled: bool = False) -> ca.Function:
        """casadi.Function (x, u, p) → λ (n_c): the contact forces (N) and moments (N·m), world axes;
        ``compiled``: as C code, built once and cached on disk (:func:`nspi_sym.codegen.compile.compile_function`)."""
        fn = self._function("contact_forces", [self.forces], ["forces"])
        return compile_function(fn) if compiled else fn

    def acceleration_function(self) -> ca.Function:
        """casadi.Function (x, u, p) → (v̇, J_c v̇ + J̇_c v)."""
        return self._function("accelerations", [self.vdot, self.contact_acceleration], ["vdot", "contact"])

    def _parameters(self, p) -> np.ndarray:
        return self.system.params.vector() if p is None else np.asarray(p, dtype=float)

    def forces_at(self, x, u, p=None) -> np.ndarray:
        """λ (n_c) at state ``x`` and joint torques ``u`` (N·m), anchors ``p`` (default: at q0)."""
        x = self.system.check_state(x)
        u = vector(u, self.system.nu, "u", hint=" (joint torques, N·m)")
        return np.asarray(self.force_function()(x, u, self._parameters(p)), dtype=float).ravel()

    # ------------------------------------------------------------------ metrics
    def normal_forces(self) -> ca.SX:
        """f_n (N, one per contact): the world-z component of each contact's force."""
        starts = np.cumsum([0] + [c.rows for c in self.contacts])[:-1]
        return ca.vertcat(*(self.forces[int(s) + 2] for s in starts))

    def friction_margins(self, mu) -> ca.SX:
        """μ f_n − ‖f_t‖ (N, one per contact), f_t = (f_x, f_y): ≥ 0 inside the friction cone.

        ``mu``: the friction coefficient, a number > 0 or an SX symbol."""
        if not isinstance(mu, ca.SX):
            mu = positive(mu, "mu", hint=" (the friction coefficient)")
        starts = np.cumsum([0] + [c.rows for c in self.contacts])[:-1]
        out = []
        for s in (int(s) for s in starts):
            out.append(mu * self.forces[s + 2] - ca.sqrt(self.forces[s] ** 2 + self.forces[s + 1] ** 2))
        return ca.vertcat(*out)

    def support_terms(self) -> ca.Function:
        """casadi.Function q → (points 2 × n_point, c 2 × 1): the point contacts' and the CoM's ground projections."""
        if "support" not in self._functions:
            robot = self.robot
            points = [robot.frame_position(c.frame)[0:2] for c in self.contacts if c.kind == "point"]
            if len(points) < 3:
                raise ModelError(
                    f"the support polygon needs 3 or more point contacts, got {len(points)} "
                    f"({[c.frame for c in self.contacts]}); a flat contact's polygon is its sole, not a frame"
                )
            self._functions["support"] = ca.Function(
                "support", [robot.q], [ca.horzcat(*points), robot.center_of_mass()[0:2]], ["q"], ["points", "com"]
            )
        return self._functions["support"]

    def support_margin(self, x) -> float:
        """The CoM's margin (m) inside the support polygon of the point contacts at state ``x``
        (:func:`support_polygon_margin`)."""
        x = self.system.check_state(x)
        points, c = (np.asarray(v, dtype=float) for v in self.support_terms()(x[: self.robot.nq]))
        return support_polygon_margin(points.T, c.ravel())

    def metrics(self, xs, us, mu, p=None) -> dict:
        """Per step of a trajectory (xs: T × n_x, us: T × n_u): ``normal_force`` (T × contacts, N),
        ``friction_margin`` (μ f_n − ‖f_t‖, N), ``support_margin`` (m, when there are 3+ point
        contacts), and their worst values ``min_normal_force``, ``min_friction_margin``,
        ``min_support_margin`` with the steps that break them (``unilateral_violations``: f_n < 0,
        ``friction_violations``: margin < 0)."""
        xs, us = np.atleast_2d(np.asarray(xs, dtype=float)), np.atleast_2d(np.asarray(us, dtype=float))
        if xs.shape[1:] != (self.system.nx,) or us.shape != (xs.shape[0], self.system.nu):
            raise ConfigError(
                f"metrics: xs has shape {xs.shape} and us {us.shape}; give T × {self.system.nx} states and "
                f"T × {self.system.nu} torques, one row per step"
            )
        mu = positive(mu, "mu", hint=" (the friction coefficient)")
        if "metrics" not in self._functions:
            s, m = self.system, ca.SX.sym("mu")
            self._functions["metrics"] = ca.Function(
                f"{s.name}_metrics",
                [s.x, s.u, s.params.symbol, m],
                [self.normal_forces(), self.friction_margins(m)],
                ["x", "u", "p", "mu"],
                ["normal", "margin"],
            )
        mapped = self._functions["metrics"].map(xs.shape[0])
        p = np.tile(self._parameters(p).reshape(-1, 1), (1, xs.shape[0]))
        out = mapped(xs.T, us.T, p, mu)
        normal, margin = (np.asarray(v, dtype=float).T for v in out)
        result = {
            "normal_force": normal,
            "friction_margin": margin,
            "min_normal_force": float(normal.min()),
            "min_friction_margin": float(margin.min()),
            "unilateral_violations": int(np.any(normal < 0, axis=1).sum()),
            "friction_violations": int(np.any(margin < 0, axis=1).sum()),
        }
        if sum(c.kind == "point" for c in self.contacts) >= 3:
            support = np.array([self.support_margin(x) for x in xs])
            result["support_margin"] = support
            result["min_support_margin"] = float(support.min())
        return result

    def __repr__(self) -> str:
        kinds = [(c.frame, c.kind) for c in self.contacts]
        return f"ContactDynamics({self.robot.name!r}, contacts={kinds}, rows={self.rows})"


def convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of 2-D ``points`` (k × 2), counter-clockwise, collinear points dropped (monotone chain)."""
    pts = sorted(map(tuple, np.asarray(points, dtype=float)))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _segment_distance(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = 0.0 if not ab.any() else float(np.clip((c - a) @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.linalg.norm(c - (a + t * ab)))


def support_polygon_margin(points, c) -> float:
    """The margin (m) of the point ``c`` (2) inside the convex hull of ``points`` (k × 2): the distance
    to the hull's boundary, positive inside, negative (minus the distance to the hull) outside.

    Inside a convex polygon with counter-clockwise vertices v_i the margin is min_i of the signed
    distances (v_{i+1} − v_i) × (c − v_i) / ‖v_{i+1} − v_i‖. A hull of fewer than three points (a
    segment or a point) has no inside: the margin is minus the distance to it.
    """
    points, c = np.asarray(points, dtype=float), np.asarray(c, dtype=float)
    if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] < 1 or c.shape != (2,):
        raise ConfigError(f"support_polygon_margin: points has shape {points.shape}, c {c.shape}; give k × 2 and 2")
    hull = convex_hull(points)
    edges = [(hull[i], hull[(i + 1) % len(hull)]) for i in range(len(hull))]
    outside = -min(_segment_distance(c, a, b) for a, b in edges)
    if len(hull) < 3:
        return outside
    signed = [((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])) / np.linalg.norm(b - a) for a, b in edges]
    return float(min(signed)) if min(signed) >= 0 else outside
