"""The (task, model) cases of the finite-difference test (tests/core/test_derive.py): the models,
their sampled states, one case per pair, and the finite-difference stencils. A new task of
:mod:`nspi_sym.tasks` gets its cases here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

import nspi_sym
from nspi_sym import compose, models, tasks
from nspi_sym.robots import Robot

from . import THREE_LINK as THREE_LINK_URDF  # revolute, continuous, prismatic, fixed

N_STATES = 20
N_ZERO_SPEED = 6  # states 0..2: every unicycle agent has s = 0; 3..5: only the first agent
TOL = 1e-6
EPS = 5e-4  # finite-difference step in state space
TAU = 1e-3  # finite-difference step in time
# per model: the free-flying arm's σ̈ stencil is rounding-bound at 1e-3 (h through the base quaternion,
# a light tool on a free base: error 1.7e-6 at 1e-3, 2.5e-7 at 2e-3, 5e-8 at 4e-3)
TAU_OF_MODEL = {"floating_torque": 2e-3}
RK4_STEPS_PER_TAU = 8

# ----------------------------------------------------------------------------- models

ARM_LENGTHS = (1.0, 0.7, 0.4)

MODELS: dict[str, Callable[[], nspi_sym.ControlAffineSystem]] = {
    "unicycle": lambda: models.unicycle(),
    "kinematic_unicycle": lambda: models.kinematic_unicycle(),
    "double_integrator": lambda: models.double_integrator(dim=2),
    "planar_arm": lambda: models.planar_arm(3, lengths=ARM_LENGTHS),
    "team2_unicycle": lambda: compose([models.unicycle(), models.unicycle()]),
    "team3_unicycle": lambda: compose([models.unicycle(), models.unicycle(), models.unicycle()]),
    "team3_kinematic": lambda: compose([models.kinematic_unicycle()] * 3),
    "robot_torque": lambda: Robot.from_urdf(THREE_LINK_URDF).system("torque"),
    "robot_velocity": lambda: Robot.from_urdf(THREE_LINK_URDF).system("velocity"),
    # the same arm on a free-flyer base with mass: q = (p, unit quaternion, joints), n_q = n_v + 1
    "floating_torque": lambda: Robot.from_urdf(_floating_arm(), floating_base=True).system("torque"),
    "floating_velocity": lambda: Robot.from_urdf(_floating_arm(), floating_base=True).system("velocity"),
}


def _floating_arm() -> str:
    """three_link.urdf with a 3 kg base link (a free-flying massless base with one joint has a singular M)."""
    inertial = (
        '<inertial><mass value="3.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial>'
    )
    return THREE_LINK_URDF.read_text().replace('<link name="base">', f'<link name="base">{inertial}', 1)


# sampler of one agent's state, by the model's name (team members use their model's sampler)
_SPEED_INDEX = {"unicycle": 2}


def _sample_agent(kind: str, rng: np.random.Generator) -> np.ndarray:
    if kind == "unicycle":  # [px, py, s, θ]
        return np.array([*rng.uniform(-3, 3, 2), rng.uniform(-2, 2), rng.uniform(0, 2 * np.pi)])
    if kind == "kinematic_unicycle":  # [px, py, θ]
        return np.array([*rng.uniform(-3, 3, 2), rng.uniform(0, 2 * np.pi)])
    if kind == "double_integrator":  # [p; v]
        return np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-2, 2, 2)])
    if kind == "planar_arm":  # [q; q̇]
        return np.concatenate([rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2, 2, 3)])
    if kind in ("robot_torque", "robot_velocity"):  # q = (shoulder, elbow, extend) [; v]; rotation errors < π
        q = np.array([*rng.uniform(-0.8, 0.8, 2), rng.uniform(-0.04, 0.09)])
        return np.concatenate([q, rng.uniform(-1, 1, 3)]) if kind == "robot_torque" else q
    if kind in ("floating_torque", "floating_velocity"):  # base near the origin, turned by up to 0.3 rad
        w = rng.uniform(-1, 1, 3)
        w *= rng.uniform(0, 0.3) / np.linalg.norm(w)
        t = np.linalg.norm(w)
        base = np.concatenate([rng.uniform(-0.1, 0.1, 3), np.sin(t / 2) * w / t, [np.cos(t / 2)]])
        q = np.concatenate([base, rng.uniform(-0.8, 0.8, 2), [rng.uniform(-0.04, 0.09)]])
        return np.concatenate([q, rng.uniform(-1, 1, 9)]) if kind == "floating_torque" else q
    raise KeyError(kind)


_TEAM_MEMBERS = {
    "team2_unicycle": ["unicycle"] * 2,
    "team3_unicycle": ["unicycle"] * 3,
    "team3_kinematic": ["kinematic_unicycle"] * 3,
}


def sample_state(model: str, k: int, rng: np.random.Generator) -> np.ndarray:
    """State number k of a model; unicycle agents get s = 0 in the first N_ZERO_SPEED states."""
    members = _TEAM_MEMBERS.get(model, [model])
    parts = []
    for i, kind in enumerate(members):
        xa = _sample_agent(kind, rng)
        if kind in _SPEED_INDEX and (k < N_ZERO_SPEED // 2 or (k < N_ZERO_SPEED and i == 0)):
            xa[_SPEED_INDEX[kind]] = 0.0
        parts.append(xa)
    return np.concatenate(parts)


# ----------------------------------------------------------------------------- cases


@dataclass(frozen=True)
class Case:
    """Task ``constructor`` on model ``model``; ``build(system)`` makes the Task, of relative degree ``degree``.

    ``min_h`` (for distance tasks): states where a row of h is below it (too close to the
    obstacle centre, where ‖p − c‖ is not differentiable) are redrawn.
    """

    constructor: Callable
    model: str
    degree: int
    build: Callable = None
    label: str = ""
    min_h: float | None = None
    kwargs: dict = field(default_factory=dict)

    @property
    def id(self) -> str:
        return f"{self.constructor.__name__}-{self.model}" + (f"-{self.label}" if self.label else "")

    def task(self, system):
        if self.build is not None:
            return self.build(system)
        return self.constructor(system, **self.kwargs)


def _formation(system):
    others = [a.name for a in system.agents[1:]]
    return tasks.formation_offsets(system, {a: (1.0 + i, -0.5 * i) for i, a in enumerate(others)})


def _neighbours(system):
    n = len(system.agents)
    return tasks.neighbour_offsets(system, [(1.0 - 0.3 * i, 0.5 * i) for i in range(n - 1)])


OBST = dict(centre=(0.5, -0.5), min_h=0.5)
ARM_OBST = dict(centre=(0.8, 0.6), min_h=0.2)


def _obstacle(model, degree, **kw):
    return Case(tasks.obstacle_distance, model, degree, kwargs={"centre": OBST["centre"], **kw}, min_h=OBST["min_h"])


# configurations where the three-link robot's frames span a triangle on the ground (fixed base, floating base)
SPREAD = {False: [0.4, 0.3, 0.02], True: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.4, 0.3, 0.02]}

CASES: list[Case] = [
    # distance to a circular obstacle, σ_i = ‖p⁽ⁱ⁾ − c‖ (one row per agent)
    _obstacle("unicycle", 2),
    _obstacle("kinematic_unicycle", 1),
    _obstacle("double_integrator", 2),
    _obstacle("team2_unicycle", 2),
    _obstacle("team3_unicycle", 2),
    _obstacle("team3_kinematic", 1),
    Case(
        tasks.obstacle_distance,
        "team3_unicycle",
        2,
        label="agent2",
        kwargs={"centre": OBST["centre"], "agents": ["agent2"]},
        min_h=OBST["min_h"],
    ),
    # position of one agent, σ = p
    Case(tasks.position, "unicycle", 2),
    Case(tasks.position, "kinematic_unicycle", 1),
    Case(tasks.position, "double_integrator", 2),
    Case(tasks.position, "team2_unicycle", 2, kwargs={"agent": "agent2"}),
    Case(tasks.position, "team3_unicycle", 2, kwargs={"agent": "agent3"}),
    Case(tasks.position, "team3_kinematic", 1, kwargs={"agent": "agent2"}),
    # centroid, σ = mean of the positions (one agent: its position)
    Case(tasks.centroid, "unicycle", 2),
    Case(tasks.centroid, "kinematic_unicycle", 1),
    Case(tasks.centroid, "double_integrator", 2),
    Case(tasks.centroid, "team2_unicycle", 2),
    Case(tasks.centroid, "team3_unicycle", 2),
    Case(tasks.centroid, "team3_unicycle", 2, label="agents13", kwargs={"agents": ["agent1", "agent3"]}),
    Case(tasks.centroid, "team3_kinematic", 1),
    # half squared distance, σ = ½‖p⁽ⁱ⁾ − p⁽ʲ⁾‖² (the paper's σ3)
    Case(tasks.half_squared_distance, "team2_unicycle", 2),
    Case(tasks.half_squared_distance, "team3_unicycle", 2),
    Case(tasks.half_squared_distance, "team3_unicycle", 2, label="pair13", kwargs={"pairs": [("agent1", "agent3")]}),
    Case(tasks.half_squared_distance, "team3_kinematic", 1),
    # formation offsets, σ = [p⁽ⁱ⁾ − p⁽ʳᵉᶠ⁾]
    Case(tasks.formation_offsets, "team2_unicycle", 2, build=_formation),
    Case(tasks.formation_offsets, "team3_unicycle", 2, build=_formation),
    Case(tasks.formation_offsets, "team3_kinematic", 1, build=_formation),
    Case(tasks.neighbour_offsets, "team2_unicycle", 2, build=_neighbours),
    Case(tasks.neighbour_offsets, "team3_unicycle", 2, build=_neighbours),
    Case(tasks.neighbour_offsets, "team3_kinematic", 1, build=_neighbours),
    # heading σ = θ: θ̇ = ω, relative degree 1 on both unicycles
    Case(tasks.heading, "unicycle", 1),
    Case(tasks.heading, "kinematic_unicycle", 1),
    Case(tasks.heading, "team2_unicycle", 1, kwargs={"agent": "agent2"}),
    Case(tasks.heading, "team3_unicycle", 1, kwargs={"agent": "agent3"}),
    Case(tasks.heading, "team3_kinematic", 1, kwargs={"agent": "agent2"}),
    # planar arm
    Case(tasks.frame_position, "planar_arm", 2, label="end_effector"),
    Case(tasks.frame_position, "planar_arm", 2, kwargs={"link": 2}),
    Case(tasks.posture, "planar_arm", 2, kwargs={"target": [0.1, -0.2, 0.3]}),
    Case(
        tasks.link_point_obstacle,
        "planar_arm",
        2,
        kwargs={"link": 2, "centre": ARM_OBST["centre"]},
        min_h=ARM_OBST["min_h"],
    ),
    Case(
        tasks.link_point_obstacle,
        "planar_arm",
        2,
        label="link3",
        kwargs={"link": 3, "centre": ARM_OBST["centre"]},
        min_h=ARM_OBST["min_h"],
    ),
    # URDF robot (tests/data/three_link.urdf) at the torque (r = 2) and velocity (r = 1) levels
    *(
        case
        for model, r in (("robot_torque", 2), ("robot_velocity", 1), ("floating_torque", 2), ("floating_velocity", 1))
        for case in (
            Case(tasks.frame_position, model, r, kwargs={"link": "tip"}),
            Case(tasks.frame_orientation, model, r, kwargs={"link": "tool", "target": (0.2, -0.1, 0.3)}),
            Case(tasks.relative_position, model, r, kwargs={"link_a": "upper", "link_b": "tip", "expressed_in": "a"}),
            Case(tasks.collision_distance, model, r, kwargs={"centre": (0.3, 0.2, 0.5)}, min_h=0.0),
            # a wide box under the arm: the spheres face its top (the box distance is C¹ across edges)
            Case(
                tasks.collision_distance,
                model,
                r,
                label="box",
                kwargs={"obstacle": "box", "centre": (0.2, 0.0, -1.0), "half_extents": (5.0, 5.0, 0.9)},
            ),
            Case(tasks.collision_distance, model, r, label="plane", kwargs={"obstacle": "plane", "offset": -0.2}),
            Case(tasks.joint_limits, model, r),
            Case(tasks.posture, model, r),
        )
    ),
    # centre of mass (a free-floating robot's torques cannot move it, m c̈ = m g: no floating_torque case)
    *(
        case
        for model, r in (("robot_torque", 2), ("robot_velocity", 1), ("floating_velocity", 1))
        for case in (
            Case(tasks.center_of_mass, model, r),
            Case(tasks.center_of_mass, model, r, label="xy", kwargs={"axes": "xy", "target": (0.1, -0.2)}),
        )
    ),
    *(
        Case(tasks.base_orientation, model, r, kwargs={"target": (0.1, -0.2, 0.15)})
        for model, r in (("floating_torque", 2), ("floating_velocity", 1))
    ),
    # contact frames (a point and a flat one) and the CoM over the mean of three frames, on every robot model
    *(
        case
        for model, r in (("robot_torque", 2), ("robot_velocity", 1), ("floating_torque", 2), ("floating_velocity", 1))
        for case in (
            Case(tasks.contact_frames, model, r, kwargs={"contacts": ["tip", ("tool", "flat")]}),
            Case(tasks.support_center, model, r, kwargs={"feet": ["upper", "tool", "tip"], "target": (0.05, -0.1)}),
            # the CoM's signed distances to the edges of the three frames' triangle (spread at q0)
            Case(
                tasks.support_polygon,
                model,
                r,
                kwargs={"feet": ["upper", "tool", "tip"], "q0": SPREAD[model.startswith("floating")]},
            ),
        )
    ),
]

# Public names of nspi_sym.tasks that are not task constructors: they build activation
# expressions (SX), not Tasks. test_helpers_are_not_task_constructors checks that.
NOT_TASK_CONSTRUCTORS = {"hard_activation", "smooth_activation"}
# deprecated names of frame_position and posture on a planar arm, checked equal to them in
# tests/tasks/test_task_names.py
DEPRECATED_TASK_CONSTRUCTORS = {"end_effector_position", "joint_centering"}


# ----------------------------------------------------------------------------- numerics


def rel_err(derived: np.ndarray, reference: np.ndarray) -> float:
    """‖derived − reference‖_∞ / max(‖reference‖_∞, 1)."""
    derived, reference = np.asarray(derived, float), np.asarray(reference, float)
    return float(np.max(np.abs(derived - reference)) / max(float(np.max(np.abs(reference), initial=0.0)), 1.0))


def stencil_d1(yp2, yp1, ym1, ym2, step):
    """4th-order central first derivative from y(±step), y(±2 step)."""
    return (-yp2 + 8 * yp1 - 8 * ym1 + ym2) / (12 * step)


def stencil_d2(yp2, yp1, y0, ym1, ym2, step):
    """4th-order central second derivative."""
    return (-yp2 + 16 * yp1 - 30 * y0 + 16 * ym1 - ym2) / (12 * step**2)


def rk4_flow(xdot: ca.Function, x: np.ndarray, u: np.ndarray, p_sys: np.ndarray, dt: float, steps: int):
    """States after steps·dt, 2·steps·dt... : returns [x(1·steps·dt), x(2·steps·dt)] for columns x, u."""
    f = lambda z: np.asarray(xdot(z, u, p_sys), dtype=float)
    out, z = [], x.copy()
    for _ in range(2):
        for _ in range(steps):
            k1 = f(z)
            k2 = f(z + 0.5 * dt * k1)
            k3 = f(z + 0.5 * dt * k2)
            k4 = f(z + dt * k3)
            z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(z.copy())
    return out


def sample_case(case: Case, system, terms, rng):
    """N_STATES states (n_x × N) and parameter vectors (n_p × N), parameters around their defaults."""
    pset = terms.params
    xs, ps = [], []
    h_fun = terms.h
    k = 0
    while len(xs) < N_STATES:
        x = sample_state(case.model, len(xs), rng)
        p = pset.vector() + rng.uniform(-0.5, 0.5, pset.size)
        k += 1
        assert k < 50 * N_STATES, "could not sample valid states"
        if case.min_h is not None and np.min(np.asarray(h_fun(x, p))) < case.min_h:
            continue
        xs.append(x)
        ps.append(p)
    return np.array(xs).T, np.array(ps).T
