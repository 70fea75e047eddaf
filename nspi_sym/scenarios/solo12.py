"""Solo12 of example-robot-data as :mod:`.quadruped_reach` uses it: its URDF with the scenario's
joint ranges on a free-flyer base, the standing pose and the three-feet start configuration.

The robot stands on its four feet frames at z = 0 (each foot a sphere of :data:`FOOT_RADIUS`);
the front-left leg (:data:`SWING`) is the one that swings. :func:`com_shift` is a standing Solo12
asked to move its centre of mass, the case the contact-force level is checked on.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import casadi as ca
import numpy as np

from nspi_sym.errors import ModelError
from nspi_sym.robots import Robot

from .panda_reach import robots_directory

URDF = "solo_description/robots/solo12.urdf"
LEGS = ("FL", "FR", "HL", "HR")
FEET = [f"{leg}_FOOT" for leg in LEGS]
SWING = "FL"
STANCE = [f"{leg}_FOOT" for leg in LEGS if leg != SWING]
SWING_FOOT = f"{SWING}_FOOT"
SWING_JOINTS = [f"{SWING}_{j}" for j in ("HAA", "HFE", "KFE")]
FOOT_RADIUS = 0.016  # m, Solo12's foot
STANDING = (0.0, 0.8, -1.6)  # rad, each leg's (HAA, HFE, KFE) standing
# the joints' ranges (rad): Solo12's URDF gives ±10 rad; these keep the hips sideways within ±0.9 rad
# and the knees bent (a straight knee is a singular leg)
JOINT_RANGES = {"HAA": (-0.9, 0.9), "HFE": (-1.5, 2.2), "KFE": (-2.8, -0.25)}


def urdf_path() -> str:
    """solo12.urdf of example-robot-data (its cmeel share folder)."""
    return str(robots_directory() / URDF)


def urdf_text(ranges: dict = JOINT_RANGES) -> str:
    """solo12.urdf with each revolute joint's limits set to ``ranges`` (by the joint name's suffix)."""
    root = ET.parse(urdf_path()).getroot()
    for joint in root.iter("joint"):
        suffix = joint.get("name", "").rsplit("_", 1)[-1]
        limit = joint.find("limit")
        if joint.get("type") == "revolute" and suffix in ranges and limit is not None:
            limit.set("lower", repr(float(ranges[suffix][0])))
            limit.set("upper", repr(float(ranges[suffix][1])))
    return ET.tostring(root, encoding="unicode")


def solo12(gravity=(0.0, 0.0, -9.81)) -> Robot:
    """Solo12 on a free-flyer base with the scenario's joint ranges, gravity ``gravity`` (m/s²)."""
    return Robot.from_urdf(urdf_text(), floating_base=True, gravity=gravity)


def q_function(robot, exprs) -> ca.Function:
    """``exprs`` (expressions of the robot's configuration q) as a casadi.Function of q."""
    return ca.Function("f", [robot.q], exprs)


def standing(robot) -> np.ndarray:
    """q with every leg at :data:`STANDING` and the feet frames at z = 0 under an upright base."""
    q = robot.neutral()
    q[7:] = list(STANDING) * 4
    z = q_function(robot, [ca.horzcat(*(robot.frame_position(f)[2] for f in FEET))])(q)
    q[2] = -float(np.mean(np.asarray(z)))
    return q


def start_configuration(robot, lift: float, margin: float) -> np.ndarray:
    """The start q (module docstring): least squares on the base position and the joints, the base
    upright. Residuals (m): the stance feet at their standing positions, the swing foot ``lift``
    above its standing position, the CoM's ground projection at the point ``margin`` inside the
    stance triangle on the inward normal of its edge nearest the CoM's standing projection, the base
    at its standing height (each weighted 100), and 10⁻² × the joints' change (rad)."""
    from scipy.optimize import least_squares

    from nspi_sym.robots.contact import convex_hull

    q_stand = standing(robot)
    feet = q_function(robot, [ca.horzcat(*(robot.frame_position(f) for f in FEET))])
    com = q_function(robot, [robot.center_of_mass()])
    p_stand = np.asarray(feet(q_stand), dtype=float)  # 3 × 4
    c_stand = np.asarray(com(q_stand), dtype=float).ravel()[:2]
    stance = [FEET.index(f) for f in STANCE]
    hull = convex_hull(p_stand[:2, stance].T)
    edges = [(hull[i], hull[(i + 1) % len(hull)]) for i in range(len(hull))]

    def signed(a, b, c):
        e = b - a
        return (e[0] * (c[1] - a[1]) - e[1] * (c[0] - a[0])) / np.linalg.norm(e)

    a, b = min(edges, key=lambda ab: signed(*ab, c_stand))
    e = (b - a) / np.linalg.norm(b - a)
    inward = np.array([-e[1], e[0]])
    c_target = c_stand + (margin - signed(a, b, c_stand)) * inward
    targets = p_stand.copy()
    targets[2, FEET.index(SWING_FOOT)] += lift
    qs = ca.SX.sym("qs", 15)  # base position and joints; the base upright
    q_sym = ca.vertcat(qs[0:3], ca.DM([0.0, 0.0, 0.0, 1.0]), qs[3:])
    f_feet = ca.substitute(ca.horzcat(*(robot.frame_position(f) for f in FEET)), robot.q, q_sym)
    f_com = ca.substitute(robot.center_of_mass()[0:2], robot.q, q_sym)
    res = ca.vertcat(
        100 * ca.reshape(f_feet - targets, -1, 1),
        100 * (f_com - c_target),
        100 * (qs[2] - q_stand[2]),
        1e-2 * (qs[3:] - q_stand[7:]),
    )
    r_fn = ca.Function("r", [qs], [res])
    J_fn = ca.Function("J", [qs], [ca.jacobian(res, qs)])
    guess = np.concatenate([q_stand[:3], q_stand[7:]])
    sol = least_squares(
        lambda z: np.asarray(r_fn(z), dtype=float).ravel(),
        guess,
        jac=lambda z: np.asarray(J_fn(z), dtype=float),
        xtol=1e-14,
        ftol=1e-14,
        gtol=1e-14,
    )
    q = np.concatenate([sol.x[:3], [0.0, 0.0, 0.0, 1.0], sol.x[3:]])
    p = np.asarray(feet(q), dtype=float)
    miss = float(np.abs(p - targets).max())
    if miss > 1e-5:
        raise ModelError(
            f"quadruped-reach: no start configuration puts the feet in place with lift={lift} m and "
            f"start_margin={margin} m (a foot misses by {miss:.4f} m); choose a smaller lift or margin"
        )
    return q


def com_shift(kp: float = 400.0, kd: float = 40.0, shift: float = 0.05):
    """A standing Solo12 on its four feet (:class:`~nspi_sym.robots.ContactDynamics`, Baumgarte
    400, 40) asked to move its CoM's ground projection ``shift`` (m) forward of the feet's centre
    at its standing height, with PD gains ``kp``, ``kd``, below an upright base (PD 25, 10): at
    the defaults faster than friction μ = 0.3 allows. Returns (dynamics, hierarchy, x0)."""
    import nspi_sym as ns
    from nspi_sym import tasks
    from nspi_sym.robots import ContactDynamics

    robot = solo12()
    q0 = standing(robot)
    dyn = ContactDynamics(robot, FEET, q0=q0, baumgarte=(400.0, 40.0), name="solo12_shift")
    s = dyn.system
    c0 = np.asarray(q_function(robot, [robot.center_of_mass()])(q0), float).ravel()
    com = [
        tasks.support_center(s, FEET, target=(shift, 0.0)),
        tasks.center_of_mass(s, axes="z", target=[c0[2]], name="com_height"),
    ]
    levels = [(tasks.base_orientation(s), ns.PD(25.0, 10.0)), ns.Level(com, ns.PD(kp, kd))]
    h = ns.Hierarchy(
        s, levels, projector="augmented", derivatives="directional", composition="compensated", name="solo12_shift"
    )
    return dyn, h, np.concatenate([q0, np.zeros(robot.nv)])
