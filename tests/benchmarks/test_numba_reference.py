"""The Numba peer of benchmarks/bench_pi_step.py against the NumPy reference (skips without numba)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("numba")

import numba_reference  # noqa: E402
from numpy_reference import SINGLE_AGENT, rollout_costs  # noqa: E402

KW = dict(dt=0.01, s_hat=1.0, **SINGLE_AGENT)
X_ACTIVE = np.array([11.0, 1.0, 1.5, 0.1])  # the obstacle task is active: the projector matters


@pytest.mark.slow  # Numba compiles three parallel functions (~10 s)
def test_numba_costs_and_step_equal_numpy():
    noise = np.random.default_rng(4).standard_normal((300, 40, 2))
    S_nb = numba_reference.rollout_costs_numba(X_ACTIVE, noise, **KW)
    S_np = rollout_costs(X_ACTIVE, noise, **KW)
    np.testing.assert_allclose(S_nb, S_np, rtol=1e-12)
    assert np.ptp(S_np) > 1.0  # the rollouts differ: the check is not of a constant
    assert numba_reference.check_against_numpy(X_ACTIVE, noise, 0.5, **KW) <= 1e-12
    numba_reference.seed(3)
    work = np.empty_like(noise)
    u, S = numba_reference.pi_step_numba(X_ACTIVE, work, 0.5, **KW)
    assert abs(work.mean()) < 0.05 and abs(work.std() - 1) < 0.05  # fresh standard normals
    np.testing.assert_allclose(S, rollout_costs(X_ACTIVE, work, **KW), rtol=1e-12)
    w = np.exp(-(S - S.min()) / 0.5)
    np.testing.assert_allclose(u, KW["s_hat"] / np.sqrt(KW["dt"]) * (w @ work[:, 0]) / w.sum(), rtol=1e-9)


@pytest.mark.slow
def test_the_check_fails_loudly_when_the_costs_differ(monkeypatch):
    noise = np.random.default_rng(5).standard_normal((50, 10, 2))
    monkeypatch.setattr(
        numba_reference, "rollout_costs", lambda x0, eps, **kw: rollout_costs(x0, eps, **kw) * (1 + 1e-8)
    )
    with pytest.raises(AssertionError, match="differ from NumPy"):
        numba_reference.check_against_numpy(X_ACTIVE, noise, 0.5, **KW)
