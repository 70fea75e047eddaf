"""The counter-based noise of the path-integral sampler (``PathIntegral(rng="philox")``) and of
exported PI controllers: Philox4x64-10 and Box–Muller, the same C code in both.

Generator: Philox4x64-10 (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC 2011),
the bit generator of ``numpy.random.Philox``: a 256-bit counter c = (c₀, c₁, c₂, c₃) and a
128-bit key k = (k₀, k₁) give four 64-bit words r₀..r₃.

Stream layout: the noise ε_{j,t,i} of sample j (0-based, over the M samples), rollout step t
(0-based within one control step's horizon) and noise dimension i (0 ≤ i < n_u), at control
step n (0-based: the n-th call of the controller since its reset) of the level with index ℓ
(0-based in the hierarchy), seed S:

    k = (S, ℓ),  c = (t, j, n, ⌊i/4⌋),  r = Philox4x64-10(c, k),
    a = r_{2q}, b = r_{2q+1} with q = ⌊(i mod 4)/2⌋,
    U(w) = ((w >> 12) + ½) · 2⁻⁵²  ∈ [2⁻⁵³, 1 − 2⁻⁵³]  (the top 52 bits; exact in a double),
    ε = √(−2 ln U(a)) · cos(2π U(b))  if i is even,
        √(−2 ln U(a)) · sin(2π U(b))  if i is odd.

Every number depends on (S, ℓ, n, j, t, i) only, so the noise is the same whatever the number
of threads, chunks or lanes. :func:`reference_normals` computes it with NumPy's own Philox (a
trusted implementation of the generator) for tests; C code (``PHILOX_C``) is emitted into the
lane kernel (:func:`nspi_sym.codegen.lanes.emit_fold_c` with ``philox=True``). The transcendental
functions come from the C library (glibc's libmvec in nspi_sym's own sampler), so two builds
agree to a few ulps, not always to the bit.
"""

from __future__ import annotations

import numpy as np

PHILOX_C = r"""
/* Philox4x64-10 (Random123; numpy.random.Philox) and the uniform U(w) = ((w >> 12) + 0.5) 2^-52 */
typedef unsigned long long nspi_u64;
#if defined(__SIZEOF_INT128__)
__extension__ typedef unsigned __int128 nspi_u128;
static inline nspi_u64 nspi_mulhilo(nspi_u64 a, nspi_u64 b, nspi_u64 *hi) {
  nspi_u128 p = (nspi_u128)a * b;
  *hi = (nspi_u64)(p >> 64);
  return (nspi_u64)p;
}
#else
static inline nspi_u64 nspi_mulhilo(nspi_u64 a, nspi_u64 b, nspi_u64 *hi) {
  nspi_u64 a0 = a & 0xFFFFFFFFULL, a1 = a >> 32, b0 = b & 0xFFFFFFFFULL, b1 = b >> 32;
  nspi_u64 p00 = a0 * b0, p01 = a0 * b1, p10 = a1 * b0, p11 = a1 * b1;
  nspi_u64 mid = (p00 >> 32) + (p01 & 0xFFFFFFFFULL) + (p10 & 0xFFFFFFFFULL);
  *hi = p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32);
  return a * b;
}
#endif
static inline void nspi_philox4x64_10(const nspi_u64 *ctr_in, nspi_u64 k0, nspi_u64 k1, nspi_u64 *out) {
  nspi_u64 c0 = ctr_in[0], c1 = ctr_in[1], c2 = ctr_in[2], c3 = ctr_in[3], hi0, hi1, lo0, lo1;
  int round;
  for (round = 0; round < 10; ++round) {
    if (round > 0) { k0 += 0x9E3779B97F4A7C15ULL; k1 += 0xBB67AE8584CAA73BULL; }
    lo0 = nspi_mulhilo(0xD2E7470EE14C6C93ULL, c0, &hi0);
    lo1 = nspi_mulhilo(0xCA5A826395121157ULL, c2, &hi1);
    c0 = hi1 ^ c1 ^ k0; c1 = lo1; c2 = hi0 ^ c3 ^ k1; c3 = lo0;
  }
  out[0] = c0; out[1] = c1; out[2] = c2; out[3] = c3;
}
static inline double nspi_u01(nspi_u64 w) { return ((double)(w >> 12) + 0.5) * 2.220446049250313e-16; }
"""


def uniform(words: np.ndarray) -> np.ndarray:
    """U(w) = ((w >> 12) + ½)·2⁻⁵² of uint64 words: doubles in (0, 1), exactly as the C code (no rounding:
    (w >> 12) + ½ has 53 significant bits)."""
    return ((np.asarray(words, dtype=np.uint64) >> np.uint64(12)).astype(np.float64) + 0.5) * 2.0**-52


def philox_words(key: tuple[int, int], counter: tuple[int, int, int, int], blocks: int) -> np.ndarray:
    """Philox4x64-10 outputs for counters c, c + (1, 0, 0, 0), ... (``blocks`` of them), shape (blocks, 4).

    NumPy's Philox increments its counter before each block, so it starts from c − 1."""
    value = (sum(int(w) << (64 * i) for i, w in enumerate(counter)) - 1) % 2**256
    words = np.array([(value >> (64 * i)) & (2**64 - 1) for i in range(4)], dtype=np.uint64)
    gen = np.random.Philox(key=np.array(key, dtype=np.uint64), counter=words)
    return gen.random_raw(4 * blocks).reshape(blocks, 4)


def reference_normals(seed: int, level: int, control_step: int, samples: int, steps: int, nu: int) -> np.ndarray:
    """ε of the module docstring's layout as an array (samples, steps, n_u), from NumPy's Philox."""
    out = np.empty((samples, steps, nu))
    for j in range(samples):
        for d in range(-(-nu // 4)):
            r = philox_words((seed, level), (0, j, control_step, d), steps)  # c₀ = t = 0..steps−1
            for i in range(4 * d, min(4 * d + 4, nu)):
                q = (i % 4) // 2
                rad = np.sqrt(-2.0 * np.log(uniform(r[:, 2 * q])))
                theta = 2.0 * np.pi * uniform(r[:, 2 * q + 1])
                out[j, :, i] = rad * (np.cos(theta) if i % 2 == 0 else np.sin(theta))
    return out


# ---------------------------------------------------------------- Philox4x32-10 in vector code
#
# ``PathIntegral(rng="philox4x32")``: a second counter-based stream, cheaper in the lane kernel.
# Philox4x64 needs 64×64→128-bit products, which x86 vector units lack, so its C code runs one
# lane at a time; Philox4x32-10 (the same paper; cuRAND's and TensorFlow's default) multiplies
# 32×32→64 bits, one vector instruction (vpmuludq) over all lanes. Its Box–Muller transform uses
# the polynomial log, sin and cos below instead of calls into the math library, so the whole
# generator is straight-line vector code. Stream layout, with the notation of the module docstring
# and n_e noise dimensions (the sample's normals as one sequence over (t, i), index q = t·n_e + i):
#
#     k = (S mod 2³², ⌊S/2³²⌋),  c = (⌊q/4⌋, j, n, ℓ) (32-bit words),  r = Philox4x32-10(c, k),
#     U(w) = (w + ½) · 2⁻³²  ∈ [2⁻³³, 1 − 2⁻³³],   p = q mod 4,  (a, b) = (r_{2⌊p/2⌋}, r_{2⌊p/2⌋+1}),
#     ε_q = √(−2 ln U(a)) · cos(2π U(b))  if p is even,  √(−2 ln U(a)) · sin(2π U(b))  if p is odd.
#
# 32-bit uniforms bound |ε| by √(2·33·ln 2) ≈ 6.8 (a tail of probability 10⁻¹¹). The polynomials
# are fdlibm's (log: Lg1..Lg7 on [√2/2, √2]; sin, cos: S1..S6, C1..C6 on [−π/4, π/4], the angle
# reduced exactly by quarter turns since 4·U(b) has 34 significant bits): within 1-2 ulp of the
# correctly rounded values, so :func:`reference_normals_4x32` (NumPy's log, cos, sin) agrees to
# about 1e-15.

PHILOX4X32_C = r"""
/* Philox4x32-10 (Random123) and Box-Muller in straight-line code, vectorisable over lanes */
typedef unsigned int nspi_u32;
/* one round on 32-bit words held in 64-bit lanes (one vector register for 8 lanes, vpmuludq) */
#define NSPI_P4X32_ROUND(c0, c1, c2, c3, k0, k1) do { \
    unsigned long long p0_ = ((c0) & 0xFFFFFFFFULL) * 0xD2511F53ULL, p1_ = ((c2) & 0xFFFFFFFFULL) * 0xCD9E8D57ULL; \
    (c0) = (p1_ >> 32) ^ (c1) ^ (k0); (c1) = p1_ & 0xFFFFFFFFULL; \
    (c2) = (p0_ >> 32) ^ (c3) ^ (k1); (c3) = p0_ & 0xFFFFFFFFULL; } while (0)
static inline __attribute__((always_inline)) double nspi_u01_32(unsigned long long w) { return ((double)(long long)w + 0.5) * 2.3283064365386963e-10; }
/* ln x for a positive normal x (fdlibm's e_log without its special cases) */
static inline __attribute__((always_inline)) double nspi_vlog(double x) {
  long long ix, k; double f, hfsq, s, z, w, t1, t2, dk;
  __builtin_memcpy(&ix, &x, 8);
  ix += (long long)(0x3ff00000 - 0x3fe6a09e) << 32;
  k = (ix >> 52) - 0x3ff;
  ix = (ix & 0x000fffffffffffffLL) + (0x3fe6a09eLL << 32);
  __builtin_memcpy(&x, &ix, 8);
  f = x - 1.0; hfsq = 0.5 * f * f; s = f / (2.0 + f); z = s * s; w = z * z;
  t1 = w * (3.999999999940941908e-01 + w * (2.222219843214978396e-01 + w * 1.531383769920937332e-01));
  t2 = z * (6.666666666666735130e-01 + w * (2.857142874366239149e-01 + w * (1.818357216161805012e-01
       + w * 1.479819860511658591e-01)));
  dk = (double)k;
  return s * (hfsq + t1 + t2) + dk * 1.90821492927058770002e-10 - hfsq + f + dk * 6.93147180369123816490e-01;
}
/* (cos 2πb, sin 2πb) for b in [0, 1): b − n/4 is exact, then fdlibm's kernels on [−π/4, π/4] */
static inline __attribute__((always_inline)) void nspi_cossin_2pi(double b, double* co, double* si) {
  double nq = __builtin_floor(4.0 * b + 0.5), x = (b - 0.25 * nq) * 6.283185307179586, z = x * x, w = z * z;
  double rs = 8.33333333332248946124e-03 + z * (-1.98412698298579493134e-04 + z * 2.75573137070700676789e-06)
              + z * w * (-2.50507602534068634195e-08 + z * 1.58969099521155010221e-10);
  double s = x + z * x * (-1.66666666666666324348e-01 + z * rs);
  double rc = z * (4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03 + z * 2.48015872894767294178e-05))
              + w * w * (-2.75573143513906633035e-07 + z * (2.08757232129817482790e-09 + z * -1.13596475577881948265e-11));
  double hz = 0.5 * z, one = 1.0 - hz, c = one + (((1.0 - one) - hz) + z * rc);
  long long n = (long long)nq & 3;
  double sw = (n & 1) ? c : s, cw = (n & 1) ? s : c;  /* quarter turns: swap, then signs */
  *si = (n & 2) ? -sw : sw;
  *co = ((n + 1) & 2) ? -cw : cw;
}
"""


def philox4x32_words(key: tuple[int, int], counters: np.ndarray) -> np.ndarray:
    """Philox4x32-10 of each row of ``counters`` (shape (..., 4), 32-bit words) with ``key``
    (two 32-bit words): the round c ← (hi(M₁c₂) ⊕ c₁ ⊕ k₀, lo(M₁c₂), hi(M₀c₀) ⊕ c₃ ⊕ k₁, lo(M₀c₀)),
    M = (0xD2511F53, 0xCD9E8D57), the key bumped by (0x9E3779B9, 0xBB67AE85) between rounds."""
    c = [np.asarray(counters, dtype=np.uint64)[..., i] & np.uint64(0xFFFFFFFF) for i in range(4)]
    mask = np.uint64(0xFFFFFFFF)
    k0, k1 = int(key[0]) & 0xFFFFFFFF, int(key[1]) & 0xFFFFFFFF
    for r in range(10):
        kk0, kk1 = np.uint64((k0 + r * 0x9E3779B9) & 0xFFFFFFFF), np.uint64((k1 + r * 0xBB67AE85) & 0xFFFFFFFF)
        p0, p1 = np.uint64(0xD2511F53) * c[0], np.uint64(0xCD9E8D57) * c[2]
        c = [(p1 >> np.uint64(32)) ^ c[1] ^ kk0, p1 & mask, (p0 >> np.uint64(32)) ^ c[3] ^ kk1, p0 & mask]
    return np.stack(c, axis=-1)


def uniform32(words: np.ndarray) -> np.ndarray:
    """U(w) = (w + ½)·2⁻³² of 32-bit words: doubles in (0, 1), exactly as the C code."""
    return (np.asarray(words, dtype=np.uint64).astype(np.float64) + 0.5) * 2.0**-32


def reference_normals_4x32(
    seed: int, level: int, control_step: int, samples: int, steps: int, nu: int, first_step: int = 0
) -> np.ndarray:
    """ε of the Philox4x32 layout above, shape (samples, steps, n_u), rollout steps
    ``first_step`` … ``first_step + steps − 1``, with NumPy's Philox4x32 words, log, cos and sin."""
    q = np.arange(first_step * nu, (first_step + steps) * nu)
    calls = np.unique(q // 4)
    j = np.arange(samples)
    ctr = np.zeros((samples, calls.size, 4), dtype=np.uint64)
    ctr[..., 0] = calls[None, :]
    ctr[..., 1] = j[:, None]
    ctr[..., 2] = control_step
    ctr[..., 3] = level
    r = philox4x32_words((seed & 0xFFFFFFFF, seed >> 32), ctr)  # (samples, calls, 4)
    idx = q // 4 - calls[0]
    p = q % 4
    a = uniform32(r[:, idx, 2 * (p // 2)])
    b = uniform32(r[:, idx, 2 * (p // 2) + 1])
    rad = np.sqrt(-2.0 * np.log(a))
    out = np.where(p % 2 == 0, rad * np.cos(2.0 * np.pi * b), rad * np.sin(2.0 * np.pi * b))
    return out.reshape(samples, steps, nu)
