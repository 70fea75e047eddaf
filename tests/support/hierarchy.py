"""The hierarchies of the priority tests (single agent, two agents, planar arm), their sampled
states with chosen tasks active, and probes that read a hierarchy's terms at a state.
"""

from __future__ import annotations

import numpy as np

import nspi_sym as ns
from nspi_sym import scenarios, tasks
from nspi_sym.controllers.base import ExternalController

EXACT = 1e-9  # "unchanged" with the undamped (rank-revealing) projector
C = np.array([20.0, 0.0])  # the scenarios' obstacle centre
N_STATES = 8


# ----------------------------------------------------------------------------- helpers
def rebuild(h: ns.Hierarchy, projector="successive", damping=0.0, external=(), smooth=False) -> ns.Hierarchy:
    """The same levels (tasks and controllers) as ``h`` with another projector/damping.

    ``external``: names of levels whose controller is replaced by a free input v_k.
    """
    levels = [ns.Level(e.task, Free() if e.task.name in external else e.controller) for e in h.levels]
    return ns.Hierarchy(h.system, levels, projector=projector, damping=damping, name=f"{h.name}_test")


class Free(ExternalController):
    """A stand-in external controller (PI/iLQR): its level's input is the free input v_k."""

    def bind(self, hierarchy, level_index):  # pragma: no cover - never simulated here
        raise NotImplementedError


class Probe:
    """Evaluates u, and per level: acc (δ+Λu), u_k, N_k, F_k (= I − Λ⁺Λ), raw Λ_k, activation."""

    def __init__(self, h: ns.Hierarchy):
        self.h = h
        outs, names = [h.u], ["u"]
        for e in h.levels:
            k = e.index
            outs += [h.task_acceleration(k), e.u, e.N, e.factor, e.terms.expr["Lambda"], e.activation]
            names += [f"acc{k}", f"u{k}", f"N{k}", f"F{k}", f"L{k}", f"a{k}"]
        self.f = h.function("probe", outs, names)
        self.K = len(h.levels)

    def __call__(self, x, params=None, v=None):
        h = self.h
        p = h.parameter_vector(params or {})
        v = np.zeros(h.n_v) if v is None else np.asarray(v, dtype=float)
        r = self.f(x=np.asarray(x, dtype=float), mem=np.zeros(h.n_mem), v=v, p=p)
        out = {k: np.asarray(val) for k, val in r.items()}
        for name in ("acc", "u", "a"):
            out[name] = [out.pop(f"{name}{k}").ravel() for k in range(self.K)] if name != "u" else out["u"].ravel()
        out["u_k"] = [out.pop(f"u{k}").ravel() for k in range(self.K)]
        for name in ("N", "F", "L"):
            out[name] = [out.pop(f"{name}{k}") for k in range(self.K)]
        return out


def heading_toward(rng, p, spread=1.3):
    """A heading θ with cos(∠(c − p) − θ) > cos(spread) > 0: the agent faces the obstacle."""
    d = C - p
    return np.arctan2(d[1], d[0]) + rng.uniform(-spread, spread)


def unicycle_state(rng, active: bool, s=None):
    """[px, py, s, θ] near the obstacle: active (distance 8.3–9.8 m, facing it) or inactive."""
    phi = rng.uniform(-np.pi, np.pi)
    if active:
        d = rng.uniform(8.3, 9.8)
        p = C + d * np.array([np.cos(phi), np.sin(phi)])
        th = heading_toward(rng, p)
    elif rng.uniform() < 0.5:  # beyond the threshold, any heading
        d = rng.uniform(10.3, 14.0)
        p = C + d * np.array([np.cos(phi), np.sin(phi)])
        th = rng.uniform(-np.pi, np.pi)
    else:  # within the threshold but facing away
        d = rng.uniform(8.3, 9.8)
        p = C + d * np.array([np.cos(phi), np.sin(phi)])
        th = heading_toward(rng, p) + np.pi
    speed = rng.uniform(0.3, 5.0) * rng.choice([-1.0, 1.0]) if s is None else s
    return np.array([p[0], p[1], speed, th])


def two_agent_state(rng, active=(True, True), s=(None, None)):
    return np.concatenate([unicycle_state(rng, a, sp) for a, sp in zip(active, s)])


ARM_CENTRE = np.array([1.0, 1.0])  # tasks.link_point_obstacle's default centre, threshold 0.5 m


def arm_state(rng, active: bool):
    """[q1, q2, q3, dq1, dq2, dq3] with the elbow within 0.1–0.45 m of the obstacle and moving
    toward it (active), or the elbow 0.6–1.2 m away (inactive). Unit links."""
    while True:
        dist = rng.uniform(0.1, 0.45) if active else rng.uniform(0.6, 1.2)
        ang = rng.uniform(-np.pi, np.pi)
        e = ARM_CENTRE + dist * np.array([np.cos(ang), np.sin(ang)])
        r = np.linalg.norm(e)
        if not 0.2 < r < 1.9:
            continue
        q2 = rng.choice([-1.0, 1.0]) * np.arccos((r**2 - 2.0) / 2.0)
        q1 = np.arctan2(e[1], e[0]) - q2 / 2.0
        q = np.array([q1, q2, rng.uniform(0.4, 2.6) * rng.choice([-1.0, 1.0])])
        dq = rng.uniform(-2, 2, 3)
        J = np.array(
            [
                [-np.sin(q1) - np.sin(q1 + q2), -np.sin(q1 + q2), 0.0],
                [np.cos(q1) + np.cos(q1 + q2), np.cos(q1 + q2), 0.0],
            ]
        )
        toward = (ARM_CENTRE - e) @ (J @ dq)
        if abs(toward) < 0.05:
            continue
        if active and toward < 0:
            dq = -dq
        return np.concatenate([q, dq])


def single_agent(**kw):
    return rebuild(scenarios.get("single-agent").build("pd").hierarchy, **kw)


def two_agents(**kw):
    return rebuild(scenarios.get("two-agents").build("pd").hierarchy, **kw)


def planar_arm(projector="successive", damping=0.0, external=(), activation="hard"):
    arm = ns.models.planar_arm(3)
    ctrl = {"elbow_obstacle": ns.PD(3.0, 1.0), "end_effector": ns.PD(4.0, 4.0), "joint_centering": ns.PD(1.0, 2.0)}
    levels = [
        tasks.link_point_obstacle(arm, link=2, activation=activation),
        tasks.frame_position(arm, name="end_effector"),
        tasks.posture(arm, name="joint_centering"),
    ]
    return ns.Hierarchy(
        arm,
        [(t, Free() if t.name in external else ctrl[t.name]) for t in levels],
        projector=projector,
        damping=damping,
        name="arm3",
    )


def random_override(rng, h: ns.Hierarchy, name: str):
    """A new value for parameter ``name``: targets moved, gains scaled."""
    default = h.params[name].default
    if name.endswith((".kp", ".kd")):
        return default * rng.uniform(1.5, 4.0) + rng.uniform(0.2, 1.0)
    if name.endswith((".distance",)):
        return default + rng.uniform(1.0, 3.0)
    return default + rng.uniform(-3.0, 3.0, default.size)


LOWER = {
    "single": ["goal.goal", "goal.kp", "goal.kd"],
    "two": ["centroid.goal", "centroid.kp", "centroid.kd", "spacing.distance", "spacing.kp", "spacing.kd"],
    "arm": [
        "end_effector.target",
        "end_effector.kp",
        "end_effector.kd",
        "joint_centering.centre",
        "joint_centering.kp",
        "joint_centering.kd",
    ],
}
LEVEL_OF = {"goal": 1, "centroid": 1, "spacing": 2, "end_effector": 1, "joint_centering": 2}
BUILD = {"single": single_agent, "two": two_agents, "arm": planar_arm}


def active_states(case, n=N_STATES, seed=0):
    rng = np.random.default_rng(seed)
    if case == "single":
        return [unicycle_state(rng, True) for _ in range(n)]
    if case == "two":  # both agents active, or only one of them
        pattern = [(True, True), (True, False), (False, True)]
        return [two_agent_state(rng, pattern[i % 3]) for i in range(n)]
    return [arm_state(rng, True) for _ in range(n)]


def assert_level1_active(out):
    assert out["a"][0].max() == 1.0, "state sampler failed to activate the obstacle task"


def active_rows(out, j=0):
    """Level j's task acceleration on its active rows (an inactive row is not protected: by design)."""
    return out["acc"][j][out["a"][j] == 1.0]
