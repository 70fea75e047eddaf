"""Every task of the library, on every model it applies to, against finite differences.

For a task map σ = h(x) on ẋ = f(x) + G(x)u, :func:`nspi_sym.derive` returns

* ``J``      = ∂h/∂q                                   (m × n_q),
* ``Jdot``   = Σ_i (∂J/∂x_i) f_i = L_f J, J along the drift (m × n_q),
* ``hdot``   = L_f h                                    (m × 1),
* ``delta``, ``Lambda`` with σ⁽ʳ⁾ = δ(x) + Λ(x) u for the relative degree r ∈ {1, 2}:
  r = 1: δ = L_f h, Λ = L_G h;  r = 2: δ = L_f² h, Λ = L_G L_f h.

They are checked here against quantities computed from nothing but ``h`` and the system's
``f`` and ``G`` evaluated numerically:

* J[:, k]   vs the 4th-order central difference of h along the state of q_k, step ε;
* Jdot      vs the 4th-order central difference of J along the direction f(x), step ε;
* δ, Λ      vs the TRUE dynamics: y(t) = h(φ_t(x)) with φ_t the flow of ẋ = f + G u for a
  constant u, computed by fine RK4 (forward and backward in time), and
  σ̇(0) ≈ [−y(2τ) + 8y(τ) − 8y(−τ) + y(−2τ)] / (12τ),
  σ̈(0) ≈ [−y(2τ) + 16y(τ) − 30y(0) + 16y(−τ) − y(−2τ)] / (12τ²).
  With u = 0 the derivative of order r is δ; with u = e_j it is δ + Λ e_j.
  Also hdot = σ̇(0) for u = 0 and, for r = 2, σ̇ does not change with u (L_G h ≡ 0).

Error measure (all terms): ‖derived − fd‖_∞ / max(‖fd‖_∞, 1) ≤ 1e-6 at each of 20 seeded
random states per case (a relative error for terms of size ≥ 1, absolute below; the states
are O(1) so the terms are). The parameters (obstacle centre, goal, ...) are drawn afresh at
every state, from one derivation per case, so the test also shows that changing a parameter
needs no re-derivation. Unicycle states include s = 0 (for every agent of a team, and for one
agent only).

The list of (task, model) cases is explicit: ``CASES`` of ``tests/support/derive_cases.py``. :func:`test_every_task_constructor_is_covered`
fails if a public constructor of :mod:`nspi_sym.tasks` has no case, and
:func:`test_cases_cover_every_applicable_model` fails if a constructor applies to a model of
:data:`MODELS` (builds a task that derives) without a case for that pair.
"""

from __future__ import annotations

import inspect

import casadi as ca
import numpy as np
import pytest

import nspi_sym
from nspi_sym import derive, models, tasks
from nspi_sym.errors import ConfigError, NspiError
from support.derive_cases import (
    CASES,
    DEPRECATED_TASK_CONSTRUCTORS,
    EPS,
    MODELS,
    N_STATES,
    NOT_TASK_CONSTRUCTORS,
    RK4_STEPS_PER_TAU,
    TAU,
    TAU_OF_MODEL,
    TOL,
    Case,
    rel_err,
    rk4_flow,
    sample_case,
    stencil_d1,
    stencil_d2,
)


@pytest.fixture(scope="module")
def derived():
    """One derivation per case, shared by the tests of this module."""
    out = {}
    for case in CASES:
        system = MODELS[case.model]()
        task = case.task(system)
        out[case.id] = (system, task, derive(system, task.h, task.params, name=task.name))
    return out


# ----------------------------------------------------------------------------- the generic test


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_terms_match_finite_differences(case: Case, derived):
    """J, Jdot, hdot, δ, Λ of ``case`` match finite differences of h and of the true flow at 20 states."""
    system, task, terms = derived[case.id]
    assert terms.relative_degree == case.degree, f"{case.id}: relative degree {terms.relative_degree}"
    rng = np.random.default_rng([20240517, len(case.id), sum(map(ord, case.id))])
    X, P = sample_case(case, system, terms, rng)
    n, m, nq, nu = N_STATES, terms.dim, system.nq, system.nu

    def ev(fn, xs, ps):
        """fn over the columns of xs, ps: array (rows × cols × B)."""
        b = xs.shape[1]
        rows, cols = fn.size_out(0)
        out = np.asarray(fn.map(b)(xs, ps), dtype=float)  # rows × (B·cols), sample-major columns
        return out.reshape(rows, b, cols).transpose(0, 2, 1)

    h = lambda xs, ps: ev(terms.h, xs, ps)[:, 0, :]  # m × B
    J = ev(terms.J, X, P)
    Jdot = ev(terms.Jdot, X, P)
    Lam = ev(terms.Lambda, X, P)
    delta = ev(terms.delta, X, P)[:, 0, :]
    hdot = ev(terms.hdot, X, P)[:, 0, :]
    assert J.shape == (m, nq, n) and Lam.shape == (m, nu, n)
    for name, arr in (("J", J), ("Jdot", Jdot), ("Lambda", Lam), ("delta", delta), ("hdot", hdot)):
        assert np.all(np.isfinite(arr)), f"{case.id}: {name} not finite (s = 0 states included)"

    # J = ∂h/∂q: central differences along each configuration state
    J_fd = np.empty_like(J)
    for k, ix in enumerate(system.q_index):
        e = np.zeros((system.nx, 1))
        e[ix] = EPS
        J_fd[:, k, :] = stencil_d1(h(X + 2 * e, P), h(X + e, P), h(X - e, P), h(X - 2 * e, P), EPS)
    # Jdot = (∂J/∂x) f: central differences of J along the drift direction f(x)
    p_sys = system.params.vector()
    xdot = system.dynamics_function()
    zeros_u = np.zeros((nu, n))
    F = np.asarray(xdot.map(n)(X, zeros_u, np.tile(p_sys[:, None], (1, n))), dtype=float)
    Jx = lambda xs: ev(terms.J, xs, P)
    Jdot_fd = stencil_d1(Jx(X + 2 * EPS * F), Jx(X + EPS * F), Jx(X - EPS * F), Jx(X - 2 * EPS * F), EPS)

    # the true flow for u = 0 and u = e_j, all at once: columns (input j, state i)
    inputs = [np.zeros(nu)] + [np.eye(nu)[j] for j in range(nu)]
    XB = np.tile(X, (1, len(inputs)))
    PB = np.tile(P, (1, len(inputs)))
    UB = np.repeat(np.array(inputs).T, n, axis=1)
    xdot_b = xdot.map(XB.shape[1])
    PS = np.tile(p_sys[:, None], (1, XB.shape[1]))
    tau = TAU_OF_MODEL.get(case.model, TAU)
    dt = tau / RK4_STEPS_PER_TAU
    xp1, xp2 = rk4_flow(xdot_b, XB, UB, PS, dt, RK4_STEPS_PER_TAU)
    xm1, xm2 = rk4_flow(xdot_b, XB, UB, PS, -dt, RK4_STEPS_PER_TAU)
    y = {k: h(v, PB) for k, v in (("p2", xp2), ("p1", xp1), ("0", XB), ("m1", xm1), ("m2", xm2))}
    d1 = stencil_d1(y["p2"], y["p1"], y["m1"], y["m2"], tau).reshape(m, len(inputs), n)
    d2 = stencil_d2(y["p2"], y["p1"], y["0"], y["m1"], y["m2"], tau).reshape(m, len(inputs), n)
    sigma_r = d1 if case.degree == 1 else d2  # σ⁽ʳ⁾ for u = 0, e_1, ..., e_nu

    failures = []
    for i in range(n):
        checks = [
            ("J", J[:, :, i], J_fd[:, :, i]),
            ("Jdot", Jdot[:, :, i], Jdot_fd[:, :, i]),
            ("hdot", hdot[:, i], d1[:, 0, i]),
            ("delta", delta[:, i], sigma_r[:, 0, i]),
        ]
        for j in range(nu):
            checks.append((f"delta+Lambda e_{j}", delta[:, i] + Lam[:, j, i], sigma_r[:, 1 + j, i]))
            if case.degree == 2:  # L_G h ≡ 0: the input does not reach σ̇
                checks.append((f"sigma_dot(u=e_{j})", hdot[:, i], d1[:, 1 + j, i]))
        for name, got, ref in checks:
            err = rel_err(got, ref)
            if not err <= TOL:
                failures.append(f"state {i} x={X[:, i].round(3).tolist()}: {name} rel. error {err:.2e}")
    assert not failures, f"{case.id}:\n" + "\n".join(failures[:10])


@pytest.mark.parametrize("case", [c for c in CASES if c.degree == 2], ids=lambda c: c.id)
def test_second_order_terms_are_the_papers_form(case: Case, derived):
    """For r = 2, σ̈ = J q̈ + J̇ q̇ (paper, Sec. II) with q̇ = P f the drift of q (P selects q from x):

    δ = J̇ P f + J P (∂f/∂x) f (always) and, since (∂J/∂x) G = 0 on the shipped models (J does
    not vary along the inputs: P G = 0, or G constant and h free of the actuated states),
    Λ = J P (∂f/∂x) G; both evaluated from the derived J, Jdot.
    """
    system, task, terms = derived[case.id]
    P_sel = np.eye(system.nx)[system.q_index]
    dfdx = ca.Function("dfdx", [system.x, system.params.symbol], [ca.jacobian(system.f, system.x), system.f, system.G])
    rng = np.random.default_rng(7)
    X, P = sample_case(case, system, terms, rng)
    for i in range(N_STATES):
        x, p = X[:, i], P[:, i]
        A, f, G = (np.asarray(v, dtype=float) for v in dfdx(x, system.params.vector()))
        J = np.asarray(terms.J(x, p))
        Jdot = np.asarray(terms.Jdot(x, p))
        qdot = P_sel @ f
        assert rel_err(terms.delta(x, p), Jdot @ qdot + J @ P_sel @ A @ f) <= 1e-12
        assert rel_err(terms.Lambda(x, p), J @ P_sel @ A @ G) <= 1e-12


@pytest.mark.parametrize("case", [c for c in CASES if c.degree == 2], ids=lambda c: c.id)
def test_directional_derivatives_give_the_same_terms(case: Case, derived):
    """derivatives="directional" (jtimes along f) equals the Jacobian-times-f form to rounding."""
    system, task, terms = derived[case.id]
    directional = derive(system, task.h, task.params, name=task.name, derivatives="directional")
    assert directional.relative_degree == 2
    X, P = sample_case(case, system, terms, np.random.default_rng(11))
    for i in range(N_STATES):
        x, p = X[:, i], P[:, i]
        for name in ("delta", "Jdot", "Lambda", "J", "hdot"):
            a, b = np.asarray(getattr(terms, name)(x, p)), np.asarray(getattr(directional, name)(x, p))
            assert rel_err(b, a) <= 1e-12, f"{case.id}: {name} at state {i}"


def test_an_unknown_derivative_form_names_the_argument():
    system = models.unicycle()
    task = tasks.position(system)
    with pytest.raises(ConfigError, match=r"derivatives='forward' must be one of \['jacobian', 'directional'\]"):
        derive(system, task.h, task.params, derivatives="forward")
    with pytest.raises(ConfigError, match="derivatives='forward'"):
        nspi_sym.Hierarchy(system, [(task, nspi_sym.PD(1.0, 1.0))], derivatives="forward")


# ----------------------------------------------------------------------------- coverage


def test_every_task_constructor_is_covered():
    """Each public name of nspi_sym.tasks is a covered task constructor, a listed helper or a listed
    deprecated name."""
    exported = set(tasks.__all__)
    covered = {c.constructor.__name__ for c in CASES}
    listed = NOT_TASK_CONSTRUCTORS | DEPRECATED_TASK_CONSTRUCTORS
    assert listed <= exported, "a listed helper or deprecated name is no longer exported; update the list"
    missing = exported - covered - listed
    assert not missing, (
        f"task constructors without a derivation test case: {sorted(missing)}; add them to CASES of tests/support/derive_cases.py"
    )
    for c in CASES:
        assert getattr(tasks, c.constructor.__name__) is c.constructor


def test_helpers_are_not_task_constructors():
    """The names excluded from coverage return SX activation values, not Tasks."""
    m = ca.SX.sym("m")
    assert isinstance(tasks.hard_activation(m), ca.SX)
    assert isinstance(tasks.smooth_activation(m, sharpness=2.0), ca.SX)
    assert NOT_TASK_CONSTRUCTORS == {"hard_activation", "smooth_activation"}


def _default_build(constructor, system):
    """The constructor with the arguments every call needs (formation offsets need one per agent)."""
    if constructor in (tasks.formation_offsets, tasks.neighbour_offsets):
        others = [a.name for a in system.agents[1:]]
        return constructor(system, [(1.0, 0.0)] * len(others))
    return constructor(system)


@pytest.mark.parametrize("name", sorted(set(tasks.__all__) - NOT_TASK_CONSTRUCTORS - DEPRECATED_TASK_CONSTRUCTORS))
def test_cases_cover_every_applicable_model(name):
    """For every model of MODELS: the pair (constructor, model) has a case, or building it fails clearly.

    "Fails clearly" is an nspi_sym error (ModelError/DerivationError) naming what is missing,
    raised by the constructor or by derive().
    """
    constructor = getattr(tasks, name)
    assert callable(constructor) and "system" in inspect.signature(constructor).parameters
    have = {c.model for c in CASES if c.constructor is constructor}
    for model, make in MODELS.items():
        if model in have:
            continue
        system = make()
        try:
            task = _default_build(constructor, system)
            derive(system, task.h, task.params, name=task.name)
        except NspiError as exc:
            assert str(exc), f"{name} on {model}: empty error message"
        else:
            pytest.fail(
                f"{name} applies to model {model!r} but CASES has no case for it; add one to tests/support/derive_cases.py"
            )
