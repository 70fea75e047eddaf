"""The counter-based noise shared by the PI sampler (rng="philox") and exported controllers."""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.codegen.lanes import lane_fold_kernel
from nspi_sym.codegen.philox import (
    PHILOX4X32_C,
    PHILOX_C,
    philox4x32_words,
    philox_words,
    reference_normals,
    reference_normals_4x32,
    uniform,
    uniform32,
)

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")


@needs_cc
@pytest.mark.parametrize("flags", [[], ["-U__SIZEOF_INT128__"]], ids=["int128", "portable-multiply"])
def test_c_philox_equals_numpy(tmp_path, flags):
    """The emitted Philox4x64-10 against NumPy's implementation, at random counters and keys."""
    src = tmp_path / "philox.c"
    src.write_text(
        PHILOX_C + "\nvoid block(const nspi_u64 *c, nspi_u64 k0, nspi_u64 k1, nspi_u64 *o)"
        " { nspi_philox4x64_10(c, k0, k1, o); }\n"
    )
    lib_path = tmp_path / "philox.so"
    subprocess.run(
        ["cc", "-std=c99", "-O2", "-shared", "-fPIC", "-w", *flags, str(src), "-o", str(lib_path)], check=True
    )
    lib = ctypes.CDLL(str(lib_path))
    lib.block.argtypes = [ctypes.c_void_p, ctypes.c_ulonglong, ctypes.c_ulonglong, ctypes.c_void_p]
    rng = np.random.default_rng(3)
    for n in range(100):
        ctr = rng.integers(0, 2**64, size=4, dtype=np.uint64)
        key = rng.integers(0, 2**64, size=2, dtype=np.uint64)
        if n % 4 == 0:
            ctr[0] = 0  # NumPy's counter starts one below: the borrow must carry
        if n % 8 == 0:
            ctr[1] = 0
        out = np.zeros(4, dtype=np.uint64)
        lib.block(ctr.ctypes.data, int(key[0]), int(key[1]), out.ctypes.data)
        np.testing.assert_array_equal(out, philox_words((int(key[0]), int(key[1])), tuple(int(c) for c in ctr), 1)[0])


def test_uniform_is_open_interval():
    words = np.array([0, 1, 2**12 - 1, 2**12, 2**64 - 1], dtype=np.uint64)
    u = uniform(words)
    assert u[0] == u[2] == 2.0**-53 and u[3] == 1.5 * 2.0**-52 and u[4] == 1 - 2.0**-53
    z = reference_normals(1, 0, 0, 2000, 3, 3).reshape(-1)
    assert abs(z.mean()) < 0.05 and abs(z.std() - 1) < 0.05


def philox_policy(**options):
    setup = scenarios.get("single-agent").build("pi", {"pi.samples": 40, "pi.horizon": 7})
    h = setup.hierarchy
    level = h.external_levels[0]
    ctrl = level.controller
    ctrl.rng, ctrl.seed, ctrl.keep_noise = "philox", 99, True
    for key, value in options.items():
        setattr(ctrl, key, value)
    policy = ctrl.bind(h, level.index)
    p = h.parameter_vector(setup.params)
    mem = h.initial_memory(setup.x0, p)
    policy.reset(x0=setup.x0, mem=mem, t0=0.0, T=setup.T, dt=setup.dt, p=p, rng=np.random.default_rng(0))
    return policy, setup.x0, mem, level.index


@needs_cc
def test_sampler_noise_is_the_documented_stream():
    policy, x0, mem, index = philox_policy(block=3, chunk=16)
    u = [policy.command(n, 0.01 * n, x0, mem) for n in range(2)]
    np.testing.assert_allclose(policy.noise[:, :7], reference_normals(99, index, 1, 40, 7, 2), rtol=0, atol=1e-14)
    assert not np.allclose(u[0], u[1])  # a new control step draws new noise


@needs_cc
def test_sampler_is_independent_of_threads_chunks_and_blocks():
    a, x0, mem, _ = philox_policy(block=3, chunk=16, threads=1)
    b, _, _, _ = philox_policy(block=5, chunk=24, threads=2)
    for n in range(3):
        np.testing.assert_array_equal(a.command(n, 0.0, x0, mem), b.command(n, 0.0, x0, mem))


def test_rng_option_errors():
    cost = ns.models.unicycle().x[0] ** 2
    with pytest.raises(ns.ConfigError, match=r"rng='pcg' must be one of \['numpy', 'philox', 'philox4x32'\]"):
        ns.PathIntegral(samples=10, noise_variance=1.0, alpha=1.0, running_cost=cost, sampler=ns.Sampler(rng="pcg"))
    for rng in ("philox", "philox4x32"):
        with pytest.raises(ns.ConfigError, match=f"rng='{rng}' draws its noise in the lane kernel"):
            ns.Sampler(rng=rng, backend="casadi")
    with pytest.raises(ns.ConfigError, match="seed=-1 must be None or an integer"):
        ns.Sampler(rng="philox", seed=-1)
    default = ns.PathIntegral(samples=10, noise_variance=1.0, alpha=1.0, running_cost=cost)
    assert default.rng == "numpy"  # default unchanged


def test_emitter_refuses_two_noise_sources():
    from nspi_sym.codegen.lanes import emit_fold_c

    z, e, c = ca.SX.sym("z", 2), ca.SX.sym("e", 2), ca.SX.sym("c")
    step = ca.Function("s", [z, e, c], [z + c * e])
    final = ca.Function("f", [z, c], [z])
    with pytest.raises(ns.ConfigError, match="three noise sources"):
        emit_fold_c(step, final, 4, "k", box_muller=True, philox=True)
    with pytest.raises(ns.ConfigError, match="three noise sources"):
        emit_fold_c(step, final, 4, "k", philox=True, philox4x32=True)
    src = emit_fold_c(step, final, 4, "k", philox=True, portable=True)
    assert "const unsigned long long* ctl" in src and "#include <math.h>" in src
    assert "#include <math.h>" not in emit_fold_c(step, final, 4, "k")  # the default is unchanged


# ---------------------------------------------------------------- Philox4x32-10 (rng="philox4x32")

# Random123's known-answer vectors of Philox4x32-10: (counter, key) -> output
KAT_4X32 = [
    ((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
    ((0xFFFFFFFF,) * 4, (0xFFFFFFFF,) * 2, (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
    (
        (0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344),
        (0xA4093822, 0x299F31D0),
        (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1),
    ),
]


def test_numpy_philox4x32_matches_the_known_answers():
    for ctr, key, want in KAT_4X32:
        assert tuple(int(w) for w in philox4x32_words(key, np.array(ctr))) == want


@pytest.fixture(scope="module")
def c_philox4x32(tmp_path_factory):
    """The emitted C (round macro, log, sin/cos) behind small entry points."""
    tmp = tmp_path_factory.mktemp("philox4x32")
    src = tmp / "p.c"
    rounds = " ".join(f"NSPI_P4X32_ROUND(c0, c1, c2, c3, k[{r}][0], k[{r}][1]);" for r in range(10))
    src.write_text(
        PHILOX4X32_C
        + f"""
void words(const unsigned long long* c, unsigned long long k0, unsigned long long k1, unsigned long long* o) {{
  unsigned long long c0 = c[0], c1 = c[1], c2 = c[2], c3 = c[3], k[10][2]; int r;
  for (r = 0; r < 10; ++r) {{ k[r][0] = (nspi_u32)(k0 + r * 0x9E3779B9ULL); k[r][1] = (nspi_u32)(k1 + r * 0xBB67AE85ULL); }}
  {rounds}
  o[0] = c0; o[1] = c1; o[2] = c2; o[3] = c3;
}}
void logs(const double* x, double* y, long n) {{ long i; for (i = 0; i < n; ++i) y[i] = nspi_vlog(x[i]); }}
void cossin(const double* b, double* c, double* s, long n) {{ long i; for (i = 0; i < n; ++i) nspi_cossin_2pi(b[i], c + i, s + i); }}
"""
    )
    lib_path = tmp / "p.so"
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-w", str(src), "-o", str(lib_path)], check=True)
    return ctypes.CDLL(str(lib_path))


@needs_cc
def test_c_philox4x32_equals_numpy(c_philox4x32):
    lib = c_philox4x32
    lib.words.argtypes = [ctypes.c_void_p, ctypes.c_ulonglong, ctypes.c_ulonglong, ctypes.c_void_p]
    rng = np.random.default_rng(5)
    cases = [(np.array(c, dtype=np.uint64), k) for c, k, _ in KAT_4X32]
    cases += [
        (rng.integers(0, 2**32, 4, dtype=np.uint64), tuple(int(w) for w in rng.integers(0, 2**32, 2)))
        for _ in range(50)
    ]
    for ctr, key in cases:
        out = np.zeros(4, dtype=np.uint64)
        lib.words(ctr.ctypes.data, key[0], key[1], out.ctypes.data)
        np.testing.assert_array_equal(out, philox4x32_words(key, ctr))


@needs_cc
def test_polynomial_log_sin_cos_are_within_two_ulp(c_philox4x32):
    """The Box–Muller functions over every uniform's range: ln U for U in [2⁻³³, 1 − 2⁻³³] and
    (cos 2πb, sin 2πb) for b in [0, 1), quarter-turn boundaries and the extremes included."""
    lib = c_philox4x32
    rng = np.random.default_rng(2)
    words = np.concatenate([rng.integers(0, 2**32, 200_000), [0, 1, 2**31, 2**32 - 1]]).astype(np.uint64)
    u = uniform32(words)
    u = np.concatenate([u, np.array([0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875]) + 2.0**-33])
    y = np.empty_like(u)
    lib.logs(u.ctypes.data_as(ctypes.c_void_p), y.ctypes.data_as(ctypes.c_void_p), ctypes.c_long(u.size))
    ref = np.log(u)
    assert np.all(np.abs(y - ref) <= 2 * np.spacing(np.abs(ref)))
    c, s = np.empty_like(u), np.empty_like(u)
    lib.cossin(*(a.ctypes.data_as(ctypes.c_void_p) for a in (u, c, s)), ctypes.c_long(u.size))
    # against long double (2πb rounded to 64 bits, not 53): within ~1 ulp of 1 (|sin|, |cos| ≤ 1)
    theta = 2 * np.arccos(np.longdouble(-1)) * u.astype(np.longdouble)
    for got, ref in ((c, np.cos(theta)), (s, np.sin(theta))):
        err = np.abs(got.astype(np.longdouble) - ref)
        assert np.all(err <= 2.5e-16), float(err.max())


@needs_cc
@pytest.mark.parametrize("ne", [3, 2])
def test_kernel_draws_the_documented_4x32_stream(ne):
    """Blocks that start mid-stream (t₀ > 0), an odd number of noise dimensions (a generator call
    spans two steps), several groups: the normals the kernel used are the reference's."""
    z, e, c = ca.SX.sym("z", 1), ca.SX.sym("e", ne), ca.SX.sym("c", 1)
    step = ca.Function("acc", [z, e, c], [z + sum(e[i] * (i + 1) for i in range(ne))])
    final = ca.Function("id", [z, c], [z])
    kern = lane_fold_kernel(step, final, lanes=8, philox4x32=True)
    G, T, t0, seed, level, n, j0 = 3, 7, 5, 2**33 + 17, 2, 4, 16
    noise = np.zeros((G, T, ne, 8))
    z0, out = np.zeros((G, 1, 8)), np.zeros((G, 1, 8))
    ctl = np.array([seed, level, n, j0, t0], dtype=np.uint64)
    kern(kern.pointers((z0, noise, np.zeros(1))), kern.pointers((out,)), G, T, ctl)
    ref = reference_normals_4x32(seed, level, n, j0 + G * 8, T, ne, first_step=t0)[j0:]
    got = noise.transpose(0, 3, 1, 2).reshape(G * 8, T, ne)
    np.testing.assert_allclose(got, ref, rtol=0, atol=4e-15)
    np.testing.assert_allclose(
        out.transpose(0, 2, 1).reshape(-1), (ref * np.arange(1, ne + 1)).sum(axis=(1, 2)), rtol=1e-12
    )


def test_4x32_reference_normals_are_standard():
    z = reference_normals_4x32(3, 0, 0, 4000, 5, 3).reshape(-1)
    assert abs(z.mean()) < 0.03 and abs(z.std() - 1) < 0.03
    assert np.abs(z).max() < np.sqrt(2 * 33 * np.log(2))  # the bound of 32-bit uniforms


@needs_cc
def test_4x32_sampler_noise_is_the_documented_stream_for_any_threads_chunks_and_blocks():
    a, x0, mem, index = philox_policy(rng="philox4x32", block=3, chunk=16, threads=1)
    b, _, _, _ = philox_policy(rng="philox4x32", block=5, chunk=24, threads=2)
    c, _, _, _ = philox_policy(rng="philox4x32", block=5, chunk=32, threads=2, lanes=16)
    for n in range(2):
        u = a.command(n, 0.01 * n, x0, mem)
        np.testing.assert_array_equal(u, b.command(n, 0.01 * n, x0, mem))
        np.testing.assert_allclose(c.command(n, 0.01 * n, x0, mem), u, rtol=1e-9)  # 16 lanes: other rounding
    np.testing.assert_allclose(a.noise[:, :7], reference_normals_4x32(99, index, 1, 40, 7, 2), rtol=0, atol=4e-15)
    np.testing.assert_array_equal(a.noise[:, :7], b.noise[:, :7])
    np.testing.assert_array_equal(a.noise[:, :7], c.noise[:, :7])  # the stream does not depend on L


def test_4x32_defaults_to_16_lanes():
    from nspi_sym.controllers.path_integral import Sampler

    assert Sampler().lanes == 8 and Sampler(rng="philox").lanes == 8  # the stored streams' L
    assert Sampler(rng="philox4x32").lanes == 16
    assert Sampler(rng="philox4x32", lanes=8).lanes == 8
    with pytest.raises(ns.ConfigError, match="lanes"):
        Sampler(lanes="many")
