"""Singularity-robust pseudo-inverses as SX expressions.

CasADi's SX ``pinv`` is ``solve(A Aᵀ, A)ᵀ`` without damping and returns NaN for a singular
A Aᵀ, which is routine here (s = 0, inactive tasks, conflicting tasks). Two robust forms:

* :func:`pinv_rank_revealing` (``damping = 0``): the exact Moore–Penrose inverse by Greville's
  recursion over the rows of A, treating a row whose component orthogonal to the previous
  rows is below ``rank_tol`` (relative to its own norm) as dependent. N = I − A⁺A is then an
  exact orthogonal projector: idempotent, symmetric, A N = 0.
* :func:`pinv_damped` (``damping = μ > 0``): A⁺_μ = Aᵀ(A Aᵀ + μ² I)⁻¹, continuous in A. Its
  projector leaks: A (I − A⁺_μ A) = μ² (A Aᵀ + μ² I)⁻¹ A, whose norm is at most
  max_i μ² σ_i / (σ_i² + μ²) ≤ μ/2 over the singular values σ_i of A.

Both branches of SX ``if_else`` are evaluated, so every division is guarded inside its branch.
"""

from __future__ import annotations

import casadi as ca

_TINY = 1e-24  # squared row norms below this count as zero rows


def pinv_rank_revealing(A: ca.SX, rank_tol: float = 1e-9) -> ca.SX:
    """Moore–Penrose pseudo-inverse (n × m) of the m × n matrix ``A`` by Greville's recursion."""
    m, n = A.shape
    if m == 0:
        return ca.SX(n, 0)
    rows_pinv = None  # P_k = pinv(A[:k, :]) of shape (n × k)
    for k in range(m):
        a = A[k, :].T  # column n × 1
        aa = ca.dot(a, a)
        if rows_pinv is None:
            indep = aa > _TINY
            safe = ca.if_else(indep, aa, 1)
            rows_pinv = ca.if_else(indep, a / safe, ca.SX.zeros(n, 1))
            continue
        Ak = A[:k, :]  # k × n; pinv(Ak) = rows_pinv (n × k)
        d = ca.mtimes(rows_pinv.T, a)  # k × 1: coefficients of a on the previous rows
        c = a - ca.mtimes(Ak.T, d)  # component of a orthogonal to the row space so far
        cc = ca.dot(c, c)
        indep = ca.logic_and(cc > rank_tol**2 * aa, cc > _TINY)
        safe_cc = ca.if_else(indep, cc, 1)
        b_indep = c / safe_cc  # n × 1 (b as a column)
        b_dep = ca.mtimes(rows_pinv, d) / (1 + ca.dot(d, d))
        b = ca.if_else(indep, b_indep, b_dep)
        rows_pinv = ca.horzcat(rows_pinv - ca.mtimes(b, d.T), b)
    return rows_pinv


def pinv_damped(A: ca.SX, damping: float) -> ca.SX:
    """Damped least-squares inverse Aᵀ (A Aᵀ + μ² I)⁻¹ with μ = ``damping`` > 0.

    A Aᵀ + μ² I is symmetric positive definite (eigenvalues ≥ μ²), so it is solved by a
    Cholesky factorisation, which is backward stable. (CasADi's SX ``solve`` factorises by
    Gram–Schmidt QR, whose error grows with the square of the condition number: for a
    rank-deficient A and μ = 1e-3 it returned A⁺_μ with errors ~1e-4 where Cholesky's are ~1e-10.)
    """
    m = A.size1()
    if m == 0:
        return ca.SX(A.size2(), 0)
    M = ca.mtimes(A, A.T) + damping**2 * ca.SX.eye(m)
    return _spd_solve(M, A, damping**2).T


def _spd_solve(M: ca.SX, B: ca.SX, floor: float) -> ca.SX:
    """M⁻¹ B for a symmetric positive definite M whose eigenvalues are all ≥ ``floor`` > 0.

    Cholesky M = L Lᵀ, then two triangular solves. A pivot is never below the smallest
    eigenvalue in exact arithmetic, so clamping it at ``floor`` only guards against round-off.
    """
    m = M.size1()
    L = [[None] * m for _ in range(m)]
    for j in range(m):
        d = M[j, j] - sum((L[j][k] * L[j][k] for k in range(j)), ca.SX(0))
        L[j][j] = ca.sqrt(ca.fmax(d, floor))
        for i in range(j + 1, m):
            L[i][j] = (M[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0))) / L[j][j]
    Y = [None] * m  # L Y = B
    for i in range(m):
        Y[i] = (B[i, :] - sum((L[i][k] * Y[k] for k in range(i)), ca.SX.zeros(1, B.size2()))) / L[i][i]
    X = [None] * m  # Lᵀ X = Y
    for i in reversed(range(m)):
        X[i] = (Y[i] - sum((L[k][i] * X[k] for k in range(i + 1, m)), ca.SX.zeros(1, B.size2()))) / L[i][i]
    return ca.vertcat(*X)


def pinv(A: ca.SX, damping: float = 0.0, rank_tol: float = 1e-9) -> ca.SX:
    """Robust pseudo-inverse: damped when ``damping`` > 0, exact rank-revealing otherwise."""
    if damping > 0:
        return pinv_damped(A, damping)
    return pinv_rank_revealing(A, rank_tol)
