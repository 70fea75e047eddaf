"""Exported PI level with the adaptive temperature (``ess_target``): built, run, compared with Python.

The C level finds λ_t by the bracketing and bisection of
:func:`nspi_sym.controllers.pi_sampler.temperature_for_ess` (``nspi_pi_temperature_for_ess``, called
here through ctypes) and runs the closed loop of ``PathIntegral(rng="philox")`` to 1e-9.
"""

from __future__ import annotations

import ctypes
import math
import shutil

import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.controllers.pi_sampler import temperature_for_ess
from nspi_sym.deploy import export
from nspi_sym.deploy.binding import DOUBLE_P, Stats, ptr
from support.exported import build, run_example

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="needs a C compiler")


def adaptive_setup(**values):
    """The single agent with a small PI level holding ESS at 0.1·M, on the shared Philox generator."""
    base = {"pi.samples": 64, "pi.horizon": 10, "T": 0.5, "pi.ess_target": 0.1}
    setup = scenarios.get("single-agent").build("pi", {**base, **values})
    ctrl = setup.hierarchy.external_levels[0].controller
    ctrl.rng = "philox"
    ctrl.seed = 2**63 + 11
    ctrl.block = 4  # blocks that do not divide the horizon exercise the masks
    return setup


def export_built(setup, out):
    out = export(setup.hierarchy, out, x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)
    build(out)
    return out


def load(directory):
    lib = ctypes.CDLL(str(directory / "libnspi_controller.so"))
    lib.nspi_controller_new.restype = ctypes.c_void_p
    lib.nspi_controller_new.argtypes = [ctypes.c_void_p]
    lib.nspi_controller_step.argtypes = [ctypes.c_void_p, ctypes.c_double, DOUBLE_P, DOUBLE_P]
    lib.nspi_controller_stats.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.nspi_controller_free.argtypes = [ctypes.c_void_p]
    lib.nspi_pi_temperature_for_ess.restype = ctypes.c_double
    lib.nspi_pi_temperature_for_ess.argtypes = [
        DOUBLE_P,
        ctypes.c_long,
        ctypes.c_double,
        ctypes.c_double,
        DOUBLE_P,
        DOUBLE_P,
    ]
    return lib


@pytest.fixture(scope="module")
def receding(tmp_path_factory):
    setup = adaptive_setup()
    return setup, export_built(setup, tmp_path_factory.mktemp("adaptive") / "c")


def assert_closed_loop_matches(out, setup) -> ns.SimulationResult:
    """The example's closed loop (its own states) equals simulate's to 1e-9."""
    h = setup.hierarchy
    nx = h.system.nx
    res = ns.simulate(h, setup.x0, setup.T, setup.dt, params=setup.params)
    rows = run_example(out)[1]
    assert rows.shape == (res.u.shape[0] + 1, 1 + nx + h.system.nu)
    np.testing.assert_allclose(rows[:-1, 1 + nx :], res.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rows[:, 1 : 1 + nx], res.x, rtol=0, atol=1e-9)
    assert np.abs(res.u).max() > 0.05  # the PI input is not trivially zero
    lam = res.stats["goal.lam"]
    assert np.ptp(lam) > 0 and np.mean(lam != h.external_levels[0].controller.lam) > 0.9  # λ_t adapted
    return res


@pytest.mark.slow
def test_receding_closed_loop_and_ess_match_python(receding):
    setup, out = receding
    h = setup.hierarchy
    res = assert_closed_loop_matches(out, setup)
    # step by step on Python's states: the same input and the same ESS, held at 0.1·M = 6.4
    lib = load(out)
    c = lib.nspi_controller_new(None)
    assert c
    st = Stats()
    for i in range(res.u.shape[0]):
        u = np.zeros(h.system.nu)
        assert lib.nspi_controller_step(c, i * setup.dt, ptr(np.ascontiguousarray(res.x[i])), ptr(u)) == 0
        np.testing.assert_allclose(u, res.u[i], rtol=0, atol=1e-9)
        assert lib.nspi_controller_stats(c, ctypes.byref(st)) == 0
        np.testing.assert_allclose(st.ess, res.stats["goal.ess"][i], rtol=1e-9)
        assert abs(st.ess - 6.4) < 0.1
    lib.nspi_controller_free(c)


@pytest.mark.slow
@pytest.mark.parametrize(
    "values",
    [{"pi.horizon": 0, "T": 0.3}, {"pi.importance_sampling": True, "T": 0.1}],
    ids=["shrinking", "importance-sampling"],
)
def test_closed_loop_matches_python(tmp_path, values):
    """Importance sampling with the adaptive temperature amplifies rounding from step to step in
    Python itself (x₀ moved by 1e-13: the inputs differ by ~1e-3 after 20 steps), so it is
    compared over 10 steps."""
    setup = adaptive_setup(**values)
    assert_closed_loop_matches(export_built(setup, tmp_path / "c"), setup)


def random_costs(rng: np.random.Generator, n: int) -> np.ndarray:
    kind = rng.integers(6)
    scale = 10.0 ** rng.uniform(-6, 6)
    if kind == 0:
        S = rng.normal(size=n) * scale
    elif kind == 1:
        S = rng.lognormal(sigma=3.0, size=n) * scale
    elif kind == 2:  # few distinct values: ties at the minimum (n₀ > 1)
        S = rng.integers(0, 4, size=n) * scale
    elif kind == 3:  # costs far from 0 with tiny gaps
        S = 1e8 + rng.uniform(size=n) * 1e-4
    elif kind == 4:  # gaps spanning the double range: the bracket is clipped
        S = 10.0 ** rng.uniform(-300, 300, size=n)
    else:
        S = rng.exponential(size=n) * scale
    bad = rng.uniform(size=n) < 0.1 * (rng.uniform() < 0.5)
    S[bad] = rng.choice([np.inf, -np.inf, np.nan], size=int(bad.sum()))
    return S


@pytest.mark.slow
def test_temperature_matches_temperature_for_ess(receding):
    """nspi_pi_temperature_for_ess equals temperature_for_ess on random costs and on its limits."""
    lib = load(receding[1])

    def c_temperature(S, target, lam_default):
        S = np.ascontiguousarray(S, dtype=float)
        gaps, w = np.zeros(max(S.size, 1)), np.zeros(max(S.size, 1))
        return lib.nspi_pi_temperature_for_ess(ptr(S), S.size, target, lam_default, ptr(gaps), ptr(w))

    rng = np.random.default_rng(0)
    exact = 0
    trials = 300
    for _ in range(trials):
        n = int(rng.choice([1, 2, 7, 8, 9, 64, 127, 128, 129, 1000, 2000, 5000]))
        S = random_costs(rng, n)
        if not np.isfinite(S).any():
            assert math.isnan(c_temperature(S, 1.0, 1.0))
            continue
        target = float(rng.choice([rng.uniform(0.0, 1.1) * n, 0.1 * n, 1.0, float(n)]))
        target = max(target, 1e-3)
        want = temperature_for_ess(S, target, lam_default=0.7)
        got = c_temperature(S, target, 0.7)
        assert got == pytest.approx(want, rel=1e-12, abs=0), (n, target)
        exact += got == want
    assert exact >= 0.95 * trials  # the same bisection path: equal to the last bit nearly always
    # limits: no positive gap -> lam_default; target below n₀ or above n -> the bracket's ends
    assert c_temperature(np.full(10, 3.0), 5.0, 0.25) == 0.25
    assert c_temperature(np.array([1.0, np.inf]), 0.5, 0.25) == 0.25
    for S, target in ((np.array([0.0, 0.0, 1.0, 2.0]), 1.5), (np.array([0.0, 1.0, 2.0]), 3.0)):
        assert c_temperature(S, target, 1.0) == temperature_for_ess(S, target, lam_default=1.0)
    assert math.isnan(c_temperature(np.array([np.nan, np.inf]), 1.0, 1.0))
