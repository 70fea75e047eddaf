"""Campaign specs and trial seeds (nspi_sym.campaigns.spec)."""

from __future__ import annotations

import numpy as np
import pytest

from nspi_sym.campaigns.spec import check_trials, trial_seed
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
