"""Strict priority of the null-space hierarchy, checked numerically at seeded random states.

Hierarchies: the paper's single-agent one (obstacle > goal), its two-agent one (obstacle >
centroid > spacing) and a three-level planar arm (elbow obstacle > end effector > joint
centring). Every quantity is read from the hierarchy's own SX expressions (one casadi
Function per hierarchy): the task accelerations δ_k + Λ_k u (``Hierarchy.task_acceleration``),
the levels' own inputs u_k, the projectors N_k and the factors I − Λ_k⁺Λ_k.

Numbering: ``levels[0]`` is the paper's level 1, so ``N[1]`` is the paper's N_2, etc.
"""

from __future__ import annotations

import numpy as np
import pytest

from support.hierarchy import (
    BUILD,
    EXACT,
    LEVEL_OF,
    LOWER,
    N_STATES,
    C,
    Probe,
    active_rows,
    active_states,
    arm_state,
    assert_level1_active,
    planar_arm,
    random_override,
    single_agent,
    two_agent_state,
    two_agents,
    unicycle_state,
)

PROJECTORS = pytest.mark.parametrize("projector", ["successive", "augmented"])
EVERY_CASE = pytest.mark.parametrize("case", ["single", "two", "arm"])


# ----------------------------------------------------------------------------- strict priority of level 1
@PROJECTORS
@EVERY_CASE
def test_level1_acceleration_independent_of_lower_targets_and_gains(case, projector):
    h = BUILD[case](projector=projector)
    probe = Probe(h)
    rng = np.random.default_rng(1)
    names = LOWER[case]
    for x in active_states(case):
        base = probe(x)
        assert_level1_active(base)
        overrides = [{n: random_override(rng, h, n)} for n in names] + [{n: random_override(rng, h, n) for n in names}]
        for ov in overrides:
            new = probe(x, ov)
            np.testing.assert_allclose(active_rows(new), active_rows(base), rtol=0, atol=EXACT, err_msg=str(ov))
            # not vacuous: the changed level's own input did change
            for n in ov:
                k = LEVEL_OF[n.split(".")[0]]
                assert np.abs(new["u_k"][k] - base["u_k"][k]).max() > 1e-6, n


@PROJECTORS
@pytest.mark.parametrize("mu", [0.05, 0.5])
@EVERY_CASE
def test_level1_damped_leak_within_bound(case, mu, projector):
    """With damping μ: ‖Δ(δ_1 + Λ_1 u)‖ ≤ (μ/2) Σ_{k>1} ‖Δu_k‖ (docs/hierarchy.md)."""
    h = BUILD[case](projector=projector, damping=mu)
    probe = Probe(h)
    rng = np.random.default_rng(2)
    names = LOWER[case]
    leaks = []
    for x in active_states(case, seed=3):
        base = probe(x)
        assert_level1_active(base)
        for ov in [{n: random_override(rng, h, n)} for n in names] + [{n: random_override(rng, h, n) for n in names}]:
            new = probe(x, ov)
            change = np.linalg.norm(active_rows(new) - active_rows(base))
            bound = mu / 2 * sum(np.linalg.norm(new["u_k"][k] - base["u_k"][k]) for k in range(1, len(h.levels)))
            assert change <= bound + 1e-12, (ov, change, bound)
            leaks.append(change)
    assert max(leaks) > 1e-9  # damping does leak: the bound is not checked against zero


@pytest.mark.parametrize("mu", [0.05, 0.5])
def test_damped_leak_bound_is_attained(mu):
    """At a state where Λ_1 has singular value μ (s = 0, cos α = μ), ‖Λ_1 N_2‖ = μ/2 exactly."""
    h = single_agent(damping=mu)
    p = C + 9.0 * np.array([-1.0, 0.0])  # 9 m west of the centre, inside the threshold
    alpha = np.arccos(mu)  # heading α off the direction to the centre
    out = Probe(h)(np.array([p[0], p[1], 0.0, alpha]))
    assert out["a"][0][0] == 1.0
    assert np.linalg.norm(out["L"][0], 2) == pytest.approx(mu, rel=1e-12)
    assert np.linalg.norm(out["L"][0] @ out["N"][1], 2) == pytest.approx(mu / 2, rel=1e-9)


@PROJECTORS
@EVERY_CASE
def test_external_input_of_lower_level_does_not_move_level1(case, projector):
    """A PI/iLQR level's free input v_k (any value) leaves δ_1 + Λ_1 u unchanged."""
    ext = {"single": ("goal",), "two": ("centroid",), "arm": ("end_effector",)}[case]
    h = BUILD[case](projector=projector, external=ext)
    assert h.n_v == h.system.nu
    probe = Probe(h)
    rng = np.random.default_rng(4)
    for x in active_states(case, seed=5):
        base = probe(x, v=np.zeros(h.n_v))
        assert_level1_active(base)
        for _ in range(4):
            v = rng.normal(scale=5.0, size=h.n_v)
            new = probe(x, v=v)
            np.testing.assert_allclose(active_rows(new), active_rows(base), rtol=0, atol=EXACT)
            np.testing.assert_array_equal(new["u_k"][1], v)
            assert np.abs(new["u"] - base["u"]).max() > 1e-6  # v does act, in the null space


@pytest.mark.parametrize("mu", [0.05, 0.5])
def test_external_input_damped_within_bound(mu):
    h = two_agents(damping=mu, external=("centroid",))
    probe = Probe(h)
    rng = np.random.default_rng(6)
    for x in active_states("two", seed=7):
        base = probe(x)
        v = rng.normal(scale=5.0, size=h.n_v)
        change = np.linalg.norm(active_rows(probe(x, v=v)) - active_rows(base))
        assert change <= mu / 2 * np.linalg.norm(v) + 1e-12


# ----------------------------------------------------------------------------- levels below 1
@pytest.mark.parametrize("case", ["two", "arm"])
def test_augmented_every_level_protected_from_every_lower_level(case):
    h = BUILD[case](projector="augmented")
    probe = Probe(h)
    rng = np.random.default_rng(8)
    if case == "two":
        states = active_states("two", n=9, seed=9) + [two_agent_state(rng, (False, False)) for _ in range(3)]
    else:
        states = active_states("arm", n=6, seed=9) + [arm_state(rng, False) for _ in range(6)]
    moved_third = 0
    for x in states:
        base = probe(x)
        for n in LOWER[case]:
            k = LEVEL_OF[n.split(".")[0]]
            new = probe(x, {n: random_override(rng, h, n)})
            for j in range(k):
                np.testing.assert_allclose(
                    active_rows(new, j), active_rows(base, j), rtol=0, atol=EXACT, err_msg=f"{n} moved level {j + 1}"
                )
            if k == 2 and np.abs(new["u"] - base["u"]).max() > 1e-6:
                moved_third += 1
    # the lowest level did act in some of these states (its null space was not always empty)
    assert moved_third >= 3


@pytest.mark.parametrize("case", ["two", "arm"])
def test_successive_level2_not_protected_from_level3_when_level1_active(case):
    """The paper's projector N_3 = (I − Λ_1⁺Λ_1)(I − Λ_2⁺Λ_2): Λ_2 N_3 ≠ 0 while level 1 is
    active, so level 3 (spacing / joint centring) moves level 2's acceleration (centroid / end
    effector). It is not a projector either (N_3² ≠ N_3). Level 1 stays protected (Λ_1 N_3 = 0)."""
    h = BUILD[case](projector="successive")
    probe = Probe(h)
    rng = np.random.default_rng(10)
    third = [n for n in LOWER[case] if LEVEL_OF[n.split(".")[0]] == 2]
    leak, non_idem, moved = [], [], []
    for x in active_states(case, n=12, seed=11):
        out = probe(x)
        assert_level1_active(out)
        N3, L1, L2 = out["N"][2], out["L"][0] * out["a"][0][:, None], out["L"][1]
        np.testing.assert_allclose(L1 @ N3, 0.0, atol=EXACT)
        leak.append(np.abs(L2 @ N3).max())
        non_idem.append(np.abs(N3 @ N3 - N3).max())
        moved.append(
            max(np.abs(probe(x, {n: random_override(rng, h, n)})["acc"][1] - out["acc"][1]).max() for n in third)
        )
    # nonzero at every state (round-off is ~1e-15), and large at typical ones
    assert min(leak) > 1e-6 and np.median(leak) > 1e-2
    assert min(non_idem) > 1e-9 and max(non_idem) > 1e-2
    assert min(moved) > 1e-6 and np.median(moved) > 1e-2
    # with the augmented projector, level 2 is unaffected at such states
    # (test_augmented_every_level_protected_from_every_lower_level)


def test_successive_level2_protected_when_level1_inactive():
    """With level 1 inactive, F_1 = I and N_3 = I − Λ_2⁺Λ_2: successive = augmented, level 2 protected."""
    h = two_agents(projector="successive")
    probe = Probe(h)
    rng = np.random.default_rng(12)
    for _ in range(N_STATES):
        x = two_agent_state(rng, (False, False))
        out = probe(x)
        assert out["a"][0].max() == 0.0
        np.testing.assert_allclose(out["L"][1] @ out["N"][2], 0.0, atol=EXACT)
        new = probe(x, {"spacing.kp": 7.0, "spacing.distance": 6.0})
        np.testing.assert_allclose(new["acc"][1], out["acc"][1], atol=EXACT)
        assert np.abs(new["u"] - out["u"]).max() > 1e-6


def test_successive_and_augmented_agree_for_two_levels():
    hs, ha = single_agent(projector="successive"), single_agent(projector="augmented")
    ps, pa = Probe(hs), Probe(ha)
    rng = np.random.default_rng(13)
    for active in (True, False):
        for _ in range(4):
            x = unicycle_state(rng, active)
            np.testing.assert_allclose(ps(x)["u"], pa(x)["u"], atol=1e-12)


# ----------------------------------------------------------------------------- projectors
@PROJECTORS
@EVERY_CASE
def test_projectors_idempotent_and_annihilate_higher_lambda(case, projector):
    h = BUILD[case](projector=projector)
    probe = Probe(h)
    rng = np.random.default_rng(14)
    states = active_states(case, seed=15)
    if case == "two":
        states += [two_agent_state(rng, (False, False)) for _ in range(2)]
    nu = h.system.nu
    for x in states:
        out = probe(x)
        La = [out["L"][k] * out["a"][k][:, None] for k in range(len(h.levels))]  # active rows
        np.testing.assert_array_equal(out["N"][0], np.eye(nu))
        for k, F in enumerate(out["F"]):  # every factor I − Λ_k⁺Λ_k: orthogonal projector, kills Λ_k
            np.testing.assert_allclose(F @ F, F, atol=EXACT)
            np.testing.assert_allclose(F, F.T, atol=EXACT)
            np.testing.assert_allclose(La[k] @ F, 0.0, atol=EXACT)
        for k in range(1, len(h.levels)):
            N = out["N"][k]
            np.testing.assert_allclose(La[0] @ N, 0.0, atol=EXACT)  # level 1 always
            if projector == "augmented" or k == 1:
                np.testing.assert_allclose(N @ N, N, atol=EXACT)
                np.testing.assert_allclose(N, N.T, atol=EXACT)
                for j in range(k):
                    np.testing.assert_allclose(La[j] @ N, 0.0, atol=EXACT)
            # successive N_3 = F_1 F_2 is idempotent only when F_1, F_2 commute: see the test above


# ----------------------------------------------------------------------------- inactive tasks
def test_inactive_obstacle_contributes_nothing_single_agent():
    h = single_agent()
    probe = Probe(h)
    rng = np.random.default_rng(16)
    for _ in range(N_STATES):
        x = unicycle_state(rng, False)
        out = probe(x)
        assert out["a"][0][0] == 0.0
        np.testing.assert_array_equal(out["u_k"][0], 0.0)
        np.testing.assert_array_equal(out["F"][0], np.eye(2))
        np.testing.assert_array_equal(out["N"][1], np.eye(2))
        np.testing.assert_allclose(out["u"], out["u_k"][1], atol=1e-15)


def test_inactive_agent_contributes_zero_block():
    """Two agents, only agent 1 active: u_1's agent-2 block is 0, F_1 is I on agent 2's inputs."""
    h = two_agents()
    probe = Probe(h)
    rng = np.random.default_rng(17)
    for _ in range(N_STATES):
        x = two_agent_state(rng, (True, False))
        out = probe(x)
        np.testing.assert_array_equal(out["a"][0], [1.0, 0.0])
        np.testing.assert_array_equal(out["u_k"][0][2:], 0.0)
        assert np.abs(out["u_k"][0][:2]).max() > 0
        F = out["F"][0]
        np.testing.assert_array_equal(F[2:, 2:], np.eye(2))
        np.testing.assert_array_equal(F[:2, 2:], 0.0)
        np.testing.assert_array_equal(F[2:, :2], 0.0)
        np.testing.assert_allclose(F[:2, :2] @ F[:2, :2], F[:2, :2], atol=EXACT)
        assert np.trace(F[:2, :2]) == pytest.approx(1.0)  # agent 1's block projects out one direction
    x = two_agent_state(rng, (False, False))
    out = probe(x)
    np.testing.assert_array_equal(out["u_k"][0], 0.0)
    np.testing.assert_array_equal(out["F"][0], np.eye(4))


# ----------------------------------------------------------------------------- rank deficiency
def _rank_deficient_two_agent_states():
    rng = np.random.default_rng(18)
    out = {
        "both_s0_active": two_agent_state(rng, (True, True), s=(0.0, 0.0)),  # Λ_2 ⊂ span Λ_1: full conflict
        "one_s0_active": two_agent_state(rng, (True, True), s=(0.0, 2.0)),
        "both_inactive_s0": two_agent_state(rng, (False, False), s=(0.0, 0.0)),
        "both_inactive": two_agent_state(rng, (False, False)),
    }
    x = two_agent_state(rng, (True, True), s=(0.0, 0.0))
    x[3] = x[7]  # equal headings
    out["s0_same_heading"] = x
    # agents on top of each other: the spacing task's Λ_3 = 0
    x = two_agent_state(rng, (True, True))
    x[4:8] = x[0:4]
    out["coincident_agents"] = x
    # heading exactly perpendicular to the direction of the obstacle (activation margin 0)
    p = C + np.array([0.0, -9.0])
    out["perpendicular"] = np.array([p[0], p[1], 0.0, 0.0, *two_agent_state(rng, (False,), s=(0.0,))])
    return out


@pytest.mark.parametrize("damping", [0.0, 0.1])
@PROJECTORS
def test_rank_deficient_two_agents_no_nan_and_priority_holds(projector, damping):
    h = two_agents(projector=projector, damping=damping)
    probe = Probe(h)
    for name, x in _rank_deficient_two_agent_states().items():
        out = probe(x)
        for key, val in out.items():
            for arr in val if isinstance(val, list) else [val]:
                assert np.all(np.isfinite(arr)), (name, key)
        if damping == 0.0:
            La1 = out["L"][0] * out["a"][0][:, None]
            for k in (1, 2):
                np.testing.assert_allclose(La1 @ out["N"][k], 0.0, atol=EXACT, err_msg=name)
            for F in out["F"]:
                np.testing.assert_allclose(F @ F, F, atol=EXACT, err_msg=name)
            new = probe(x, {"centroid.goal": [0.0, 30.0], "spacing.kp": 9.0})
            np.testing.assert_allclose(active_rows(new), active_rows(out), atol=EXACT, err_msg=name)


def test_full_conflict_leaves_level2_no_room():
    """Both agents at s = 0 and active: Λ_2 lies in the row space of Λ_1, so Λ_2 N_2 = 0."""
    out = Probe(two_agents())(_rank_deficient_two_agent_states()["both_s0_active"])
    np.testing.assert_array_equal(out["a"][0], [1.0, 1.0])
    np.testing.assert_allclose(out["L"][1] @ out["N"][1], 0.0, atol=EXACT)
    assert np.linalg.matrix_rank(out["L"][1], tol=1e-9) == 2


@pytest.mark.parametrize("damping", [0.0, 0.1])
def test_rank_deficient_single_agent_and_arm_no_nan(damping):
    h = single_agent(damping=damping)
    probe = Probe(h)
    rng = np.random.default_rng(19)
    for x in [unicycle_state(rng, True, s=0.0), unicycle_state(rng, False, s=0.0), np.array([0.0, 0.0, 0.0, 0.0])]:
        out = probe(x)
        assert all(np.all(np.isfinite(a)) for v in out.values() for a in (v if isinstance(v, list) else [v]))
        assert np.linalg.matrix_rank(out["L"][1]) == 1  # the goal task's Λ at s = 0
    arm = planar_arm(damping=damping)
    pa = Probe(arm)
    for x in [np.zeros(6), np.array([0.7, 0.0, 0.0, 0.3, -0.2, 0.1]), np.array([0.5, np.pi, 0.0, 0.0, 0.0, 0.0])]:
        out = pa(x)  # stretched / folded arm: end-effector Jacobian rank 1
        assert all(np.all(np.isfinite(a)) for v in out.values() for a in (v if isinstance(v, list) else [v]))
