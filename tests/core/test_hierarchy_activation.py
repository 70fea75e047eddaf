"""Hard and smooth activation of a hierarchy's levels: continuity across the thresholds, the
smooth level's blended projector, and the smooth blend as a symmetric contraction.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios, tasks
from nspi_sym.errors import ConfigError
from support.hierarchy import C, Probe, rebuild, single_agent, two_agent_state

# ----------------------------------------------------------------------------- activation
_SWEEPS: dict[int, tuple] = {}


def _sweep(h, states):
    """Rows [u, N_2, δ_1 + Λ_1 u, a_1] along ``states``, in one mapped call."""
    cached = _SWEEPS.get(id(h))
    if cached is None or cached[0] is not h:
        col = ca.vertcat(h.u, ca.vec(h.levels[1].N), h.task_acceleration(0), h.levels[0].activation)
        cached = _SWEEPS[id(h)] = (h, h.function("sweep", [col], ["row"]))
    fn = cached[1]
    n = len(states)
    X = np.array(states, dtype=float).T
    p = np.tile(h.parameter_vector()[:, None], n)
    return np.asarray(fn.map(n)(X, np.zeros((h.n_mem, n)), np.zeros((h.n_v, n)), p)).T


def _distance_sweep(d_values, heading_offset=0.3, speed=2.0):
    phi = 2.8  # direction from the centre
    out = []
    for d in d_values:
        p = C + d * np.array([np.cos(phi), np.sin(phi)])
        out.append(np.array([p[0], p[1], speed, phi + np.pi + heading_offset]))
    return out


def test_smooth_activation_continuous_across_threshold():
    base = scenarios.get("single-agent").build("pd", {"activation": "smooth"}).hierarchy
    h = rebuild(base)
    step = 1e-4
    rows = _sweep(h, _distance_sweep(np.arange(9.7, 10.3, step)))
    jumps = np.abs(np.diff(rows, axis=0)).max(axis=0)
    assert jumps.max() < 5e-3  # Lipschitz: ≤ ~50 per metre at a 0.1 mm step
    a = rows[:, -1]
    assert a[0] > 0.8 and a[-1] < 0.2 and np.all(np.diff(a) < 0)  # blends down through the threshold
    # halving the step halves the largest jump (continuity, not a small jump)
    rows2 = _sweep(h, _distance_sweep(np.arange(9.95, 10.05, step / 2)))
    assert np.abs(np.diff(rows2, axis=0)).max() < 0.6 * jumps.max()
    # the hard activation jumps there
    hard = _sweep(single_agent(), _distance_sweep(np.arange(9.99, 10.01, step)))
    assert np.abs(np.diff(hard, axis=0)).max() > 0.5


def test_smooth_activation_continuous_across_heading_condition():
    base = scenarios.get("single-agent").build("pd", {"activation": "smooth"}).hierarchy
    h = rebuild(base)
    hard_h = single_agent()

    def max_jump(hier, step):  # heading swept through "perpendicular to c − p" (toward-margin 0)
        offsets = np.pi / 2 + np.arange(-0.02, 0.02, step)  # facing the obstacle → facing away
        rows = _sweep(hier, [_distance_sweep([9.0], heading_offset=o)[0] for o in offsets])
        return np.abs(np.diff(rows, axis=0)).max()

    j1, j2 = max_jump(h, 2e-4), max_jump(h, 1e-4)
    assert j1 < 5e-2 and j2 < 0.6 * j1  # jumps shrink with the step: continuous
    hard1, hard2 = max_jump(hard_h, 2e-4), max_jump(hard_h, 1e-4)
    assert hard1 > 0.5 and hard2 > 0.5  # the hard switch jumps by the same amount at any step


def test_smooth_level_blends_its_projector():
    """In the transition band the smooth level's factor is I − Λ⁺ diag(a) Λ: trace 2 − a for the
    single obstacle row, tending to I (no projection) as a → 0 far from the obstacle."""
    h = rebuild(scenarios.get("single-agent").build("pd", {"activation": "smooth"}).hierarchy)
    probe, hard = Probe(h), Probe(single_agent())
    seen = []
    for d in (9.0, 9.8, 10.0, 10.2, 11.0, 14.0, 18.0):
        x = _distance_sweep([d])[0]
        out = probe(x)
        a = out["a"][0][0]
        seen.append(a)
        F = out["F"][0]
        assert np.trace(F) == pytest.approx(2.0 - a, abs=1e-12)
        np.testing.assert_array_equal(out["N"][1], F)
        if d < 10.0:  # where the hard task is active: u_1 = a · (hard u_1)
            np.testing.assert_allclose(out["u_k"][0], a * hard(x)["u_k"][0], rtol=1e-12)
        if d >= 14.0:
            np.testing.assert_allclose(F, np.eye(2), atol=1e-6)
    assert seen[0] > 0.9 and 0.3 < seen[2] < 0.7 and seen[-1] < 1e-9


def test_smooth_fully_active_equals_hard():
    """Deep inside the activation region (a ≈ 1) the smooth level equals the hard one."""
    smooth = rebuild(scenarios.get("single-agent").build("pd", {"activation": "smooth"}).hierarchy)
    ps, ph = Probe(smooth), Probe(single_agent())
    x = _distance_sweep([8.2], heading_offset=0.0)[0]
    s, hd = ps(x), ph(x)
    a = s["a"][0][0]
    assert 1 - 2e-4 < a < 1
    # u_1 scales by a, the projector is I − Λ⁺ a Λ: both within O(1 − a) of the hard level's
    np.testing.assert_allclose(s["u"], hd["u"], rtol=0, atol=10 * (1 - a) * max(1.0, np.abs(hd["u"]).max()))
    np.testing.assert_allclose(s["N"][1], hd["N"][1], rtol=0, atol=10 * (1 - a))


def test_smooth_activation_two_agents_continuous():
    h = rebuild(scenarios.get("two-agents").build("pd", {"activation": "smooth"}).hierarchy)
    other = np.array([0.0, -20.0, 1.0, 0.0])
    states = [np.concatenate([x, other]) for x in _distance_sweep(np.arange(9.8, 10.2, 1e-4))]
    rows = _sweep(h, states)
    assert np.abs(np.diff(rows, axis=0)).max() < 5e-3


def test_augmented_with_smooth_activation_is_refused():
    """The stacked projector I − Λ̄⁺Λ̄ is invariant to scaling a row by its activation, so it cannot
    blend: a smooth obstacle row would project out its direction wherever a > ~1e-12 (≈ 15.5 m
    from the centre instead of 10 m) and jump there. The hierarchy refuses the combination."""
    base = scenarios.get("single-agent").build("pd", {"activation": "smooth"}).hierarchy
    with pytest.raises(ConfigError, match="augmented.*smooth.*obstacle.*successive"):
        rebuild(base, projector="augmented")
    rebuild(base, projector="successive")  # fine
    # a smooth task on the last level is never stacked, so it is allowed
    arm = ns.models.planar_arm(3)
    ns.Hierarchy(
        arm,
        [
            (tasks.frame_position(arm, name="end_effector"), ns.PD(1.0, 1.0)),
            (tasks.link_point_obstacle(arm, activation="smooth"), ns.PD(1.0, 1.0)),
        ],
        projector="augmented",
    )


# ----------------------------------------------------------------------------- smooth blend is a contraction
def _blend_factor(a_values, damping=0.0):
    """Factor of a smooth level with rows [1, 0], [1, 1e-3] (ẋ = u in the plane) at activations a."""
    import casadi as ca

    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 2)
    plane = ns.ControlAffineSystem(x, u, ca.SX.zeros(2, 1), ca.SX.eye(2), name="plane")
    a = ns.parameter("a", [0.0, 0.0])
    task = ns.Task("pair", h=ca.vertcat(x[0], x[0] + 1e-3 * x[1]), target=[0.0, 0.0], activation=a, smooth=True)
    task.params.add(a)
    rest = ns.Task("rest", h=x, target=[0.0, 0.0])
    h = ns.Hierarchy(plane, [(task, ns.PD(1.0)), (rest, ns.PD(1.0))], damping=damping)
    F = ca.Function("F", h.inputs, [h.levels[0].factor])
    values = h.parameter_vector({"a": a_values})
    return np.asarray(F(np.zeros(2), np.zeros(h.n_mem), np.zeros(h.n_v), values))


@pytest.mark.parametrize("damping", [0.0, 1e-3])
def test_smooth_factor_is_a_symmetric_contraction(damping):
    """The plain blend I − Λ⁺ diag(a) Λ has norm ≈ 500 here; the layer-cake blend is symmetric with
    eigenvalues in [0, 1], so it never amplifies the lower levels' inputs."""
    Lam = np.array([[1.0, 0.0], [1.0, 1e-3]])
    plain = np.eye(2) - np.linalg.pinv(Lam) @ np.diag([1.0, 0.5]) @ Lam
    assert np.linalg.norm(plain, 2) > 400  # the bug this replaces
    rng = np.random.default_rng(14)
    for a in [(1.0, 0.5), (0.5, 1.0), (0.3, 0.3), *rng.uniform(0, 1, (20, 2))]:
        F = _blend_factor(list(a), damping)
        np.testing.assert_allclose(F, F.T, atol=1e-12)
        eig = np.linalg.eigvalsh((F + F.T) / 2)
        assert eig.min() >= -1e-12 and eig.max() <= 1 + 1e-12, (a, eig)


def test_smooth_factor_is_the_projector_at_hard_activations_and_continuous():
    lam1 = np.array([[1.0, 0.0]])
    np.testing.assert_allclose(_blend_factor([1.0, 0.0]), np.eye(2) - np.linalg.pinv(lam1) @ lam1, atol=1e-12)
    lam2 = np.array([[1.0, 1e-3]])
    np.testing.assert_allclose(_blend_factor([0.0, 1.0]), np.eye(2) - np.linalg.pinv(lam2) @ lam2, atol=1e-9)
    np.testing.assert_allclose(_blend_factor([1.0, 1.0]), np.zeros((2, 2)), atol=1e-9)
    np.testing.assert_allclose(_blend_factor([0.0, 0.0]), np.eye(2), atol=1e-15)
    # continuous where the two activations cross (the order of the layers swaps there)
    below, above = _blend_factor([0.5 - 1e-9, 0.5]), _blend_factor([0.5 + 1e-9, 0.5])
    np.testing.assert_allclose(below, above, atol=1e-8)


def test_smooth_rows_without_shared_inputs_keep_the_plain_blend():
    """Two agents' obstacle rows share no input: the blend is I − Λ⁺ diag(a) Λ, as before."""
    import casadi as ca

    h = rebuild(scenarios.get("two-agents").build("pd", {"activation": "smooth"}).hierarchy)
    e = h.levels[0]
    Lam, a = e.terms.expr["Lambda"], e.activation
    plain = ca.SX.eye(h.system.nu) - ca.mtimes([ns.linalg.pinv(Lam), ca.diag(a), Lam])
    f = ca.Function("f", h.inputs, [e.factor, plain])
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = two_agent_state(rng)
        new, old = f(x, np.zeros(h.n_mem), np.zeros(h.n_v), h.parameter_vector())
        np.testing.assert_allclose(np.asarray(new), np.asarray(old), atol=1e-12)


def test_bad_metric_is_a_clear_error():
    uni = ns.models.unicycle()
    goal = tasks.position(uni)
    with pytest.raises(ConfigError, match=r"metric has shape \(3, 3\); the system has n_u = 2"):
        ns.Hierarchy(uni, [(goal, ns.PD(1.0))], metric=ca.SX.eye(3))
    with pytest.raises(ConfigError, match="depends on the input u"):
        ns.Hierarchy(uni, [(goal, ns.PD(1.0))], metric=ca.diag(1 + uni.u * uni.u))
    with pytest.raises(ConfigError, match=r"metric uses symbols \['k'\]"):
        ns.Hierarchy(uni, [(goal, ns.PD(1.0))], metric=ca.SX.sym("k") * ca.SX.eye(2))
    with pytest.raises(ConfigError, match="MX expression"):
        ns.Hierarchy(uni, [(goal, ns.PD(1.0))], metric=ca.MX.eye(2))


def test_a_constant_metric_reweights_the_inputs_and_keeps_priority():
    # σ₁ = p_x + p_y on a 2-D double integrator (Λ₁ = [1, 1]); with W = diag(1, 4) the level's
    # input of least uᵀW⁻¹u is W Λᵀ(ΛWΛᵀ)⁻¹ r = (1, 4)/5 r, not the plain (1, 1)/2 r
    dbl = ns.models.double_integrator()
    p = dbl.select("position")
    sum_task = ns.Task(name="sum", h=p[0] + p[1], target=ca.SX(1.0))
    lower = tasks.position(dbl, target=(0.0, 5.0))
    h = ns.Hierarchy(dbl, [(sum_task, ns.PD(2.0, 1.0)), (lower, ns.PD(1.0, 1.0))], metric=ca.diag(ca.SX([1.0, 4.0])))
    f = h.function("t", [h.levels[0].u, h.levels[0].Lambda, h.levels[1].N, h.u])
    x = np.array([0.3, -0.2, 0.1, 0.05])
    pv = h.parameter_vector()
    u1, Lam, N2, u = (
        np.asarray(a).ravel() if i != 2 else np.asarray(a)
        for i, a in enumerate(f(x, h.initial_memory(x, pv), np.zeros(h.n_v), pv))
    )
    r = 2.0 * (1.0 - (0.3 - 0.2)) + 1.0 * (-(0.1 + 0.05))  # K_p σ̃ + K_d dσ̃/dt, δ₁ = 0
    np.testing.assert_allclose(u1, np.array([1.0, 4.0]) / 5.0 * r, rtol=1e-12)
    np.testing.assert_allclose(Lam @ N2, 0.0, atol=1e-12)  # the lower level cannot move σ̈₁
    np.testing.assert_allclose(Lam @ u, r, rtol=1e-12)
