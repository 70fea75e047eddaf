"""PathIntegral(..., sampler=Sampler(...)): the execution options apart from the estimator's."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym.controllers.path_integral import PathIntegral, Sampler

COST = ca.SX.sym("x") ** 2


def make(**kwargs):
    return PathIntegral(samples=10, noise_variance=0.1, alpha=10.0, running_cost=COST, **kwargs)


def test_the_sampler_holds_the_execution_options():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pi = make(sampler=Sampler(threads=2, block=4, chunk=32, lanes=16, precision="float32", rng="philox", seed=7))
    assert (pi.threads, pi.block, pi.chunk, pi.lanes, pi.precision, pi.rng, pi.seed) == (
        2,
        4,
        32,
        16,
        "float32",
        "philox",
        7,
    )
    assert make().sampler == Sampler()
    pi.threads = 1  # the options read and set as attributes
    assert pi.sampler.threads == 1


def test_the_controller_keeps_its_own_copy_of_the_sampler():
    shared = Sampler(threads=2)
    a, b = make(sampler=shared), make(sampler=shared)
    a.threads = 1
    assert b.threads == 2 and shared.threads == 2


def test_the_old_keywords_warn_and_name_the_new_spelling():
    with pytest.warns(DeprecationWarning, match=r"PathIntegral\(threads=2\) is deprecated; use "):
        pi = make(threads=2)
    assert pi.threads == 2 and pi.sampler == Sampler(threads=2)
    with pytest.warns(DeprecationWarning, match=r"sampler=Sampler\(block=4, keep_noise=True\)"):
        pi = make(block=4, keep_noise=True)
    assert pi.block == 4 and pi.keep_noise is True


def test_sampler_errors_are_named():
    with pytest.raises(ns.ConfigError, match=r"threads=0 must be None \(all cores\) or an integer >= 1"):
        Sampler(threads=0)
    with pytest.raises(ns.ConfigError, match="precision='float32' is an option of the lanes backend"):
        Sampler(precision="float32", backend="casadi")
    with pytest.raises(ns.ConfigError, match="give the sampler's options in Sampler"):
        make(sampler=Sampler(), threads=2)
    with pytest.raises(TypeError, match="threadz"):
        make(threadz=2)
    with pytest.raises(ns.ConfigError, match="sampler=3 must be None or"):
        make(sampler=3)


def test_three_names_for_the_three_quantities():
    pi = make()
    assert pi.lam == pytest.approx(10.0 * 0.1) and pi.noise == pytest.approx(0.1**0.5)
    with pytest.warns(DeprecationWarning, match=r"PathIntegral\(noise=0.5\) is deprecated; use .*noise_variance"):
        old = PathIntegral(samples=10, noise=0.5, alpha=2.0, running_cost=COST)
    assert old.noise_variance == pytest.approx(0.25) and old.lam == pytest.approx(0.5)
    given_lam = PathIntegral(samples=10, noise_variance=0.25, lam=0.5, running_cost=COST)
    assert given_lam.alpha == pytest.approx(2.0)


@pytest.mark.parametrize(("option", "value"), [("block", 7), ("samples", 640), ("horizon", 25), ("keep_noise", True)])
def test_changing_a_sized_option_after_reset_is_refused_not_a_crash(option, value):
    """The sampler's buffers are sized at reset for M, B, H, the threads and the kept noise; a
    step after one of them changed is a ConfigError naming it (it read past the buffers before)."""
    from nspi_sym import scenarios
    from nspi_sym.errors import ConfigError

    setup = scenarios.get("single-agent").build("pi", {"pi.samples": 64, "pi.horizon": 10, "T": 0.2})
    ctrl = ns.Controller(setup.hierarchy, dt=setup.dt, seed=0)
    ctrl.reset(setup.x0, T=setup.T)
    ctrl.step(0.0, setup.x0)
    level = setup.hierarchy.level("goal").controller
    old = getattr(level, option)
    setattr(level, option, value)
    try:
        with pytest.raises(ConfigError, match=f"PathIntegral's {option} from {old!r} to {value!r} after its sampler"):
            ctrl.step(setup.dt, setup.x0)
        ctrl.reset(setup.x0, T=setup.T)  # sized anew: it steps
        assert np.all(np.isfinite(ctrl.step(0.0, setup.x0)))
    finally:
        setattr(level, option, old)
        ctrl.close()
