"""What legged scenarios share: stance metrics, contact forces, a floor plant, figures.

A legged scenario holds some feet on the ground with
:class:`~nspi_sym.robots.contact.ContactDynamics` (x = (q, v) of a floating-base robot, u = the
joint torques) and builds its :class:`~nspi_sym.campaigns.scenario.Setup` with the fields this
module makes::

    from nspi_sym.campaigns import legged

    dyn = ContactDynamics(robot, stance, q0=q0, baumgarte=(400.0, 40.0))
    limits = legged.StanceLimits(min_base_height=0.15, max_base_tilt=0.35, max_foot_slip=0.01)
    setup = Setup(
        hierarchy=..., x0=..., ...,
        chain=legged.chain_function(dyn.system, legs, last=swing_leg),   # the robot drawn
        **legged.setup_fields(dyn, limits, mu=1.0),                       # margins, signals, figures
    )
    plants = {"mujoco": lambda setup: legged.floor_plant(dyn.system, urdf, feet_spheres, ...)}

What each part is:

* **Stance margins** (:func:`stance_margins`, casadi Functions of x for ``Setup.margins``; each
  becomes the trial metrics ``min_<name>`` and ``<name>_violated``, and a violation fails the
  trial): ``base_height`` = z_base − h_min (m), ``base_tilt`` = θ_max − θ (rad, θ the angle
  between the base's z axis and the world's, θ = arccos(1 − 2(ξ_x² + ξ_y²)/‖ξ‖²) for the
  quaternion ξ = (x, y, z, w)), ``foot_slip`` = s_max − ‖p_xy(q) − p_xy(q₀)‖ per stance foot
  (m, the foot frame's horizontal distance from its start).
* **Contact-force margins** (:func:`force_margins`, Functions of (x, u), evaluated at each
  control step's state and input): ``friction_cone`` = μ f_n − ‖f_t‖ (N, per contact, the model's
  λ(x, u) of :meth:`ContactDynamics.forces_at` for a horizontal ground: f_n = f_z, f_t = (f_x,
  f_y)) and ``normal_force`` = f_n (N: a contact that pulls the ground has f_n < 0). Both fail the
  trial when negative.
* **Signals** (:func:`signals`, ``Setup.signals``, stored per trial as ``signal_<name>``):
  ``contact_forces`` (the model's λ, N, per control step), ``com`` (the CoM, m, per state),
  ``feet`` (the stance feet's positions, m, per state).
* **Floor plant** (:func:`floor_plant`): the robot's URDF in MuJoCo on a free joint over a floor
  (sliding friction μ), collision spheres at the feet (and wherever asked), the elliptic friction
  cone with ``impratio`` 10 (MuJoCo's setting against the soft contacts' creep), boxes as
  obstacles. It is a :class:`GroundForces` plant: every control step records MuJoCo's measured
  ground-contact force on each foot (``info["foot_forces"]``, N, world axes, 3 per foot, at the
  step's last physics step) and its cone margin (``info["foot_friction_margin"]``, N), stored by a
  trial as ``stats_plant.foot_forces`` and ``stats_plant.foot_friction_margin``.
* **A limb's rollout model** (:func:`chain_maps`): the state and input maps of a path-integral
  level whose rollouts run on a fixed-base chain of some joints (a leg, an arm): the chain's
  joints of x, and the whole body's level input that executes the task acceleration the chain
  predicts.
* **Figures** (:func:`.legged_figures.figure_function`, ``Setup.figures``): a top view (the stance feet's support
  polygon, the CoM's ground path of every trial, the last chain point's path, the obstacles'
  footprints) and the contact forces over time (each stance foot's normal force, the model's and,
  on MuJoCo, the measured one; the friction-cone margin). The robot itself is drawn by the 3-D
  figures and animations from ``Setup.chain``: :func:`chain_function` is one polyline through
  every leg (out along a leg and back to its hip, hip to hip along the body), the swing leg last
  so that its foot is the path the 3-D figures trace.

Contacts are points on a horizontal ground (normal: world z). A flat contact's force rows are
checked the same way; its moments (the centre of pressure inside the sole) are not.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..checks import non_negative, positive
from ..errors import ConfigError, ModelError
from .legged_figures import SIGNAL_COM, SIGNAL_FEET, SIGNAL_FORCES, figure_function

STANCE_METRICS = ("base_height", "base_tilt", "foot_slip")
FORCE_METRICS = ("friction_cone", "normal_force")
ELLIPTIC_IMPRATIO = 10.0  # MuJoCo's documented setting against the soft contacts' creep


@dataclass(frozen=True)
class StanceLimits:
    """Bounds of a standing robot: the base above ``min_base_height`` (m, world z), tilted at most
    ``max_base_tilt`` (rad), each stance foot within ``max_foot_slip`` (m) of its start."""

    min_base_height: float
    max_base_tilt: float
    max_foot_slip: float = 0.01

    def __post_init__(self):
        for name in ("min_base_height", "max_base_tilt", "max_foot_slip"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not np.isfinite(value):
                raise ConfigError(f"StanceLimits.{name}={value!r} must be a finite number")
        positive(self.max_base_tilt, "max_base_tilt", hint=" (rad)")
        positive(self.max_foot_slip, "max_foot_slip", hint=" (m)")


def _robot(system):
    robot = getattr(system, "robot", None)
    if robot is None or not getattr(robot, "floating_base", False):
        raise ModelError(
            f"legged: system {getattr(system, 'name', system)!r} is not a floating-base robot's; build it with "
            f"ContactDynamics(Robot.from_urdf(path, floating_base=True), feet).system"
        )
    return robot


def _frames(robot, frames, who: str) -> list[str]:
    if isinstance(frames, str) or not frames:
        raise ConfigError(f"{who}: {frames!r} must be a non-empty list of frame names of {robot.name!r}")
    missing = [f for f in frames if f not in robot.links]
    if missing:
        raise ModelError(f"{who}: {robot.name!r} has no frame(s) {missing}; its frames are {robot.links}")
    return list(frames)


def tilt_angle(xi):
    """The angle (rad) between the base's z axis and the world's, from the quaternion ξ = (x, y, z, w)
    (SX or a NumPy 4-vector, any norm > 0): arccos(1 − 2(x² + y²)/‖ξ‖²)."""
    if isinstance(xi, ca.SX | ca.MX):
        c = 1 - 2 * (xi[0] ** 2 + xi[1] ** 2) / ca.sumsqr(xi)
        return ca.acos(ca.fmin(1, ca.fmax(-1, c)))
    xi = np.asarray(xi, dtype=float)
    c = 1 - 2 * (xi[..., 0] ** 2 + xi[..., 1] ** 2) / np.sum(xi * xi, axis=-1)
    return np.arccos(np.clip(c, -1.0, 1.0))


def stance_margins(system, feet, q0, limits: StanceLimits) -> dict[str, ca.Function]:
    """``Setup.margins`` of a standing robot (module docstring): ``base_height`` (m), ``base_tilt``
    (rad) and ``foot_slip`` (m, one per frame of ``feet``, from its position at ``q0``)."""
    robot = _robot(system)
    feet = _frames(robot, feet, "stance_margins")
    q0 = np.asarray(q0, dtype=float).ravel()
    if q0.size != robot.nq:
        raise ConfigError(
            f"stance_margins: q0 has {q0.size} values; give the robot's {robot.nq} ({robot.coordinate_names})"
        )
    x, q = system.x, robot.q
    start = np.asarray(
        ca.Function("feet0", [q], [ca.horzcat(*(robot.frame_position(f)[0:2] for f in feet))])(q0), dtype=float
    )
    slip = ca.vertcat(*(ca.norm_2(robot.frame_position(f)[0:2] - start[:, k]) for k, f in enumerate(feet)))
    return {
        "base_height": ca.Function("base_height", [x], [q[2] - limits.min_base_height], ["x"], ["margin"]),
        "base_tilt": ca.Function("base_tilt", [x], [limits.max_base_tilt - tilt_angle(q[3:7])], ["x"], ["margin"]),
        "foot_slip": ca.Function("foot_slip", [x], [limits.max_foot_slip - slip], ["x"], ["margin"]),
    }


def _fixed_parameters(dyn, expr: ca.SX, torque_offset=None) -> ca.SX:
    """``expr`` with the contact dynamics' parameters (the Baumgarte anchors) at their values and,
    with ``torque_offset`` (an SX of ``dyn.system.x``, N·m), the torques τ = u + τ₀(x)."""
    params = dyn.system.params
    if params.size:
        expr = ca.substitute(expr, params.symbol, ca.DM(params.vector()))
    if torque_offset is not None:
        s = dyn.system
        offset = ca.SX(torque_offset)
        if offset.shape != (s.nu, 1):
            raise ConfigError(f"torque_offset has shape {offset.shape}; give {s.nu} joint torques (N·m) of the state")
        expr = ca.substitute(expr, s.u, s.u + offset)
    return expr


def force_margins(dyn, mu: float, torque_offset=None) -> dict[str, ca.Function]:
    """``Setup.margins`` of (x, u) (module docstring): ``friction_cone`` = μ f_n − ‖f_t‖ and
    ``normal_force`` = f_n (N, one per contact of ``dyn``), with the friction coefficient ``mu``.
    ``torque_offset``: τ₀(x) (SX of the state, N·m) when the hierarchy's input is u = τ − τ₀(x)."""
    mu = positive(mu, "mu", hint=" (the floor's friction coefficient)")
    s = dyn.system
    cone = _fixed_parameters(dyn, dyn.friction_margins(mu), torque_offset)
    normal = _fixed_parameters(dyn, dyn.normal_forces(), torque_offset)
    return {
        "friction_cone": ca.Function("friction_cone", [s.x, s.u], [cone], ["x", "u"], ["margin"]),
        "normal_force": ca.Function("normal_force", [s.x, s.u], [normal], ["x", "u"], ["margin"]),
    }


def signals(dyn, torque_offset=None) -> dict[str, ca.Function]:
    """``Setup.signals``: the model's contact forces λ(x, u) (N, world axes, the rows of ``dyn``; τ =
    u + ``torque_offset``),
    the CoM (m) and the contact frames' positions (m, 3 per contact)."""
    s, robot = dyn.system, dyn.robot
    feet = ca.vertcat(*(robot.frame_position(c.frame) for c in dyn.contacts))
    return {
        SIGNAL_FORCES: ca.Function(
            "contact_forces", [s.x, s.u], [_fixed_parameters(dyn, dyn.forces, torque_offset)], ["x", "u"], ["f"]
        ),
        SIGNAL_COM: ca.Function("com", [s.x], [robot.center_of_mass()], ["x"], ["com"]),
        SIGNAL_FEET: ca.Function("feet", [s.x], [feet], ["x"], ["feet"]),
    }


def setup_fields(dyn, limits: StanceLimits, mu: float, q0=None, torque_offset=None, plant_feet=None) -> dict:
    """``margins``, ``signals`` and ``figures`` of a legged scenario's Setup (``Setup(..., **fields)``):
    the stance margins of ``dyn``'s contact frames from ``q0`` (default: ``dyn.q0``), the force margins
    with friction ``mu``, the signals and the figures; ``torque_offset`` (SX of the state, N·m):
    the hierarchy's input is u = τ − τ₀(x) (e.g. gravity fed forward), the forces are at τ;
    ``plant_feet``: the feet (bodies) the floor plant measures, in its order (default: the contacts')."""
    if not isinstance(limits, StanceLimits):
        raise ConfigError(f"setup_fields: limits={limits!r} must be a legged.StanceLimits")
    feet = [c.frame for c in dyn.contacts]
    q0 = dyn.q0 if q0 is None else q0
    return {
        "margins": {**stance_margins(dyn.system, feet, q0, limits), **force_margins(dyn, mu, torque_offset)},
        "signals": signals(dyn, torque_offset),
        "figures": figure_function(feet, mu, plant_feet),
    }


def chain_function(system, legs: list[list[str]], last: int = -1) -> ca.Function:
    """``Setup.chain``: x → 3 × P points, one polyline through every leg of ``legs`` (each a list of
    frames from the hip to the foot): the hip of leg ``last``, then each other leg out to its foot
    and back to its hip, hip to hip, back to the hip of leg ``last`` and out along it to its foot
    (the last point, whose path the 3-D figures draw)."""
    robot = _robot(system)
    if not legs or any(isinstance(leg, str) or not leg for leg in legs):
        raise ConfigError(f"chain_function: legs={legs!r} must be a list of frame lists (hip ... foot), one per leg")
    for leg in legs:
        _frames(robot, leg, "chain_function")
    n = len(legs)
    if not -n <= last < n:
        raise ConfigError(f"chain_function: last={last} must index one of the {n} legs")
    last %= n
    order = [legs[last][0]]
    for k, leg in enumerate(legs):
        if k != last:
            order += list(leg) + list(reversed(leg[:-1]))
    order += list(legs[last])
    points = ca.horzcat(*(robot.frame_position(f) for f in order))
    return ca.Function("legged_chain", [system.x], [points], ["x"], ["points"])


def chain_maps(system, task, rollout, level: str, joints: list[str], name: str = "chain"):
    """The state and input maps of a :class:`~nspi_sym.controllers.path_integral.RolloutModel` whose
    rollout hierarchy ``rollout`` is a fixed-base chain of the floating-base ``system``'s ``joints``
    (the chain's joints, in its order): s(x) = x_r = (q_r, v_r), those joints' angles and rates of
    x; m(x, ũ_r) = Λ⁺(δ_r + Λ_r ũ_r − δ), the input of the whole body's level whose task is ``task``
    that gives it the task acceleration the chain's level ``level`` predicts for the chain's input
    ũ_r (Λ, δ that task's terms in ``system``, Λ_r, δ_r the level's in the chain, at x_r = s(x);
    Λ⁺ = Λᵀ(ΛΛᵀ)⁻¹, Λ of full row rank). With the task-space input of a compensated hierarchy the
    whole body's task acceleration δ + Λv is then the chain's δ_r + Λ_r ũ_r. ``system``'s
    parameters (e.g. contact anchors) enter at their values. Returns (state_map, input_map), the
    input map compiled."""
    from ..codegen.compile import compile_function
    from ..derive import derive

    robot = _robot(system)
    missing = [j for j in joints if j not in robot.joint_names]
    if missing or not joints:
        raise ConfigError(
            f"chain_maps: joints={joints!r} must name joints of the robot; its joints: {robot.joint_names}"
        )
    index = [robot.joint_names.index(j) for j in joints]
    n_base = robot.nq - len(robot.joint_names)  # 7: position and quaternion
    rows = [n_base + i for i in index] + [robot.nq + robot.nv - len(robot.joint_names) + i for i in index]
    x = system.x
    chain = rollout.system
    if chain.nx != len(rows):
        raise ConfigError(
            f"chain_maps: the rollout hierarchy's state has {chain.nx} numbers, the joints give {len(rows)}"
        )
    state_map = ca.Function(f"{name}_state", [x], [x[rows]], ["x"], ["x_r"])
    u_r = ca.SX.sym("u_r", chain.nu)
    inner = rollout.level(level)
    predicted = ca.substitute(inner.delta + ca.mtimes(inner.Lambda, u_r), chain.x, x[rows])
    outer = derive(system, task.h, task.params, name=task.name, derivatives="directional")
    Lam, delta = outer.expr["Lambda"], outer.expr["delta"]
    v = ca.mtimes(Lam.T, ca.solve(ca.mtimes(Lam, Lam.T), predicted - delta))
    if system.params.size:
        v = ca.substitute(v, system.params.symbol, system.params.vector())
    input_map = compile_function(ca.Function(f"{name}_input", [x, u_r], [v], ["x", "u_r"], ["v"]))
    return state_map, input_map


# ---------------------------------------------------------------------- MuJoCo
class GroundForces:
    """A :class:`~nspi_sym.plants.MujocoPlant` that also measures each foot's ground-contact force.

    After every step ``info`` holds the plant's own entries and ``foot_forces`` (N, world axes,
    (f_x, f_y, f_z) of each body of ``feet`` in turn: the sum of MuJoCo's contact forces between the
    floor and that body's geoms, on the body, at the step's last physics step) and
    ``foot_friction_margin`` (μ f_z − ‖(f_x, f_y)‖ per foot, N; 0 for a foot off the ground).
    """

    def __init__(self, plant, feet: list[str], mu: float):
        import mujoco

        from ..plants.mjspec import FLOOR

        self.plant, self.system, self.mu = plant, plant.system, positive(mu, "mu", hint=" (the floor's friction)")
        model = plant.model
        bodies = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f) for f in feet]
        missing = [f for f, b in zip(feet, bodies) if b < 0]
        if missing:
            raise ModelError(f"GroundForces: feet {missing} are not bodies of the MuJoCo model")
        self.feet, self._bodies = list(feet), bodies
        self._floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR)
        if self._floor < 0:
            raise ModelError("GroundForces: the MuJoCo model has no floor (nspi_sym.plants.add_floor)")
        self.info: dict = {}

    @property
    def model(self):
        return self.plant.model

    @property
    def data(self):
        return self.plant.data

    def foot_forces(self) -> np.ndarray:
        """(n_feet, 3) ground forces on each foot now (N, world axes)."""
        import mujoco

        model, data = self.plant.model, self.plant.data
        out = np.zeros((len(self.feet), 3))
        f6 = np.zeros(6)
        for i in range(data.ncon):
            con = data.contact[i]
            g1, g2 = int(con.geom[0]), int(con.geom[1])
            if self._floor not in (g1, g2):
                continue
            other = g2 if g1 == self._floor else g1
            body = int(model.geom_bodyid[other])
            if body not in self._bodies:
                continue
            mujoco.mj_contactForce(model, data, i, f6)
            world = np.asarray(con.frame, dtype=float).reshape(3, 3).T @ f6[:3]  # on geom2, along the normal 1→2
            out[self._bodies.index(body)] += world if other == g2 else -world
        return out

    def _record(self) -> None:
        f = self.foot_forces()
        margin = self.mu * f[:, 2] - np.linalg.norm(f[:, :2], axis=1)
        self.info = {**self.plant.info, "foot_forces": f.ravel(), "foot_friction_margin": margin}

    def reset(self, x0) -> np.ndarray:
        x = self.plant.reset(x0)
        self._record()
        return x

    def step(self, u, dt: float) -> np.ndarray:
        x = self.plant.step(u, dt)
        self._record()
        return x

    def measure(self) -> np.ndarray:
        return self.plant.measure()

    def close(self) -> None:
        self.plant.close()

    def identity(self) -> dict:
        return {**self.plant.identity(), "ground_forces": {"feet": self.feet, "mu": self.mu}}


def floor_plant(
    system,
    urdf,
    feet: list[str],
    foot_radius: float,
    *,
    friction: float = 1.0,
    floor_height: float | None = None,
    physics_dt: float = 0.001,
    spheres: dict | None = None,
    boxes=(),
    elliptic: bool = True,
    torque_offset=None,
    description: str | None = None,
) -> GroundForces:
    """The floating-base robot of ``system`` in MuJoCo (module docstring): the URDF ``urdf`` on a free
    joint, a sphere of ``foot_radius`` (m) at the origin of each body of ``feet`` (plus ``spheres``,
    {body: [((x, y, z), r), ...]} in the body frames, e.g. on a shin that must clear an obstacle), a
    floor at ``floor_height`` (m; default −``foot_radius``: the spheres rest on it when the foot
    frames are at z = 0) with sliding friction ``friction``, the boxes ``boxes`` ((centre,
    half-extents), m) as obstacles, MuJoCo steps of ``physics_dt`` (s), the elliptic cone with
    ``impratio`` 10 (``elliptic=False``: MuJoCo's default pyramidal cone, which lets the feet creep).
    ``torque_offset``: a casadi.Function x → τ₀ (N·m, one per joint) added to the input at every
    control step (ctrl = u + τ₀(x) at the step's measured state, held over it), for a design system
    whose input is u = τ − τ₀(x) (e.g. the joints' gravity torques fed forward)."""
    import mujoco

    from ..plants import MujocoPlant, add_box, add_floor, add_spheres, load_spec

    _robot(system)
    foot_radius = positive(foot_radius, "foot_radius", hint=" (m)")
    non_negative(friction, "friction", hint=" (the floor's sliding friction coefficient)")
    spec = load_spec(urdf)
    rows = {foot: [((0.0, 0.0, 0.0), foot_radius)] for foot in feet}
    for body, extra in (spheres or {}).items():
        rows[body] = [*rows.get(body, []), *extra]
    add_spheres(spec, rows)
    add_floor(spec, friction=friction, height=-foot_radius if floor_height is None else floor_height)
    for k, (centre, half) in enumerate(boxes):
        add_box(spec, centre, half, name=f"obstacle{k}")
    if elliptic:
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.option.impratio = ELLIPTIC_IMPRATIO
    input_map = None
    if torque_offset is not None:
        if torque_offset.n_in() != 1 or torque_offset.size1_out(0) != system.nu:
            raise ConfigError(
                f"floor_plant: torque_offset must be a casadi.Function x -> {system.nu} joint torques, got "
                f"{torque_offset.n_in()} input(s) and {torque_offset.size1_out(0)} output(s)"
            )
        held: dict = {}

        def input_map(u, model, data):  # ctrl = u + τ₀(x), x measured now
            return np.asarray(u, dtype=float) + np.asarray(torque_offset(held["plant"].measure()), dtype=float).ravel()

    plant = MujocoPlant(
        system,
        spec,
        physics_dt=physics_dt,
        input_map=input_map,
        description=description or f"{Path(urdf).name} on a floor",
    )
    if torque_offset is not None:
        held["plant"] = plant
    return GroundForces(plant, feet, friction if friction > 0 else 1.0)
