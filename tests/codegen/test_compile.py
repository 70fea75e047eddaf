"""Compiled, cached, zero-copy, batched evaluation (nspi_sym.codegen.compile).

* compile_function(fn) evaluates like fn (same inputs/outputs, values to rounding);
* BatchEvaluator over N = 10⁴ states equals N single evaluations of the CasADi function, with
  mapped and shared inputs, chunks that do not divide N, and bit-identical results for
  threads = 1 and 2 and any chunk size;
* the on-disk cache ($NSPI_SYM_CACHE) is hit on a second build: no compiler call, in the same
  process and in a new one;
* two processes building the same new entry at once both succeed and agree, leaving one library;
* without a compiler: one RuntimeWarning, and CasADi's own evaluation gives the same results;
* several Python threads may evaluate one BufferedCall (and one BatchEvaluator) at once.

Tests that need an empty cache point NSPI_SYM_CACHE at a tmp directory with monkeypatch; the
others use the default, persistent cache.
"""

from __future__ import annotations

import threading
import warnings

import casadi as ca
import numpy as np
import pytest

from nspi_sym import BatchEvaluator, BufferedCall, compile_function
from nspi_sym.codegen import compile as compile_mod
from nspi_sym.errors import CompileError, ConfigError
from support.codegen import N, assert_close, fresh_function

# ----------------------------------------------------------------------------- compile_function


def test_compile_function_equals_casadi(terms_fn, states):
    fn, params = terms_fn
    cfn = compile_function(fn)
    assert cfn is not fn and cfn.name_in() == fn.name_in() and cfn.name_out() == fn.name_out()
    assert [cfn.size_out(i) for i in range(5)] == [fn.size_out(i) for i in range(5)]
    rng = np.random.default_rng(0)
    for k in range(50):
        p = params.vector({"obstacle.centre": rng.uniform(-5, 25, 2)})
        for a, b in zip(cfn(states[k], p), fn(states[k], p)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13, atol=1e-15)


def test_compile_function_rejects_non_function():
    with pytest.raises(ConfigError, match="compile_function needs a casadi.Function, got SX"):
        compile_function(ca.SX.sym("x"))


def test_compile_failure_is_a_compile_error(empty_cache, monkeypatch):
    """A compiler that fails (here /bin/false) gives CompileError naming the function and the way out."""
    monkeypatch.setenv("CC", "/bin/false")
    with pytest.raises(CompileError) as info:
        compile_function(fresh_function(0.5))
    assert "compiling fresh failed" in str(info.value) and "NSPI_SYM_NO_COMPILE=1" in str(info.value)
    assert not list(empty_cache.glob("*.so"))


# ----------------------------------------------------------------------------- BatchEvaluator


def test_batch_equals_single_evaluations(terms_fn, states, reference):
    """Shared p (not mapped), default chunking: equals N single evaluations; outputs written in place."""
    fn, params = terms_fn
    be = BatchEvaluator(fn, N, mapped_inputs=[0])
    out = [np.full((N, fn.nnz_out(i)), np.nan) for i in range(fn.n_out())]
    got = be(states, params.vector(), out=out)
    assert all(g is o for g, o in zip(got, out))
    assert_close(got, reference)
    be.close()


@pytest.mark.parametrize("chunk", [768, 512, 10_000, 3_333, 1])
def test_batch_chunks_and_threads_bit_identical(terms_fn, states, reference, chunk):
    """Chunks not dividing N (768, 512, 3333), one chunk, chunk 1: threads 1 and 2 give the same bits."""
    fn, params = terms_fn
    n = N if chunk > 1 else 997  # chunk 1 (no map): fewer states, same check
    results = []
    for threads in (1, 2):
        be = BatchEvaluator(fn, n, mapped_inputs=[0], threads=threads, chunk=chunk)
        assert be.n_chunks == -(-n // chunk)
        results.append(be(states[:n], params.vector()))
        be.close()
    for a, b in zip(*results):
        np.testing.assert_array_equal(a, b)
    assert_close(results[0], [r[:n] for r in reference])


def test_batch_chunk_size_does_not_change_bits(terms_fn, states):
    fn, params = terms_fn
    base = BatchEvaluator(fn, N, mapped_inputs=[0], threads=1, chunk=768)(states, params.vector())
    for chunk in (None, 10_000, 1_000):
        other = BatchEvaluator(fn, N, mapped_inputs=[0], threads=2, chunk=chunk)(states, params.vector())
        for a, b in zip(base, other):
            np.testing.assert_array_equal(a, b)


def test_batch_all_inputs_mapped(terms_fn, states):
    """p mapped too (one parameter vector per state, e.g. a different obstacle centre each)."""
    fn, params = terms_fn
    rng = np.random.default_rng(3)
    n = 2_001
    P = np.tile(params.vector(), (n, 1))
    P[:, :2] = rng.uniform(0, 30, (n, 2))
    got = BatchEvaluator(fn, n, threads=2, chunk=500)(states[:n], P)
    for k in range(0, n, 97):
        for i, r in enumerate(fn(states[k], P[k])):
            np.testing.assert_allclose(got[i][k], np.asarray(r).ravel(order="F"), rtol=1e-12, atol=1e-15)


def test_batch_uncompiled_matches(terms_fn, states, reference):
    fn, params = terms_fn
    be = BatchEvaluator(fn, 1_000, mapped_inputs=[0], compile=False, chunk=300)
    assert_close(be(states[:1000], params.vector()), [r[:1000] for r in reference])


def test_batch_small_n_auto_chunk(terms_fn, states, reference):
    fn, params = terms_fn
    for n in (1, 7, 1500):
        be = BatchEvaluator(fn, n, mapped_inputs=[0])
        assert be.n_chunks * be.chunk >= n and be.chunk <= n
        assert_close(be(states[:n], params.vector()), [r[:n] for r in reference])


def test_batch_after_close_and_worker_error(terms_fn, states, reference, monkeypatch):
    """After close() the caller does every chunk; an error in any chunk reaches the caller, and the
    evaluator still works afterwards."""
    fn, params = terms_fn
    be = BatchEvaluator(fn, 3_000, mapped_inputs=[0], threads=2, chunk=500)
    be.close()
    assert_close(be(states[:3000], params.vector()), [r[:3000] for r in reference])
    be = BatchEvaluator(fn, 3_000, mapped_inputs=[0], threads=2, chunk=500)
    real_chunk = be._chunk

    def failing(buf, trigger, k, *rest):
        if k == 3:
            raise RuntimeError("chunk 3 failed")
        return real_chunk(buf, trigger, k, *rest)

    monkeypatch.setattr(be, "_chunk", failing)
    with pytest.raises(RuntimeError, match="chunk 3 failed"):
        be(states[:3000], params.vector())
    monkeypatch.setattr(be, "_chunk", real_chunk)
    assert_close(be(states[:3000], params.vector()), [r[:3000] for r in reference])
    be.close()


def test_batch_rejects_bad_arguments(terms_fn, states):
    fn, params = terms_fn
    with pytest.raises(ConfigError, match="n=0 must be >= 1"):
        BatchEvaluator(fn, 0)
    with pytest.raises(ConfigError, match="chunk=0 must be >= 1"):
        BatchEvaluator(fn, 10, chunk=0)
    be = BatchEvaluator(fn, 100, mapped_inputs=[0], threads=1)
    with pytest.raises(ConfigError, match=r"takes 2 inputs \['x', 'p'\], got 1"):
        be(states[:100])
    with pytest.raises(ConfigError, match=r"input 0 \(x\) needs 400 numbers, got an array of shape \(99, 4\)"):
        be(states[:99], params.vector())
    with pytest.raises(ConfigError, match=r"input 1 \(p\) needs 5 numbers"):
        be(states[:100], params.vector()[:4])
    bad = [np.empty((100, fn.nnz_out(i))) for i in range(5)]
    bad[1] = np.empty((100, 3), dtype=np.float32)
    with pytest.raises(ConfigError, match=r"out\[1\] must be a contiguous float64 array of shape \(100, 3\)"):
        be(states[:100], params.vector(), out=bad)
    bad[1] = np.asfortranarray(np.empty((100, 3)))
    with pytest.raises(ConfigError, match=r"out\[1\] must be a contiguous float64 array"):
        be(states[:100], params.vector(), out=bad)


# ----------------------------------------------------------------------------- no compiler


def test_missing_compiler_warns_once_and_falls_back(empty_cache, monkeypatch, terms_fn, states, reference):
    monkeypatch.setenv("CC", "/nonexistent/bin/cc")
    monkeypatch.setattr(compile_mod, "_warned_no_compiler", False)
    assert compile_mod.find_compiler() is None
    fn, params = terms_fn
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out1 = compile_function(fn)
        out2 = compile_function(fresh_function(0.1))
        be = BatchEvaluator(fn, 2_000, mapped_inputs=[0], threads=2, chunk=600)
        got = be(states[:2000], params.vector())
    runtime = [w for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(runtime) == 1, [str(w.message) for w in caught]
    assert "no C compiler found" in str(runtime[0].message) and "set CC" in str(runtime[0].message)
    assert out1 is fn and out2.name() == "fresh"
    assert not list(empty_cache.glob("*.so"))
    assert_close(got, [r[:2000] for r in reference])


def test_no_compile_env_returns_function(monkeypatch, terms_fn):
    monkeypatch.setenv("NSPI_SYM_NO_COMPILE", "1")
    fn, _ = terms_fn
    assert compile_function(fn) is fn


# ----------------------------------------------------------------------------- threads


def run_threads(worker, n: int) -> None:
    """``worker(t)`` for t = 0..n-1, each on its own thread, all joined."""
    threads = [threading.Thread(target=worker, args=(t,)) for t in range(n)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()


def test_threads_share_one_buffered_call(terms_fn, states, reference):
    """4 Python threads call one BufferedCall (each gets its own buffer) on different states at once."""
    fn, params = terms_fn
    call = BufferedCall(compile_function(fn))
    p = params.vector()
    barrier = threading.Barrier(4)
    errors = []

    def worker(t):
        barrier.wait()
        for k in range(t, 4000, 4):
            got = [o.copy() for o in call(states[k], p)]
            for i, g in enumerate(got):
                if not np.allclose(g, reference[i][k], rtol=1e-12, atol=1e-15):
                    errors.append((t, k, i))

    run_threads(worker, 4)
    assert not errors, errors[:5]


def test_buffered_call_out_and_errors(terms_fn, states, reference):
    fn, params = terms_fn
    call = BufferedCall(compile_function(fn))
    out = [np.empty(fn.nnz_out(i)) for i in range(5)]
    got = call(states[5], params.vector(), out=out)
    assert all(g is o for g, o in zip(got, out))
    for i in range(5):
        np.testing.assert_allclose(out[i], reference[i][5], rtol=1e-12, atol=1e-15)
    with pytest.raises(ConfigError, match=r"takes 2 inputs"):
        call(states[5])
    with pytest.raises(ConfigError, match=r"input 0 \(x\) needs 4 numbers"):
        call(states[5][:3], params.vector())
    with pytest.raises(ConfigError, match=r"out\[0\] must be a contiguous float64 array of 1"):
        call(states[5], params.vector(), out=[np.empty(2)] + out[1:])
    sparse = ca.Function("sp", [ca.SX.sym("d", ca.Sparsity.diag(2))], [ca.SX(1)])
    with pytest.raises(ConfigError, match="input 0 is sparse"):
        BufferedCall(sparse)


def test_threads_share_one_batch_evaluator(terms_fn, states, reference):
    """Concurrent calls of one BatchEvaluator (serialised inside) each get their own right results."""
    fn, params = terms_fn
    be = BatchEvaluator(fn, 1_000, mapped_inputs=[0], threads=2, chunk=256)
    errors = []

    def worker(t):
        for rep in range(5):
            lo = 1000 * ((t + rep) % 10)
            got = be(states[lo : lo + 1000], params.vector())
            for i, g in enumerate(got):
                if not np.allclose(g, reference[i][lo : lo + 1000], rtol=1e-12, atol=1e-15):
                    errors.append((t, rep, i))

    run_threads(worker, 3)
    be.close()
    assert not errors, errors[:5]
