"""A URDF robot as symbolic kinematics and dynamics, and as a :class:`ControlAffineSystem`.

``Robot.from_urdf(path_or_xml)`` parses the file once (no meshes, no network). Its movable
joints (revolute, continuous, prismatic; one coordinate each, rad or m) form q in depth-first
tree order; v = q̇. Every quantity is an SX expression of q (and v):

* ``frame_position(link)``, ``frame_rotation(link)``: world placement of any link's frame;
* ``frame_jacobian(link)``: 6 × n, rows (ṗ; ω) in world axes (Pinocchio's LOCAL_WORLD_ALIGNED);
* ``frame_acceleration_bias(link)``: J̇ v, the frame's classical acceleration (p̈; ω̇) at q̈ = 0;
* ``mass_matrix()``: M(q), ``bias_forces()``: b(q, v) = C(q, v) v + g(q), ``forward_dynamics(τ)``:
  q̈ = M⁻¹(τ − b) through an LᵀDL factorisation of M, never a symbolic inverse.

``system(control)`` is the robot as ẋ = f(x) + G(x) u:

* ``"velocity"``: x = q, u = q̇;                f = 0,             G = I;
* ``"acceleration"``: x = (q, v), u = q̈;        f = (v, 0),        G = (0; I);
* ``"torque"``: x = (q, v), u = τ (N·m or N);   f = (v, −M⁻¹ b),   G = (0; M⁻¹).

Mimic joints: by default (``mimic="independent"``, as Pinocchio) a mimic joint is a joint of
its own with its own coordinate. With ``mimic="follow"`` it has no coordinate:
q_j = multiplier · q_leader + offset, and the dynamics are reduced to the leaders' coordinates,
M = Sᵀ M_full S, b = Sᵀ b_full with S = ∂q_full/∂q.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping

import casadi as ca
import numpy as np

from nspi_sym.errors import ModelError
from nspi_sym.params import Parameter, ParameterSet
from nspi_sym.system import ControlAffineSystem, size_of

from . import dynamics
from .com import center_of_mass_terms
from .kinematics import joint_motion_numeric, world_placements
from .spheres import link_spheres
from .urdf import Joint, Limits, RobotDescription, parse_urdf

CONTROL_LEVELS = ("velocity", "acceleration", "torque")
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)


def _lock(description: RobotDescription, locked: Mapping[str, float]) -> RobotDescription:
    """A copy of ``description`` whose joints in ``locked`` are fixed at the given values."""
    movable = {j.name: j for j in description.joints if j.movable}
    known = {j.name for j in description.joints}
    joints = []
    for name, value in locked.items():
        if name not in known:
            raise ModelError(f"locked_joints: {name!r} is not a joint of the robot; movable joints are {list(movable)}")
        if name not in movable:
            raise ModelError(
                f"locked_joints: joint {name!r} is already fixed; lock only movable joints {list(movable)}"
            )
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ModelError(f"locked_joints[{name!r}] = {value!r} must be a number (rad or m)") from None
        lim = movable[name].limits
        if not np.isfinite(value) or not lim.lower <= value <= lim.upper:
            raise ModelError(
                f"locked_joints[{name!r}] = {value} is outside the joint's limits [{lim.lower}, {lim.upper}]"
            )
    for j in description.joints:
        if j.name in locked:
            origin = j.origin.compose(joint_motion_numeric(j, float(locked[j.name])))
            j = dataclasses.replace(j, type="fixed", origin=origin, limits=Limits(), mimic=None)
        joints.append(j)
    return dataclasses.replace(description, joints=joints)


def _identifier(name: str) -> str:
    out = re.sub(r"\W", "_", name)
    return out if out.isidentifier() else f"robot_{out}"


class Robot:
    """Symbolic model of a fixed-base URDF robot (see the module docstring).

    Build it with :meth:`from_urdf`. ``gravity``: (3,) m/s² in the world (root link) frame, or a
    :class:`nspi_sym.Parameter` of size 3 to change it without re-deriving.
    """

    floating_base = False
    #: the class of ``from_urdf(..., floating_base=True)``, set by :mod:`.floating` (which imports this module)
    floating_base_class: type | None = None

    def __init__(self, description: RobotDescription, gravity=DEFAULT_GRAVITY, mimic: str = "independent"):
        if mimic not in ("independent", "follow"):
            raise ModelError(f"mimic={mimic!r} must be 'independent' (as Pinocchio) or 'follow'")
        self.description = description
        self.name = _identifier(description.name)
        self.mimic = mimic
        self.params = ParameterSet()
        if isinstance(gravity, Parameter):
            if gravity.size != 3:
                raise ModelError(f"gravity parameter {gravity.name!r} has {gravity.size} entries; it needs 3 (m/s²)")
            self.params.add(gravity)
            self.gravity = gravity.symbol
        else:
            g = np.asarray(gravity, dtype=float).ravel()
            if g.size != 3 or not np.all(np.isfinite(g)):
                raise ModelError(f"gravity={gravity!r} must be 3 finite numbers (m/s², world frame)")
            self.gravity = g
        movable = [j for j in description.joints if j.movable]
        followers = {j.name: j.mimic for j in movable if j.mimic is not None} if mimic == "follow" else {}
        self._joints: list[Joint] = [j for j in movable if j.name not in followers]
        if not self._joints:
            raise ModelError(f"robot {description.name!r} has no movable joint (all fixed or locked)")
        self.q = ca.vertcat(*(ca.SX.sym(f"q_{j.name}") for j in self._joints))
        self.v = ca.vertcat(*(ca.SX.sym(f"v_{j.name}") for j in self._joints))
        index = {j.name: i for i, j in enumerate(self._joints)}
        # every movable joint's coordinate as an affine function of one coordinate of q:
        # q_j = multiplier · q[column] + offset, stored as (column, multiplier, offset) (linear in the joints)
        self._affine: list[tuple[int, float, float]] = []
        for j in movable:
            name, mult, off = j.name, 1.0, 0.0
            seen = set()
            while name in followers:
                if name in seen:
                    raise ModelError(f"mimic joints {sorted(seen)} follow each other in a cycle")
                seen.add(name)
                mult, off = mult * followers[name].multiplier, off + mult * followers[name].offset
                name = followers[name].joint
            if name not in index:
                raise ModelError(
                    f"joint {j.name!r} mimics {name!r}, which is not a movable joint of the robot (unknown, fixed "
                    f"or locked); use mimic='independent' or lock the mimic joint too"
                )
            self._affine.append((index[name], mult, off))
        self._movable = movable
        self._q_full = self._full(self.q, offsets=True)
        self._v_full = self._full(self.v, offsets=False)
        self._frames = None
        self._bodies = None
        self._cache: dict = {}

    def _full(self, coords: ca.SX, offsets: bool) -> list[ca.SX]:
        """Every movable joint's coordinate (or rate, without offsets) from ``coords`` (n × 1)."""
        out = []
        for k, mult, off in self._affine:
            e = coords[k] if mult == 1.0 else mult * coords[k]
            out.append(e + off if offsets and off != 0.0 else e)
        return out

    @property
    def _S(self) -> np.ndarray:
        """∂q_full/∂q, dense (movable joints × n); built only for mimic='follow'."""
        S = np.zeros((len(self._affine), self.nq))
        for r, (k, mult, _) in enumerate(self._affine):
            S[r, k] = mult
        return S

    @classmethod
    def from_urdf(
        cls,
        source,
        *,
        locked_joints: Mapping[str, float] | None = None,
        gravity=DEFAULT_GRAVITY,
        mimic: str = "independent",
        floating_base: bool = False,
    ) -> Robot:
        """Parse ``source`` (a .urdf path or the XML text); lock ``locked_joints`` {name: value (rad or m)}.

        ``floating_base=True``: the root link moves freely (Pinocchio's free flyer), a
        :class:`~nspi_sym.robots.floating.FloatingBaseRobot` with q = (base position, unit quaternion, joints).
        """
        description = parse_urdf(source)
        if locked_joints:
            description = _lock(description, dict(locked_joints))
        if floating_base:
            return Robot.floating_base_class(description, gravity=gravity, mimic=mimic)
        return cls(description, gravity=gravity, mimic=mimic)

    # ------------------------------------------------------------------ joints
    nq = size_of("q")

    @property
    def nv(self) -> int:
        return self.nq

    @property
    def joint_names(self) -> list[str]:
        """The movable joints, in the order of q and v."""
        return [j.name for j in self._joints]

    @property
    def joints(self) -> list[Joint]:
        return list(self._joints)

    @property
    def links(self) -> list[str]:
        """Every link (a frame), in the file's order."""
        return list(self.description.links)

    @property
    def lower_limits(self) -> np.ndarray:
        """Lower position limits (rad or m), −inf for continuous joints."""
        return np.array([j.limits.lower for j in self._joints])

    @property
    def upper_limits(self) -> np.ndarray:
        return np.array([j.limits.upper for j in self._joints])

    @property
    def velocity_limits(self) -> np.ndarray:
        """|q̇| limits (rad/s or m/s), inf when the URDF gives none."""
        return np.array([j.limits.velocity for j in self._joints])

    @property
    def effort_limits(self) -> np.ndarray:
        """|τ| limits (N·m or N), inf when the URDF gives none."""
        return np.array([j.limits.effort for j in self._joints])

    def neutral(self) -> np.ndarray:
        """q inside the limits: 0 where 0 is allowed, else the middle of the range."""
        lo, hi = self.lower_limits, self.upper_limits
        q0 = np.zeros(self.nq)
        outside = (lo > 0) | (hi < 0)
        q0[outside] = 0.5 * (lo[outside] + hi[outside])
        return q0

    # ------------------------------------------------------------------ kinematics
    def _placements(self) -> dict:
        if self._frames is None:
            coords = {j.name: qj for j, qj in zip(self._movable, self._q_full)}
            self._frames = world_placements(self.description, coords)
        return self._frames

    def _link(self, link: str) -> tuple[ca.SX, ca.SX]:
        frames = self._placements()
        if link not in frames:
            raise ModelError(f"robot {self.description.name!r} has no link {link!r}; links are {self.links}")
        return frames[link]

    def frame_position(self, link: str) -> ca.SX:
        """World position (m, 3 × 1) of the origin of ``link``'s frame."""
        return self._link(link)[1]

    def frame_rotation(self, link: str) -> ca.SX:
        """World orientation (3 × 3, link to world coordinates) of ``link``'s frame."""
        return self._link(link)[0]

    def frame_jacobian(self, link: str) -> ca.SX:
        """6 × n: rows 0–2 ∂p/∂q (ṗ = J v), rows 3–5 the world angular velocity ω = J v.

        The geometric Jacobian: for each movable joint j between the root and ``link``, with world
        axis a_j = R_j a (R_j its child link's rotation) through the point p_j, column j is
        (a_j × (p − p_j); a_j) for a revolute joint and (a_j; 0) for a prismatic one (then mapped
        to the coordinates, J = J_joints S, for mimic joints that follow their leader).
        """
        key = ("J", link)
        if key not in self._cache:
            _, p = self._link(link)
            frames = self._placements()
            rows = {j.name: r for r, j in enumerate(self._movable)}
            cols = [ca.SX.zeros(6, 1) for _ in self._movable]
            joint = self.description.parent_joint(link)
            while joint is not None:
                if joint.movable:
                    Rj, pj = frames[joint.child]
                    a = ca.mtimes(Rj, ca.SX(joint.axis.reshape(3, 1)))
                    if joint.type == "prismatic":
                        cols[rows[joint.name]] = ca.vertcat(a, ca.SX.zeros(3, 1))
                    else:
                        cols[rows[joint.name]] = ca.vertcat(ca.cross(a, p - pj), a)
                joint = self.description.parent_joint(joint.parent)
            J = ca.horzcat(*cols)
            self._cache[key] = J if self.mimic == "independent" else ca.mtimes(J, ca.SX(self._S))
        return self._cache[key]

    def _root_velocity(self) -> tuple[ca.SX, ca.SX]:
        """(ω, ṗ) of the root link frame in world axes: at rest for a fixed base."""
        return ca.SX.zeros(3, 1), ca.SX.zeros(3, 1)

    def _velocities(self) -> dict:
        """World angular velocity ω and origin velocity ṗ of every link frame (tree recursion from
        :meth:`_root_velocity`)."""
        if "vel" not in self._cache:
            frames = self._placements()
            speeds = {j.name: vj for j, vj in zip(self._movable, self._v_full)}
            out = {self.description.root: self._root_velocity()}
            for joint in self.description.joints:
                w, pd = out[joint.parent]
                pd = pd + ca.cross(w, frames[joint.child][1] - frames[joint.parent][1])
                if joint.movable:
                    a = ca.mtimes(frames[joint.child][0], ca.SX(joint.axis.reshape(3, 1))) * speeds[joint.name]
                    if joint.type == "prismatic":
                        pd = pd + a
                    else:
                        w = w + a
                out[joint.child] = (w, pd)
            self._cache["vel"] = out
        return self._cache["vel"]

    def frame_acceleration_bias(self, link: str) -> ca.SX:
        """J̇ v (6 × 1): the frame's classical acceleration (p̈; ω̇) in world axes when q̈ = 0.

        With ȧ_j = ω_j × a_j (ω_j, ṗ_j: angular and origin velocity of joint j's child frame, ṗ of
        ``link``): Σ over revolute j of ((ȧ_j × (p − p_j) + a_j × (ṗ − ṗ_j)) v_j; ȧ_j v_j) plus Σ over
        prismatic j of (ȧ_j v_j; 0).
        """
        key = ("Jdot_v", link)
        if key not in self._cache:
            _, p = self._link(link)
            frames, vel = self._placements(), self._velocities()
            speeds = {j.name: vj for j, vj in zip(self._movable, self._v_full)}
            pdot = vel[link][1]
            lin, ang = ca.SX.zeros(3, 1), ca.SX.zeros(3, 1)
            joint = self.description.parent_joint(link)
            while joint is not None:
                if joint.movable:
                    Rj, pj = frames[joint.child]
                    wj, pdj = vel[joint.child]
                    a = ca.mtimes(Rj, ca.SX(joint.axis.reshape(3, 1)))
                    adot = ca.cross(wj, a)
                    if joint.type == "prismatic":
                        lin = lin + adot * speeds[joint.name]
                    else:
                        lin = lin + (ca.cross(adot, p - pj) + ca.cross(a, pdot - pdj)) * speeds[joint.name]
                        ang = ang + adot * speeds[joint.name]
                joint = self.description.parent_joint(joint.parent)
            self._cache[key] = ca.vertcat(lin, ang)
        return self._cache[key]

    def center_of_mass(self) -> ca.SX:
        """World position (m, 3 × 1) of the centre of mass of the moving bodies (:mod:`.com`)."""
        if "com" not in self._cache:
            self._cache["com"] = center_of_mass_terms(self)
        return self._cache["com"][0]

    def center_of_mass_jacobian(self) -> ca.SX:
        """3 × n_v: ċ = J_c v (Pinocchio's ``jacobianCenterOfMass``)."""
        self.center_of_mass()
        return self._cache["com"][1]

    def collision_spheres(self, link: str) -> list[tuple[np.ndarray, float]]:
        """Spheres (centre in ``link``'s frame (m), radius (m)) covering its URDF collision geometry."""
        return link_spheres(self.description, link)

    # ------------------------------------------------------------------ dynamics
    def _dynamic_bodies(self) -> list:
        if self._bodies is None:
            self._bodies = dynamics.build_bodies(self.description, check=True)
            self._X = dynamics.placements(self._bodies, self._q_full)
        return self._bodies

    def _reduce(self, full: ca.SX, both_sides: bool) -> ca.SX:
        S = ca.SX(self._S)
        if self.mimic == "independent":
            return full
        return ca.mtimes(ca.mtimes(S.T, full), S) if both_sides else ca.mtimes(S.T, full)

    def mass_matrix(self) -> ca.SX:
        """M(q), n × n, symmetric positive definite (kg·m², kg·m, kg by joint types)."""
        if "M" not in self._cache:
            bodies = self._dynamic_bodies()
            self._cache["M"] = self._reduce(dynamics.crba(bodies, self._X), both_sides=True)
        return self._cache["M"]

    def inverse_dynamics(self, a: ca.SX) -> ca.SX:
        """τ = M(q) a + b(q, v) (n × 1) for joint accelerations ``a`` (SX or numbers)."""
        bodies = self._dynamic_bodies()
        a = ca.SX(a)
        a_full = self._full(a, offsets=False)
        tau = dynamics.rnea(bodies, self._X, self._v_full, a_full, self.gravity)
        return self._reduce(ca.vertcat(*tau), both_sides=False)

    def bias_forces(self) -> ca.SX:
        """b(q, v) = C(q, v) v + g(q), n_v × 1 (N·m or N): inverse dynamics at v̇ = 0 (q̈ = 0 for a
        fixed base)."""
        if "b" not in self._cache:
            self._cache["b"] = self.inverse_dynamics(ca.SX.zeros(self.nv, 1))
        return self._cache["b"]

    def _factor(self):
        if "ltdl" not in self._cache:
            parents = [b.parent for b in self._dynamic_bodies()] if self.mimic == "independent" else None
            if parents is None:
                parents = list(range(-1, self.nq - 1))  # a chain covers the dense reduced M
            L, d = dynamics.ltdl(self.mass_matrix(), parents)
            self._cache["ltdl"] = (L, d, parents)
        return self._cache["ltdl"]

    def solve_mass_matrix(self, B) -> ca.SX:
        """M(q)⁻¹ B by the LᵀDL factorisation of M (B: n × r, SX or numbers)."""
        L, d, parents = self._factor()
        return dynamics.ltdl_solve(L, d, parents, ca.SX(B))

    def forward_dynamics(self, tau) -> ca.SX:
        """q̈ = M⁻¹ (τ − b) (n × 1)."""
        return self.solve_mass_matrix(ca.SX(tau) - self.bias_forces())

    # ------------------------------------------------------------------ as a system
    def system(self, control: str = "torque", name: str | None = None) -> ControlAffineSystem:
        """The robot as a :class:`ControlAffineSystem` at the given control level (see the module docstring).

        The system's ``q`` is :attr:`q`; groups ``"joints"`` (q) and, for the second-order
        levels, ``"joint_rates"`` (v). ``system.robot`` is this robot (the frame tasks use it).
        """
        if control not in CONTROL_LEVELS:
            raise ModelError(f"control={control!r} must be one of {CONTROL_LEVELS}")
        n = self.nq
        name = name or f"{self.name}_{control}"
        if control == "velocity":
            system = ControlAffineSystem(
                x=self.q,
                u=self.v,
                f=ca.SX.zeros(n, 1),
                G=ca.SX.eye(n),
                q=self.q,
                name=name,
                params=self.params,
                groups={"joints": list(range(n))},
            )
        else:
            if control == "acceleration":
                u = ca.vertcat(*(ca.SX.sym(f"a_{j}") for j in self.joint_names))
                lower_f, lower_G = ca.SX.zeros(n, 1), ca.SX.eye(n)
            else:
                u = ca.vertcat(*(ca.SX.sym(f"tau_{j}") for j in self.joint_names))
                sol = self.solve_mass_matrix(ca.horzcat(self.bias_forces(), ca.SX.eye(n)))
                lower_f, lower_G = -sol[:, 0], sol[:, 1:]
            system = ControlAffineSystem(
                x=ca.vertcat(self.q, self.v),
                u=u,
                f=ca.vertcat(self.v, lower_f),
                G=ca.vertcat(ca.SX.zeros(n, n), lower_G),
                q=self.q,
                name=name,
                params=self.params,
                groups={"joints": list(range(n)), "joint_rates": list(range(n, 2 * n))},
            )
        system.robot = self
        system.control = control
        return system

    def __repr__(self) -> str:
        return f"Robot({self.description.name!r}, n_q={self.nq}, joints={self.joint_names})"
