"""Input smoothing (Savitzky–Golay, low-pass) of sampled level inputs, and the smoothness metric."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.campaigns.summary import input_smoothness
from nspi_sym.controllers.path_integral import PathIntegral
from nspi_sym.controllers.smoothing import Smoothing
from nspi_sym.errors import ConfigError
from support.path_integral import single_agent


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"kind": "kalman"}, "kind='kalman'"),
        ({"window": 4}, "window=4 must be an odd integer >= 3"),
        ({"window": 5, "order": 5}, r"order=5 must be an integer in \[0, window\)"),
        ({"kind": "lowpass", "beta": 1.0}, r"beta=1.0 must be a number in \[0, 1\)"),
    ],
)
def test_bad_options_are_rejected(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        Smoothing(**kwargs)
    with pytest.raises(ConfigError, match="smoothing=.* must be None or"):
        PathIntegral(samples=4, noise_variance=0.1, alpha=1.0, running_cost=ca.SX(0), smoothing="savgol")


def test_savgol_keeps_a_quadratic_and_damps_jitter():
    t = np.arange(20.0)[:, None]
    quad = np.hstack([0.1 * t**2 - t, 2 - 0.05 * t**2])
    state = Smoothing("savgol", window=7, order=2).start()
    for row in quad[:6]:
        state.applied(row)
    np.testing.assert_allclose(state.smooth(quad[6:]), quad[6:], atol=1e-9)  # a degree-2 fit is exact
    jitter = np.random.default_rng(0).normal(size=(20, 2))
    state = Smoothing("savgol", window=7, order=2).start()
    for row in jitter[:6]:
        state.applied(row)
    smoothed = state.smooth(jitter[6:])
    assert np.mean(np.abs(np.diff(smoothed, axis=0))) < 0.5 * np.mean(np.abs(np.diff(jitter[6:], axis=0)))


def test_lowpass_is_the_first_order_recursion():
    state = Smoothing("lowpass", beta=0.75).start()
    state.applied(np.array([1.0]))
    out = state.smooth(np.array([[0.0], [2.0]]))
    np.testing.assert_allclose(out.ravel(), [0.75, 0.75 * 0.75 + 0.25 * 2.0])
    assert Smoothing("lowpass").start().smooth(np.array([[3.0]]))[0, 0] == 3.0  # nothing to blend yet


def _pi_hierarchy(smoothing, importance_sampling=False):
    opts = dict(samples=64, noise_variance=0.5, alpha=1.0, horizon=10, chunk=32, block=5)
    h, _, _ = single_agent(**opts, importance_sampling=importance_sampling, smoothing=smoothing)
    return h


@pytest.mark.parametrize("importance_sampling", [False, True])
def test_smoothing_the_level_input_keeps_strict_priority(importance_sampling):
    """Smoothed before projection: wherever the obstacle task is active its acceleration is its
    PD law exactly, whatever the path-integral level asks for."""
    x0 = [11.0, 1.0, 1.5, 0.1]  # inside the activation zone, heading for the centre
    results = {}
    for label, smoothing in (("raw", None), ("savgol", Smoothing("savgol", window=5, order=1))):
        h = _pi_hierarchy(smoothing, importance_sampling)
        results[label] = r = ns.simulate(h, x0, T=0.3, dt=0.01, seed=2)
        e, u = h.levels[0], ca.SX.sym("u", h.system.nu)
        acc = ca.Function("acc", [h.system.x, u, h.p], [e.delta + ca.mtimes(e.terms.expr["Lambda"], u)])
        law = ca.Function("law", h.inputs, [h.task_acceleration(0)])  # v = 0: level 1's own PD law
        p = h.parameter_vector({"obstacle.fd_dt": 0.01} if "obstacle.fd_dt" in h.params else {})
        active = 0
        for i in range(len(r.u)):
            if r.activation[i, 0] < 1:
                continue
            demanded = law(r.x[i], np.zeros(0), np.zeros(h.n_v), p).full()
            np.testing.assert_allclose(acc(r.x[i], r.u[i], p).full(), demanded, atol=1e-8)
            active += 1
        assert active > 10
    raw, smooth = (input_smoothness([{"u": results[k].u, "dt": 0.01}]) for k in ("raw", "savgol"))
    assert smooth["mean"] < raw["mean"]


def test_smoothness_metric_is_the_pooled_input_rate():
    u1 = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 4.0]])  # rates 5/Δt, 0
    u2 = np.array([[1.0, 0.0], [1.0, 1.0]])  # rate 1/Δt
    got = input_smoothness([{"u": u1, "dt": 0.5}, {"u": u2, "dt": 0.5}])
    assert got["mean"] == pytest.approx((10 + 0 + 2) / 3)
    assert got["p95"] == pytest.approx(np.percentile([10, 0, 2], 95))
    assert input_smoothness([]) == {"mean": None, "p95": None}


def test_scenario_smoothing_values_reach_the_path_integral():
    setup = scenarios.get("two-agents").build("pi", {"smoothing": "savgol", "smoothing.window": 5})
    ctrl = setup.hierarchy.level("centroid").controller
    assert ctrl.smoothing.kind == "savgol" and ctrl.smoothing.window == 5
    with pytest.raises(ConfigError, match="window=4"):
        scenarios.get("two-agents").build("pi", {"smoothing": "savgol", "smoothing.window": 4})
