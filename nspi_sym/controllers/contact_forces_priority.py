"""The contact-force filter's change in priority order: a sequence of QPs, one per level.

Given the cone rows C u ≥ d (:mod:`.contact_forces`), the input limits, the composed input u_h
and the levels' input matrices Λ_1 … Λ_K (activated, highest priority first), the change
Δ = u − u_h is chosen lexicographically:

    e_1 = min ‖Λ̂_1 Δ‖²  over the feasible Δ (C (u_h + Δ) ≥ d, u_min ≤ u_h + Δ ≤ u_max),
    e_k = min ‖Λ̂_k Δ‖²  over the feasible Δ with Λ_j Δ = Λ_j Δ_j* for every j < k,
    Δ*  = argmin ½ Δᵀ W Δ over the feasible Δ that keep every Λ_k Δ,

Λ̂_k = Λ_k / ‖Λ_k‖_F. Each stage's minimisers share one Λ_k Δ (the cost is strictly convex in
Λ_k Δ), so fixing it is the lexicographic constraint, and the last stage is strictly convex:
Δ* is unique. A level's task acceleration changes only where the cone cannot be met otherwise,
and then only after every level below it has given what it can; the change no level sees
(the internal forces of a robot on several feet) is free until the last stage.

Stage k is a QP in z, Δ = Δ₀ + B z, with B an orthonormal basis of the directions the levels
above leave (B = I first; after stage k, B ← B · null(Λ̂_k B)): Hessian (Λ̂_k B)ᵀ(Λ̂_k B) + εI
(ε = ``REGULARISATION``, which biases e_k by about ε), the cone and the input limits as rows of B z.
A stage is skipped when Δ₀ is already feasible and Λ_k Δ₀ = 0 (nothing can do better than 0), or
when Λ̂_k B = 0 (the directions left move nothing the level sees).
Each stage's solver is kept per (stage, size) and so hot-started from the previous step's.
"""

from __future__ import annotations

import numpy as np

REGULARISATION = 1e-9  # ε of each stage's Hessian (its task rows are scaled to norm 1)
RANK_TOL = 1e-9  # singular values of Λ̂_k B below this (relative to 1) span no task direction
FEASIBLE_TOL = 1e-6  # N


def null_space(M: np.ndarray, tol: float = RANK_TOL) -> np.ndarray:
    """An orthonormal basis (columns) of the null space of ``M``."""
    if M.shape[0] == 0:
        return np.eye(M.shape[1])
    _, s, Vt = np.linalg.svd(M, full_matrices=True)
    rank = int(np.sum(s > tol * max(1.0, float(s[0]) if s.size else 1.0)))
    return Vt[rank:].T.copy()


def lexicographic_change(solve, C, d, W, levels, u, lo, hi):
    """u* = u + Δ* (module docstring), or None when the rows cannot be met within the limits.

    ``solve(key, H, g, A, lba, uba)`` solves min ½ zᵀHz + gᵀz s.t. lba ≤ A z ≤ uba with the
    solver kept under ``key`` and returns z or None; ``levels``: the Λ_k (m_k × n_u arrays)."""
    n = len(u)
    delta, B, feasible = np.zeros(n), np.eye(n), False
    A_rows = np.vstack([C, np.eye(n)])

    def stage(key, H, g):
        base = u + delta
        lba = np.concatenate([d - C @ base, lo - base])
        uba = np.concatenate([np.full(len(d), np.inf), hi - base])
        return solve(key, H, g, A_rows @ B, lba, uba)

    for k, L in enumerate(levels):
        scale = float(np.linalg.norm(L))
        if B.shape[1] == 0:
            break
        if scale == 0.0:
            continue
        LB = (L / scale) @ B
        if np.linalg.norm(LB) <= RANK_TOL:  # the directions left move nothing this level sees
            continue
        r = (L / scale) @ delta
        if not (feasible and np.linalg.norm(r) <= RANK_TOL):
            z = stage((k, B.shape[1]), LB.T @ LB + REGULARISATION * np.eye(B.shape[1]), LB.T @ r)
            if z is None:
                return None
            delta = delta + B @ z
            feasible = True
        B = B @ null_space(LB)
    if B.shape[1] > 0:
        z = stage(("last", B.shape[1]), B.T @ W @ B, B.T @ (W @ delta))
        if z is None:
            return None
        delta = delta + B @ z
    sol = u + delta
    return sol if np.min(C @ sol - d) >= -FEASIBLE_TOL else None
