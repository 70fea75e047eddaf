"""benchmarks/panda_reference.py (Python + Pinocchio rollouts) against the compiled sampler's costs.

The PI-step benchmark trusts this reference to 1e-8; here a few short rollouts of the
``panda-reach`` sampler, evaluated by CasADi's interpreter, are recomputed by it for both cost
timings, with importance sampling on a non-zero nominal input.
"""

from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from nspi_sym.campaigns.trial import build_setup  # noqa: E402
from nspi_sym.errors import ConfigError  # noqa: E402
from nspi_sym.scenarios import panda_reach  # noqa: E402

try:
    panda_reach.robots_directory()
except ConfigError as exc:
    pytest.skip(f"{exc}", allow_module_level=True)

from panda_reference import panda_reach_reference  # noqa: E402

pytestmark = pytest.mark.usefixtures("interpreted")  # tests/conftest.py: CasADi's interpreter


@pytest.mark.slow
@pytest.mark.parametrize("cost_timing", ["start", "end"])
def test_reference_rollout_costs_equal_the_samplers(cost_timing):
    H = 4
    overrides = {
        "pi.samples": 8,
        "pi.horizon": H,
        "sampler.threads": 1,
        "pi.cost_timing": cost_timing,
        "cost.velocity_weight": 2.0,
    }
    setup = build_setup("panda-reach", "pi", overrides)
    values = panda_reach.SCENARIO.values(overrides)
    h = setup.hierarchy
    level = next(e for e in h.levels if e.external_slice is not None)
    ctrl = level.controller
    ctrl.chunk = 8
    policy = ctrl.bind(h, level.index)
    p = h.params.vector(setup.params)
    mem0 = np.zeros(h.n_mem)
    policy.reset(x0=setup.x0, mem=mem0, t0=0.0, T=setup.T, dt=setup.dt, p=p, rng=np.random.default_rng(3))
    policy.command(0, 0.0, setup.x0, mem0)  # a non-zero nominal for the next step's correction
    nominal = policy.nominal.copy()
    assert np.any(nominal[:H] != 0)
    policy.command(1, setup.dt, setup.x0, mem0)
    ref = panda_reach_reference(setup, values)
    L = policy.L
    for j in range(ctrl.samples):
        eps = np.asarray(policy.noise_all[j // L, :H, : h.system.nu, j % L], dtype=float)
        S_ref = ref.rollout_cost(
            setup.x0, eps, nominal[:H], setup.dt, ctrl.noise, ctrl.alpha, ctrl.importance_sampling, cost_timing
        )
        assert abs(S_ref - policy.S[j]) <= 1e-9 * max(abs(S_ref), 1.0), (j, S_ref, policy.S[j])
