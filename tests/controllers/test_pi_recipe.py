"""The rollout functions' recipe (nspi_sym.controllers.pi_recipe): a PI level bound again finds its
lane kernel by the recipe without building the rollout functions, and steps as the first did; the
recipe is the same for the same level built anew and differs when the functions would."""

from __future__ import annotations

import numpy as np
import pytest

from nspi_sym.codegen import compile as compile_mod
from nspi_sym.codegen import lanes
from nspi_sym.codegen.compile import find_compiler
from nspi_sym.controllers.pi_recipe import rollout_recipe
from nspi_sym.controllers.pi_sampler import PathIntegralPolicy
from support.path_integral import ACTIVE, bound_policy, single_agent


def _recipe(**pi_kwargs) -> bytes:
    h, pi, _ = single_agent(**pi_kwargs)
    level = h.external_levels[0]
    return rollout_recipe(PathIntegralPolicy.symbolic(pi, h, level.index))


def test_the_same_level_built_anew_has_the_same_recipe():
    assert _recipe() == _recipe()


def test_the_recipe_changes_with_what_the_rollout_functions_are_made_of():
    base = _recipe()
    assert _recipe(cost_timing="end") != base
    h, pi, cost = single_agent()
    pi.running_cost = 2.0 * cost
    level = h.external_levels[0]
    assert rollout_recipe(PathIntegralPolicy.symbolic(pi, h, level.index)) != base


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
def test_a_level_bound_again_finds_its_kernel_without_building_the_rollout_functions(tmp_path, monkeypatch):
    monkeypatch.setenv("NSPI_SYM_CACHE", str(tmp_path))
    monkeypatch.delenv("NSPI_SYM_NO_COMPILE", raising=False)
    monkeypatch.delenv("NSPI_SYM_NO_LANES", raising=False)
    monkeypatch.setattr(compile_mod, "_loaded", {})
    monkeypatch.setattr(lanes, "_loaded", {})
    h, _, _ = single_agent(samples=64, horizon=8)
    first, _, mem = bound_policy(h, ACTIVE, seed=4)
    assert first.backend == "lanes"
    expected = [np.array(first.command(k, 0.01 * k, ACTIVE, mem), float) for k in range(3)]
    monkeypatch.setattr(lanes, "_loaded", {})  # as in a new process

    def not_built(self):
        raise AssertionError("the rollout functions were built although their kernel was recorded")

    monkeypatch.setattr(PathIntegralPolicy, "_step_functions", not_built)
    h_again, _, _ = single_agent(samples=64, horizon=8)
    again, _, mem = bound_policy(h_again, ACTIVE, seed=4)
    assert again.backend == "lanes"
    got = [np.array(again.command(k, 0.01 * k, ACTIVE, mem), float) for k in range(3)]
    np.testing.assert_array_equal(np.array(got), np.array(expected))
    assert np.all(np.isfinite(got))
