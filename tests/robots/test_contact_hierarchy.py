"""A task hierarchy on the contact-consistent system keeps the contacts and strict priority.

Solo12 stands on three point feet (FL, FR, HL) and swings HR. The hierarchy CoM > base orientation
> swing foot > posture (``projector="augmented"``, every level a free input v_k as a path-integral
or iLQR level has) is evaluated at seeded random states with random inputs: changing the inputs of
the levels below level j changes neither level j's task acceleration nor the contact accelerations
J_c v̇ + J̇_c v (which stay 0), ≤ 1e-9.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import tasks
from support import ROOT
from support.contact import SOLO, built, random_state
from support.hierarchy import Free, Probe
from support.robots import needs_erd

TOL = 1e-9
STANCE = ["FL_FOOT", "FR_FOOT", "HL_FOOT"]
N_STATES = 8


@pytest.fixture(scope="module")
def stance():
    dyn = built(SOLO, STANCE)
    s = dyn.system
    levels = [
        (tasks.center_of_mass(s), Free()),
        (tasks.base_orientation(s), Free()),
        (tasks.frame_position(s, link="HR_FOOT", name="swing"), Free()),
        (tasks.posture(s), Free()),
    ]
    h = ns.Hierarchy(s, levels, projector="augmented", derivatives="directional", name="stance")
    return dyn, h, Probe(h)


@needs_erd
def test_lower_levels_change_neither_the_contacts_nor_a_higher_level(stance):
    dyn, h, probe = stance
    acc = dyn.acceleration_function()
    sizes = [len(range(*lv.external_slice.indices(h.n_v))) for lv in h.levels]
    starts = np.cumsum([0] + sizes)
    rng = np.random.default_rng(21)
    moved = 0.0
    for _ in range(N_STATES):
        q, v, _ = random_state(dyn.robot, rng)
        x = np.concatenate([q, v])
        base = rng.normal(size=h.n_v) * 10
        ref = probe(x, v=base)
        for j in range(len(h.levels)):
            w = base.copy()
            w[starts[j + 1] :] = rng.normal(size=h.n_v - starts[j + 1]) * 10  # every level below j
            out = probe(x, v=w)
            for k in range(j + 1):
                scale = max(1.0, float(np.abs(ref["acc"][k]).max()))
                assert np.abs(out["acc"][k] - ref["acc"][k]).max() <= TOL * scale, (j, k)
            contact = np.asarray(acc(x=x, u=out["u"], p=[])["contact"]).ravel()
            assert np.abs(contact).max() <= TOL
            moved = max(moved, float(np.abs(out["u"] - ref["u"]).max()))
    assert moved > 1.0  # the lower levels' inputs do reach the torques


@needs_erd
def test_every_level_moves_its_task_on_the_held_robot(stance):
    """The contacts leave 18 − 9 = 9 directions: CoM (3), base orientation (3) and swing foot (3) get
    full rank at a standing state, so each level tracks any demanded acceleration; posture gets none."""
    dyn, h, probe = stance
    q = dyn.robot.neutral()
    q[7:] = [0.0, 0.8, -1.6] * 4
    x = np.concatenate([q, np.zeros(dyn.robot.nv)])
    out = probe(x)
    ranks = [np.linalg.matrix_rank(L @ N, tol=1e-8) for L, N in zip(out["L"], out["N"])]
    assert ranks == [3, 3, 3, 0]


@needs_erd
def test_the_standing_example_holds_its_feet(monkeypatch, capsys):
    """examples/standing_solo12.py for 50 ms (uncompiled): the feet stay put, no foot pulls, the
    orientation level stays on target and the CoM level's error shrinks."""
    monkeypatch.setenv("NSPI_SYM_NO_COMPILE", "1")
    spec = importlib.util.spec_from_file_location("standing_solo12", ROOT / "examples" / "standing_solo12.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    result = example.main(["--seconds", "0.05"])
    printed = capsys.readouterr().out
    assert "feet moved at most 0.000 mm" in printed and "steps pulling a foot 0" in printed
    assert result.errors[-1, 0] <= 1e-6 and result.errors[-1, 1] < result.errors[0, 1]
