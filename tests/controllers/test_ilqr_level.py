"""ILQR.replace: a copy of a level controller with some constructor arguments changed."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import tasks
from nspi_sym.controllers.ilqr import ILQR, LineSearch, Regularisation
from nspi_sym.errors import ConfigError


def test_replace_keeps_every_argument_it_is_not_given():
    system = ns.models.unicycle()
    position = system.select("position")
    old = ILQR(
        7,
        0.3,
        ca.sumsqr(position),
        2.0 * ca.sumsqr(position),
        4,
        regularisation=Regularisation(initial=1e-3),
        line_search=LineSearch(steps=(1.0, 0.5)),
        cost_tolerance=1e-7,
        gradient_tolerance=1e-5,
        bounds=([-1.0, -2.0], [1.0, 2.0]),
        bounds_mode="clamp",
        warm_start=False,
        initial_noise=0.01,
        compile=False,
        terminal_residual=position,
    )
    new = old.replace(max_iterations=9)
    assert new is not old and new.max_iterations == 9
    for name in (
        "horizon",
        "alpha",
        "regularisation",
        "line_search",
        "cost_tolerance",
        "gradient_tolerance",
        "bounds",
        "bounds_mode",
        "warm_start",
        "initial_noise",
        "compile",
    ):
        assert getattr(new, name) == getattr(old, name), name
    costs = ca.Function(
        "costs", [system.x], [new.running_cost - old.running_cost, new.terminal_cost - old.terminal_cost]
    )
    x = np.random.default_rng(0).standard_normal(4)
    assert [float(c) for c in costs(x)] == [0.0, 0.0]
    assert new.terminal_residual.numel() == 2 and new.running_residual.numel() == 0


def test_replace_turns_a_scalar_cost_into_the_same_residual_cost():
    system = ns.models.unicycle()
    position = system.select("position")
    goal = tasks.position(system, target=[1.0, 0.0])
    old = ILQR(horizon=5, running_cost=0.5 * ca.sumsqr(position), compile=False)
    new = old.replace(running_cost=None, running_residual=position)
    problem = new.bind(ns.Hierarchy(system, [(goal, new)]), 0).problem()
    assert problem.gauss_newton and not old.bind(ns.Hierarchy(system, [(goal, old)]), 0).problem().gauss_newton
    same = ca.Function("d", [system.x], [new.running_cost - old.running_cost])
    x = np.random.default_rng(1).standard_normal(4)
    assert float(same(x)) == pytest.approx(0.0, abs=1e-14 * math.fsum(x**2))


def test_replace_names_an_unknown_argument():
    old = ILQR(running_cost=ca.sumsqr(ns.models.unicycle().x), compile=False)
    with pytest.raises(ConfigError, match=r"unknown argument\(s\) \['horizn'\].*'horizon'"):
        old.replace(horizn=3)
    with pytest.raises(ConfigError, match="horizon"):
        old.replace(horizon=0)
