"""Libraries built in background threads (nspi_sym.codegen.background).

* compile_later returns at once; a BufferedCall over its result waits at the first call and
  evaluates what compile_function's library evaluates; two requests share one build; a cached
  library comes back done; a failing build raises CompileError at the first use;
* libraries started together build side by side: the second one's compiler runs while the
  first one's does (two slots).
"""

from __future__ import annotations

import numpy as np
import pytest

from nspi_sym import BufferedCall, compile_function
from nspi_sym.codegen import units
from nspi_sym.codegen.background import compile_later
from nspi_sym.codegen.compile import Compiling
from nspi_sym.errors import CompileError
from support.codegen import fresh_function


def test_compile_later_returns_at_once_and_builds_in_the_background(empty_cache, terms_fn, states, reference):
    """compile_later: a Compiling at once; a BufferedCall over it waits at its first call and
    evaluates what compile_function's library evaluates; two requests of one new function share
    one build; a cached library comes back done."""
    fn = fresh_function(8.125)
    first, second = compile_later(fn), compile_later(fn)
    assert isinstance(first, Compiling) and first.symbolic is fn and first.key == second.key
    assert first.result() is second.result()
    assert len(list(empty_cache.glob("*.so"))) == 1
    assert compile_later(fn).done()
    x = np.array([0.5, -0.25, 2.0])
    np.testing.assert_array_equal(np.asarray(first.result()(x)[0]), np.asarray(compile_function(fn)(x)[0]))
    terms, params = terms_fn
    call = BufferedCall(compile_later(terms))
    assert call.n_in == terms.n_in() and call.out_sizes == [terms.nnz_out(i) for i in range(terms.n_out())]
    got = call(states[3], params.vector())
    for i, ref in enumerate(reference):
        np.testing.assert_allclose(got[i], ref[3], rtol=1e-12, atol=1e-12)


def test_compile_later_raises_the_build_error_at_the_result(empty_cache, monkeypatch):
    monkeypatch.setenv("CC", "/bin/false")
    pending = compile_later(fresh_function(9.75))
    with pytest.raises(CompileError):
        BufferedCall(pending)(np.zeros(3))


def test_libraries_started_together_build_side_by_side(empty_cache, monkeypatch):
    import subprocess
    import threading
    import time

    monkeypatch.setattr(units, "build_jobs", lambda: 2)
    running, peak, lock = [0], [0], threading.Lock()
    real_run = subprocess.run

    def slow_run(cmd, *args, **kwargs):
        with lock:
            running[0] += 1
            peak[0] = max(peak[0], running[0])
        try:
            time.sleep(0.3)
            return real_run(cmd, *args, **kwargs)
        finally:
            with lock:
                running[0] -= 1

    monkeypatch.setattr(units.subprocess, "run", slow_run)
    pending = [compile_later(fresh_function(t)) for t in (10.5, 11.5)]
    x = np.array([1.0, 0.5, -2.0])
    for t, p in zip((10.5, 11.5), pending):
        np.testing.assert_allclose(np.asarray(p.result()(x)[0]), np.asarray(fresh_function(t)(x)[0]), rtol=1e-14)
    assert peak[0] == 2
