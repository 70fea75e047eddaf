"""The panda-reach hierarchy's closed-loop rollout in plain Python with Pinocchio (reference).

One rollout step of the path integral's end-effector level, written out by hand: at every
(sample, step) Pinocchio gives M(q) (``crba``), the frames' placements, Jacobians (world-
aligned) and classical accelerations at q̈ = 0, and the forward dynamics (``aba``); NumPy does
the task algebra of :mod:`nspi_sym.hierarchy` for the four levels of ``panda-reach``:

* every task's σ, J, δ = J a₀ + J̇v (a₀ = q̈ at u = 0) and Λ = J M⁻¹ L₀ (τ = L₀ u + g(q), the
  scenario's gravity compensation, g from ``computeGeneralizedGravity``);
* hard activations a = [threshold − σ > 0]·[σ̇ < 0] (joint limits, collision spheres);
* PD levels u_k = Λ_a⁺ (a ⊙ (K_p σ̃ − K_d σ̇ − δ)), damped inverses Λ_a⁺ = Λ_aᵀ(Λ_aΛ_aᵀ + μ²I)⁻¹;
* the end-effector level's input u₃ = Λ₃⁺Λ₃ v (task space, the scenario's default
  ``task_space=True``), v = ū + ŝ ε/√Δt;
* the successive composition u = u₁ + F₁(u₂ + F₂(u₃ + F₃ u₄)), F_k w = w − Λ_k⁺(Λ_k w);
* the Euler step and the rollout cost S = Σ_t (L(x) Δt + α ŝ ū_t·ε_t √Δt + ½ α‖ū_t‖² Δt) + φ(x_H), with
  x = x_t or x_{t+1} as the sampler's ``cost_timing`` ("start" or "end"),
  L = w‖p − p*‖² + w_v‖ṗ‖² + w_c Σ max(0, threshold − σ_i)², φ = w_T‖p − p*‖² + w_Tv‖ṗ‖².

A collision sphere (centre c in its link's frame, radius r) has world centre x = p + R c,
velocity J_x v with J_x = J_lin − [R c]× J_ang, and acceleration at q̈ = 0
a_lin + α × (R c) + ω × (ω × R c); with the box distance d(x) (gradient g, Hessian Hd),
σ = d − r, σ̇ = gᵀẋ, δ = gᵀ(J_x a₀ + ẍ₀) + ẋᵀ Hd ẋ.

Slow by design (the Python overhead of a per-sample, per-step loop is what the benchmark
measures): :func:`rollout_costs` over a few samples checks the compiled sampler's costs.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def box_distance(x, centre, half):
    """Signed distance (m) from ``x`` to an axis-aligned box, its gradient and Hessian."""
    s = np.sign(x - centre)
    z = np.abs(x - centre) - half
    pos = np.maximum(z, 0.0)
    out = float(np.sqrt(pos @ pos))
    if out > 0:
        g_hat = pos / out
        P = np.diag((z > 0).astype(float))
        Hd = (P - np.outer(g_hat, g_hat)) / out
        return out, s * g_hat, (s[:, None] * Hd) * s[None, :]
    k = int(np.argmax(z))
    g = np.zeros(3)
    g[k] = s[k]
    return float(z[k]), g, np.zeros((3, 3))


def damped_solve(A: np.ndarray, w: np.ndarray, mu: float) -> np.ndarray:
    """A⁺_μ w = Aᵀ (A Aᵀ + μ² I)⁻¹ w."""
    return A.T @ np.linalg.solve(A @ A.T + mu**2 * np.eye(A.shape[0]), w)


def panda_reach_reference(setup, values: dict) -> PandaReachReference:
    """The reference of a ``panda-reach`` setup built from ``values``: Pinocchio's model of the
    same URDF with the fingers locked at 0, and the scenario's collision spheres."""
    from nspi_sym.scenarios import panda_reach

    full = pin.buildModelFromUrdf(str(panda_reach.robots_directory() / panda_reach.URDF))
    model = pin.buildReducedModel(full, [full.getJointId(j) for j in panda_reach.FINGERS], pin.neutral(full))
    spheres = [(link, c, r) for link, items in panda_reach.SPHERES.items() for c, r in items]
    return PandaReachReference(model, setup, values, spheres, panda_reach.END_EFFECTOR)


class PandaReachReference:
    """The hierarchy of ``panda-reach`` (torque level, mass metric) evaluated with Pinocchio."""

    def __init__(self, model, setup, values: dict, spheres: list[tuple[str, np.ndarray, float]], ee: str):
        if not values["pi.task_space"]:
            raise ValueError("the reference implements the task-space input (task_space=True) only")
        self.model, self.data = model, model.createData()
        h = setup.hierarchy
        robot = h.system.robot
        self.L0 = np.asarray(h.system.input_matrix, dtype=float)
        self.gravity_compensation = bool(h.system.gravity_compensation)
        self.lo, self.hi = robot.lower_limits, robot.upper_limits
        self.values = values
        self.mu = values["damping"]
        self.ee = model.getFrameId(ee)
        self.spheres = [(model.getFrameId(link), np.asarray(c, dtype=float), r) for link, c, r in spheres]
        self.frames = sorted({f for f, _, _ in self.spheres} | {self.ee})
        self.target = np.asarray(values["target"], dtype=float)
        self.box = (
            np.asarray(values["wall_centre"], dtype=float),
            np.asarray(values["wall_half_extents"], dtype=float),
        )
        self.q_post = np.asarray(values["start"], dtype=float)

    def _kinematics(self, q, v):
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        out = {}
        for f in self.frames:
            J = pin.getFrameJacobian(model, data, f, LWA)
            acc = pin.getFrameClassicalAcceleration(model, data, f, LWA)
            vel = pin.getFrameVelocity(model, data, f, LWA)
            out[f] = (data.oMf[f].translation.copy(), data.oMf[f].rotation.copy(), J.copy(), acc.linear.copy(),
                      acc.angular.copy(), vel.angular.copy())  # fmt: skip
        return out

    def levels(self, q, v, Minv_L0, a0):
        """(σ̃, σ̇, δ, Λ, activation) of the four levels at (q, v)."""
        val = self.values
        kin = self._kinematics(q, v)
        n = len(q)
        # level 1: joint limits, rows (u_i − q_i, q_i − l_i)
        J1 = np.zeros((2 * n, n))
        J1[0::2] = -np.eye(n)
        J1[1::2] = np.eye(n)
        s1 = np.empty(2 * n)
        s1[0::2], s1[1::2] = self.hi - q, q - self.lo
        target1 = val["limit_margin"] * np.repeat(self.hi - self.lo, 2)
        rate1 = J1 @ v
        act1 = ((target1 - s1 > 0) & (-rate1 > 0)).astype(float)
        l1 = (target1 - s1, rate1, J1 @ a0, J1 @ Minv_L0, act1)
        # level 2: collision spheres against the box
        rows = []
        for f, c, r in self.spheres:
            p, R, J, a_lin, alpha, omega = kin[f]
            rc = R @ c
            Jx = J[:3] - skew(rc) @ J[3:]
            xdot = Jx @ v
            x_acc0 = Jx @ a0 + a_lin + np.cross(alpha, rc) + np.cross(omega, np.cross(omega, rc))
            d, g, Hd = box_distance(p + rc, *self.box)
            rows.append((d - r, g @ Jx, g @ xdot, g @ x_acc0 + xdot @ Hd @ xdot))
        s2 = np.array([r[0] for r in rows])
        J2 = np.array([r[1] for r in rows])
        rate2 = np.array([r[2] for r in rows])
        act2 = ((val["threshold"] - s2 > 0) & (-rate2 > 0)).astype(float)
        l2 = (val["safe_distance"] - s2, rate2, np.array([r[3] for r in rows]), J2 @ Minv_L0, act2)
        # level 3: end-effector position
        p, _, J, a_lin, _, _ = kin[self.ee]
        J3 = J[:3]
        l3 = (self.target - p, J3 @ v, J3 @ a0 + a_lin, J3 @ Minv_L0, np.ones(3))
        # level 4: posture
        l4 = (self.q_post - q, v.copy(), a0.copy(), Minv_L0.copy(), np.ones(n))
        return [l1, l2, l3, l4], p

    def step(self, x, v_ee, dt):
        """x⁺ (Euler) and the end-effector position at x, with the end-effector level's input v_ee."""
        model, data, val = self.model, self.data, self.values
        n = model.nv
        q, v = x[:n], x[n:]
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        Minv_L0 = np.linalg.solve(M, self.L0)
        tau_g = pin.computeGeneralizedGravity(model, data, q) if self.gravity_compensation else np.zeros(n)
        a0 = pin.aba(model, data, q, v, tau_g)
        levels, _ = self.levels(q, v, Minv_L0, a0)
        gains = [(val["limit_kp"], val["limit_kd"]), (val["collision_kp"], val["collision_kd"]), None,
                 (val["posture_kp"], val["posture_kd"])]  # fmt: skip
        us, lams = [], []
        for (err, rate, delta, Lam, act), g in zip(levels, gains):
            La = act[:, None] * Lam
            lams.append(La)
            if g is None:  # the path integral's level, in task space: Λ_a⁺Λ_a v
                us.append(damped_solve(La, La @ v_ee, self.mu))
            else:
                us.append(damped_solve(La, act * (g[0] * err - g[1] * rate - delta), self.mu))
        u = us[-1]
        for k in range(len(us) - 2, -1, -1):
            u = us[k] + u - damped_solve(lams[k], lams[k] @ u, self.mu)
        qdd = pin.aba(model, data, q, v, self.L0 @ u + tau_g)
        return np.concatenate([q + dt * v, v + dt * qdd])

    def clearances(self, q):
        pin.framesForwardKinematics(self.model, self.data, q)
        out = []
        for f, c, r in self.spheres:
            x = self.data.oMf[f].translation + self.data.oMf[f].rotation @ c
            out.append(box_distance(x, *self.box)[0] - r)
        return np.array(out)

    def ee_state(self, x):
        """End-effector position and velocity (m, m/s, world axes) at x = (q, v)."""
        n = self.model.nq
        pin.forwardKinematics(self.model, self.data, x[:n], x[n:])
        pin.updateFramePlacements(self.model, self.data)
        velocity = pin.getFrameVelocity(self.model, self.data, self.ee, LWA).linear.copy()
        return self.data.oMf[self.ee].translation.copy(), velocity

    def running_cost(self, x):
        val = self.values
        p, pdot = self.ee_state(x)
        e = p - self.target
        intrusion = np.maximum(0.0, val["threshold"] - self.clearances(x[: self.model.nq]))
        return (
            val["cost.weight"] * (e @ e)
            + val["cost.velocity_weight"] * (pdot @ pdot)
            + val["cost.clearance_weight"] * (intrusion @ intrusion)
        )

    def terminal_cost(self, x):
        p, pdot = self.ee_state(x)
        e = p - self.target
        return self.values["cost.terminal_weight"] * (e @ e) + self.values["cost.terminal_velocity_weight"] * (
            pdot @ pdot
        )

    def rollout_cost(self, x0, eps, ubar, dt, s_hat, alpha, importance_sampling, cost_timing="start"):
        """S of one rollout: noise ``eps`` (H × n_u), nominal ``ubar`` (H × n_u); ``cost_timing``
        "start" charges L(x_t) for t < H, "end" L(x_{t+1}) (as ``PathIntegral(cost_timing=...)``)."""
        x, S = np.asarray(x0, dtype=float).copy(), 0.0
        for t in range(eps.shape[0]):
            if cost_timing == "start":
                S += self.running_cost(x) * dt
            x = self.step(x, ubar[t] + s_hat * eps[t] / np.sqrt(dt), dt)
            if cost_timing == "end":
                S += self.running_cost(x) * dt
            if importance_sampling:
                S += alpha * s_hat * (ubar[t] @ eps[t]) * np.sqrt(dt) + 0.5 * alpha * (ubar[t] @ ubar[t]) * dt
        return S + self.terminal_cost(x)
