"""Campaign specs and trial seeds (nspi_sym.campaigns.spec)."""

from __future__ import annotations

import numpy as np
import pytest

from nspi_sym.campaigns.spec import check_trials, describe_difference, make_spec, trial_seed
from nspi_sym.errors import ConfigError

TINY = {"T": 2.0}  # single-agent, 200 Euler steps


def test_trial_seed_is_the_spawned_child_and_independent_of_order():
    seeds = [trial_seed(7, i) for i in range(5)]
    children = np.random.SeedSequence(7).spawn(5)
    assert seeds == [int(c.generate_state(1, dtype=np.uint64)[0]) for c in children]
    assert len(set(seeds)) == 5
    assert trial_seed(7, 3) == seeds[3]  # asking for one alone gives the same value
    assert trial_seed(8, 3) != seeds[3]


@pytest.mark.parametrize("bad", [-1, 1.5, "3", True])
def test_bad_seed_is_a_clear_error(bad):
    with pytest.raises(ConfigError, match="seed"):
        trial_seed(bad, 0)


@pytest.mark.parametrize("bad", [0, -3, 2.0, True])
def test_trials_must_be_a_positive_integer(bad):
    with pytest.raises(ConfigError, match="trials"):
        check_trials(bad)


def test_a_changed_preset_is_named_with_the_flags_that_restore_it():
    stored = make_spec("run", "two-agents", ["pi"], 2, 0, {"T": 2.0}, preset="paper").to_json()
    asked = make_spec("run", "two-agents", ["pi"], 2, 0, {}, preset="recommended")
    message = describe_difference(stored, asked)
    assert "cost.clearance_weight: 0.0 vs 100.0" in message
    assert message.endswith("it was started with --preset paper --set T=2.0; pass the same")
    same_preset = make_spec("run", "two-agents", ["pi"], 2, 0, {"T": 3.0}, preset="paper")
    assert "started with --preset paper --set T=2.0" in describe_difference(stored, same_preset)
    unchanged = make_spec("run", "two-agents", ["pi"], 5, 0, {"T": 2.0}, preset="paper")
    assert describe_difference(stored, unchanged) == "trials 2 vs 5"
