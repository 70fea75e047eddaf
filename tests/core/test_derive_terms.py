"""What derive() decides beyond the terms: the relative degree (scale-free, however small the
input term), parameters that change targets and centres without re-deriving, and the argument
checks of the term functions.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import nspi_sym
from nspi_sym import derive, models, tasks
from nspi_sym.errors import ModelError
from support.derive_cases import MODELS

# ----------------------------------------------------------------------------- relative degree


def test_relative_degree_obstacle_kinematic_vs_dynamic_unicycle():
    """σ = ‖p − c‖: ṗ = v(cos θ, sin θ) carries the input on the kinematic unicycle (r = 1);
    on the dynamic unicycle ṗ = s(cos θ, sin θ) does not, s̈/θ̈ do (r = 2)."""
    kin, dyn = models.kinematic_unicycle(), models.unicycle()
    tk, td = tasks.obstacle_distance(kin), tasks.obstacle_distance(dyn)
    terms_k = derive(kin, tk.h, tk.params)
    terms_d = derive(dyn, td.h, td.params)
    assert terms_k.relative_degree == 1
    assert terms_d.relative_degree == 2
    # r = 1: δ = L_f h = 0 (no drift), Λ = ∂h/∂p (cos θ, sin θ) · [1, 0]
    x = np.array([1.0, 2.0, 0.3])
    p = terms_k.params.vector()
    c = np.array([20.0, 0.0])
    r = x[:2] - c
    e = np.array([np.cos(x[2]), np.sin(x[2])])
    np.testing.assert_allclose(np.asarray(terms_k.delta(x, p)).ravel(), [0.0], atol=0)
    np.testing.assert_allclose(np.asarray(terms_k.Lambda(x, p)).ravel(), [r @ e / np.linalg.norm(r), 0.0], rtol=1e-14)
    # the same map on the double integrator: p̈ = a, r = 2
    di = models.double_integrator()
    to = tasks.obstacle_distance(di)
    assert derive(di, to.h, to.params).relative_degree == 2
    # a function of the speed of the dynamic unicycle: ṡ = a, r = 1
    assert derive(dyn, dyn.select("speed")).relative_degree == 1


# ----------------------------------------------------------------------------- parameters


def test_obstacle_centre_changes_terms_without_rederiving():
    """One derivation of σ1 = ‖p − c‖; evaluated with two centres c it gives the terms for each
    (closed forms of docs/derivations.md): h = ‖p − c‖, Λ = [r·e, s r×e]/‖r‖,
    δ = s² (r×e)²/‖r‖³ with r = p − c, e = (cos θ, sin θ), r×e = r_y cos θ − r_x sin θ."""
    sysm = models.unicycle()
    task = tasks.obstacle_distance(sysm)
    terms = derive(sysm, task.h, task.params)
    x = np.array([3.0, 1.5, 1.2, 0.4])
    values = {}
    for centre in ((20.0, 0.0), (4.0, -2.0)):
        p = terms.params.vector({"obstacle.centre": centre})
        r = x[:2] - np.array(centre)
        d = np.linalg.norm(r)
        s, th = x[2], x[3]
        cross = r[1] * np.cos(th) - r[0] * np.sin(th)
        np.testing.assert_allclose(float(terms.h(x, p)), d, rtol=1e-14)
        np.testing.assert_allclose(
            np.asarray(terms.Lambda(x, p)).ravel(),
            [(r[0] * np.cos(th) + r[1] * np.sin(th)) / d, s * cross / d],
            rtol=1e-13,
        )
        np.testing.assert_allclose(float(terms.delta(x, p)), s**2 * cross**2 / d**3, rtol=1e-12)
        values[centre] = np.asarray(terms.delta(x, p)).item()
    assert values[(20.0, 0.0)] != values[(4.0, -2.0)]


TARGET_CASES = [
    # constructor, model, parameter name, new value, expected target σ_d
    (tasks.position, "unicycle", "goal.goal", [3.0, -4.0], [3.0, -4.0]),
    (tasks.centroid, "team2_unicycle", "centroid.goal", [7.0, 1.0], [7.0, 1.0]),
    (tasks.half_squared_distance, "team2_unicycle", "spacing.distance", [3.0], [4.5]),
    (tasks.heading, "unicycle", "heading.angle", [1.25], [1.25]),
    (tasks.frame_position, "planar_arm", "frame_position.target", [0.2, 0.9], [0.2, 0.9]),
    (tasks.posture, "planar_arm", "posture.centre", [0.1, 0.2, 0.3], [0.1, 0.2, 0.3]),
    (tasks.obstacle_distance, "unicycle", "obstacle.safe_distance", [5.0], [5.0]),
]


@pytest.mark.parametrize(
    "constructor, model, pname, value, expected", TARGET_CASES, ids=[f"{c[0].__name__}-{c[2]}" for c in TARGET_CASES]
)
def test_parameters_set_targets_without_rederiving(constructor, model, pname, value, expected):
    """A task's desired value σ_d is an expression of its parameters: a new value, no new task."""
    system = MODELS[model]()
    task = constructor(system)
    fn = ca.Function("target", [task.params.symbol], [task.target])
    default = np.asarray(fn(task.params.vector())).ravel()
    new = np.asarray(fn(task.params.vector({pname: value}))).ravel()
    np.testing.assert_allclose(new, expected, rtol=1e-15)
    assert not np.allclose(new, default)


def test_neighbour_offsets_rows_and_errors():
    """h = [p⁽ʲ⁾ − p⁽ⁱ⁾] per pair (default consecutive); bad pairs and offset counts are named."""
    system = MODELS["team3_unicycle"]()
    task = tasks.neighbour_offsets(system, [(1.0, 0.0), (0.0, 2.0)])
    fn = ca.Function("no", [system.x, task.params.symbol], [task.h, task.target])
    x = np.arange(12.0)  # positions (0, 1), (4, 5), (8, 9)
    h, target = fn(x, task.params.vector())
    np.testing.assert_array_equal(h.full().ravel(), [4, 4, 4, 4])
    np.testing.assert_array_equal(target.full().ravel(), [1, 0, 0, 2])
    pair13 = tasks.neighbour_offsets(system, [(0.0, 0.0)], pairs=[("agent1", "agent3")])
    np.testing.assert_array_equal(ca.Function("p", [system.x], [pair13.h])(x).full().ravel(), [8, 8])
    with pytest.raises(ModelError, match="need 2 planar offsets"):
        tasks.neighbour_offsets(system, [(1.0, 0.0)])
    with pytest.raises(ModelError, match=r"need 2 planar offsets \(dx, dy\)"):
        tasks.neighbour_offsets(system, [(1.0, 2.0, 3.0), (4.0,)])
    with pytest.raises(ModelError, match="need 2 planar offsets"):
        tasks.neighbour_offsets(system, [1.0, 0.0, 0.0, 2.0])
    with pytest.raises(ModelError, match=r"\(agent, agent\) pairs"):
        tasks.neighbour_offsets(system, [(1.0, 0.0)], pairs=[("agent1", "agent2", "agent3")])
    with pytest.raises(ModelError, match="join an agent to itself"):
        tasks.neighbour_offsets(system, [(1.0, 0.0)], pairs=[("agent2", "agent2")])
    with pytest.raises(ModelError, match="no agent 'agent9'"):
        tasks.neighbour_offsets(system, [(1.0, 0.0)], pairs=[("agent1", "agent9")])


def test_formation_offsets_parameter():
    """σ_d of formation_offsets is the stacked offsets parameter; h = [p⁽ⁱ⁾ − p⁽¹⁾]."""
    system = MODELS["team3_unicycle"]()
    task = tasks.formation_offsets(system, {"agent2": (1.0, 0.0), "agent3": (0.0, 2.0)})
    fn = ca.Function("fo", [system.x, task.params.symbol], [task.h, task.target])
    x = np.arange(12.0)
    h, target = fn(x, task.params.vector({"formation.offsets": [5, 6, 7, 8]}))
    np.testing.assert_array_equal(np.asarray(target).ravel(), [5, 6, 7, 8])
    np.testing.assert_array_equal(np.asarray(h).ravel(), [4, 4, 8, 8])


def test_term_functions_check_their_arguments():
    uni = models.unicycle()
    obstacle = tasks.obstacle_distance(uni)
    terms = derive(uni, obstacle.h, obstacle.params, name="obstacle")
    p = terms.params.vector()
    with pytest.raises(
        ModelError, match=r"obstacle_Lambda: x has shape \(2,\); it needs 4 numbers \['px', 'py', 's', 'theta'\]"
    ):
        terms.Lambda([1.0, 2.0], p)
    with pytest.raises(ModelError, match=r"obstacle_delta takes \(x, p\) with p = terms\.params\.vector\(\)"):
        terms.delta([1.0, 2.0, 1.0, 0.0])
    with pytest.raises(ModelError, match=r"obstacle_J: p has shape \(1,\); it needs \d+ numbers"):
        terms.J([1.0, 2.0, 1.0, 0.0], [1.0])
    with pytest.raises(ModelError, match=r"obstacle_h: x=.* must be 4 numbers"):
        terms.h(["a", 2.0, 1.0, 0.0], p)
    # a CasADi DM and a column are accepted; the Function's own methods are reachable
    x = ca.DM([1.0, 2.0, 1.0, 0.0])
    np.testing.assert_array_equal(np.asarray(terms.Lambda(x, p)), np.asarray(terms.Lambda(np.array(x), p)))
    assert terms.Lambda.n_instructions() > 0 and terms.Lambda.name() == "obstacle_Lambda"


# ----------------------------------------------------------------------------- relative degree: scale-free decision
def _chain_with_bump():
    """ẋ1 = x2 + exp(−(x1 − 20)²) u, ẋ2 = u: L_G x1 = exp(−(x1 − 20)²) ≠ 0 (≈ 1e-210 where the old
    probe sampled, x1 ∈ [−2, 2], so it was classed as relative degree 2)."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    G = ca.vertcat(ca.exp(-((x[0] - 20) ** 2)), 1)
    return nspi_sym.ControlAffineSystem(x, u, ca.vertcat(x[1], 0), G, name="bump")


def test_relative_degree_one_however_small_the_input_term():
    system = _chain_with_bump()
    terms = derive(system, system.x[0])
    assert terms.relative_degree == 1
    np.testing.assert_allclose(float(terms.Lambda([20.0, 0.0])), 1.0)


@pytest.mark.parametrize("scale", [1.0, 1e-13, 1e-200])
def test_relative_degree_does_not_depend_on_the_scale_of_the_map(scale):
    """h = s·exp(−‖p − c‖²/8), c = (20, 0), on the unicycle: ≈ 1e-22·s at the probe states."""
    uni = models.unicycle()
    p = uni.select("position")
    h = scale * ca.exp(-ca.sumsqr(p - ca.DM([20.0, 0.0])) / 8)
    assert derive(uni, h).relative_degree == 2
    assert derive(uni, scale * p[0]).relative_degree == 2


def test_cancelled_input_terms_still_count_as_zero():
    """L_G h = ((x₁ + 1)² − x₁² − 2x₁) − 1: zero, though not structurally (CasADi does not expand
    the square); the rounding residue (up to ~1e-10 at |x₁| = 10³) is far below the relative
    tolerance times the size of its terms, so h has relative degree 2."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    G = ca.vertcat((x[0] + 1) ** 2 - x[0] ** 2 - 2 * x[0], 1)
    system = nspi_sym.ControlAffineSystem(x, u, ca.vertcat(x[1], 0), G, name="hidden_zero")
    terms = derive(system, x[0] - x[1])
    assert terms.relative_degree == 2
    L_G_h = ca.simplify(ca.mtimes(ca.jacobian(x[0] - x[1], x), G))
    assert not L_G_h.is_zero()  # so the decision was numerical, relative to the size of the terms


@pytest.mark.parametrize("sharpness", [-5.0, 0.0, float("inf"), float("nan")])
def test_smooth_activation_needs_a_positive_sharpness(sharpness):
    uni = models.unicycle()
    with pytest.raises(ModelError, match=r"sharpness=.* must be a finite number > 0"):
        tasks.obstacle_distance(uni, activation="smooth", sharpness=sharpness)
