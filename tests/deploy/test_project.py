"""check_design: the export's arguments checked as simulate checks them, one error each."""

from __future__ import annotations

import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.deploy.project import check_design
from nspi_sym.simulate import check_run


@pytest.fixture(scope="module")
def setup():
    return scenarios.get("single-agent").build("pd")


def test_a_good_design_has_whole_steps_and_simulates_defaults(setup):
    h = setup.hierarchy
    d = check_design(h, x0=setup.x0, T=0.5, dt=0.01, seed=2**64 - 1, method="rk4")
    assert (d.T, d.dt, d.n_steps, d.seed, d.method) == (0.5, 0.01, 50, 2**64 - 1, "rk4")
    plan = check_run(h, setup.x0, 0.5, 0.01)
    np.testing.assert_array_equal(d.p, plan.p)  # the same parameter vector (fd_dt = Δt) as a simulation


@pytest.mark.parametrize(
    "change, message",
    [
        ({"dt": 0.0}, r"dt=0\.0 must be a finite number > 0 \(s\)"),
        ({"T": float("nan")}, r"T=nan must be a finite number > 0 \(s\)"),
        ({"T": "ten"}, r"T='ten' must be a number \(s\)"),
        ({"T": 0.005}, r"dt=0\.01 is larger than T=0\.005; choose dt <= T"),
        ({"T": 1.005}, r"T=1\.005 is not a whole number of steps dt=0\.01"),
        ({"T": 1e7}, r"more than 1e\+08; shorten T or enlarge dt"),
        ({"method": "rk45"}, r"method='rk45' must be 'euler' or 'rk4'"),
        ({"seed": -1}, r"seed=-1 must be an integer >= 0 and <= 18446744073709551615 \(the exported"),
        ({"seed": 2**64}, r"seed=18446744073709551616 must be an integer >= 0 and <= 18446744073709551615"),
        ({"seed": True}, r"seed=True must be an integer"),
    ],
)
def test_bad_arguments_name_the_value_and_the_fix(setup, change, message):
    args = {"x0": setup.x0, "T": 1.0, "dt": 0.01, **change}
    with pytest.raises(ns.ConfigError, match=message):
        check_design(setup.hierarchy, **args)
