"""Building CasADi's C in parallel translation units (nspi_sym.codegen.units).

* a function over the threshold is cut into pieces spread over several units, one under it is
  left as CasADi wrote it;
* the split library computes what the single function computes and what CasADi's own
  evaluation gives: to rounding at -O3, bit for bit at -O1 (the flags of code that large);
* a function large enough to be split has its own cache key;
* compile_function builds split libraries the same way; a failing compiler is a CompileError;
* lane code of many segments is cut into units of about equal cost, computing bit for bit what
  one unit computes;
* the compiler slots let at most n compilers run at once, the costliest waiting one first.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from nspi_sym import compile_function
from nspi_sym.codegen import units
from nspi_sym.errors import CompileError
from support.codegen import fresh_function


def _long_function(seed: float = 0.0, rounds: int = 30) -> ca.Function:
    """An SX function of a few thousand statements: products, sums, sin, fmax, if_else, division."""
    x = ca.SX.sym("x", 6)
    p = ca.SX.sym("p", 2)
    z = x
    outs = []
    for k in range(rounds):
        z = ca.vertcat(
            z[1:] * (1 + 0.01 * k) + ca.sin(z[:-1] + p[0]),
            ca.fmax(z[0], p[1]) / (1 + ca.sumsqr(z)),
        )
        z = ca.if_else(z > 0.3 + seed, z, -0.5 * z)
        if k % 10 == 0:
            outs.append(ca.sum1(z))
    return ca.Function("long_fn", [x, p], [z, ca.vertcat(*outs)])


def _generate(fn: ca.Function, directory) -> str:
    gen = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False, "casadi_real": "double"})
    gen.add(fn)
    gen.generate(str(directory) + "/")
    return str(directory / f"{fn.name()}.c")


@pytest.fixture
def small_pieces(monkeypatch):
    monkeypatch.setattr(units, "PIECE_STATEMENTS", 100)
    monkeypatch.setattr(units, "UNIT_STATEMENTS", 300)


def test_a_long_function_is_cut_into_pieces_over_several_units(tmp_path, small_pieces):
    fn = _long_function()
    source = open(_generate(fn, tmp_path)).read()
    main, parts = units.split_units(source, "t_", split=500)
    assert len(parts) >= 3
    calls = [line for line in main.split("\n") if line.startswith("  t_casadi_f")]
    assert len(calls) >= 3 * 3  # several pieces per unit
    exported = [line for part in parts for line in part.split("\n") if line.startswith("CASADI_SYMBOL_EXPORT")]
    assert not exported  # the entry points stay in main
    assert units.split_units(source, "t_", split=10**9) == (source, [])


@pytest.mark.parametrize("large", [False, True], ids=["O3", "O1"])
def test_the_split_library_computes_what_the_single_function_computes(tmp_path, small_pieces, large):
    """To rounding at -O3 (the compiler may fuse a multiply and an add across a piece's edge
    differently); bit for bit at -O1, the flags of the code large enough to be split."""
    from nspi_sym.codegen.compile import DEFAULT_FLAGS, LARGE_SOURCE_FLAGS, find_compiler

    compiler = find_compiler()
    if compiler is None:
        pytest.skip("no C compiler")
    fn = _long_function()
    src = _generate(fn, tmp_path)
    libs = {}
    for name, split in (("single", 10**9), ("split", 500)):
        out = tmp_path / f"{name}.so"
        flags = LARGE_SOURCE_FLAGS if large else DEFAULT_FLAGS
        units.build_library(type(tmp_path)(src), out, compiler, flags, fn.name(), split=split)
        libs[name] = ca.external(fn.name(), str(out))
    assert len(list(tmp_path.glob("long_fn_u*.c"))) >= 3  # the split build did use several units
    rng = np.random.default_rng(3)
    for _ in range(20):
        x, p = rng.standard_normal(6), rng.uniform(-1, 1, 2)
        single, split, interpreted = libs["single"](x, p), libs["split"](x, p), fn(x, p)
        for a, b, c in zip(single, split, interpreted):
            if large:
                assert np.array_equal(np.asarray(a), np.asarray(b))
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-13, atol=1e-15)
            np.testing.assert_allclose(np.asarray(b), np.asarray(c), rtol=1e-12, atol=1e-14)


def test_a_function_that_may_be_split_has_its_own_cache_key(monkeypatch):
    from nspi_sym.codegen.compile import DEFAULT_FLAGS, function_key, largest_sx_function

    fn = _long_function()
    X, p = ca.MX.sym("X", 6, 3), ca.MX.sym("p", 2)
    wrapped = ca.Function("wrapped", [X, p], fn.map("long_map", "serial", 3, [1], [])(X, p))
    assert largest_sx_function(wrapped) == largest_sx_function(fn) == fn.n_instructions()
    keys = {}
    for split in (10**9, fn.n_instructions() - 1):
        monkeypatch.setattr(units, "SPLIT_STATEMENTS", split)
        keys[split] = (function_key(fn, DEFAULT_FLAGS), function_key(wrapped, DEFAULT_FLAGS))
    whole, pieces = keys.values()
    assert whole[0] != pieces[0] and whole[1] != pieces[1]


def test_compile_function_builds_a_split_library(empty_cache, small_pieces, monkeypatch):
    monkeypatch.setattr(units, "SPLIT_STATEMENTS", 500)
    fn = _long_function(0.1)
    compiled = compile_function(fn)
    x, p = np.linspace(-1, 1, 6), np.array([0.2, -0.3])
    for a, b in zip(compiled(x, p), fn(x, p)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-14)


def test_a_failing_compiler_of_a_split_build_is_a_compile_error(tmp_path, small_pieces):
    fn = fresh_function(0.25)
    src = _generate(fn, tmp_path)
    with pytest.raises(CompileError, match="compiling fresh failed"):
        units.build_library(type(tmp_path)(src), tmp_path / "x.so", "/bin/false", ("-O1",), "fresh", split=0)


def test_lane_code_in_several_units_computes_bit_for_bit_what_one_unit_does(tmp_path, monkeypatch):
    import ctypes

    from nspi_sym.codegen import lane_source
    from nspi_sym.codegen.compile import find_compiler
    from nspi_sym.codegen.lanes import LANE_FLAGS, LaneKernel

    compiler = find_compiler()
    if compiler is None:
        pytest.skip("no C compiler")
    monkeypatch.setattr(lane_source, "SEGMENT", 8)
    monkeypatch.setattr(units, "UNIT_SEGMENTS", 3)
    monkeypatch.setattr(units, "UNIT_LOOPS", 24)  # about 3 segments of 8 loops per unit
    step = _long_function(rounds=3)
    z, e, c = ca.SX.sym("z", 6), ca.SX.sym("e", 2), ca.SX.sym("c", 2)
    nxt = step(ca.vertcat(z[:4], z[4:] + e), c)[0]
    step = ca.Function("lstep", [z, e, c], [nxt])
    final = ca.Function("lfinal", [z, c], [z * c[0]])
    source = lane_source.emit_fold_c(step, final, 8, "lk")
    main, parts = units.split_segments(source)
    assert len(parts) >= 3 and "lk_step_0(" in main and "lk_step_0(" not in parts[-1]
    src = tmp_path / "lk.c"
    src.write_text(source)
    rng = np.random.default_rng(5)
    G, T = 2, 3
    args = (rng.normal(size=(G, 6, 8)), rng.normal(size=(G, T, 2, 8)), np.array([0.4, -0.2]))
    outs = {}
    for name, segments in (("one", 10**6), ("several", 3)):
        monkeypatch.setattr(units, "UNIT_SEGMENTS", segments)
        lib = tmp_path / f"{name}.so"
        units.build_library(src, lib, compiler, LANE_FLAGS, "lk", libs=("-lmvec", "-lm"))
        kern = LaneKernel(ctypes.CDLL(str(lib)), "lk", 8)
        outs[name] = np.zeros((G, 6, 8))
        kern(kern.pointers(args), kern.pointers((outs[name],)), G, T)
    assert len(list(tmp_path.glob("lk_u*.c"))) == len(parts)
    assert np.all(np.isfinite(outs["one"])) and np.array_equal(outs["one"], outs["several"])


def test_balanced_cuts_make_runs_of_about_equal_cost():
    costs = [256] * 97 + [50]
    bounds = units.balanced_cuts(costs, 9)
    assert bounds[0] == 0 and bounds[-1] == len(costs) and len(bounds) == 10
    sums = [sum(costs[a:b]) for a, b in zip(bounds, bounds[1:])]
    assert max(sums) - min(sums) <= 256 + 50
    assert units.balanced_cuts([5], 3) == [0, 1]
    assert units.balanced_cuts([10, 1, 1, 1, 1], 2) == [0, 1, 5]


def test_compiler_slots_run_at_most_n_at_once_costliest_first():
    import threading
    import time

    slots = units._Slots(1)
    order, running, peak = [], [0], [0]
    gate = threading.Event()

    def job(cost):
        with slots.hold(cost):
            running[0] += 1
            peak[0] = max(peak[0], running[0])
            if cost == 0:
                gate.wait(5)  # holds the only slot until every other job waits
            order.append(cost)
            running[0] -= 1

    first = threading.Thread(target=job, args=(0,))
    first.start()
    time.sleep(0.05)
    waiting = [threading.Thread(target=job, args=(c,)) for c in (1, 30, 7, 12)]
    for t in waiting:
        t.start()
    while len(slots._waiting) < 4:
        time.sleep(0.01)
    gate.set()
    for t in [first, *waiting]:
        t.join(5)
    assert order == [0, 30, 12, 7, 1] and peak[0] == 1
