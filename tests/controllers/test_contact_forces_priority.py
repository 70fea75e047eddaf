"""The priority-ordered change on small problems whose answer is known by hand, with scipy's SLSQP
as the stage solver (the filter's own stages use qpOASES: tests/controllers/test_contact_forces.py)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from nspi_sym.controllers.contact_forces_priority import lexicographic_change, null_space


def slsqp(key, H, g, A, lba, uba):
    """min ½ zᵀHz + gᵀz s.t. lba ≤ A z ≤ uba (infinite bounds dropped); None where it ends infeasible."""
    lo, hi = np.isfinite(lba), np.isfinite(uba)
    cons = [
        {"type": "ineq", "fun": lambda z: A[lo] @ z - lba[lo], "jac": lambda z: A[lo]},
        {"type": "ineq", "fun": lambda z: uba[hi] - A[hi] @ z, "jac": lambda z: -A[hi]},
    ]
    cons = [c for c, used in zip(cons, (lo.any(), hi.any())) if used]
    res = minimize(lambda z: 0.5 * z @ H @ z + g @ z, np.zeros(len(g)), jac=lambda z: H @ z + g,
                   constraints=cons, method="SLSQP", options={"ftol": 1e-15, "maxiter": 500})  # fmt: skip
    ok = np.all(A @ res.x >= lba - 1e-9) and np.all(A @ res.x <= uba + 1e-9)  # SLSQP may stop at a vertex
    return res.x if ok else None


def test_null_space_is_an_orthonormal_basis():
    rng = np.random.default_rng(0)
    M = rng.normal(size=(3, 2)) @ rng.normal(size=(2, 6))  # rank 2
    N = null_space(M)
    assert N.shape == (6, 4)
    np.testing.assert_allclose(M @ N, 0, atol=1e-12)
    np.testing.assert_allclose(N.T @ N, np.eye(4), atol=1e-12)
    assert null_space(np.zeros((0, 3))).shape == (3, 3)


def test_the_higher_level_is_kept_and_the_lower_gives_way():
    # u = (u1, u2, u3); the row u1 + u2 ≥ 1; level 1 watches u1, level 2 watches u2; u3 moves nothing
    C, d = np.array([[1.0, 1.0, 0.0]]), np.array([1.0])
    levels = [np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]])]
    inf = np.full(3, np.inf)
    u = lexicographic_change(slsqp, C, d, np.eye(3), levels, np.zeros(3), -inf, inf)
    np.testing.assert_allclose(u, [0.0, 1.0, 0.0], atol=1e-6)  # level 1 unchanged, level 2 gives way
    # with u2 limited to 0.4, level 1 gives the rest
    u = lexicographic_change(slsqp, C, d, np.eye(3), levels, np.zeros(3), -inf, np.array([inf[0], 0.4, inf[2]]))
    np.testing.assert_allclose(u, [0.6, 0.4, 0.0], atol=1e-6)


def test_a_direction_no_level_watches_is_used_first():
    # the row u1 + u3 ≥ 1; level 1 watches u1: the change goes to u3, which no level sees
    C, d = np.array([[1.0, 0.0, 1.0]]), np.array([1.0])
    inf = np.full(3, np.inf)
    u = lexicographic_change(slsqp, C, d, np.eye(3), [np.array([[1.0, 0.0, 0.0]])], np.zeros(3), -inf, inf)
    np.testing.assert_allclose(u, [0.0, 0.0, 1.0], atol=1e-6)


def test_infeasible_rows_give_none():
    C, d = np.array([[1.0, 0.0]]), np.array([1.0])
    lim = np.full(2, 0.5)
    assert lexicographic_change(slsqp, C, d, np.eye(2), [np.eye(2)], np.zeros(2), -lim, lim) is None
