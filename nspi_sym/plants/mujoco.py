"""A MuJoCo model as the plant: the system's state read from, and its input written to, MuJoCo.

:class:`MujocoPlant` steps a MuJoCo model (an MJCF file, a URDF file or an ``mujoco.MjSpec``)
with the :class:`nspi_sym.plant.Plant` protocol. The system's state x = (q, v) is mapped to
MuJoCo's ``qpos``/``qvel`` by joint name (one coordinate per joint: hinge or slide), the input u
to the actuators' controls by a matrix (ctrl = B u) or a callable ``(u, model, data) -> ctrl``.
Each control step Δt runs Δt / ``physics_dt`` MuJoCo steps with the input held; the gravity
compensation of a torque-level robot (τ = L₀u + g(q)) is done by MuJoCo's own model at every
physics step (``body.gravcomp = 1``, the joints' ``actgravcomp`` so it counts against their
actuator force limits), as a robot's firmware compensates gravity with its own model.

Obstacles are the geoms of MuJoCo's world body; :func:`~.mjspec.add_box` adds one,
:func:`~.mjspec.add_spheres` gives a body collision spheres (the model's building blocks are in
:mod:`nspi_sym.plants.mjspec`). A floating-base robot (``system.robot.floating_base``) moves on a
free joint of its root body (added when the model has none): x = (p, ξ, q, ν, ω, q̇) with ξ =
(x, y, z, w) and ν, ω in base axes (Pinocchio's free flyer) maps to MuJoCo's qpos (p, quaternion
(w, x, y, z), q) and qvel (R ν in world axes, ω in body axes, q̇). :func:`~.mjspec.add_floor` gives it a
ground: the floor is not an obstacle, its contacts are counted apart (``ground_contacts``). Contacts happen only between a sphere and an obstacle
(``contype``/``conaffinity``); every other geom has none. After each step ``info`` holds
``contacts`` (the most robot–obstacle contacts at any physics step of it), ``penetration``
(the deepest, m, 0 without contact), ``contact_steps`` and ``substeps``.

This module imports only :mod:`nspi_sym.plant`, :mod:`nspi_sym.system`, :mod:`nspi_sym.errors`
and ``mujoco`` (imported here, so the rest of the package runs without it).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from nspi_sym.errors import ConfigError, ModelError
from nspi_sym.plant import check_input
from nspi_sym.system import ControlAffineSystem

from .mjspec import (
    FLOOR,
    add_free_joint,
    add_motors,
    compensate_gravity,
    compile_spec,
    integrator_value,
    load_spec,
    require_mujoco,
)

try:
    import mujoco
except ImportError:  # pragma: no cover - the optional extra
    mujoco = None


def system_joints(system: ControlAffineSystem) -> list[str]:
    """The joints of a robot system (``system.robot.joint_names``), else ``system.q``'s names."""
    robot = getattr(system, "robot", None)
    if robot is not None:
        return list(robot.joint_names)
    return [str(system.x[i].name()) for i in range(system.nx // 2)]


class MujocoPlant:
    """A MuJoCo model stepped as the plant of ``system`` (see the module docstring).

    ``model``: an MJCF path, a URDF path or an ``mujoco.MjSpec`` (copied; edited: motors,
    gravity compensation, options). ``state_map``: the model's joint of each of the system's
    coordinates, in order (default: the robot's ``joint_names``); x = (q, v) needs n_x = 2 × that.
    ``input_map``: ctrl = B u for a matrix B (n_actuators × n_u), or a callable
    ``(u, model, data) -> ctrl`` called once per control step; default: the system's
    ``input_matrix`` (its L₀) or the identity. A model without actuators gets a torque motor per
    mapped joint. ``gravity_compensation`` (default: the system's own flag): MuJoCo adds g(q) of
    its model at every physics step. ``physics_dt`` (s): MuJoCo's step (default: the model's);
    ``integrator``: ``"euler"``, ``"rk4"``, ``"implicit"`` or ``"implicitfast"`` (default: the
    model's). ``gravity`` (m/s², default: the robot's) sets the model's. ``description`` names
    the model in ``identity()``.
    """

    def __init__(
        self,
        system: ControlAffineSystem,
        model,
        *,
        state_map: list[str] | None = None,
        input_map: Callable | np.ndarray | None = None,
        physics_dt: float | None = None,
        integrator: str | None = None,
        gravity_compensation: bool | None = None,
        gravity=None,
        description: str | None = None,
    ):
        mj = require_mujoco()
        if not isinstance(system, ControlAffineSystem):
            raise ConfigError(f"MujocoPlant needs a ControlAffineSystem, got {type(system).__name__}")
        self.system = system
        self.source = description or (str(model) if not isinstance(model, mj.MjSpec) else "an MjSpec")
        spec = load_spec(model)
        joints = list(state_map) if state_map is not None else system_joints(system)
        robot = getattr(system, "robot", None)
        self.base = robot.base_link if getattr(robot, "floating_base", False) else None
        base_states = 13 if self.base else 0  # (p, ξ) and (ν, ω)
        if system.nx != 2 * len(joints) + base_states:
            base = " plus the floating base's 13 (p, ξ, ν, ω)" if self.base else ""
            raise ConfigError(
                f"system {system.name!r} has n_x = {system.nx} states {system.state_names}; the MuJoCo plant "
                f"needs x = (q, v), 2 × {len(joints)} for the joints {joints}{base}"
            )
        if self.base:
            add_free_joint(spec, self.base)
        free = [j for j in spec.joints if j.type == mj.mjtJoint.mjJNT_FREE and j.parent.name == self.base]
        movable = [j.name for j in spec.joints if j.type != mj.mjtJoint.mjJNT_FREE and j.type != mj.mjtJoint.mjJNT_BALL]
        if set(movable) != set(joints) or len(movable) + len(free) != len(spec.joints):
            raise ConfigError(
                f"the MuJoCo model's joints {[j.name for j in spec.joints]} ({self.source}) do not match the "
                f"system's {joints}: missing in MuJoCo {[n for n in joints if n not in movable]}, extra in MuJoCo "
                f"{[j.name for j in spec.joints if j.name not in joints]}"
            )
        if gravity_compensation is None:
            gravity_compensation = bool(getattr(system, "gravity_compensation", False))
        self.gravity_compensation = gravity_compensation
        if gravity_compensation:
            compensate_gravity(spec, joints)
        if len(spec.actuators) == 0:
            add_motors(spec, joints)
        if gravity is None and getattr(system, "robot", None) is not None:
            g = np.asarray(system.robot.gravity, dtype=object)
            gravity = g.astype(float) if all(isinstance(v, int | float | np.floating) for v in g.ravel()) else None
        if gravity is not None:
            spec.option.gravity = np.asarray(gravity, dtype=float).ravel()
        if integrator is not None:
            spec.option.integrator = integrator_value(integrator)
        if physics_dt is not None:
            if not (isinstance(physics_dt, int | float) and math.isfinite(physics_dt) and physics_dt > 0):
                raise ConfigError(f"physics_dt={physics_dt!r} must be a number > 0 (s)")
            spec.option.timestep = float(physics_dt)
        self.spec = spec
        self.model = compile_spec(spec, self.source)
        self.data = mj.MjData(self.model)
        self.physics_dt = float(self.model.opt.timestep)
        self.joints = joints
        ids = [mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_JOINT, n) for n in joints]
        self._qadr = np.array([self.model.jnt_qposadr[i] for i in ids])
        self._dadr = np.array([self.model.jnt_dofadr[i] for i in ids])
        if self.base:
            root = next(i for i in range(self.model.njnt) if self.model.jnt_type[i] == mj.mjtJoint.mjJNT_FREE)
            self._base_q, self._base_v = int(self.model.jnt_qposadr[root]), int(self.model.jnt_dofadr[root])
        floor = mj.mj_name2id(self.model, mj.mjtObj.mjOBJ_GEOM, FLOOR)
        self._input = self._input_map(input_map)
        self._world_geoms = np.flatnonzero(self.model.geom_bodyid == 0)
        self._is_world = self.model.geom_bodyid == 0
        self._is_floor = np.zeros(self.model.ngeom, dtype=bool)
        if floor >= 0:
            self._is_floor[floor] = True
            self._is_world = self._is_world & ~self._is_floor  # the ground is not an obstacle
        self._started = False
        self.info: dict[str, Any] = {}
        self._bad = [int(w) for w in (mj.mjtWarning.mjWARN_BADQPOS, mj.mjtWarning.mjWARN_BADQVEL)]
        self._bad.append(int(mj.mjtWarning.mjWARN_BADQACC))

    # ------------------------------------------------------------------ maps
    def _input_map(self, input_map):
        nu, na = self.system.nu, self.model.nu
        if callable(input_map):
            return input_map
        if input_map is None:
            B = getattr(self.system, "input_matrix", None)
            input_map = np.eye(na, nu) if B is None else B
        B = np.asarray(input_map, dtype=float)
        if B.shape != (na, nu):
            raise ConfigError(
                f"input_map has shape {B.shape}; the MuJoCo model has {na} actuators "
                f"{[self.model.actuator(i).name for i in range(na)]} and the system {nu} inputs {self.system.input_names}: "
                f"give a ({na}, {nu}) matrix or a callable (u, model, data) -> ctrl"
            )
        return lambda u, model, data: B @ u

    def measure(self) -> np.ndarray:
        """x = (q, v) of the mapped joints (and the floating base), now."""
        qpos, qvel = self.data.qpos, self.data.qvel
        if not self.base:
            return np.concatenate([qpos[self._qadr], qvel[self._dadr]])
        a, b = self._base_q, self._base_v
        w, *xyz = qpos[a + 3 : a + 7]
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, qpos[a + 3 : a + 7])
        nu = R.reshape(3, 3).T @ qvel[b : b + 3]  # world -> base axes
        q = np.concatenate([qpos[a : a + 3], xyz, [w], qpos[self._qadr]])
        return np.concatenate([q, nu, qvel[b + 3 : b + 6], qvel[self._dadr]])

    def _write_state(self, x0: np.ndarray) -> None:
        n, data = len(self.joints), self.data
        if not self.base:
            data.qpos[self._qadr], data.qvel[self._dadr] = x0[:n], x0[n:]
            return
        a, b, nq = self._base_q, self._base_v, n + 7
        xi = x0[3:7] / np.linalg.norm(x0[3:7])
        quat = np.array([xi[3], xi[0], xi[1], xi[2]])
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, quat)
        data.qpos[a : a + 3], data.qpos[a + 3 : a + 7], data.qpos[self._qadr] = x0[0:3], quat, x0[7:nq]
        data.qvel[b : b + 3] = R.reshape(3, 3) @ x0[nq : nq + 3]  # base axes -> world
        data.qvel[b + 3 : b + 6], data.qvel[self._dadr] = x0[nq + 3 : nq + 6], x0[nq + 6 :]

    # ------------------------------------------------------------------ protocol
    def reset(self, x0) -> np.ndarray:
        mj = mujoco
        x0 = self.system.check_state(x0, "x0")
        mj.mj_resetData(self.model, self.data)
        self._write_state(x0)
        mj.mj_forward(self.model, self.data)
        self._started = True
        self.info = {"contacts": 0, "penetration": 0.0, "contact_steps": 0, "substeps": 0, "ground_contacts": 0}
        return self.measure()

    def substeps(self, dt) -> int:
        """The number of physics steps in ``dt``, or a :class:`ConfigError` if it is not whole."""
        if not (isinstance(dt, int | float | np.floating) and math.isfinite(dt) and dt > 0):
            raise ConfigError(f"dt={dt!r} must be a number > 0 (s)")
        n = round(dt / self.physics_dt)
        if n < 1 or abs(n * self.physics_dt - dt) > 1e-9 * dt:
            raise ConfigError(
                f"dt = {dt:g} s is not a whole number of MuJoCo steps of physics_dt = {self.physics_dt:g} s "
                f"({dt / self.physics_dt:g}); choose a dt that is a multiple of physics_dt, or another physics_dt"
            )
        return n

    def step(self, u, dt: float) -> np.ndarray:
        if not self._started:
            raise ConfigError("MujocoPlant.step() before reset(x0); call reset first")
        mj, model, data = mujoco, self.model, self.data
        n = self.substeps(dt)
        u = check_input(self.system, u, finite=False)
        if not np.all(np.isfinite(u)):  # a diverging controller: an outcome of the run, as in simulate
            raise FloatingPointError(f"the input to the MuJoCo plant is not finite: u = {u.tolist()}")
        ctrl = np.asarray(self._input(u, model, data), dtype=float).ravel()
        if ctrl.size != model.nu or not np.all(np.isfinite(ctrl)):
            raise ModelError(f"input_map gave ctrl={ctrl.tolist()}; MuJoCo needs {model.nu} finite actuator controls")
        data.ctrl[:] = ctrl
        bad = [(w, data.warning[w].number) for w in self._bad]  # each warning and its count before the period
        t_start, qpos, qvel, failed_at = data.time, data.qpos.copy(), data.qvel.copy(), None
        contacts, depth, touching, ground = 0, 0.0, 0, 0
        is_world, is_floor = self._is_world, self._is_floor
        for _ in range(n):
            t_before = data.time
            mj.mj_step(model, data)
            if data.time <= t_before:
                # MuJoCo reset its state and time (a bad position, velocity or acceleration, which it
                # warns of): the step from t_before is where it broke
                failed_at = t_before + model.opt.timestep
                break
            if data.ncon:
                geom = data.contact.geom
                ground = max(ground, int((is_floor[geom[:, 0]] | is_floor[geom[:, 1]]).sum()))
                hit = (is_world[geom[:, 0]] != is_world[geom[:, 1]]) & ~is_floor[geom[:, 0]] & ~is_floor[geom[:, 1]]
                k = int(hit.sum())
                if k:
                    touching += 1
                    contacts = max(contacts, k)
                    depth = max(depth, float(-data.contact.dist[hit].min()))
        x = self.measure() if failed_at is None else None
        if (
            failed_at is not None
            or any(data.warning[w].number > before for w, before in bad)
            or not np.all(np.isfinite(x))
        ):
            self._started = False
            names = [mj.mjtWarning(w).name for w, before in bad if data.warning[w].number > before]
            failed_at = data.time if failed_at is None else failed_at
            data.qpos[:], data.qvel[:], data.time = qpos, qvel, t_start
            raise FloatingPointError(  # an outcome of the closed loop (a trial counts it as diverged)
                f"MuJoCo's state went non-finite (NaN or diverged; MuJoCo warnings {names}) in the physics step "
                f"ending at t = {failed_at:g} s in {self.source}, x = {self.measure().tolist()} at the start of "
                f"this control period (t = {t_start:g} s); reduce physics_dt or the input (u = {u.tolist()})"
            )
        self.info = {
            "contacts": contacts,
            "penetration": max(depth, 0.0),
            "contact_steps": touching,
            "substeps": n,
            "ground_contacts": ground,
        }
        return x

    def close(self) -> None:
        self._started = False

    def contact_pairs(self) -> list[tuple[str, str]]:
        """(robot body, obstacle geom) of every robot–obstacle contact now."""
        out = []
        for i in range(self.data.ncon):
            g1, g2 = (int(g) for g in self.data.contact.geom[i])
            if self._is_world[g1] != self._is_world[g2]:
                robot, obstacle = (g2, g1) if self._is_world[g1] else (g1, g2)
                body = self.model.body(int(self.model.geom_bodyid[robot])).name
                out.append((body, self.model.geom(obstacle).name))
        return out

    def identity(self) -> dict[str, Any]:
        mj, m = mujoco, self.model
        opt = m.opt
        joints = {}
        for name in self.joints:
            j = m.joint(name)
            dof = int(m.jnt_dofadr[j.id])
            joints[name] = {
                "armature": float(m.dof_armature[dof]),
                "damping": float(m.dof_damping[dof]),
                "frictionloss": float(m.dof_frictionloss[dof]),
                "range": [float(v) for v in m.jnt_range[j.id]] if m.jnt_limited[j.id] else None,
                "actuator_force_range": [float(v) for v in m.jnt_actfrcrange[j.id]]
                if m.jnt_actfrclimited[j.id]
                else None,
            }
        blob = np.zeros(mj.mj_sizeModel(m), dtype=np.uint8)
        mj.mj_saveModel(m, None, blob)
        return {
            "kind": "mujoco",
            "mujoco": mj.__version__,
            "model": self.source,
            "model_sha256": hashlib.sha256(blob.tobytes()).hexdigest(),
            "timestep": float(opt.timestep),
            "integrator": mj.mjtIntegrator(opt.integrator).name,
            "gravity": [float(v) for v in opt.gravity],
            "gravity_compensation": self.gravity_compensation,
            "floating_base": self.base,
            "joints": joints,
            "options": {
                "cone": mj.mjtCone(opt.cone).name,
                "solver": mj.mjtSolver(opt.solver).name,
                "iterations": int(opt.iterations),
                "tolerance": float(opt.tolerance),
                "impratio": float(opt.impratio),
                "disableflags": int(opt.disableflags),
                "enableflags": int(opt.enableflags),
            },
            "obstacles": [
                {"name": m.geom(int(g)).name, "type": mj.mjtGeom(m.geom_type[g]).name, "pos": m.geom_pos[g].tolist()}
                for g in self._world_geoms
            ],
            "collision_spheres": int(np.sum((m.geom_type == mj.mjtGeom.mjGEOM_SPHERE) & ~self._is_world)),
        }
