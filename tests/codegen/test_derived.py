"""Compiled functions found by their recipe before they are derived (nspi_sym.codegen.derived).

* a second request with the same recipe loads the library without deriving anything (in this
  process with the in-memory table cleared, and in a new process), and computes what the
  derived function computes;
* a different recipe misses: a changed input of the derivation is derived and built anew;
* a record naming a damaged or missing library is not followed: the function is derived and the
  library rebuilt;
* iLQR's passes: the same problem again derives nothing, a changed cost weight or horizon
  derives and builds new passes, and the solution equals CasADi's interpreted evaluation.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from nspi_sym.codegen import compile as compile_mod
from nspi_sym.codegen.compile import find_compiler
from nspi_sym.codegen.derived import RECORD_PREFIX, compile_derived, recipe_key
from support.codegen import fresh_function

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
TESTS = Path(__file__).parents[1]


class Deriver:
    """derive() of fresh_function(tag), counting its calls."""

    def __init__(self, tag: float):
        self.tag, self.calls = tag, 0

    def __call__(self) -> ca.Function:
        self.calls += 1
        return fresh_function(self.tag)


def _records(cache):
    return sorted(cache.glob(f"{RECORD_PREFIX}*.json"))


def test_the_same_recipe_loads_the_library_without_deriving(empty_cache, monkeypatch):
    derive = Deriver(2.75)
    first = compile_derived(b"fresh 2.75", derive).result()
    assert derive.calls == 1 and len(_records(empty_cache)) == 1
    monkeypatch.setattr(compile_mod, "_loaded", {})
    again = compile_derived(b"fresh 2.75", derive)
    assert derive.calls == 1 and again.done()
    x = np.array([0.4, -1.5, 3.0])
    for a, b, c in zip(again.result()(x), first(x), fresh_function(2.75)(x)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        np.testing.assert_allclose(np.asarray(a), np.asarray(c), rtol=1e-14)
    assert again.symbolic.name() == "fresh" and again.symbolic.name_in() == ["x"]


def test_a_different_recipe_misses(empty_cache):
    derive_a, derive_b = Deriver(3.5), Deriver(-3.5)
    compile_derived(b"fresh 3.5", derive_a).result()
    b = compile_derived(b"fresh -3.5", derive_b).result()
    assert derive_a.calls == 1 and derive_b.calls == 1 and len(_records(empty_cache)) == 2
    x = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(np.asarray(b(x)[0]), np.asarray(fresh_function(-3.5)(x)[0]), rtol=1e-14)
    assert recipe_key(b"fresh 3.5", compile_mod.DEFAULT_FLAGS) != recipe_key(b"fresh -3.5", compile_mod.DEFAULT_FLAGS)
    assert recipe_key(b"fresh 3.5", ("-O1",)) != recipe_key(b"fresh 3.5", compile_mod.DEFAULT_FLAGS)


@pytest.mark.parametrize("damage", ["delete", "truncate", "garbage record"])
def test_a_record_of_a_missing_or_damaged_library_is_not_followed(empty_cache, monkeypatch, damage):
    derive = Deriver(5.25)
    compile_derived(b"fresh 5.25", derive).result()
    (record,) = _records(empty_cache)
    lib = empty_cache / f"nspi_{json.loads(record.read_text())['key']}.so"
    if damage == "delete":
        lib.unlink()
    elif damage == "truncate":  # a new file (this process has the library mapped)
        cut = lib.with_name("cut.so")
        cut.write_bytes(lib.read_bytes()[:100])
        os.replace(cut, lib)
    else:
        record.write_text("{not json")
    monkeypatch.setattr(compile_mod, "_loaded", {})
    with pytest.warns(RuntimeWarning, match="rebuilding") if damage == "truncate" else _nothing():
        fn = compile_derived(b"fresh 5.25", derive).result()
    assert derive.calls == 2
    x = np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(np.asarray(fn(x)[0]), np.asarray(fresh_function(5.25)(x)[0]), rtol=1e-14)
    monkeypatch.setattr(compile_mod, "_loaded", {})
    compile_derived(b"fresh 5.25", derive).result()
    assert derive.calls == 2  # the record (rewritten) leads to the rebuilt library


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_a_new_process_loads_by_the_recipe(empty_cache):
    code = textwrap.dedent(
        """
        import sys
        from nspi_sym.codegen.derived import compile_derived
        from support.codegen import fresh_function
        calls = []
        fn = compile_derived(b"fresh 7.5", lambda: calls.append(1) or fresh_function(7.5)).result()
        print(len(calls), float(fn([1.0, 2.0, 3.0])[0][0]))
        """
    )
    runs = [
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=TESTS)
        for _ in range(2)
    ]
    (n1, v1), (n2, v2) = (r.stdout.split() for r in runs)
    assert (n1, n2) == ("1", "0") and v1 == v2


# ------------------------------------------------------------------------------------ iLQR's passes


def _problem(weight: float):
    from nspi_sym.controllers.ilqr import OptimalControlProblem

    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 1)
    x_next = ca.vertcat(x[0] + 0.1 * x[1], x[1] + 0.1 * (u[0] - p[0] * ca.sin(x[0])))
    return OptimalControlProblem(
        x, u, x_next, weight * ca.sumsqr(u), ca.sumsqr(x - ca.DM([1.0, 0.0])), p=p, name="pendulum"
    )


@pytest.fixture
def counted_passes(monkeypatch):
    from nspi_sym.controllers.ilqr import solver as solver_mod

    calls = []
    for name in ("backward_function", "forward_function"):
        real = getattr(solver_mod, name)
        monkeypatch.setattr(solver_mod, name, lambda *a, _real=real, _name=name: calls.append(_name) or _real(*a))
    return calls


def _solve(weight: float, horizon: int = 20, compile: bool = True):
    from nspi_sym.controllers.ilqr import ILQRSolver

    solver = ILQRSolver(_problem(weight), horizon, max_iterations=5, compile=compile)
    return solver.solve(np.array([0.0, 0.0]), p=np.array([0.5]))


def test_ilqr_passes_of_the_same_problem_are_not_derived_again(empty_cache, monkeypatch, counted_passes):
    first = _solve(0.1)
    assert sorted(counted_passes) == ["backward_function", "forward_function"]
    monkeypatch.setattr(compile_mod, "_loaded", {})
    again = _solve(0.1)
    assert len(counted_passes) == 2, "a same-input rebuild derived the passes again"
    np.testing.assert_array_equal(again.U, first.U)
    reference = _solve(0.1, compile=False)
    np.testing.assert_allclose(first.U, reference.U, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("change", [{"weight": 0.2}, {"horizon": 21}])
def test_a_changed_ilqr_problem_or_horizon_misses(empty_cache, counted_passes, change):
    _solve(0.1)
    n_records = len(_records(empty_cache))
    changed = _solve(change.get("weight", 0.1), change.get("horizon", 20))
    assert len(counted_passes) == 4 and len(_records(empty_cache)) == n_records + 2
    reference = _solve(change.get("weight", 0.1), change.get("horizon", 20), compile=False)
    np.testing.assert_allclose(changed.U, reference.U, rtol=1e-9, atol=1e-12)
