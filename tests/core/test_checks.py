"""nspi_sym.checks: the argument checks shared by the core, the controllers and the campaigns."""

from __future__ import annotations

import numpy as np
import pytest

from nspi_sym import checks
from nspi_sym.errors import ConfigError, NspiDeprecationWarning


def test_numbers():
    assert checks.finite_number(np.float64(-2.5), "x") == -2.5
    assert checks.positive(3, "x") == 3.0 and isinstance(checks.positive(3, "x"), float)
    assert checks.non_negative(0, "x") == 0.0
    for bad in (True, "1", None, float("nan"), float("inf"), [1.0]):
        with pytest.raises(ConfigError, match="must be a finite number"):
            checks.finite_number(bad, "x")
    with pytest.raises(ConfigError, match=r"^MPPI: lam=0 must be a finite number > 0$"):
        checks.positive(0, "lam", owner="MPPI: ")
    with pytest.raises(ConfigError, match=r"^w=-1.0 must be a finite number >= 0 \(a weight\)$"):
        checks.non_negative(np.float32(-1.0), "w", hint=" (a weight)")


def test_integers_and_choices():
    assert checks.integer(np.int64(4), "n") == 4
    assert checks.integer(0, "seed", minimum=0) == 0
    for bad in (0, True, 2.0, "3"):
        with pytest.raises(ConfigError, match=r"n=.* must be an integer >= 1"):
            checks.integer(bad, "n")
    assert checks.integer(7, "window", 3, odd=True) == 7
    with pytest.raises(ConfigError, match=r"^window=8 must be an odd integer >= 3 \(steps\)$"):
        checks.integer(8, "window", 3, odd=True, hint=" (steps)")
    assert checks.integer(2**64 - 1, "seed", 0, maximum=2**64 - 1) == 2**64 - 1
    with pytest.raises(
        ConfigError, match=r"^seed=18446744073709551616 must be an integer >= 0 and <= 18446744073709551615$"
    ):
        checks.integer(2**64, "seed", 0, maximum=2**64 - 1)
    assert checks.optional_integer(None, "threads", none="all cores") is None
    with pytest.raises(ConfigError, match=r"threads=0 must be None \(all cores\) or an integer >= 1"):
        checks.optional_integer(0, "threads", none="all cores")
    assert checks.choice("end", "cost_timing", ("start", "end")) == "end"
    with pytest.raises(ConfigError, match=r"cost_timing='middle' must be one of \['start', 'end'\]"):
        checks.choice("middle", "cost_timing", ("start", "end"))


def test_ranges():
    assert checks.in_range(0, "beta", 0, 1) == 0.0 and isinstance(checks.in_range(0, "beta", 0, 1), float)
    assert checks.in_range(np.int64(4), "order", 0, 5, integer=True) == 4
    for bad in (1.0, -0.1, float("nan"), True, "0.5"):
        with pytest.raises(ConfigError, match=r"beta=.* must be a number in \[0, 1\)"):
            checks.in_range(bad, "beta", 0, 1)
    with pytest.raises(ConfigError, match=r"^order=5 must be an integer in \[0, window\) = \[0, 5\)$"):
        checks.in_range(5, "order", 0, 5, integer=True, upper_name="window")
    with pytest.raises(ConfigError, match=r"order=1\.0 must be an integer"):
        checks.in_range(1.0, "order", 0, 5, integer=True)


def test_vectors():
    np.testing.assert_array_equal(checks.vector([1, 2], 2, "goal"), [1.0, 2.0])
    with pytest.raises(ConfigError, match=r"goal has shape \(3,\); give 2 numbers"):
        checks.vector([1, 2, 3], 2, "goal")
    with pytest.raises(ConfigError, match="must be finite"):
        checks.vector([1, np.nan], 2, "goal")
    with pytest.raises(ConfigError, match="must be 2 numbers"):
        checks.vector(["a", "b"], 2, "goal")


def test_a_renamed_keyword_warns_with_nspi_sym_s_deprecation_class():
    assert checks.renamed("f", "old", "new", None, 2.0) == 2.0
    with pytest.warns(NspiDeprecationWarning, match=r"^f\(old=\.\.\.\) is deprecated; use f\(new=\.\.\.\)$"):
        assert checks.renamed("f", "old", "new", 1.0, None) == 1.0
    assert issubclass(NspiDeprecationWarning, DeprecationWarning)
    with pytest.raises(ConfigError, match=r"f: give new= only \(old= is its deprecated name\)"):
        checks.renamed("f", "old", "new", 1.0, 2.0)
