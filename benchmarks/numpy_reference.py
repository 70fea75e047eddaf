"""Hand-vectorised NumPy rollout of the single-agent hierarchy: the reference the compiled
sampler is measured against (and checked to give the same costs).

The rollout is the paper's: obstacle-distance task (PD, hard activation) above the goal task
(path integral, input ŝ ε/√Δt), the input u = u₁ + N₂ ũ with N₂ = I − Λ₁⁺Λ₁, explicit Euler,
running cost L = w‖p − p_g‖² at the start of each step (as iLQR charges it) and terminal cost φ = L(x_T). Everything is
vectorised over samples; the loop is over time steps only.
"""

from __future__ import annotations

import math

import numpy as np

# the single-agent scenario's defaults as rollout_costs takes them: obstacle centre (m), safe
# distance and activation threshold (m), the obstacle task's PD gains, the goal (m), the cost weight
SINGLE_AGENT = dict(
    centre=(20.0, 0.0), safe_distance=12.0, threshold=10.0, kp=3.0, kd=0.0, goal=(40.0, 0.0), weight=0.07
)


def rollout_costs(x0, noise, dt, s_hat, centre, safe_distance, threshold, kp, kd, goal, weight):
    """Costs S_j of the rollouts of every sample j; ``noise`` has shape (M, H, 2)."""
    M, H, _ = noise.shape
    px = np.full(M, float(x0[0]))
    py = np.full(M, float(x0[1]))
    s = np.full(M, float(x0[2]))
    th = np.full(M, float(x0[3]))
    S = np.zeros(M)
    cx, cy = centre
    gx, gy = goal
    scale = s_hat / math.sqrt(dt)
    for t in range(H):
        c, sn = np.cos(th), np.sin(th)
        dx, dy = px - cx, py - cy
        d = np.sqrt(dx * dx + dy * dy)
        radial = (dx * c + dy * sn) / d  # n·(cos θ, sin θ)
        tangential = (dy * c - dx * sn) / d
        active = ((threshold - d) > 0) & (-(dx * c + dy * sn) > 0)
        a = active.astype(float)
        lam_a = a * radial  # Λ₁ = [n·h, s (n × h)], rows scaled by the activation
        lam_w = a * s * tangential
        delta = s * s * tangential * tangential / d
        d_rate = s * radial
        rhs = kp * (safe_distance - d) - kd * d_rate - delta
        norm2 = lam_a * lam_a + lam_w * lam_w
        ok = norm2 > 1e-24
        inv = np.where(ok, 1.0 / np.where(ok, norm2, 1.0), 0.0)
        pa, pw = lam_a * inv, lam_w * inv  # Λ₁⁺ (column)
        u1a, u1w = pa * a * rhs, pw * a * rhs
        va, vw = scale * noise[:, t, 0], scale * noise[:, t, 1]
        # N₂ v = v − Λ₁⁺ (Λ₁ v)
        proj = lam_a * va + lam_w * vw
        ua = u1a + va - pa * proj
        uw = u1w + vw - pw * proj
        S += weight * ((px - gx) ** 2 + (py - gy) ** 2) * dt
        px = px + dt * s * c
        py = py + dt * s * sn
        s = s + dt * ua
        th = th + dt * uw
    S += weight * ((px - gx) ** 2 + (py - gy) ** 2)
    return S
