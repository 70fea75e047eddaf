"""The linearised cones against their definitions: the inscribed pyramid's rows against the cone
‖f_t‖ ≤ μ f_z, and the wrench cone's 16 rows against the corner forces' linear programme (a
wrench is in the cone iff some corner forces, each in its 4-face pyramid, sum to it)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import linprog

from nspi_sym.controllers.contact_forces_cone import cone_rows, pyramid_rows, wrench_cone_matrix
from nspi_sym.errors import ConfigError
from support.contact import TALOS, TALOS_SOLES, built
from support.robots import needs_erd

MU = 0.7


@pytest.mark.parametrize("faces", [3, 4, 8])
def test_the_pyramid_is_inscribed_in_the_cone(faces):
    f = ca.SX.sym("f", 3)
    rows = ca.Function("rows", [f], [pyramid_rows(f, MU, faces)])
    rng = np.random.default_rng(faces)
    for _ in range(500):
        force = np.concatenate([rng.normal(size=2), [rng.uniform(0.1, 2.0)]])
        r = np.asarray(rows(force)).ravel()
        if r.min() >= 0:
            assert np.linalg.norm(force[:2]) <= MU * force[2] + 1e-12
    for k in range(faces):  # the edges between faces lie on the cone
        phi = (2 * k + 1) * np.pi / faces
        r = np.asarray(rows([MU * np.cos(phi), MU * np.sin(phi), 1.0])).ravel()
        assert np.sort(r)[:2] == pytest.approx([0.0, 0.0], abs=1e-12)


def corner_generators(mu, fwd, back, half):
    """The 16 edges of the four corners' pyramids (|f_x|, |f_y| ≤ μ' f_z) as wrenches about the
    rectangle's centre, in the sole frame."""
    m, X, Y = mu * np.cos(np.pi / 4), (fwd + back) / 2, half
    out = []
    for corner in ([X, Y, 0], [X, -Y, 0], [-X, Y, 0], [-X, -Y, 0]):
        for edge in ([m, m, 1], [m, -m, 1], [-m, m, 1], [-m, -m, 1]):
            out.append(np.concatenate([edge, np.cross(corner, edge)]))
    return np.array(out).T


def test_the_wrench_cone_is_the_corner_pyramids_sum():
    fwd, back, half = 0.12, 0.08, 0.065
    U = wrench_cone_matrix(MU, (fwd + back) / 2, half)
    G = corner_generators(MU, fwd, back, half)
    rng = np.random.default_rng(0)
    assert min((U @ (G @ rng.exponential(size=16))).min() for _ in range(500)) >= -1e-12
    inside = 0
    for _ in range(600):
        w = rng.normal(size=6) * [0.3, 0.3, 1.0, 0.05, 0.05, 0.03]
        w[2] = abs(w[2]) + 0.5
        lp = linprog(np.zeros(16), A_eq=G, b_eq=w, bounds=[(0, None)] * 16, method="highs")
        assert ((U @ w).min() >= 0) == (lp.status == 0)
        inside += lp.status == 0
    assert 100 < inside < 500  # both sides were sampled


@needs_erd
def test_the_sole_rows_are_the_wrench_cone_in_the_sole_frame():
    dyn = built(TALOS, TALOS_SOLES)
    rect = (0.12, 0.08, 0.065)
    lam = ca.SX.sym("lam", dyn.rows)
    cones = cone_rows(dyn, lam, MU, soles={f: rect for f, _ in TALOS_SOLES})
    assert cones.friction.numel() == 32 and len(cones.friction_names) == 32
    fn = ca.Function("rows", [dyn.robot.q, lam], [cones.friction, cones.normal])
    R_fn = ca.Function("R", [dyn.robot.q], [dyn.robot.frame_rotation(f) for f, _ in TALOS_SOLES])
    U = wrench_cone_matrix(MU, 0.1, 0.065)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = dyn.q0 + np.concatenate([np.zeros(7), rng.uniform(-0.2, 0.2, dyn.robot.nq - 7)])
        w = rng.normal(size=12)
        rows, normal = (np.asarray(v).ravel() for v in fn(q, w))
        for k, R in enumerate(np.asarray(r) for r in R_fn(q)):
            f, m_o = w[6 * k : 6 * k + 3], w[6 * k + 3 : 6 * k + 6]
            centre = R @ [0.02, 0.0, 0.0]  # (forward − back)/2 ahead of the frame
            local = np.concatenate([R.T @ f, R.T @ (m_o - np.cross(centre, f))])
            np.testing.assert_allclose(rows[16 * k : 16 * (k + 1)], U @ local, atol=1e-12)
            assert normal[k] == f[2]


@needs_erd
def test_flat_contacts_need_their_soles():
    dyn = built(TALOS, TALOS_SOLES)
    lam = ca.SX.sym("lam", dyn.rows)
    with pytest.raises(ConfigError, match="missing \\['right_sole_link'\\]"):
        cone_rows(dyn, lam, MU, soles={"left_sole_link": (0.1, 0.1, 0.05)})
    with pytest.raises(ConfigError, match="forward, back, half_width"):
        cone_rows(dyn, lam, MU, soles={"left_sole_link": (0.1, 0.1), "right_sole_link": (0.1, 0.1, 0.05)})
    with pytest.raises(ConfigError, match="faces"):
        cone_rows(dyn, lam, MU, faces=2, soles={f: (0.1, 0.1, 0.05) for f, _ in TALOS_SOLES})
