"""Plain MPPI on panda-reach: its parameters, a few closed-loop steps, the stored campaigns' keys kept."""

from __future__ import annotations

import numpy as np

from nspi_sym import scenarios
from nspi_sym.campaigns.sampling_options import mppi_options
from nspi_sym.campaigns.spec import make_spec
from nspi_sym.campaigns.trial import build_setup, simulate_setup


def test_mppi_runs_a_few_steps_on_the_panda():
    setup = build_setup("panda-reach", "pd", {"T": 0.1, "mppi.samples": 16, "sampler.precision": "float32"})
    options = mppi_options(setup)
    assert options["lam"] == 1.0 * 0.02 and options["horizon"] == 50 and options["ess_target"] == 0.1
    result = simulate_setup(setup, "mppi", 0)
    assert result.x.shape == (6, 14) and np.isfinite(result.x).all()
    assert np.abs(result.u).max() > 0  # it acts
    assert result.level_names == ["joint_limits", "collision", "end_effector", "posture"]
    ess = result.stats["mppi.ess"]
    assert len(ess) == 5 and np.all((ess >= 1) & (ess <= 16))


def test_the_mppi_defaults_leave_panda_campaigns_their_keys():
    params = scenarios.get("panda-reach").parameters
    assert all(p.later for name, p in params.items() if name.startswith("mppi."))
    plain = make_spec("compare", "panda-reach", ["pd", "pi"], 2, 0, {})
    assert not [k for k in plain.values if k.startswith("mppi.")]
    changed = make_spec("compare", "panda-reach", ["pd", "mppi"], 2, 0, {"mppi.horizon": 25})
    assert changed.values["mppi.horizon"] == 25 and changed.key != plain.key
