"""A humanoid's whole-body hierarchy on its contact-consistent dynamics: Talos standing on both
soles under orientation > CoM > right hand > posture (benchmarks/bench_wholebody_step.py's
hierarchy), compensated. Over 50 ms on the design model (uncompiled) the two upper levels hold
their targets exactly while the hand level moves toward its own."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import nspi_sym as ns
from support import ROOT
from support.robots import needs_erd


@needs_erd
@pytest.mark.slow
def test_talos_keeps_orientation_and_com_while_the_hand_moves(monkeypatch):
    monkeypatch.setenv("NSPI_SYM_NO_COMPILE", "1")
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    spec = importlib.util.spec_from_file_location(
        "bench_wholebody_step", ROOT / "benchmarks" / "bench_wholebody_step.py"
    )
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    dyn, h, x0 = bench.build()
    assert [e.task.name for e in h.levels] == ["base_orientation", "center_of_mass", "hand", "posture"]
    result = ns.simulate(h, x0, T=0.05, dt=0.001, method="rk4")
    errors = result.errors
    assert np.max(errors[:, 0]) <= 1e-9 and np.max(errors[:, 1]) <= 1e-9
    assert errors[-1, 2] < errors[0, 2] - 1e-3  # the hand closes on its 10 cm
    robot = dyn.robot
    forces = np.array([dyn.forces_at(x, u) for x, u in zip(result.x[:-1], result.u)])
    weight = 9.81 * sum(link.inertial.mass for link in robot.description.links.values() if link.inertial is not None)
    assert np.all(forces[:, [2, 8]] > 0) and abs(forces[0, [2, 8]].sum() - weight) < 0.05 * weight
