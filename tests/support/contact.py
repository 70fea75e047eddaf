"""Robots in contact for the contact tests: Solo12 on its four point feet, Talos on its two flat soles,
random states, and Pinocchio's free-flyer model with our (q, v, τ) mapped into it by joint name.
"""

from __future__ import annotations

import numpy as np

from nspi_sym.robots import ContactDynamics, Robot

from .robots import pin, robot_path, sample_q

SOLO = "solo_description/robots/solo12.urdf"
SOLO_FEET = ["FL_FOOT", "FR_FOOT", "HL_FOOT", "HR_FOOT"]
TALOS = "talos_data/robots/talos_reduced.urdf"
TALOS_SOLES = [("left_sole_link", "flat"), ("right_sole_link", "flat")]

_BUILT: dict = {}


def built(rel: str, contacts, **kwargs) -> ContactDynamics:
    """ContactDynamics of the robot at ``rel`` (example-robot-data), built once per arguments."""
    key = (rel, repr(contacts), repr(sorted(kwargs.items())))
    if key not in _BUILT:
        _BUILT[key] = ContactDynamics(Robot.from_urdf(robot_path(rel), floating_base=True), contacts, **kwargs)
    return _BUILT[key]


def random_state(robot, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, v, τ): base in [−1, 1]³ with a uniform random unit quaternion, joints inside their limits,
    v in [−1, 1], joint torques in [−5, 5] N·m."""
    xi = rng.normal(size=4)
    q = np.concatenate([rng.uniform(-1, 1, 3), xi / np.linalg.norm(xi), sample_q(robot, rng)])
    return q, rng.uniform(-1, 1, robot.nv), rng.uniform(-5, 5, robot.n_joints)


class FreeFlyer:
    """Pinocchio's ``buildModelFromUrdf(path, JointModelFreeFlyer())`` and our coordinates in it."""

    def __init__(self, rel: str, robot):
        self.model = pin.buildModelFromUrdf(robot_path(rel), pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        joints = [self.model.joints[self.model.getJointId(n)] for n in robot.joint_names]
        self.iq = list(range(7)) + [j.idx_q for j in joints]
        self.iv = list(range(6)) + [j.idx_v for j in joints]

    def state(self, q, v, tau):
        """Pinocchio's (q, v, τ) for ours (τ: the joint torques; the base gets none)."""
        qp, vp, tp = pin.neutral(self.model), np.zeros(self.model.nv), np.zeros(self.model.nv)
        qp[self.iq], vp[self.iv], tp[self.iv[6:]] = q, v, tau
        return qp, vp, tp

    def frame(self, name: str) -> int:
        return self.model.getFrameId(name, pin.FrameType.BODY)

    def contact_terms(self, qp, vp, contacts) -> tuple[np.ndarray, np.ndarray]:
        """(J_c, J̇_c v) from Pinocchio: LOCAL_WORLD_ALIGNED frame Jacobians and classical accelerations."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, qp, vp, np.zeros(model.nv))
        pin.computeJointJacobians(model, data, qp)
        pin.updateFramePlacements(model, data)
        J, a = [], []
        for c in contacts:
            fid = self.frame(c.frame)
            J.append(pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[: c.rows])
            a.append(pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector[: c.rows])
        return np.vstack(J), np.concatenate(a)


__all__ = ["SOLO", "SOLO_FEET", "TALOS", "TALOS_SOLES", "FreeFlyer", "built", "random_state"]
