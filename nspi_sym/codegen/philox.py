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
