"""humanoid-reach's reduced rollout model: the maps between Talos's whole body and its right arm as
a fixed-base chain (:class:`nspi_sym.controllers.path_integral.RolloutModel`'s state, parameter and
input maps).

The chain's root is the whole body's base link at the start; the arm's parent link (the torso,
``torso_2_link``) has a fixed pose (R₀, o₀) in it. A world point p is seen by the chain at
p_r = o₀ + R₀ R(q)ᵀ (p − o(q)), the place it has relative to the torso at q, (R(q), o(q)) the
torso's pose in the whole body (m); at the start configuration this is p − base. The chain's
hand acceleration a_r (m/s², its root's axes) is R(q) R₀ᵀ a_r in the world. The whole body
executes it as the hand level's input v = Λ⁺(a − δ) (Λ, δ that level's terms in the whole-body
model; Λ⁺ = Λᵀ(ΛΛᵀ)⁻¹, Λ of full row rank 3 away from the arm's singular poses), so that its
hand acceleration δ + Λv is a.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from nspi_sym.campaigns.scenario import ScenarioParam
from nspi_sym.codegen.compile import compile_function
from nspi_sym.codegen.derived import attach_recipe, recipe_so_far
from nspi_sym.derive import derive
from nspi_sym.robots import Robot
from nspi_sym.task import Task

# the scenario parameters of the path integral on the arm chain
PARAMETERS = {
    "pi.rollout_frame": ScenarioParam(
        "torso",
        "path integral on the arm chain: the wall and the target in the chain's frame as seen from the torso at "
        "each control step ('torso', a parameter map of the state) or from the base at the start ('start')",
        choices=("torso", "start"),
    ),
    "pi.rollout_dt": ScenarioParam(
        0.0,
        "path integral on the arm chain: the rollouts' Euler step Δt_r (H steps look H·Δt_r ahead); 0 = Δt",
        "s",
        minimum=0.0,
        maximum=1.0,
    ),
    "pi.hand_acceleration_limit": ScenarioParam(
        0.0,
        "path integral on the arm chain: the norm of the hand acceleration the whole body executes bounded to "
        "this; 0 = no bound",
        "m/s²",
        minimum=0.0,
        maximum=1e3,
    ),
    "pi.executed_by": ScenarioParam(
        "body",
        "path integral on the arm chain: the chain's hand acceleration executed by the least-norm input of the "
        "whole body's joints ('body') or of the right arm's alone ('arm'; the levels above project it)",
        choices=("body", "arm"),
    ),
    "pi.rollout_input_limit": ScenarioParam(
        0.0,
        "path integral on the arm chain: its rollouts' input (mass-scaled torques, τ = L₀u + g) clipped to "
        "±this (RolloutModel.input_limits); 0 = not clipped",
        "√(kg)·m/s²",
        minimum=0.0,
        maximum=1e6,
    ),
    "pi.rollout_damping": ScenarioParam(
        0.01,
        "path integral: pseudo-inverse damping μ of the arm chain's hierarchy (its input mass-scaled, as "
        "panda-reach's; with the whole body's 1e-3 the gripper's nearly parallel sphere rows blow the rollouts up)",
        minimum=0.0,
    ),
}


def fixed_base_chain(urdf: str, robot: Robot, q0, joints: list[str], locked: dict, gravity) -> Robot:
    """The ``joints`` of ``robot`` (``urdf`` on a free flyer, ``locked`` locked) as a fixed-base chain:
    every other joint also locked, at its value in ``q0`` (rad); the base link is the root."""
    lock = dict(locked)
    lock.update({name: float(q0[7 + k]) for k, name in enumerate(robot.joint_names) if name not in joints})
    return Robot.from_urdf(urdf, locked_joints=lock, gravity=gravity)


def torso_frame_map(robot: Robot, chain: Robot, torso: str, q: ca.SX):
    """(to_chain, rotation): to_chain(p) = o₀ + R₀ R(q)ᵀ (p − o(q)) for a world point p (m, an SX of
    q), and the rotation R(q) R₀ᵀ from the chain's root axes to the world's; ``torso`` is the
    link both robots share, ``q`` the whole body's configuration."""
    q_chain = ca.SX.sym("q", chain.nq)
    pose = ca.Function("torso_in_chain", [q_chain], [chain.frame_position(torso), chain.frame_rotation(torso)])
    o0, R0 = (ca.DM(np.asarray(v, dtype=float)) for v in pose(np.zeros(chain.nq)))
    o = ca.substitute(robot.frame_position(torso), robot.q, q)
    R = ca.substitute(robot.frame_rotation(torso), robot.q, q)

    def to_chain(p) -> ca.SX:
        return o0 + ca.mtimes(R0, ca.mtimes(R.T, ca.DM(np.asarray(p, dtype=float)) - o))

    return to_chain, ca.mtimes(R, R0.T)


def arm_rows(robot: Robot, chain: Robot) -> list[int]:
    """The rows of the whole body's x = (q, v) that are the chain's x_r = (q_r, v_r) (free flyer:
    7 configuration and 6 rate coordinates before the joints)."""
    index = [robot.joint_names.index(n) for n in chain.joint_names]
    return [7 + i for i in index] + [robot.nq + 6 + i for i in index]


def parameter_map(hierarchy, x: ca.SX, moving: dict) -> ca.Function:
    """π: x ↦ p_r, the rollout ``hierarchy``'s parameter vector with each parameter named in
    ``moving`` the SX of x given there, the others at their values."""
    params = hierarchy.params
    named = ca.vertcat(*(params[k].symbol for k in moving))
    p_r = ca.substitute(params.symbol, named, ca.vertcat(*moving.values()))
    p_r = ca.substitute(p_r, params.symbol, ca.DM(hierarchy.parameter_vector()))
    return ca.Function("upper_body_params", [x], [p_r], ["x"], ["p_r"])


def hand_input_map(
    dynamics,
    full_hand: Task,
    inner,
    chain_x: ca.SX,
    rows: list[int],
    rotation=None,
    limit: float = 0.0,
    inputs: list[int] | None = None,
) -> ca.Function:
    """m: (x, ũ_r) ↦ v = Λ⁺(a − δ), compiled: a = R a_r, a_r = δ_r + Λ_r ũ_r the hand acceleration
    the chain's hand level ``inner`` predicts at x_r = x[rows] (``chain_x`` its state symbol), R =
    ``rotation`` (an SX of x; None: the identity), Λ, δ those of ``full_hand`` in the whole body
    ``dynamics`` (its contact anchors at their values). ``limit`` > 0 (m/s²) bounds the executed
    acceleration's norm: a ← a·min(1, limit/‖a‖) (0: no bound). ``inputs``: the entries of the
    whole body's input v may use (e.g. the arm's joint torques; None: all): v = S(ΛS)⁺(a − δ) with S
    the selection of those columns, the least-norm input of the arm alone."""
    system = dynamics.system
    x = system.x
    u_r = ca.SX.sym("u_r", inner.Lambda.size2())
    outer = derive(system, full_hand.h, full_hand.params, name="hand", derivatives="directional")
    predicted = ca.substitute(inner.delta + ca.mtimes(inner.Lambda, u_r), chain_x, x[rows])
    if rotation is not None:
        predicted = ca.mtimes(rotation, predicted)
    if limit > 0:
        predicted = predicted * ca.fmin(1, limit / ca.sqrt(ca.sumsqr(predicted) + 1e-12))
    Lam, delta = outer.expr["Lambda"], outer.expr["delta"]
    S = ca.DM.eye(Lam.size2()) if inputs is None else ca.DM.eye(Lam.size2())[:, inputs]
    LS = ca.mtimes(Lam, S)
    v = ca.mtimes(S, ca.mtimes(LS.T, ca.solve(ca.mtimes(LS, LS.T), predicted - delta)))
    if dynamics.params.size:  # the contact anchors (Baumgarte terms in δ)
        v = ca.substitute(v, dynamics.params.symbol, dynamics.params.vector())
    fn = ca.Function("upper_body_input", [x, u_r], [v], ["x", "u_r"], ["v"])
    so_far = recipe_so_far("humanoid_arm.hand_input_map")  # in a scenario build: found by its recipe
    return compile_function(fn if so_far is None else attach_recipe(fn, so_far))
