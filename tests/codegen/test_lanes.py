"""Lane-parallel fold kernels agree with CasADi's own evaluation of the same functions."""

from __future__ import annotations

import os

import casadi as ca
import numpy as np
import pytest

from nspi_sym.codegen import cache, lane_source, lanes
from nspi_sym.codegen.lanes import emit_fold_c, lane_fold_kernel
from nspi_sym.errors import ConfigError

L = 8


def _functions():
    z = ca.SX.sym("z", 3)
    e = ca.SX.sym("e", 2)
    k = ca.SX.sym("k", 1)  # per-step shared input
    c = ca.SX.sym("c", 2)  # constant
    # every operation class the emitter translates: arithmetic, comparisons, if_else, math
    nxt = ca.vertcat(
        z[0] + c[0] * ca.sin(z[1]) * e[0] - ca.cos(z[2]) / (1 + z[0] ** 2),
        ca.if_else(z[1] > 0, ca.sqrt(ca.fabs(z[1]) + 1), -ca.exp(-(z[1] ** 2))) + k[0] * e[1],
        z[2]
        + ca.atan2(z[0], 1 + z[1] ** 2) * c[1]
        + ca.fmin(z[0], 0.5)
        - ca.fmax(z[1], -0.5)
        + ca.tanh(z[2])
        + ca.log(1 + z[0] ** 2)
        + ca.logic_and(z[0] > 0, z[1] < 1),
    )
    step = ca.Function("step", [z, e, k, c], [nxt])
    final = ca.Function("final", [z, c], [ca.vertcat(z[0], z[1], z[2] + c[0] * z[0] ** 2)])
    return step, final


def _reference(step, final, z0, E, K, C):
    out = np.empty_like(z0)
    for j in range(z0.shape[0]):
        z = z0[j]
        for t in range(E.shape[1]):
            z = step(z, E[j, t], K[t], C).full().ravel()
        out[j] = final(z, C).full().ravel()
    return out


def _segment(monkeypatch, segment):
    """Emit bodies in pieces of ``segment`` instructions (the cache key follows)."""
    monkeypatch.setattr(lane_source, "SEGMENT", segment)
    monkeypatch.setattr(lanes, "SEGMENT", segment)


# float32: inputs rounded to float and ~5 steps of float arithmetic and libmvec's float functions
FOLD_TOLERANCE = {"float64": 1e-12, "float32": 2e-5}


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("segment", [None, 4], ids=["one-function", "split-into-functions"])
def test_fold_kernel_matches_casadi(segment, precision, monkeypatch):
    """Also with the body split into many small C functions (as for large hierarchies)."""
    if segment is not None:
        _segment(monkeypatch, segment)
    step, final = _functions()
    assert step.n_instructions() > 4 * 3 and final.n_instructions() > 4
    source = emit_fold_c(step, final, L, "k", precision=precision)
    assert ("k_step_2(" in source and "k_final_1(" in source) == (segment is not None)
    assert ("float w[" in source) == (precision == "float32")
    kern = lane_fold_kernel(step, final, lanes=L, precision=precision)
    assert kern is not None
    rng = np.random.default_rng(0)
    G, T = 3, 5
    z0 = rng.normal(size=(G * L, 3))
    E = rng.normal(size=(G * L, T, 2))
    K = rng.normal(size=(T, 1))
    C = np.array([0.3, -0.7])
    # lane-major layouts: (G, n, L) and (G, T, n, L)
    z0_l = np.ascontiguousarray(z0.reshape(G, L, 3).transpose(0, 2, 1))
    E_l = np.ascontiguousarray(E.reshape(G, L, T, 2).transpose(0, 2, 3, 1))
    out = np.zeros((G, 3, L))
    args = (z0_l, E_l, np.ascontiguousarray(K), C)
    kern(kern.pointers(args), kern.pointers((out,)), G, T)
    got = out.transpose(0, 2, 1).reshape(G * L, 3)
    tol = FOLD_TOLERANCE[precision]
    np.testing.assert_allclose(got, _reference(step, final, z0, E, K, C), rtol=tol, atol=tol)
    if precision == "float32":  # float arithmetic, not double rounded at the end
        assert not np.allclose(got, _reference(step, final, z0, E, K, C), rtol=1e-10, atol=1e-10)


def test_an_unknown_precision_is_a_clear_error():
    step, final = _functions()
    with pytest.raises(ConfigError, match="precision='float16' must be one of"):
        emit_fold_c(step, final, L, "k", precision="float16")


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("segment", [None, 3], ids=["one-function", "split-into-functions"])
def test_box_muller_writes_back_the_normals_it_used(segment, precision, monkeypatch):
    if segment is not None:
        _segment(monkeypatch, segment)
    z = ca.SX.sym("z", 2)
    e = ca.SX.sym("e", 3)  # odd count: draws are padded to 4 per step
    c = ca.SX.sym("c", 1)
    step = ca.Function("acc", [z, e, c], [ca.vertcat(z[0] + e[0] + e[1] + e[2], z[1] + e[2] ** 2)])
    final = ca.Function("id", [z, c], [z])
    kern = lane_fold_kernel(step, final, lanes=L, box_muller=True, precision=precision)
    G, T = 50, 40
    rng = np.random.default_rng(1)
    U = rng.random((G, T, 4, L), dtype=np.float32)
    z0 = np.zeros((G, 2, L))
    out = np.zeros((G, 2, L))
    kern(kern.pointers((z0, U, np.zeros(1))), kern.pointers((out,)), G, T)
    uniforms = np.random.default_rng(1).random((G, T, 4, L), dtype=np.float32)  # the same draws again
    normals = U[:, :, :3, :].astype(np.float64)  # now the standard normals
    tol = {"float64": 1e-9, "float32": 1e-5}[precision]  # float32: 120 float additions
    np.testing.assert_allclose(out[:, 0, :], normals.sum(axis=(1, 2)), rtol=tol, atol=tol)
    np.testing.assert_allclose(out[:, 1, :], (normals[:, :, 2, :] ** 2).sum(axis=1), rtol=tol)
    flat = U.ravel().astype(np.float64)
    assert abs(flat.mean()) < 0.02 and abs(flat.std() - 1) < 0.02  # N(0, 1) draws
    # Box–Muller of the uniforms in double, rounded to float32 (float32: computed in float, a few ulp)
    a, b = uniforms[:, :, 0::2].astype(np.float64), uniforms[:, :, 1::2].astype(np.float64)
    r = np.sqrt(-2 * np.log(1 - a))
    expected = np.stack([r * np.cos(2 * np.pi * b), r * np.sin(2 * np.pi * b)], axis=3).reshape(G, T, 4, L)
    if precision == "float64":  # the double value rounded: within one float32 ulp
        assert np.all(np.abs(U - expected) <= np.spacing(np.abs(expected).astype(np.float32)))
    else:  # θ = 2πb rounded to float: an absolute error of a few ulp of r
        r4 = np.repeat(r, 2, axis=2)
        assert np.all(np.abs(U - expected) <= 8 * np.spacing(np.maximum(r4, 1).astype(np.float32)))


def test_unsupported_operation_is_a_clear_error():
    z = ca.SX.sym("z")
    step = ca.Function("s", [z, ca.SX.sym("e"), ca.SX.sym("c")], [ca.erfinv(z)])
    final = ca.Function("f", [z, ca.SX.sym("c")], [z])
    with pytest.raises(ConfigError, match="not supported"):
        emit_fold_c(step, final, 4, "k")


def test_disabled_lanes_fall_back(monkeypatch):
    monkeypatch.setenv("NSPI_SYM_NO_LANES", "1")
    step, final = _functions()
    assert lane_fold_kernel(step, final) is None


# ----------------------------------------------------------------------------- every supported operation
def _every_operation():
    """A step function using every operation the emitter translates, on operands a, b, c (z[0..2])."""
    n = 40
    z = ca.SX.sym("z", n)
    e = ca.SX.sym("e", 1)
    c = ca.SX.sym("c", 1)
    a, b, w = z[0], z[1], z[2]
    pos = 1 + b**2  # > 0 (NaN stays NaN)
    unit = ca.tanh(w)  # in (−1, 1) for asin/acos
    ops = [
        a + b,
        a - b,
        a * b,
        a / pos,
        a < b,
        a <= b,
        ca.eq(a, b),
        ca.ne(a, b),
        ca.logic_and(a > 0, b > 0),
        ca.logic_or(a > 0, b > 0),
        ca.logic_not(a > 0),
        ca.if_else(a > 0, ca.log(a), b),  # the unselected log of a negative (NaN) must not leak
        ca.if_else(a > 0, b, ca.sqrt(a)),
        ca.fmin(a, b),
        ca.fmax(a, b),
        ca.power(pos, a),  # pow with a symbolic exponent
        pos**2.5,  # constpow
        ca.atan2(a, b),
        ca.copysign(pos, a),
        ca.fmod(a, pos),
        -a,
        a**2,  # sq
        a + a,  # twice
        ca.sqrt(pos),
        1 / pos,  # inv
        ca.fabs(a),
        ca.sin(a) + ca.cos(b),
        ca.tan(unit),
        ca.exp(unit),
        ca.log(pos),
        ca.atan(a),
        ca.asin(unit),
        ca.acos(unit),
        ca.tanh(a),
        ca.sinh(unit) + ca.cosh(unit),
        ca.erf(a),
        ca.floor(a * 3.7),
        ca.ceil(a * 3.7),
        ca.sign(a),
        c[0] * e[0] + a,
    ]
    assert len(ops) == n
    step = ca.Function("every_op", [z, e, c], [ca.vertcat(*ops)])
    final = ca.Function("final_id", [z, c], [z])
    return step, final


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_every_supported_operation_matches_casadi_including_nan_and_signed_zero(precision):
    step, final = _every_operation()
    used = {step.instruction_id(k) for k in range(step.n_instructions())}
    emitted = (set(lane_source._BINARY) | set(lane_source._UNARY)) - {ca.OP_ASSIGN}  # SX functions carry no assignments
    assert emitted <= used, f"operations not exercised: {sorted(emitted - used)}"
    kern = lane_fold_kernel(step, final, lanes=L, precision=precision)
    assert kern is not None
    n = step.nnz_in(0)
    # lanes: ordinary values of both signs, exact zeros (sign, floor, comparisons), ±0 and NaN
    # operands (NaN must flow through arithmetic and stay out of unselected blends)
    a = np.array([0.7, -1.3, 0.0, -0.0, 2.5, np.nan, -2.5, 1e-3] * 2)
    b = np.array([0.2, 0.4, 0.0, -0.5, 2.5, 1.0, np.nan, -3.0] * 2)
    w = np.array([0.3, -0.9, 1.5, 0.0, -4.0, 0.1, 2.0, np.nan] * 2)
    G = a.size // L
    z0 = np.zeros((G * L, n))
    z0[:, 0], z0[:, 1], z0[:, 2] = a, b, w
    E = np.linspace(-1, 1, G * L).reshape(G * L, 1, 1)
    C = np.array([0.6])
    z0_l = np.ascontiguousarray(z0.reshape(G, L, n).transpose(0, 2, 1))
    E_l = np.ascontiguousarray(E.reshape(G, L, 1, 1).transpose(0, 2, 3, 1))
    out = np.zeros((G, n, L))
    kern(kern.pointers((z0_l, E_l, C)), kern.pointers((out,)), G, 1)
    got = out.transpose(0, 2, 1).reshape(G * L, n)
    if precision == "float32":  # the kernel reads its inputs rounded to float
        z0, E, C = (a.astype(np.float32).astype(np.float64) for a in (z0, E, C))
    ref = np.array([step(z0[j], E[j, 0], C).full().ravel() for j in range(G * L)])
    # libmvec's transcendental functions are within 4 ulp of libm's (float: of float's ulp)
    rtol, atol = (1e-14, 1e-15) if precision == "float64" else (2e-6, 1e-6)
    np.testing.assert_allclose(got, ref, rtol=rtol, atol=atol, equal_nan=True)
    assert np.array_equal(np.isnan(got), np.isnan(ref))
    assert np.array_equal(np.signbit(got[:, 20]), np.signbit(ref[:, 20]))  # −a keeps the sign of zero
    nan_lane = 5  # a = NaN: if_else(a > 0, log a, b) selects b, and sign(NaN) is NaN
    assert got[nan_lane, 11] == b[nan_lane] and np.isnan(got[nan_lane, 38])


def test_float32_rounds_constants_and_overflows_beyond_float_range():
    z, e, c = ca.SX.sym("z"), ca.SX.sym("e"), ca.SX.sym("c")
    step = ca.Function("big", [z, e, c], [z * 1e300 + 0.1])
    final = ca.Function("id", [z, c], [z])
    results = {}
    for precision in ("float64", "float32"):
        kern = lane_fold_kernel(step, final, lanes=L, precision=precision)
        z0, out = np.full((1, 1, L), 2.0), np.zeros((1, 1, L))
        kern(kern.pointers((z0, np.zeros((1, 1, 1, L)), np.zeros(1))), kern.pointers((out,)), 1, 1)
        results[precision] = out[0, 0, 0]
    assert results["float64"] == 2e300  # (0.1 is below its resolution)
    assert results["float32"] == np.inf  # float(1e300) is +inf, as C's conversion of the double
    zero = ca.Function("small", [z, e, c], [z * 0.0 + 0.1])
    kern = lane_fold_kernel(zero, final, lanes=L, precision="float32")
    out = np.zeros((1, 1, L))
    kern(kern.pointers((np.zeros((1, 1, L)), np.zeros((1, 1, 1, L)), np.zeros(1))), kern.pointers((out,)), 1, 1)
    assert out[0, 0, 0] == float(np.float32(0.1))  # the constant rounded to float, then widened


def test_arithmetic_is_the_functions_own_operation_for_operation(monkeypatch):
    """Without transcendental functions the kernel's results are CasADi's interpreted evaluation
    to the last bit: every product is rounded before the sum that uses it, as in the SX algorithm
    (no fused multiply-add contracted by the compiler, whatever it forwards between loops)."""
    _segment(monkeypatch, 64)
    z, e, c = ca.SX.sym("z", 4), ca.SX.sym("e", 2), ca.SX.sym("c", 3)
    a = z[0] * z[1] + z[2]  # product-then-sum chains, the shape a compiler contracts into FMAs
    b = a * c[0] + z[3] * e[0] - z[1] * c[1]
    nxt = ca.vertcat(a * b + c[2], b / (1 + a * a) - z[2] * e[1], z[0] * z[3] + a * c[1], b * b - a * z[1])
    step = ca.Function("step", [z, e, c], [nxt])
    final = ca.Function("final", [z, c], [z * c[0] + z[::-1]])
    kern = lane_fold_kernel(step, final, lanes=L)
    assert kern is not None
    rng = np.random.default_rng(3)
    G, T = 2, 6
    z0, E, C = rng.normal(size=(G * L, 4)) * 0.5, rng.normal(size=(G * L, T, 2)) * 0.1, np.array([0.9, -0.3, 0.2])
    out = np.zeros((G, 4, L))
    args = (
        np.ascontiguousarray(z0.reshape(G, L, 4).transpose(0, 2, 1)),
        np.ascontiguousarray(E.reshape(G, L, T, 2).transpose(0, 2, 3, 1)),
        C,
    )
    kern(kern.pointers(args), kern.pointers((out,)), G, T)
    got = out.transpose(0, 2, 1).reshape(G * L, 4)
    ref = np.empty_like(z0)
    for j in range(G * L):
        x = z0[j]
        for t in range(T):
            x = step(x, E[j, t], C).full().ravel()
        ref[j] = final(x, C).full().ravel()
    assert np.all(np.isfinite(ref)) and np.array_equal(got, ref)


class Functions:
    """(step, final) of :func:`_functions`, counting the calls that build them."""

    def __init__(self):
        self.calls = 0

    def __call__(self):
        self.calls += 1
        return _functions()


def _run_kernel(kern):
    rng = np.random.default_rng(5)
    G, T = 2, 4
    args = (rng.normal(size=(G, 3, L)), rng.normal(size=(G, T, 2, L)), rng.normal(size=(T, 1)), np.array([0.3, -0.7]))
    out = np.zeros((G, 3, L))
    kern(kern.pointers(args), kern.pointers((out,)), G, T)
    return out


def test_a_recorded_kernel_is_found_by_its_recipe_without_building_its_functions(empty_cache, monkeypatch):
    """The second request of a recipe loads the kernel (the in-memory table cleared, as in a new
    process) and builds nothing; another recipe, or other options, build their own kernel."""
    first = Functions()
    kern, functions = lanes.recorded_fold_kernel(b"recipe one", first, L)
    assert kern is not None and functions is not None and first.calls == 1
    expected = _run_kernel(kern)
    monkeypatch.setattr(lanes, "_loaded", {})
    again = Functions()
    found, functions = lanes.recorded_fold_kernel(b"recipe one", again, L)
    assert found is not None and functions is None and again.calls == 0
    assert found.symbol == kern.symbol and np.array_equal(_run_kernel(found), expected)
    other = Functions()
    assert lanes.recorded_fold_kernel(b"recipe two", other, L)[1] is not None and other.calls == 1
    boxed = Functions()
    kern_box, _ = lanes.recorded_fold_kernel(b"recipe one", boxed, L, box_muller=True)
    assert boxed.calls == 1 and kern_box.symbol != kern.symbol


def test_a_record_naming_a_damaged_kernel_is_not_followed(empty_cache, monkeypatch):
    kern, _ = lanes.recorded_fold_kernel(b"damaged", Functions(), L)
    library = empty_cache / f"{kern.symbol}.so"
    damaged = library.with_suffix(".damaged")  # a new file in its place: the loaded one stays mapped
    damaged.write_bytes(b"not a library")
    os.replace(damaged, library)
    monkeypatch.setattr(lanes, "_loaded", {})
    rebuilt = Functions()
    kern_again, functions = lanes.recorded_fold_kernel(b"damaged", rebuilt, L)
    assert rebuilt.calls == 1 and functions is not None and kern_again is not None
    assert cache.check(library) is None  # rebuilt and verified
    assert np.all(np.isfinite(_run_kernel(kern_again)))


def test_without_lanes_the_functions_are_built_for_casadis_code(empty_cache, monkeypatch):
    monkeypatch.setenv("NSPI_SYM_NO_LANES", "1")
    made = Functions()
    kern, functions = lanes.recorded_fold_kernel(b"no lanes", made, L)
    assert kern is None and made.calls == 1 and functions[0].name() == "step"
