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

import itertools
from typing import Any

import casadi as ca

from .errors import ConfigError

_TINY = 1e-24  # squared row norms below this count as zero rows


def pinv_rank_revealing(A: ca.SX, rank_tol: float = 1e-9) -> ca.SX:
    """Moore–Penrose pseudo-inverse (n × m) of the m × n matrix ``A`` by Greville's recursion."""
    m, n = A.shape
    if m == 0:
        return ca.SX(n, 0)
    a = A[0, :].T  # column n × 1
    aa = ca.dot(a, a)
    indep = aa > _TINY
    rows_pinv = ca.if_else(indep, a / ca.if_else(indep, aa, 1), ca.SX.zeros(n, 1))  # P_k = pinv(A[:k, :]), n × k
    for k in range(1, m):
        a = A[k, :].T
        aa = ca.dot(a, a)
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
    """Damped least-squares inverse Aᵀ (A Aᵀ + μ² I)⁻¹ with μ = ``damping`` > 0, as a matrix."""
    return PseudoInverse(A, damping).matrix


class PseudoInverse:
    """A⁺ of an m × n SX matrix, applied to vectors without forming it where that is cheaper.

    ``damping`` = μ > 0: A⁺_μ b = Aᵀ (A Aᵀ + μ² I)⁻¹ b through one Cholesky factor of the
    m × m matrix A Aᵀ + μ² I (symmetric positive definite, eigenvalues ≥ μ²), so it is backward
    stable. (CasADi's SX ``solve`` factorises by Gram–Schmidt QR, whose error grows with the
    square of the condition number: for a rank-deficient A and μ = 1e-3 it returned A⁺_μ with
    errors ~1e-4 where Cholesky's are ~1e-10.) The factor keeps the sparsity of A Aᵀ: for a
    banded A Aᵀ (tasks coupling neighbouring agents only) the factor is banded and
    :meth:`apply` costs O(m) operations, where the matrix A⁺_μ would be dense, O(m n).

    ``damping`` = 0: the exact Moore–Penrose inverse by Greville's recursion
    (:func:`pinv_rank_revealing`), which is formed as a matrix.

    ``metric`` = W (n × n, symmetric positive definite, e.g. the mass matrix M(q) of a
    torque-controlled robot): the W⁻¹-weighted inverse, whose A⁺ b is the least-squares
    solution of A x = b of least xᵀ W⁻¹ x: A⁺_W = W Aᵀ (A W Aᵀ)⁻¹ for full row rank (with
    damping W Aᵀ (A W Aᵀ + μ² I)⁻¹; exact, L (A L)⁺ with W = L Lᵀ, rank-revealing). With
    A = J M⁻¹ and W = M this is Khatib's dynamically consistent inverse, A⁺_M = Jᵀ(J M⁻¹ Jᵀ)⁻¹,
    and I − A⁺_M A the dynamically consistent null-space projector. A A⁺_W A = A still holds,
    so strict priority does; I − A⁺_W A is a projector orthogonal in the W⁻¹ inner product.
    """

    def __init__(self, A: ca.SX, damping: float = 0.0, rank_tol: float = 1e-9, metric: ca.SX | None = None):
        self.A = A
        self.damping = float(damping)
        self.metric = metric
        self._matrix: ca.SX | None = None
        self._factor: list[list[Any]] | None = None
        # W Aᵀ (n × m), the right factor of every form; W = I without a metric
        self._WAt = A.T if metric is None else ca.mtimes(metric, A.T)
        if self.damping > 0:
            m = A.size1()
            self._factor = _cholesky(ca.mtimes(A, self._WAt) + self.damping**2 * ca.SX.eye(m), self.damping**2)
        elif metric is None:
            self._matrix = pinv_rank_revealing(A, rank_tol)
        else:  # W = L Lᵀ: A⁺_W = L (A L)⁺, the W⁻¹-weighted minimum-norm least-squares inverse
            L = _lower_matrix(_cholesky(metric, _TINY))
            self._matrix = ca.mtimes(L, pinv_rank_revealing(ca.mtimes(A, L), rank_tol))

    def apply(self, b: ca.SX) -> ca.SX:
        """A⁺ b for an m × c ``b``."""
        if self._factor is None:
            assert self._matrix is not None  # exact form: the matrix is built in __init__
            return ca.mtimes(self._matrix, b)
        if self.A.size1() == 0:
            return ca.SX(self.A.size2(), b.size2())
        return ca.mtimes(self._WAt, _cholesky_solve(self._factor, b))

    @property
    def matrix(self) -> ca.SX:
        """A⁺ as an n × m matrix (dense in general; formed on first use)."""
        if self._matrix is None:
            if self.A.size1() == 0:
                self._matrix = ca.SX(self.A.size2(), 0)
            else:
                assert self._factor is not None  # damped form: the factor is built in __init__
                self._matrix = _cholesky_solve(self._factor, self._WAt.T).T
        return self._matrix


def _cholesky(M: ca.SX, floor: float) -> list[list]:
    """Lower Cholesky factor L (rows of SX scalars, L[i][j] for j ≤ i) of the symmetric positive
    definite M, whose eigenvalues are all ≥ ``floor`` > 0.

    Structural zeros of M below its profile stay exact zeros in L (SX folds 0·x and x + 0), so
    no work is spent on them. A pivot is never below the smallest eigenvalue in exact
    arithmetic, so clamping it at ``floor`` only guards against round-off.

    Column by column: L[j][j] = √max(M_jj − Σ_{k<j} L_jk², floor) and, for the rows below at
    once, L[i][j] = (M_ij − Σ_{k<j} L_ik L_jk) / L_jj, the sums one product of SX matrices
    (summed over k in increasing order from 0, the same operations as a scalar loop's).
    """
    m = M.size1()
    L: list[list[Any]] = [[None] * (i + 1) for i in range(m)]
    F = ca.SX.zeros(m, m)  # the factor so far (dense: entries found to be 0 are the constant 0)
    for j in range(m):
        row = F[j, :j].T  # L[j][0..j-1]
        d = M[j, j] - ca.dot(row, row)
        L[j][j] = ca.sqrt(ca.fmax(d, floor))
        if j + 1 < m:
            below = ca.densify(M[j + 1 :, j] - ca.mtimes(F[j + 1 :, :j], row)) / L[j][j]
            F[j + 1 :, j] = below
            for i in range(j + 1, m):
                L[i][j] = below[i - j - 1]
        F[j, j] = L[j][j]
    return L


def _lower_matrix(L: list[list]) -> ca.SX:
    """The rows of :func:`_cholesky`'s factor as an SX lower-triangular matrix."""
    m = len(L)
    out = ca.SX(m, m)
    for i, row in enumerate(L):
        for j, v in enumerate(row):
            out[i, j] = v
    return out


def _cholesky_solve(L: list[list], B: ca.SX) -> ca.SX:
    """M⁻¹ B = L⁻ᵀ L⁻¹ B by forward then backward substitution, row by row of B: row i of
    L Y = B is Y_i = (B_i − Σ_{k<i} L_ik Y_k) / L_ii, each sum one product of SX matrices
    (summed over k in increasing order from 0, the same operations as a scalar loop's)."""
    m, c = len(L), B.size2()
    Y = ca.SX.zeros(m, c)  # L Y = B (dense: entries found to be 0 are the constant 0)
    for i in range(m):
        Y[i, :] = ca.densify(B[i, :] - ca.mtimes(ca.horzcat(*L[i][:i]), Y[:i, :])) / L[i][i]
    X = ca.SX.zeros(m, c)  # Lᵀ X = Y
    for i in reversed(range(m)):
        column = ca.horzcat(*(L[k][i] for k in range(i + 1, m)))
        X[i, :] = ca.densify(Y[i, :] - ca.mtimes(column, X[i + 1 :, :])) / L[i][i]
    return X


def pinv(A: ca.SX, damping: float = 0.0, rank_tol: float = 1e-9) -> ca.SX:
    """Robust pseudo-inverse matrix: damped when ``damping`` > 0, exact rank-revealing otherwise."""
    return PseudoInverse(A, damping, rank_tol).matrix


MAX_COUPLED_ROWS = 6  # a blend over c coupled rows sums 2^c − 1 projectors


def blended_projection(A: ca.SX, a: ca.SX, inverse, structure: ca.SX | None = None):
    """P_a, the activation-blended projection onto the rows of ``A`` (m × n) with weights
    ``a`` ∈ [0, 1]^m, as ``(matrix, apply)`` with ``apply(w)`` = P_a w.

    Layer-cake form: with the activations sorted, a_(1) ≥ … ≥ a_(m), and P_k the orthogonal
    projector onto the rows of the k most active,

        P_a = Σ_k (a_(k) − a_(k+1)) P_k   (a_(m+1) = 0),

    written without sorting as Σ_S w_S P_S over the nonempty row sets S with
    w_S = max(0, min_{i∈S} a_i − max_{j∉S} a_j). A convex combination (Σ w_S = max a ≤ 1) of
    orthogonal projectors, so P_a is symmetric with eigenvalues in [0, 1] and I − P_a is a
    contraction (‖I − P_a‖ ≤ 1) for every a; P_a is continuous in a and is the projector onto
    the active rows where every a_i ∈ {0, 1}. (The plain blend A⁺ diag(a) A is neither
    symmetric nor bounded: norm ≈ 500 for rows [1, 0], [1, 10⁻³] at a = (1, 0.5).) Rows whose
    entries share no column of ``structure`` (default ``A``) are orthogonal, so the sum splits
    over the groups of coupled rows; a group of one row gives a_i A_i⁺ A_i. ``inverse(B)``
    returns the :class:`PseudoInverse` of a row subset B (damped or exact); with damping
    μ > 0 each P_S = B⁺_μ B still has eigenvalues in [0, 1).
    """
    m, n = A.shape
    structure = A if structure is None else structure
    groups = _coupled_row_groups(structure)
    big = [g for g in groups if len(g) > MAX_COUPLED_ROWS]
    if big:
        raise ConfigError(
            f"rows {big[0]} of a smoothly activated task are coupled (they share inputs); blending more than "
            f"{MAX_COUPLED_ROWS} coupled rows needs 2^{len(big[0])} − 1 projectors: split the task or use a hard activation"
        )
    terms = []  # (weight, rows, pseudo-inverse)
    for group in groups:
        for size in range(1, len(group) + 1):
            for subset in itertools.combinations(group, size):
                rest = [j for j in group if j not in subset]
                low = a[subset[0]]
                for i in subset[1:]:
                    low = ca.fmin(low, a[i])
                high = ca.SX(0)
                for j in rest:
                    high = ca.fmax(high, a[j])
                weight = ca.fmax(0, low - high)
                rows = list(subset)
                terms.append((weight, rows, inverse(A[rows, :])))

    def apply(w: ca.SX) -> ca.SX:
        out = ca.SX.zeros(n, w.size2())
        for weight, rows, inv in terms:
            out += weight * inv.apply(ca.mtimes(A[rows, :], w))
        return out

    matrix = ca.SX.zeros(n, n)
    for weight, rows, inv in terms:
        matrix += weight * ca.mtimes(inv.matrix, A[rows, :])
    return matrix, apply


def _coupled_row_groups(A: ca.SX) -> list[list[int]]:
    """The rows of A grouped so that rows of different groups share no structurally nonzero column."""
    m, n = A.shape
    parent = list(range(m))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    owner: dict[int, int] = {}
    for i in range(m):
        for k in range(n):
            if not A[i, k].is_zero():
                if k in owner:
                    parent[find(i)] = find(owner[k])
                else:
                    owner[k] = i
    groups: dict[int, list[int]] = {}
    for i in range(m):
        groups.setdefault(find(i), []).append(i)
    return list(groups.values())
