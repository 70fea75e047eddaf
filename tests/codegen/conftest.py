"""Fixtures of the compiled-evaluation tests: the obstacle terms, N seeded states and their
single evaluations, and an empty compile cache."""

from __future__ import annotations

import numpy as np
import pytest

from nspi_sym.codegen import compile as compile_mod
from nspi_sym.codegen import lanes
from support.codegen import N, obstacle_terms


@pytest.fixture(scope="module")
def terms_fn():
    return obstacle_terms()


@pytest.fixture(scope="module")
def states():
    rng = np.random.default_rng(11)
    X = np.column_stack(
        [rng.uniform(5, 35, N), rng.uniform(-15, 15, N), rng.uniform(-2, 2, N), rng.uniform(0, 2 * np.pi, N)]
    )
    X[:100, 2] = 0.0
    return X


@pytest.fixture(scope="module")
def reference(terms_fn, states):
    """N single evaluations of the (interpreted) CasADi function, one state at a time: (N, nnz_out) per output."""
    fn, params = terms_fn
    p = params.vector()
    outs = [np.empty((N, fn.nnz_out(i))) for i in range(fn.n_out())]
    for k in range(N):
        for i, r in enumerate(fn(states[k], p)):
            outs[i][k] = np.asarray(r).ravel(order="F")
    return outs


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    """NSPI_SYM_CACHE -> an empty tmp dir, and no in-memory loaded libraries (CasADi's and lane kernels)."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("NSPI_SYM_CACHE", str(cache))
    monkeypatch.setattr(compile_mod, "_loaded", {})
    monkeypatch.setattr(lanes, "_loaded", {})
    monkeypatch.delenv("NSPI_SYM_NO_COMPILE", raising=False)
    return cache
