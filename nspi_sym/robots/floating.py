"""A URDF robot on a floating base: a free-flyer root joint, as Pinocchio's ``JointModelFreeFlyer``.

Coordinates (Pinocchio's order and conventions):

* q = (p, ξ, q_joints), n_q = n_v + 1: p (m) the root link's origin in the world, ξ = (x, y, z, w)
  a unit quaternion (vector part first) rotating base coordinates into world coordinates, then
  one coordinate per movable joint as for a fixed base;
* v = (ν, ω, q̇_joints): the base's linear velocity ν (m/s) and angular velocity ω (rad/s), both
  in base axes, then the joint rates.

The configuration's time derivative is q̇ = T(q) v with ṗ = R(ξ) ν, ξ̇ = ½ ξ ⊗ (ω, 0)
(:func:`quaternion_rate_matrix`), joints q̇_j = v_j. The systems of
:meth:`FloatingBaseRobot.system` use this q̇ in f, so ẋ = f(x) + G(x) u is an ODE on R^{n_x} whose
flow keeps ‖ξ‖. A step is taken on the manifold instead of x + Δt ẋ: :meth:`FloatingBaseRobot.integrate`
is Pinocchio's ``integrate``, q ⊕ v Δt = (M(q) · exp₆(ν Δt, ω Δt), q_joints + v_j Δt) on SE(3)
(the base placement M), and ``system.retract`` maps an increment Δx computed in R^{n_x} (e.g.
Δt·ẋ) to its tangent vector at x (ν = Rᵀ Δp, ω = 2 E(ξ)ᵀ Δξ / ‖ξ‖², exact for Δx = Δt T(q) v)
before integrating, so Euler's x ⊕ Δt ẋ is exactly (q ⊕ v Δt, v + Δt v̇). For RK4, ``system.project``
(ξ/‖ξ‖ after the classical step) keeps the order 4; see :meth:`FloatingBaseRobot.system`.

R(ξ) = I + 2 (w [u]× + [u]×²)/‖ξ‖² (u the vector part) is a rotation for any ξ ≠ 0, so every term
is defined (and smooth) near the unit sphere, e.g. at the stages of an RK4 step.

The dynamics add the base body (the root link and the links fixed to it) with a six-degree-of-
freedom joint to :mod:`.dynamics`' RNEA and CRBA (Featherstone, RBDA §9.2): b(q, v) and M(q)
are (6 + n) in Pinocchio's order, the base rows being the wrench (force; torque) in base axes.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from nspi_sym.errors import ModelError
from nspi_sym.system import ControlAffineSystem, size_of

from . import dynamics
from .kinematics import world_placements
from .robot import CONTROL_LEVELS, DEFAULT_GRAVITY, Robot
from .urdf import RobotDescription

BASE_COORDINATES = ("x", "y", "z", "qx", "qy", "qz", "qw")
BASE_RATES = ("vx", "vy", "vz", "wx", "wy", "wz")
_SMALL = 1e-6  # θ² below this: series of the exponential maps (θ ≲ 1e-3 rad)


def skew(a) -> ca.SX:
    """[a]× (3 × 3 SX) with [a]× b = a × b."""
    a = ca.SX(a)
    return ca.vertcat(ca.horzcat(0, -a[2], a[1]), ca.horzcat(a[2], 0, -a[0]), ca.horzcat(-a[1], a[0], 0))


def quaternion_rotation(xi) -> ca.SX:
    """R(ξ) for ξ = (x, y, z, w): I + 2 (w [u]× + [u]×²)/‖ξ‖², a rotation for any ξ ≠ 0."""
    xi = ca.SX(xi)
    U = skew(xi[0:3])
    return ca.SX.eye(3) + 2 * (xi[3] * U + ca.mtimes(U, U)) / ca.sumsqr(xi)


def quaternion_rate_matrix(xi) -> ca.SX:
    """E(ξ) (4 × 3) with ξ ⊗ (ω, 0) = E(ξ) ω, so ξ̇ = ½ E(ξ) ω for ω in body axes; Eᵀ E = ‖ξ‖² I."""
    xi = ca.SX(xi)
    return ca.vertcat(xi[3] * ca.SX.eye(3) + skew(xi[0:3]), -xi[0:3].T)


def quaternion_product(a, b) -> ca.SX:
    """a ⊗ b for quaternions (x, y, z, w)."""
    a, b = ca.SX(a), ca.SX(b)
    u, s, v, t = a[0:3], a[3], b[0:3], b[3]
    return ca.vertcat(s * v + t * u + ca.cross(u, v), s * t - ca.dot(u, v))


def _exp_coefficients(w: ca.SX):
    """sin(θ/2)/θ, cos(θ/2), (1 − cos θ)/θ², (θ − sin θ)/θ³ for θ = ‖w‖, with series near θ = 0."""
    t2 = ca.sumsqr(w)
    small = t2 < _SMALL
    t2s = ca.if_else(small, 1.0, t2)
    t = ca.sqrt(t2s)
    half_sin = ca.if_else(small, 0.5 - t2 / 48 + t2**2 / 3840, ca.sin(t / 2) / t)
    half_cos = ca.if_else(small, 1 - t2 / 8 + t2**2 / 384, ca.cos(t / 2))
    b = ca.if_else(small, 0.5 - t2 / 24 + t2**2 / 720, (1 - ca.cos(t)) / t2s)
    c = ca.if_else(small, 1.0 / 6 - t2 / 120 + t2**2 / 5040, (t - ca.sin(t)) / (t2s * t))
    return half_sin, half_cos, b, c


def integrate_base(p, xi, nu, omega) -> tuple[ca.SX, ca.SX]:
    """(p, ξ) ⊕ (ν, ω): the placement M · exp₆(ν, ω) (Pinocchio's free-flyer ``integrate``).

    exp₆(ν, ω) = (exp₃(ω), V(ω) ν), V = I + (1 − cos θ)/θ² [ω]× + (θ − sin θ)/θ³ [ω]×² (θ = ‖ω‖), so
    p⁺ = p + R(ξ) V ν and ξ⁺ = ξ ⊗ (sin(θ/2) ω/θ, cos(θ/2)), normalised.
    """
    p, xi, nu, omega = ca.SX(p), ca.SX(xi), ca.SX(nu), ca.SX(omega)
    half_sin, half_cos, b, c = _exp_coefficients(omega)
    W = skew(omega)
    V = ca.SX.eye(3) + b * W + c * ca.mtimes(W, W)
    p_next = p + ca.mtimes(quaternion_rotation(xi), ca.mtimes(V, nu))
    xi_next = quaternion_product(xi, ca.vertcat(half_sin * omega, half_cos))
    return p_next, xi_next / ca.norm_2(xi_next)


class FloatingBaseRobot(Robot):
    """A :class:`Robot` whose root link moves freely (see the module docstring).

    Build it with ``Robot.from_urdf(path, floating_base=True)``. :attr:`q` (n_q = n_v + 1) and
    :attr:`v` (n_v = 6 + joints) include the base; :attr:`q_joints`, :attr:`v_joints` are the joints'
    alone; the joint properties (``joint_names``, limits) describe the joints only. Jacobians are
    6 × n_v (or 3 × n_v) with respect to v, M and b are n_v, ``forward_dynamics(τ)`` takes the
    generalised force (base wrench in base axes; joint forces).
    """

    floating_base = True

    def __init__(self, description: RobotDescription, gravity=DEFAULT_GRAVITY, mimic: str = "independent"):
        if mimic != "independent":
            raise ModelError(
                f"floating_base=True supports mimic='independent' only (got mimic={mimic!r}); a mimic joint is a "
                f"joint of its own, as in Pinocchio"
            )
        super().__init__(description, gravity=gravity, mimic=mimic)
        self.q_joints, self.v_joints = self.q, self.v
        self.base_link = description.root
        qb = ca.vertcat(*(ca.SX.sym(f"q_base_{c}") for c in BASE_COORDINATES))
        vb = ca.vertcat(*(ca.SX.sym(f"v_base_{c}") for c in BASE_RATES))
        self.q = ca.vertcat(qb, self.q_joints)
        self.v = ca.vertcat(vb, self.v_joints)
        self._base_p, self._base_xi = qb[0:3], qb[3:7]
        self._base_R = quaternion_rotation(self._base_xi)
        self._base_nu, self._base_omega = vb[0:3], vb[3:6]

    # ------------------------------------------------------------------ coordinates
    nv = size_of("v")
    n_joints = size_of("q_joints")

    @property
    def coordinate_names(self) -> list[str]:
        """Names of the entries of q: the base's (x, y, z, qx, qy, qz, qw), then the joints."""
        return [f"base_{c}" for c in BASE_COORDINATES] + self.joint_names

    @property
    def rate_names(self) -> list[str]:
        """Names of the entries of v: the base's (vx, vy, vz, wx, wy, wz), then the joints."""
        return [f"base_{c}" for c in BASE_RATES] + self.joint_names

    def neutral(self) -> np.ndarray:
        """q with the base at the world origin (identity quaternion) and the joints as for a fixed base."""
        lo, hi = self.lower_limits, self.upper_limits
        q0 = np.zeros(self.n_joints)
        outside = (lo > 0) | (hi < 0)
        q0[outside] = 0.5 * (lo[outside] + hi[outside])
        return np.concatenate([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], q0])

    def base_placement(self) -> tuple[ca.SX, ca.SX]:
        """(R, p): the base (root link) frame's world orientation and position."""
        return self._base_R, self._base_p

    def configuration_rate_matrix(self, q=None) -> ca.SX:
        """T(q) (n_q × n_v) with q̇ = T(q) v: blocks R(ξ), ½ E(ξ), I (``q`` default: :attr:`q`)."""
        q = self.q if q is None else ca.SX(q)
        nj = self.n_joints
        T = ca.SX.zeros(self.nq, self.nv)
        T[0:3, 0:3] = quaternion_rotation(q[3:7])
        T[3:7, 3:6] = 0.5 * quaternion_rate_matrix(q[3:7])
        T[7:, 6:] = ca.SX.eye(nj)
        return T

    def integrate(self, q, v, dt=1.0) -> ca.SX:
        """q ⊕ v·dt (n_q × 1 SX), Pinocchio's ``integrate(model, q, v * dt)``: the base by exp₆ on SE(3),
        the joints additively (``q``, ``v``, ``dt``: SX or numbers)."""
        q, v = ca.SX(q), ca.SX(v) * dt
        p, xi = integrate_base(q[0:3], q[3:7], v[0:3], v[3:6])
        return ca.vertcat(p, xi, q[7:] + v[6:])

    def tangent(self, q, dq) -> ca.SX:
        """The tangent vector (n_v) of an increment ``dq`` (n_q) at ``q``: (Rᵀ Δp, 2 Eᵀ Δξ/‖ξ‖², Δq_j).

        The left inverse of T(q): tangent(q, T(q) w) = w for every w.
        """
        q, dq = ca.SX(q), ca.SX(dq)
        xi = q[3:7]
        nu = ca.mtimes(quaternion_rotation(xi).T, dq[0:3])
        omega = 2 * ca.mtimes(quaternion_rate_matrix(xi).T, dq[3:7]) / ca.sumsqr(xi)
        return ca.vertcat(nu, omega, dq[7:])

    # ------------------------------------------------------------------ kinematics
    def _placements(self) -> dict:
        if self._frames is None:
            coords = {j.name: qj for j, qj in zip(self._movable, self._q_full)}
            self._frames = world_placements(self.description, coords, root=(self._base_R, self._base_p))
        return self._frames

    def _root_velocity(self) -> tuple[ca.SX, ca.SX]:
        """(R ω, R ν): the moving base's angular and origin velocity in world axes."""
        R = self._base_R
        return ca.mtimes(R, self._base_omega), ca.mtimes(R, self._base_nu)

    def _base_columns(self, point: ca.SX) -> ca.SX:
        """6 × 6: (ṗ; ω) in world axes of a point fixed to the base, per unit base rate (ν, ω)."""
        R, pb = self._base_R, self._base_p
        return ca.vertcat(
            ca.horzcat(R, -ca.mtimes(skew(point - pb), R)),
            ca.horzcat(ca.SX.zeros(3, 3), R),
        )

    def frame_jacobian(self, link: str) -> ca.SX:
        """6 × n_v: rows (ṗ; ω) in world axes (LOCAL_WORLD_ALIGNED) with respect to v.

        Base columns: ν moves every frame by R ν, ω turns it about the base origin, (R ω) × (p − p_b),
        so (R, −[p − p_b]× R; 0, R); the joints' columns as for a fixed base, with world axes.
        """
        key = ("J_floating", link)
        if key not in self._cache:
            _, p = self._link(link)
            self._cache[key] = ca.horzcat(self._base_columns(p), super().frame_jacobian(link))
        return self._cache[key]

    def frame_acceleration_bias(self, link: str) -> ca.SX:
        """J̇ v (6 × 1): the frame's classical acceleration (p̈; ω̇) in world axes at v̇ = 0.

        To the joints' terms (with the base's motion in every velocity) the base adds
        R (ω × ν) + (R ω) × (ṗ − ṗ_b) to p̈ (ṗ, ṗ_b: the world velocities of the frame and the base).
        """
        key = ("Jdot_v_floating", link)
        if key not in self._cache:
            vel = self._velocities()
            w_b, pd_b = vel[self.description.root]
            pd = vel[link][1]
            extra = ca.mtimes(self._base_R, ca.cross(self._base_omega, self._base_nu)) + ca.cross(w_b, pd - pd_b)
            self._cache[key] = super().frame_acceleration_bias(link) + ca.vertcat(extra, ca.SX.zeros(3, 1))
        return self._cache[key]

    # ------------------------------------------------------------------ dynamics
    def _base_inertia(self) -> dynamics.BaseInertia:
        if "base" not in self._cache:
            base = dynamics.base_inertia(self.description, check=True)
            top = [b.joint.name for b in self._dynamic_bodies() if b.parent < 0]
            if base.mass == 0 and len(top) <= 1:
                raise ModelError(
                    f"the floating base of {self.description.name!r} (links {base.links}) has no mass and one joint "
                    f"{top} on it: turning the base against that joint moves nothing, so M(q) is singular; give the "
                    f"root link an <inertial>"
                )
            self._cache["base"] = base
        return self._cache["base"]

    def mass_matrix(self) -> ca.SX:
        """M(q), n_v × n_v, in Pinocchio's order (base ν, base ω, joints)."""
        if "M" not in self._cache:
            bodies = self._dynamic_bodies()
            self._cache["M"] = dynamics.crba_floating(bodies, self._X, self._base_inertia())
        return self._cache["M"]

    def _gravity_in_base(self) -> ca.SX:
        g = self.gravity if isinstance(self.gravity, ca.SX) else ca.SX(np.asarray(self.gravity).reshape(3, 1))
        return ca.mtimes(self._base_R.T, g)

    def inverse_dynamics(self, a) -> ca.SX:
        """τ = M(q) a + b(q, v) (n_v × 1): the base wrench (force N, torque N·m, base axes), then the joints'.

        ``a`` = v̇ (n_v): the base's spatial acceleration in base axes, then the joint accelerations.
        """
        bodies = self._dynamic_bodies()
        a = ca.SX(a)
        a_joints = [a[6 + k] for k in range(self.n_joints)]
        wrench, tau = dynamics.rnea_floating(
            bodies, self._X, self._base_inertia(), self.v[0:6], a[0:6], self._v_full, a_joints, self._gravity_in_base()
        )
        return ca.vertcat(wrench, *tau)

    def _factor(self):
        if "ltdl" not in self._cache:
            # the base's six rates as a chain, each body under its parent (the top bodies under the base)
            parents = [-1, 0, 1, 2, 3, 4] + [5 if b.parent < 0 else b.parent + 6 for b in self._dynamic_bodies()]
            L, d = dynamics.ltdl(self.mass_matrix(), parents)
            self._cache["ltdl"] = (L, d, parents)
        return self._cache["ltdl"]

    # ------------------------------------------------------------------ as a system
    def system(self, control: str = "torque", name: str | None = None) -> ControlAffineSystem:
        """The floating-base robot as a :class:`ControlAffineSystem`; q̇ = T(q) v (module docstring).

        * ``"velocity"``: x = q, u = v (base twist in base axes, joint rates), f = 0, G = T(q);
        * ``"acceleration"``: x = (q, v), u = v̇, f = (T(q) v, 0), G = (0; I);
        * ``"torque"``: x = (q, v), u = the joint forces (the base is not actuated: no contacts here),
          f = (T(q) v, −M⁻¹ b), G = (0; M⁻¹ Sᵀ) with S = (0 I) selecting the joints.

        Groups: ``"base_position"``, ``"base_orientation"`` (ξ), ``"joints"`` (indices into x) and, for
        the second-order levels, ``"base_velocity"`` (ν, ω) and ``"joint_rates"``. ``system.robot`` is
        this robot; two CasADi Functions step on the manifold (module docstring):

        * ``system.retract`` (x, dx) → x ⊕ dx: the Euler step ``retract(x, Δt ẋ)`` is exactly
          (q ⊕ v Δt, v + Δt v̇), Pinocchio's ``integrate``;
        * ``system.project`` x → x with ξ/‖ξ‖: RK4 keeps its order 4 as the classical step in R^{n_x}
          (every term is invariant to ‖ξ‖) followed by ``project`` (the projection method, Hairer,
          Lubich and Wanner, *Geometric Numerical Integration*, §IV.4). Through ``retract`` the RK4
          combination would be of order 1: it reads the world-frame Δp as a twist.
        """
        if control not in CONTROL_LEVELS:
            raise ModelError(f"control={control!r} must be one of {CONTROL_LEVELS}")
        nq, nv, nj = self.nq, self.nv, self.n_joints
        name = name or f"{self.name}_floating_{control}"
        T = self.configuration_rate_matrix()
        groups = {"base_position": [0, 1, 2], "base_orientation": [3, 4, 5, 6], "joints": list(range(7, nq))}
        if control == "velocity":
            x, u, f, G = self.q, self.v, ca.SX.zeros(nq, 1), T
        else:
            x = ca.vertcat(self.q, self.v)
            groups["base_velocity"] = list(range(nq, nq + 6))
            groups["joint_rates"] = list(range(nq + 6, nq + nv))
            if control == "acceleration":
                u = ca.vertcat(*(ca.SX.sym(f"a_{n}") for n in self.rate_names))
                lower_f, lower_G = ca.SX.zeros(nv, 1), ca.SX.eye(nv)
            else:
                u = ca.vertcat(*(ca.SX.sym(f"tau_{j}") for j in self.joint_names))
                select = ca.vertcat(ca.SX.zeros(6, nj), ca.SX.eye(nj))
                sol = self.solve_mass_matrix(ca.horzcat(self.bias_forces(), select))
                lower_f, lower_G = -sol[:, 0], sol[:, 1:]
            f = ca.vertcat(ca.mtimes(T, self.v), lower_f)
            G = ca.vertcat(ca.SX.zeros(nq, u.numel()), lower_G)
        system = ControlAffineSystem(x=x, u=u, f=f, G=G, q=self.q, name=name, params=self.params, groups=groups)
        dx = ca.SX.sym("dx", x.numel())
        q_next = self.integrate(x[0:nq], self.tangent(x[0:nq], dx[0:nq]))
        x_next = q_next if control == "velocity" else ca.vertcat(q_next, x[nq:] + dx[nq:])
        system.retract = ca.Function(f"{name}_retract", [x, dx], [x_next], ["x", "dx"], ["x_next"])
        xi = x[3:7]
        x_unit = ca.vertcat(x[0:3], xi / ca.norm_2(xi), x[7:])
        system.project = ca.Function(f"{name}_project", [x], [x_unit], ["x"], ["x_unit"])
        system.robot = self
        system.control = control
        return system

    def __repr__(self) -> str:
        return f"FloatingBaseRobot({self.description.name!r}, n_q={self.nq}, n_v={self.nv}, joints={self.joint_names})"


Robot.floating_base_class = FloatingBaseRobot
