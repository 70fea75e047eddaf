"""panda-reach's iLQR level: its costs as residuals, equal to the scenario's scalar costs."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from nspi_sym.campaigns.trial import build_setup
from nspi_sym.controllers import ILQR, PathIntegral

# every term of L and φ weighted, and a collision threshold that the random states cross
VALUES = {
    "cost.weight": 100.0,
    "cost.terminal_weight": 1000.0,
    "cost.velocity_weight": 3.0,
    "cost.terminal_velocity_weight": 7.0,
    "cost.clearance_weight": 1000.0,
    "threshold": 0.3,
    "safe_distance": 0.35,
}


def _level(setup, kind):
    h = setup.hierarchy
    level = next(lv for lv in h.levels if isinstance(lv.controller, kind))
    return h, level.controller


def _costs(setup, kind):
    """(L, φ, intrusion) at states x as a function of x, with the setup's parameter values."""
    h, ctrl = _level(setup, kind)
    collision = next(lv.task for lv in h.levels if lv.task.name == "collision")
    intrusion = ca.mmax(collision.params["collision.threshold"].symbol - collision.h)
    fn = ca.Function("costs", [h.system.x, h.p], [ctrl.running_cost, ctrl.terminal_cost, intrusion])
    p = h.params.vector()
    return lambda x: [float(v) for v in fn(x, p)]


@pytest.fixture(scope="module")
def setups():
    return build_setup("panda-reach", "ilqr", VALUES), build_setup("panda-reach", "pi", VALUES)


def test_the_ilqr_level_takes_its_costs_as_residuals(setups):
    _, ilqr = _level(setups[0], ILQR)
    assert ilqr.running_residual.numel() == 3 + 3 + 12  # √2(√w e, √w_v ṗ, √w_c intrusion per sphere)
    assert ilqr.terminal_residual.numel() == 3 + 3
    for plain in (ilqr.running_cost_plain, ilqr.terminal_cost_plain):
        assert plain.is_zero()  # nothing left for the exact Hessian


def test_the_residual_costs_equal_the_scalar_costs_at_random_states(setups):
    ilqr, pi = setups
    residual, scalar = _costs(ilqr, ILQR), _costs(pi, PathIntegral)
    rng = np.random.default_rng(7)
    nq = ilqr.x0.size // 2
    crossing = 0
    for _ in range(25):
        x = ilqr.x0 + np.concatenate([0.4 * rng.standard_normal(nq), 1.5 * rng.standard_normal(nq)])
        (l_r, phi_r, intrusion), (l_s, phi_s, _) = residual(x), scalar(x)
        assert l_s > 0 and phi_s > 0
        assert abs(l_r - l_s) <= 1e-12 * abs(l_s), (l_r, l_s)
        assert abs(phi_r - phi_s) <= 1e-12 * abs(phi_s), (phi_r, phi_s)
        crossing += intrusion > 0
    assert crossing >= 10  # the clearance term was exercised
