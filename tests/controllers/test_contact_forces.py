"""The contact-force filter (a min-change QP keeping the contact forces in their linearised cones)
against a brute-force reference: the least-distance programme solved by Lawson and Hanson's NNLS
(scipy.optimize.nnls on the dual), at seeded random states of a standing Solo12; its inactive
case, a degenerate active set, the contact accelerations, an infeasible cone and a closed loop.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import nnls

import nspi_sym as ns
from nspi_sym.controllers.contact_forces import ContactForceFilter
from nspi_sym.errors import ConfigError, ModelError
from nspi_sym.robots import ContactDynamics
from nspi_sym.scenarios.solo12 import com_shift
from support.robots import needs_erd

pytestmark = [needs_erd, pytest.mark.usefixtures("interpreted")]
MU = 0.7


@pytest.fixture(scope="module")
def solo():
    from nspi_sym.scenarios.solo12 import FEET, solo12, standing

    robot = solo12()
    q0 = standing(robot)
    return ContactDynamics(robot, FEET, q0=q0), np.concatenate([q0, np.zeros(robot.nv)])


def reference(C, d, W, u_h, lo=None, hi=None):
    """argmin ½ (u − u_h)ᵀ W (u − u_h) s.t. C u ≥ d (and lo ≤ u ≤ hi): with W = L Lᵀ and z = Lᵀ (u − u_h),
    the least-distance programme min ‖z‖ s.t. G z ≥ h, solved as NNLS of [Gᵀ; hᵀ] y ≈ e (Lawson–Hanson, ch. 23)."""
    n = len(u_h)
    rows, rhs = [C], [d]
    if lo is not None:
        rows += [np.eye(n), -np.eye(n)]
        rhs += [lo, -hi]
    A, b = np.vstack(rows), np.concatenate(rhs)
    Linv_T = np.linalg.inv(np.linalg.cholesky(W)).T
    G, h = A @ Linv_T, b - A @ u_h
    E = np.vstack([G.T, h[None, :]])
    e = np.zeros(n + 1)
    e[-1] = 1.0
    y, _ = nnls(E, e, maxiter=50 * E.shape[1])
    r = E @ y - e
    assert abs(r[-1]) > 1e-12, "the reference finds the rows infeasible"
    return u_h + Linv_T @ (-r[:n] / r[-1])


def random_state(x0, rng):
    x = x0.copy()
    x[7:19] += rng.uniform(-0.1, 0.1, 12)
    x[19:] = rng.uniform(-0.5, 0.5, 18)
    return x


def test_inactive_returns_the_input_itself(solo):
    dyn, x0 = solo
    strict = ContactForceFilter(dyn, MU, margin=2.0, compiled=False)
    loose = ContactForceFilter(dyn, MU, margin=1.0, compiled=False)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = random_state(x0, rng)
        inside = strict.filter(x, rng.uniform(-3, 3, 12))  # every row holds with 1 N to spare for `loose`
        assert loose.filter(x, inside) is inside and not loose.active
        assert loose.stats["active"][-1] == 0


@pytest.mark.parametrize("solver", ["qpoases", "osqp", "proxqp"])
def test_active_rows_hold_and_match_the_reference(solo, solver):
    dyn, x0 = solo
    filt = ContactForceFilter(dyn, MU, margin=1.0, min_normal=0.5, solver=solver, compiled=False)
    rng = np.random.default_rng(1)
    for _ in range(10):
        x, u_h = random_state(x0, rng), rng.uniform(-4, 4, 12)
        C, d, W = filt.terms(x)
        assert np.min(C @ u_h - d) < 0  # the composed input leaves a cone
        u = filt.filter(x, u_h)
        assert filt.active and np.min(C @ u - d) >= -1e-9
        assert np.abs(u - reference(C, d, W, u_h)).max() <= 1e-6
        # C u − d is the forces' rows: the filtered forces inside the pyramids with the margin
        f = dyn.forces_at(x, u).reshape(4, 3)
        assert np.all(MU * np.cos(np.pi / 4) * f[:, 2] - np.abs(f[:, :2]).max(axis=1) >= 1.0 - 1e-9)


def test_qpoases_is_hot_started_from_the_last_working_set(solo):
    dyn, x0 = solo
    filt = ContactForceFilter(dyn, MU, margin=1.0, compiled=False)
    rng = np.random.default_rng(6)
    x, u_h = random_state(x0, rng), rng.uniform(-4, 4, 12)
    for k in range(5):  # a slowly moving state and input, as from one control step to the next
        filt.filter(x + 1e-4 * k, u_h + 1e-3 * k)
    cold, *warm = filt.stats["iterations"]
    assert cold > 0 and max(warm) < cold
    filt.reset()
    filt.filter(x, u_h)
    assert filt.stats["iterations"] == [cold]  # reset forgets the working set


def test_input_limits_and_a_weight_are_part_of_the_qp(solo):
    dyn, x0 = solo
    W = np.diag(np.linspace(0.5, 3.0, 12))
    filt = ContactForceFilter(dyn, MU, margin=1.0, weight=np.diag(W), compiled=False)
    lo, hi = -2.5 * np.ones(12), 2.5 * np.ones(12)
    filt.reset(input_limits=(lo, hi))
    rng = np.random.default_rng(2)
    for _ in range(5):
        x, u_h = random_state(x0, rng), rng.uniform(-2.5, 2.5, 12)
        C, d, W_x = filt.terms(x)
        np.testing.assert_array_equal(W_x, W)
        u = filt.filter(x, u_h)
        assert np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9)
        assert np.abs(u - reference(C, d, W, u_h, lo, hi)).max() <= 1e-6


def test_a_degenerate_active_set_solves(solo):
    """margin m and f_min = m/μ' make the pyramid's apex (0, 0, f_min) a point where all four faces
    and the normal row meet: a foot pushed to pull the ground ends there, 5 active rows of rank 3."""
    dyn, x0 = solo
    m = 1.0
    filt = ContactForceFilter(dyn, MU, margin=m, min_normal=m / (MU * np.cos(np.pi / 4)), compiled=False)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = random_state(x0, rng)
        C, d, W = filt.terms(x)
        fl = [k for k, name in enumerate(filt.row_names) if name.startswith("FL_FOOT")]
        normal = filt.row_names.index("FL_FOOT.normal")
        u_h = -30.0 * C[normal] / np.linalg.norm(C[normal]) + rng.uniform(-1, 1, 12)
        u = filt.filter(x, u_h)
        rows = C @ u - d
        active = np.flatnonzero(rows <= 1e-7)
        assert set(fl) <= set(active)
        assert np.linalg.matrix_rank(C[active], tol=1e-8) < len(active)  # degenerate
        assert rows.min() >= -1e-9
        assert np.abs(u - reference(C, d, W, u_h)).max() <= 1e-6
        f = dyn.forces_at(x, u)[0:3]
        assert np.allclose(f, [0.0, 0.0, m / (MU * np.cos(np.pi / 4))], atol=1e-7)


def test_the_contact_accelerations_stay_zero(solo):
    dyn, x0 = solo
    filt = ContactForceFilter(dyn, MU, margin=1.0, compiled=False)
    acc = dyn.acceleration_function()
    rng = np.random.default_rng(4)
    for _ in range(5):
        x, u_h = random_state(x0, rng), rng.uniform(-4, 4, 12)
        u = filt.filter(x, u_h)
        assert filt.active
        contact = np.asarray(acc(x, u, dyn.system.params.vector())[1]).ravel()
        assert np.abs(contact).max() <= 1e-9


def test_an_infeasible_cone_raises_or_softens(solo):
    dyn, x0 = solo
    lo, hi = -0.05 * np.ones(12), 0.05 * np.ones(12)  # too little torque to press a foot with 20 N
    strict = ContactForceFilter(dyn, MU, margin=0.0, min_normal=20.0, compiled=False)
    strict.reset(input_limits=(lo, hi))
    with pytest.raises(ModelError, match="infeasible.*min_normal=20.0.*infeasible='soften'"):
        strict.filter(x0, np.zeros(12))
    soft = ContactForceFilter(dyn, MU, margin=0.0, min_normal=20.0, infeasible="soften", compiled=False)
    soft.reset(input_limits=(lo, hi))
    u = soft.filter(x0, np.zeros(12))
    assert np.all(np.isfinite(u)) and np.all(u >= lo - 1e-9) and np.all(u <= hi + 1e-9)
    assert soft.stats["violation"][-1] > 0
    # softened toward the least violation: the rows miss by less than with the composed input
    C, d, _ = soft.terms(x0)
    missed = np.linalg.norm(np.maximum(d - C @ u, 0.0))
    assert missed < np.linalg.norm(np.maximum(d - C @ np.zeros(12), 0.0))
    assert soft.stats["violation"][-1] == pytest.approx(np.max(d - C @ u), rel=1e-3)


def test_bad_arguments_are_named(solo):
    dyn, _ = solo
    with pytest.raises(ConfigError, match="contact-consistent dynamics"):
        ContactForceFilter(object(), MU)
    with pytest.raises(ConfigError, match="positive definite"):
        ContactForceFilter(dyn, MU, weight=-np.ones(12), compiled=False)
    with pytest.raises(ConfigError, match="mu"):
        ContactForceFilter(dyn, 0.0, compiled=False)
    with pytest.raises(ConfigError, match="solver"):
        ContactForceFilter(dyn, MU, solver="cplex", compiled=False)
    with pytest.raises(ConfigError, match="soles"):
        ContactForceFilter(dyn, MU, soles={"FL_FOOT": (0.1, 0.1, 0.05)}, compiled=False)


def test_a_closed_loop_leaves_the_cone_without_the_filter_and_stays_inside_with_it():
    dyn, h, x0 = com_shift()
    mu = 0.3
    free = ns.simulate(h, x0, T=0.3, dt=0.001, method="rk4")
    assert dyn.metrics(free.x[:-1], free.u, mu=mu)["friction_violations"] > 0
    filt = ContactForceFilter(dyn, mu, margin=0.5, hierarchy=h, compiled=False)
    held = ns.simulate(h, x0, T=0.3, dt=0.001, method="rk4", input_filter=filt)
    m = dyn.metrics(held.x[:-1], held.u, mu=mu)  # the stored u is the filtered one
    assert m["friction_violations"] == 0 and m["unilateral_violations"] == 0
    assert m["min_friction_margin"] >= 0.5 - 1e-6  # the pyramid's margin is inside the cone's
    assert held.stats["input_filter.active"].sum() > 0
    assert np.abs(held.errors[:, 0]).max() <= 1e-3  # the base stays upright: the CoM level gives way
    assert held.errors[-1, 1] < 0.5 * held.errors[0, 1]  # and the CoM still moves toward its target


def test_an_inactive_filter_leaves_the_closed_loop_unchanged_bit_for_bit():
    dyn, h, x0 = com_shift(25.0, 10.0, 0.03)
    free = ns.simulate(h, x0, T=0.02, dt=0.001, method="rk4")
    filt = ContactForceFilter(dyn, 10.0, margin=0.0, min_normal=0.0, hierarchy=h, compiled=False)
    same = ns.simulate(h, x0, T=0.02, dt=0.001, method="rk4", input_filter=filt)
    assert same.stats["input_filter.active"].sum() == 0
    np.testing.assert_array_equal(same.u, free.u)
    np.testing.assert_array_equal(same.x, free.x)


def test_flat_soles_on_talos_match_the_reference():
    from support.contact import TALOS, TALOS_SOLES, built

    dyn = built(TALOS, TALOS_SOLES)
    filt = ContactForceFilter(dyn, MU, margin=1.0, soles={f: (0.1, 0.1, 0.065) for f, _ in TALOS_SOLES}, compiled=False)
    assert filt.n_rows == 2 * 17
    x0 = np.concatenate([dyn.q0, np.zeros(dyn.robot.nv)])
    rng = np.random.default_rng(5)
    for _ in range(3):
        x = x0.copy()
        x[dyn.robot.nq :] = rng.uniform(-0.3, 0.3, dyn.robot.nv)
        u_h = rng.uniform(-20, 20, dyn.system.nu)
        C, d, W = filt.terms(x)
        u = filt.filter(x, u_h)
        assert filt.active and np.min(C @ u - d) >= -1e-9
        assert np.abs(u - reference(C, d, W, u_h)).max() <= 1e-6


def test_a_torque_offset_shifts_the_input(solo):
    """With u = τ − τ₀(x) (gravity fed forward, say) the rows are those of τ = u + τ₀."""
    dyn, x0 = solo
    offset = 0.3 * ca.sin(dyn.system.x[7:19])  # any τ₀(x), N·m
    shifted = ContactForceFilter(dyn, MU, torque_offset=offset, compiled=False)
    plain = ContactForceFilter(dyn, MU, compiled=False)
    tau0 = ca.Function("tau0", [dyn.system.x], [offset])
    rng = np.random.default_rng(7)
    for _ in range(3):
        x, u = random_state(x0, rng), rng.uniform(-4, 4, 12)
        (C, d, _), (C0, d0, _) = shifted.terms(x), plain.terms(x)
        tau = u + np.asarray(tau0(x)).ravel()
        np.testing.assert_allclose(C @ u - d, C0 @ tau - d0, atol=1e-10)
    with pytest.raises(ConfigError, match="torque_offset has shape"):
        ContactForceFilter(dyn, MU, torque_offset=ca.SX.zeros(3), compiled=False)


def test_on_mujoco_the_filtered_loop_stands_where_the_unfiltered_one_slips():
    pytest.importorskip("mujoco")
    from nspi_sym.campaigns import legged
    from nspi_sym.scenarios.solo12 import FEET, FOOT_RADIUS, urdf_path

    dyn, h, x0 = com_shift()
    mu, robot = 0.3, dyn.robot
    feet = ca.Function("feet", [robot.q], [ca.horzcat(*(robot.frame_position(f) for f in FEET))])

    def run(filt):
        plant = legged.floor_plant(h.system, urdf_path(), FEET, FOOT_RADIUS, friction=mu, physics_dt=5e-4)
        r = ns.simulate(h, x0, T=0.3, dt=1e-3, method="rk4", plant=plant, input_filter=filt)
        p0 = np.asarray(feet(r.x[0, : robot.nq]))
        return r, max(float(np.abs(np.asarray(feet(x[: robot.nq])) - p0)[:2].max()) for x in r.x)

    try:
        _, slip = run(None)
        assert slip > 0.01
    except FloatingPointError:  # the slipping feet make MuJoCo's state diverge
        pass
    r, slip = run(ContactForceFilter(dyn, mu, margin=0.5, hierarchy=h, compiled=False))
    assert slip < 0.01 and dyn.metrics(r.x[:-1], r.u, mu=mu)["friction_violations"] == 0


class Recorder:
    """An input filter that records (x, u_h, u*) of the filter it wraps."""

    def __init__(self, filt):
        self.filt, self.calls = filt, []

    def reset(self, params, input_limits):
        self.filt.reset(params, input_limits)

    def filter(self, x, u):
        out = self.filt.filter(x, u)
        self.calls.append((x.copy(), np.array(u), np.array(out)))
        return out


def test_the_degenerate_set_of_the_closed_form_attempt_solves():
    """The CoM shift with W = I (the smallest change in torque): after 40 ms both front feet sit at
    the apex of their margin-shifted pyramids, all their faces active: 12 active rows of rank 10,
    where a primal–dual active-set iteration cycled. qpOASES's u* equals the reference at every step."""
    dyn, h, x0 = com_shift()
    rec = Recorder(ContactForceFilter(dyn, 0.3, margin=0.5, compiled=False))
    ns.simulate(h, x0, T=0.05, dt=0.001, method="rk4", input_filter=rec)
    sets = []
    for x, u_h, u in rec.calls:
        C, d, W = rec.filt.terms(x)
        rows = C @ u - d
        active = np.flatnonzero(rows <= 1e-7)
        sets.append((len(active), int(np.linalg.matrix_rank(C[active], tol=1e-8))))
        assert rows.min() >= -1e-9
        assert np.abs(u - reference(C, d, W, u_h)).max() <= 1e-6
    assert (12, 10) in sets


def test_the_controller_names_a_filter_without_filter():
    _, h, _ = com_shift(25.0, 10.0, 0.03)
    with pytest.raises(ConfigError, match="input_filter=.*needs filter"):
        ns.Controller(h, 0.001, input_filter=object())


def lexicographic_reference(C, d, W, levels, u_h):
    """The priority-ordered change by scipy's SLSQP: stage by stage min ½‖Λ̂_k Δ‖² over the cone, each
    stage's Λ̂_k Δ then held by equality rows (an orthonormal basis of Λ̂_k's rows), last min ½ ΔᵀWΔ."""
    from scipy.optimize import minimize

    cons = [{"type": "ineq", "fun": lambda D: C @ (u_h + D) - d, "jac": lambda D: C}]
    D = np.zeros(len(u_h))
    opts = {"ftol": 1e-16, "maxiter": 1000}
    for L in levels:
        if not np.any(L):
            continue
        U, s, Vt = np.linalg.svd(L / np.linalg.norm(L), full_matrices=False)
        R = np.diag(s[s > 1e-9]) @ Vt[s > 1e-9]  # Λ̂ᵀΛ̂ = RᵀR with R of full row rank
        res = minimize(lambda D, R=R: 0.5 * np.sum((R @ D) ** 2), D, jac=lambda D, R=R: R.T @ (R @ D),
                       constraints=cons, method="SLSQP", options=opts)  # fmt: skip
        D, e = res.x, R @ res.x
        cons.append({"type": "eq", "fun": lambda D, R=R, e=e: R @ D - e, "jac": lambda D, R=R: R})
    res = minimize(lambda D: 0.5 * D @ W @ D, D, jac=lambda D: W @ D, constraints=cons, method="SLSQP", options=opts)
    return u_h + res.x


def test_in_priority_order_the_change_matches_a_stagewise_reference():
    dyn, h, x0 = com_shift()
    filt = ContactForceFilter(dyn, 0.3, margin=0.5, hierarchy=h, compiled=False)
    control = h.control_function()
    p, rng = h.parameter_vector(), np.random.default_rng(8)
    for _ in range(5):
        x = random_state(x0, rng)
        u_h = np.asarray(control(x, h.initial_memory(x, p), np.zeros(h.n_v), p)[0]).ravel()
        C, d, W = filt.terms(x)
        levels = filt.levels(x)
        assert np.min(C @ u_h - d) < 0
        u = filt.filter(x, u_h)
        assert np.min(C @ u - d) >= -1e-9
        ref = lexicographic_reference(C, d, W, levels, u_h)
        assert np.min(C @ ref - d) >= -1e-7
        # each stage's optimum: every level's change of task acceleration, then the change's size
        # (u* itself is not compared: where the cone leaves the internal forces a thin set, a 1e-8
        # difference in a level's kept value moves it by hundredths of a N·m)
        for L in levels:
            Lh = L / np.linalg.norm(L)
            assert np.linalg.norm(Lh @ (u - u_h)) == pytest.approx(np.linalg.norm(Lh @ (ref - u_h)), abs=1e-6)
        assert 0.5 * np.sum((u - u_h) ** 2) <= 0.5 * np.sum((ref - u_h) ** 2) * (1 + 1e-6)
