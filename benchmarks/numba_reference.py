"""The single-agent PI step in Numba: the peer a Python user would write instead of this project.

The same hierarchy and rollout as :mod:`numpy_reference` (obstacle-distance task, PD, hard
activation, above the goal task driven by the path-integral input ŝ ε/√Δt; explicit Euler;
L = w‖p − p_g‖² charged at the start of each step, φ = L(x_T)), written as one loop per sample
and compiled by Numba with ``parallel=True``: each thread takes samples (``prange``), draws
their normals with Numba's own generator, rolls them out, then the weights
w_j = exp(−(S_j − min S)/λ) and the input ũ = (ŝ/√Δt) Σ_j w_j ε_{j,0} / Σ_j w_j are formed.
No ``fastmath``: the arithmetic is IEEE as NumPy's, so the costs on the same noise agree with
:func:`numpy_reference.rollout_costs` to rounding (:func:`check_against_numpy`).

Install: ``pip install numba`` (the ``bench`` extra of pyproject.toml).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy_reference import rollout_costs


@numba.njit(cache=False, inline="always")
def _rollout(x0, noise, j, dt, scale, cx, cy, safe_distance, threshold, kp, kd, gx, gy, weight):
    """S_j of sample j on its noise ``noise[j]`` (H, 2): the loop body of numpy_reference.rollout_costs."""
    px, py, s, th = x0[0], x0[1], x0[2], x0[3]
    S = 0.0
    for t in range(noise.shape[1]):
        c, sn = math.cos(th), math.sin(th)
        dx, dy = px - cx, py - cy
        d = math.sqrt(dx * dx + dy * dy)
        radial = (dx * c + dy * sn) / d
        tangential = (dy * c - dx * sn) / d
        a = 1.0 if ((threshold - d) > 0) and (-(dx * c + dy * sn) > 0) else 0.0
        lam_a = a * radial
        lam_w = a * s * tangential
        delta = s * s * tangential * tangential / d
        d_rate = s * radial
        rhs = kp * (safe_distance - d) - kd * d_rate - delta
        norm2 = lam_a * lam_a + lam_w * lam_w
        inv = 1.0 / norm2 if norm2 > 1e-24 else 0.0
        pa, pw = lam_a * inv, lam_w * inv
        u1a, u1w = pa * a * rhs, pw * a * rhs
        va, vw = scale * noise[j, t, 0], scale * noise[j, t, 1]
        proj = lam_a * va + lam_w * vw
        ua = u1a + va - pa * proj
        uw = u1w + vw - pw * proj
        S += weight * ((px - gx) ** 2 + (py - gy) ** 2) * dt
        px = px + dt * s * c
        py = py + dt * s * sn
        s = s + dt * ua
        th = th + dt * uw
    return S + weight * ((px - gx) ** 2 + (py - gy) ** 2)


@numba.njit(parallel=True, cache=False)
def _costs(x0, noise, dt, scale, cx, cy, safe_distance, threshold, kp, kd, gx, gy, weight):
    M = noise.shape[0]
    S = np.empty(M)
    for j in numba.prange(M):
        S[j] = _rollout(x0, noise, j, dt, scale, cx, cy, safe_distance, threshold, kp, kd, gx, gy, weight)
    return S


@numba.njit(parallel=True, cache=False)
def _step(x0, noise, lam, dt, scale, cx, cy, safe_distance, threshold, kp, kd, gx, gy, weight):
    M, H = noise.shape[0], noise.shape[1]
    S = np.empty(M)
    for j in numba.prange(M):
        for t in range(H):  # Numba's generator: one stream per thread
            noise[j, t, 0] = np.random.standard_normal()
            noise[j, t, 1] = np.random.standard_normal()
        S[j] = _rollout(x0, noise, j, dt, scale, cx, cy, safe_distance, threshold, kp, kd, gx, gy, weight)
    S_min = np.inf
    for j in range(M):
        if math.isfinite(S[j]) and S[j] < S_min:
            S_min = S[j]
    total, ua, uw = 0.0, 0.0, 0.0
    for j in range(M):
        w = math.exp(-(S[j] - S_min) / lam) if math.isfinite(S[j]) else 0.0
        total += w
        ua += w * noise[j, 0, 0]
        uw += w * noise[j, 0, 1]
    return np.array([scale * ua / total, scale * uw / total]), S


def _args(dt, s_hat, centre, safe_distance, threshold, kp, kd, goal, weight):
    return (dt, s_hat / math.sqrt(dt), *centre, safe_distance, threshold, kp, kd, *goal, weight)


def rollout_costs_numba(x0, noise, dt, s_hat, centre, safe_distance, threshold, kp, kd, goal, weight):
    """Costs S_j of every sample on ``noise`` (M, H, 2), as :func:`numpy_reference.rollout_costs`."""
    args = _args(dt, s_hat, centre, safe_distance, threshold, kp, kd, goal, weight)
    return _costs(np.asarray(x0, dtype=float), np.ascontiguousarray(noise, dtype=float), *args)


def pi_step_numba(x0, noise, lam, dt, s_hat, centre, safe_distance, threshold, kp, kd, goal, weight):
    """One PI step: fills ``noise`` (M, H, 2) with fresh normals, rolls out, weighs; returns (ũ, S)."""
    args = _args(dt, s_hat, centre, safe_distance, threshold, kp, kd, goal, weight)
    return _step(np.asarray(x0, dtype=float), noise, float(lam), *args)


def seed(value: int) -> None:
    """Seed Numba's generator (every thread's stream)."""
    _seed(value)


@numba.njit(parallel=True, cache=False)
def _seed(value):
    for i in numba.prange(numba.get_num_threads()):
        np.random.seed(value + i)


def check_against_numpy(x0, noise, lam, **kw) -> float:
    """Raise if Numba's costs or input differ from NumPy's on ``noise``; return the largest
    relative cost difference (the check the benchmark runs before timing)."""
    S_nb = rollout_costs_numba(x0, noise, **kw)
    S_np = rollout_costs(x0, noise, **kw)
    rel = float(np.max(np.abs(S_nb - S_np) / np.maximum(1.0, np.abs(S_np))))
    if not rel <= 1e-10:
        raise AssertionError(
            f"Numba's rollout costs differ from NumPy's by {rel:.2e} (relative); expected rounding only"
        )
    # the step draws its own noise: its costs and input must be NumPy's on that noise
    work = np.empty_like(noise)
    u_step, S_step = pi_step_numba(x0, work, lam, **kw)
    S_ref = rollout_costs(x0, work, **kw)
    rel_step = float(np.max(np.abs(S_step - S_ref) / np.maximum(1.0, np.abs(S_ref))))
    w = np.exp(-(S_ref - S_ref.min()) / lam)
    u_ref = kw["s_hat"] / math.sqrt(kw["dt"]) * (w @ work[:, 0]) / w.sum()
    if not (rel_step <= 1e-10 and np.allclose(u_step, u_ref, rtol=1e-8, atol=1e-12)):
        raise AssertionError(
            f"the Numba step differs from NumPy on its own noise: costs by {rel_step:.2e}, input {u_step} vs {u_ref}"
        )
    return max(rel, rel_step)
