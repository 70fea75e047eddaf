"""One trial: controller names and the worker entry point (nspi_sym.campaigns.trial)."""

from __future__ import annotations

import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym.campaigns import trial
from nspi_sym.campaigns.spec import trial_seed
from nspi_sym.errors import ConfigError

TINY = {"T": 2.0}  # single-agent, 200 Euler steps


TINY = {"T": 2.0}  # single-agent, 200 Euler steps


def test_controller_names_are_checked():
    assert trial.parse_controllers("pd") == ["pd"]
    with pytest.raises(ConfigError, match=r"unknown controller\(s\) \['pid'\].*valid names.*'pd'"):
        trial.parse_controllers("pd,pid")
    with pytest.raises(ConfigError, match="more than once"):
        trial.parse_controllers("pd,pd")
    with pytest.raises(ConfigError, match="no controller"):
        trial.parse_controllers(" , ")


def test_run_trial_equals_a_direct_simulation():
    task = {
        "scenario": "single-agent",
        "controller": "pd",
        "overrides": TINY,
        "index": 2,
        "trial_seed": trial_seed(0, 2),
    }
    out = trial.run_trial(task)
    setup = trial.build_setup("single-agent", "pd", TINY)
    direct = ns.simulate(setup.hierarchy, setup.x0, setup.T, setup.dt, params=setup.params, seed=task["trial_seed"])
    assert out["index"] == 2 and out["controller"] == "pd"
    np.testing.assert_array_equal(out["arrays"]["x"], direct.x)
    np.testing.assert_array_equal(out["arrays"]["errors"], direct.errors)
    assert list(out["arrays"]["level_names"]) == ["obstacle", "goal"]
    assert int(out["arrays"]["goal_index"]) == 1
    assert out["arrays"]["x"].shape == (201, 4)


def test_a_two_agent_trial_stores_its_final_spacing():
    result = trial.run_trial(
        {"scenario": "two-agents", "controller": "pd", "overrides": {"T": 0.5}, "index": 0, "trial_seed": 1}
    )
    a = result["arrays"]
    x = a["x"][-1]
    assert a["final_spacings"] == pytest.approx([np.hypot(x[0] - x[4], x[1] - x[5])])
    assert float(a["spacing_desired"]) == 4.0


def test_margins_and_signals_of_x_or_of_x_and_u_are_evaluated_along_the_trial():
    import casadi as ca

    from nspi_sym.errors import ConfigError

    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    of_x = ca.Function("of_x", [x], [ca.vertcat(x[0] - 1, 2 * x[1])])
    of_xu = ca.Function("of_xu", [x, u], [x[0] * u[0]])
    X = np.arange(8.0).reshape(4, 2)  # 4 states, 3 control steps
    U = np.array([[1.0], [-2.0], [0.5]])
    np.testing.assert_array_equal(trial.evaluate_along(of_x, X, U), np.column_stack([X[:, 0] - 1, 2 * X[:, 1]]))
    np.testing.assert_array_equal(trial.evaluate_along(of_xu, X, U), (X[:3, 0] * U[:, 0]).reshape(3, 1))
    three = ca.Function("three", [x, u, ca.SX.sym("p")], [x[0]])
    with pytest.raises(ConfigError, match="has 3 inputs; a margin or signal takes x or"):
        trial.evaluate_along(three, X, U)


def test_trial_arrays_store_the_setups_margins_and_signals():
    import casadi as ca

    setup = trial.build_setup("single-agent", "pd", {"T": 0.1})
    s = setup.hierarchy.system
    setup.margins = {"speed": ca.Function("speed", [s.x, s.u], [1.0 - ca.sumsqr(s.u)])}
    setup.signals = {"position": ca.Function("position", [s.x], [s.x[0:2]])}
    result = trial.simulate_setup(setup, "pd", 0)
    arrays = trial.trial_arrays(setup, result)
    np.testing.assert_allclose(arrays["margin_speed"][:, 0], 1.0 - np.sum(result.u**2, axis=1))
    np.testing.assert_allclose(arrays["signal_position"], result.x[:, 0:2])
    from nspi_sym.campaigns.summary import trial_metrics

    m = trial_metrics(arrays)
    assert m["min_speed"] == pytest.approx(float(arrays["margin_speed"].min()))
    assert m["speed_violated"] is bool(arrays["margin_speed"].min() < 0)
