"""The C source of a lane-parallel fold: an SX function evaluated on L samples at once with SIMD.

CasADi's generated code evaluates a mapped function one sample after another with scalar
instructions, so every sample pays for its own sin, cos, sqrt and division. Here C code is
emitted from the SX function's own algorithm (``Function.instruction_id`` /
``instruction_input`` / ``instruction_output``): every work variable holds L lanes and every
instruction becomes a loop over the lanes, which the compiler turns into vector instructions;
sin, cos, exp, log... use glibc's vector math library (libmvec) through SIMD declarations.
The arithmetic is the function's own, in the same order, so results agree with CasADi's to
rounding (libmvec's transcendental functions are within 4 ulp); with ``precision="float32"``
the same algorithm runs in float.

Data layout ("lane-major"): a mapped input with n numbers per sample is stored for G groups
of L samples as an array of shape (G, n, L) (C order); a shared input is one vector for all.
Compiling and loading: :mod:`nspi_sym.codegen.lanes`.
"""

from __future__ import annotations

import re

import casadi as ca
import numpy as np

from ..errors import ConfigError
from .philox import PHILOX4X32_C, PHILOX_C

SIMD_MATH = ("sin", "cos", "tan", "exp", "log", "pow", "atan", "atan2", "tanh", "sinh", "cosh", "asin", "acos", "erf")
# Branch-free forms: a conditional expression inside the lane loop stops GCC from vectorising
# it, so comparisons convert booleans to 0.0/1.0 and selections blend bit patterns
# (nspi_blend), keeping C's semantics: the unselected operand never leaks, NaN included.
_BINARY = {
    ca.OP_ADD: "{0} + {1}",
    ca.OP_SUB: "{0} - {1}",
    ca.OP_MUL: "{0} * {1}",
    ca.OP_DIV: "{0} / {1}",
    ca.OP_LT: "(double)({0} < {1})",
    ca.OP_LE: "(double)({0} <= {1})",
    ca.OP_EQ: "(double)({0} == {1})",
    ca.OP_NE: "(double)({0} != {1})",
    ca.OP_AND: "(double)(({0} != 0) & ({1} != 0))",
    ca.OP_OR: "(double)(({0} != 0) | ({1} != 0))",
    ca.OP_IF_ELSE_ZERO: "nspi_blend({0} != 0, {1}, 0.0)",
    ca.OP_FMIN: "nspi_blend(({0} < {1}) | ({1} != {1}), {0}, {1})",
    ca.OP_FMAX: "nspi_blend(({0} > {1}) | ({1} != {1}), {0}, {1})",
    ca.OP_POW: "pow({0}, {1})",
    ca.OP_CONSTPOW: "pow({0}, {1})",
    ca.OP_ATAN2: "atan2({0}, {1})",
    ca.OP_COPYSIGN: "copysign({0}, {1})",
    ca.OP_FMOD: "fmod({0}, {1})",
}
_UNARY = {
    ca.OP_ASSIGN: "{0}",
    ca.OP_NEG: "-{0}",
    ca.OP_SQ: "{0} * {0}",
    ca.OP_TWICE: "2.0 * {0}",
    ca.OP_SQRT: "sqrt({0})",
    ca.OP_INV: "1.0 / {0}",
    ca.OP_FABS: "fabs({0})",
    ca.OP_SIN: "sin({0})",
    ca.OP_COS: "cos({0})",
    ca.OP_TAN: "tan({0})",
    ca.OP_EXP: "exp({0})",
    ca.OP_LOG: "log({0})",
    ca.OP_ATAN: "atan({0})",
    ca.OP_ASIN: "asin({0})",
    ca.OP_ACOS: "acos({0})",
    ca.OP_TANH: "tanh({0})",
    ca.OP_SINH: "sinh({0})",
    ca.OP_COSH: "cosh({0})",
    ca.OP_ERF: "erf({0})",
    ca.OP_NOT: "(double)({0} == 0)",
    ca.OP_FLOOR: "floor({0})",
    ca.OP_CEIL: "ceil({0})",
    ca.OP_SIGN: "nspi_blend({0} == {0}, (double)({0} > 0) - (double)({0} < 0), {0})",
}
_MATH_NAMES = (*SIMD_MATH, "sqrt", "fabs", "copysign", "fmod", "floor", "ceil")


def _float_form(code: str) -> str:
    """The float32 form of an emitted expression: float casts, literals and math functions."""
    code = code.replace("(double)", "(float)").replace("nspi_blend(", "nspi_blendf(")
    code = re.sub(r"(?<![\w.])(\d+\.\d*(?:e[-+]?\d+)?|\d+e[-+]?\d+)(?![\w.])", r"\1f", code)
    return re.sub(rf"\b({'|'.join(_MATH_NAMES)})\(", r"\1f(", code)


_BINARY_F = {op: _float_form(t) for op, t in _BINARY.items()}
_UNARY_F = {op: _float_form(t) for op, t in _UNARY.items()}
PRECISIONS = ("float64", "float32")


def _body(fn: ca.Function, source, target, L: int, work: str = "double") -> list[str]:
    """C statements evaluating ``fn`` on L lanes: one ``omp simd`` loop over the lanes per
    instruction, work variable k in ``w[k][0..L)``. ``source(i, nz)`` / ``target(o, nz)`` give
    the C rvalue / lvalue (indexed by the lane j) of input i and output o at nonzero nz.

    One loop per instruction vectorises reliably and ran 2-3x faster than one loop around
    the whole body. Long bodies are compiled in pieces (:func:`_segments`); compile time is
    then about 0.6 ms per instruction (at :data:`~.lanes.LANE_FLAGS`), and :func:`lane_fold_kernel` takes functions up to
    ``MAX_INSTRUCTIONS``. ``work``: the C type of the work variables, "double" or "float"
    (constants rounded to float, the float variants of the math functions).
    """
    binary, unary = (_BINARY, _UNARY) if work == "double" else (_BINARY_F, _UNARY_F)
    if not fn.is_a("SXFunction"):
        raise ConfigError(f"{fn.name()}: lane code needs an SX function (expand() an MX one first)")
    lines = []
    loop = f'_Pragma("omp simd") for (j = 0; j < {L}; ++j)'
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        ins, outs = fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            lines.append(f"{loop} w[{outs[0]}][j] = {source(*ins)};")
        elif op == ca.OP_OUTPUT:
            lines.append(f"{loop} {target(*outs)} = w[{ins[0]}][j];")
        elif op == ca.OP_CONST:
            c = float(fn.instruction_constant(k))
            if work == "float":
                with np.errstate(over="ignore"):
                    c = float(np.float32(c))  # beyond float's range: ±inf, as the conversion of the double
            lit = repr(c) if np.isfinite(c) else ("(1.0/0.0)" if c > 0 else ("(-1.0/0.0)" if c < 0 else "(0.0/0.0)"))
            lit = lit if work == "double" else _float_form(lit)
            lines.append(f"{loop} w[{outs[0]}][j] = {lit};")
        elif op in binary:
            lines.append(f"{loop} w[{outs[0]}][j] = {binary[op].format(f'w[{ins[0]}][j]', f'w[{ins[1]}][j]')};")
        elif op in unary:
            lines.append(f"{loop} w[{outs[0]}][j] = {unary[op].format(f'w[{ins[0]}][j]')};")
        else:
            raise ConfigError(f"{fn.name()}: operation {op} is not supported in lane code")
    return lines


SEGMENT = 256  # instructions per generated C function


def _segments(
    prefix: str, lines: list[str], L: int, real: str, e_arg: str = "e", work: str = "double"
) -> tuple[str, list[str]]:
    """Split a body into functions of at most ``SEGMENT`` instruction loops each.

    GCC's optimisation time grows faster than linearly with a function's size (minutes for one
    function of 10⁴ loops), so a large body is compiled as a chain of small non-inlined
    functions on the same work array: compile time then grows linearly with the instruction
    count, and the per-call overhead (one call per segment and step, for 8 samples) is
    negligible beside the segment's work. Returns (definitions, statements calling them).
    """
    if len(lines) <= SEGMENT:
        return "", lines
    defs, calls = [], []
    for i in range(0, len(lines), SEGMENT):
        name = f"{prefix}_{i // SEGMENT}"
        body = "\n  ".join(lines[i : i + SEGMENT])
        defs.append(
            f"static __attribute__((noinline)) void {name}({work} (*restrict w)[{L}], const {work} (*restrict zi)[{L}], "
            f"{work} (*restrict zo)[{L}], {real}* restrict e, double* restrict r, const double** arg, long t) {{\n"
            f"  int j;\n  {body}\n}}"
        )
        calls.append(f"{name}(w, (const {work} (*)[{L}])zi, zo, {e_arg}, r, arg, t);")
    return "\n".join(defs), calls


def _declarations(real: str, suffix: str) -> str:
    """C declarations of the math functions for ``real`` ("double", or "float" with suffix "f")."""
    simd = "\n".join(
        f'__attribute__((simd("notinbranch"), const)) {real} {f}{suffix}({real});'
        for f in SIMD_MATH
        if f not in ("pow", "atan2")
    )
    simd += f'\n__attribute__((simd("notinbranch"), const)) {real} pow{suffix}({real}, {real});'
    simd += f'\n__attribute__((simd("notinbranch"), const)) {real} atan2{suffix}({real}, {real});'
    r, f = real, suffix
    simd += f"""
{r} sqrt{f}({r}); {r} fabs{f}({r}); {r} copysign{f}({r}, {r}); {r} fmod{f}({r}, {r});
{r} floor{f}({r}); {r} ceil{f}({r});"""
    return simd


def _header(portable: bool = False, work: str = "double") -> str:
    """Declarations: libmvec's SIMD variants (declared const so the lane loop stays vectorisable).

    ``portable``: only with ``NSPI_LIBMVEC`` defined; otherwise ``<math.h>`` (any C library).
    ``work="float"`` adds the float variants (sinf, ...) and their blend.
    """
    simd = _declarations("double", "")
    if work == "float":
        simd += "\n" + _declarations("float", "f")
    if portable:
        simd = f"#if defined(NSPI_LIBMVEC)\n{simd}\n#else\n#include <math.h>\n#endif"
    return (
        simd
        + """
static inline double nspi_blend(int c, double a, double b) {
  long long m = -(long long)c, x, y;
  __builtin_memcpy(&x, &a, 8); __builtin_memcpy(&y, &b, 8);
  x = (x & m) | (y & ~m);
  __builtin_memcpy(&a, &x, 8);
  return a;
}
"""
        + (_BLEND_FLOAT if work == "float" else "")
    )


_BLEND_FLOAT = """static inline float nspi_blendf(int c, float a, float b) {
  int m = -c, x, y;
  __builtin_memcpy(&x, &a, 4); __builtin_memcpy(&y, &b, 4);
  x = (x & m) | (y & ~m);
  __builtin_memcpy(&a, &x, 4);
  return a;
}
"""


def emit_fold_c(
    step: ca.Function,
    final: ca.Function,
    lanes: int,
    symbol: str,
    box_muller: bool = False,
    philox: bool = False,
    portable: bool = False,
    precision: str = "float64",
    philox4x32: bool = False,
) -> str:
    """C source of ``symbol(const double** arg, double** res, long groups, long steps)``.

    Folds ``step(z, e, <shared per-step inputs>, <shared constants>) -> z⁺`` over ``steps``
    steps for G groups of L lanes, then applies ``final(z, <constants>) -> z_out``. Argument
    layout: arg[0] = z₀ (G, n_z, L); arg[1] = per-sample per-step input e (G, steps, n_e, L);
    arg[2..1+s] = shared per-step inputs (steps, n) each; the rest are shared constants, passed
    to ``step`` after the per-step inputs and to ``final`` after z (in order, all of them).
    res[0] = z_out (G, n_z, L).

    With ``box_muller`` the per-sample input e is float32 and holds, for each step, 2⌈n_e/2⌉
    uniform draws in [0, 1) from NumPy; each pair (a, b) becomes the standard normals
    r cos(2πb), r sin(2πb) with r = √(−2 ln(1 − a)) (Box–Muller), rounded to float32, written
    back into e (so the caller sees the normals that were used) and fed to ``step``. Float32
    uniforms bound |ε| by √(2·24·ln 2) ≈ 5.8, a tail of probability 10⁻⁸.

    With ``philox`` the kernel draws e itself: the signature gains ``const unsigned long long*
    ctl`` = (k₀, k₁, n, j₀, t₀), and e (float64, shape (G, steps, n_e, L), written by the
    kernel) holds the standard normals of :mod:`nspi_sym.codegen.philox` for key (k₀, k₁),
    control step n, sample j = j₀ + g·L + lane and rollout step t₀ + t. ``portable`` declares
    libmvec's SIMD functions only when ``NSPI_LIBMVEC`` is defined (else ``<math.h>``), for
    builds outside nspi_sym (exported controllers).

    With ``philox4x32`` the kernel draws e itself as with ``philox`` (the same ``ctl``; k₀ is the
    64-bit seed S, k₁ the level ℓ), from the Philox4x32-10 stream of :mod:`nspi_sym.codegen.philox`
    (key (S mod 2³², ⌊S/2³²⌋), counter (⌊q/4⌋, j, n, ℓ) for normal q = t·n_e + i). Each group's
    whole block of normals is drawn before its steps, four normals per generator call, in one
    vector loop over the lanes with the polynomial log, sin and cos of that module (no calls).

    ``precision="float32"``: the work variables and the carried state z are float (twice the
    lanes per vector instruction, and float division and square root are cheaper); inputs are
    rounded to float when read, results widened to double when written. The noise is drawn as
    with float64 (the same normals) and rounded when a step reads it.
    """
    if box_muller + philox + philox4x32 > 1:
        raise ConfigError("fold: box_muller, philox and philox4x32 are three noise sources; choose one")
    if precision not in PRECISIONS:
        raise ConfigError(f"fold: precision={precision!r} must be one of {list(PRECISIONS)}")
    work = "double" if precision == "float64" else "float"
    L = lanes
    nz = step.nnz_in(0)
    ne = step.nnz_in(1)
    # step inputs: z, e, then shared per-step inputs, then constants; final inputs: z, constants
    n_const = final.n_in() - 1
    n_steps_in = step.n_in() - 2 - n_const
    if n_steps_in < 0 or step.nnz_out(0) != nz or final.nnz_in(0) != nz or final.nnz_out(0) != nz:
        raise ConfigError("fold: step(z, e, per-step..., constants...) -> z and final(z, constants...) -> z expected")
    per_step = [step.nnz_in(2 + i) for i in range(n_steps_in)]
    ne_store = 2 * (-(-ne // 2)) if box_muller else ne
    real = "float" if box_muller else "double"
    for i in range(n_const):
        if step.nnz_in(2 + n_steps_in + i) != final.nnz_in(1 + i):
            raise ConfigError("fold: step and final must take the same constants")

    def step_src(i, k):
        if i == 0:
            return f"zi[{k}][j]"
        if i == 1:
            return f"e[{k * L} + j]"
        if i < 2 + n_steps_in:
            return f"arg[{i}][t * {per_step[i - 2]} + {k}]"
        return f"arg[{i}][{k}]"

    def final_src(i, k):
        return f"zi[{k}][j]" if i == 0 else f"arg[{1 + n_steps_in + i}][{k}]"

    step_lines = _body(step, step_src, lambda o, k: f"zo[{k}][j]", L, work)
    step_defs, step_calls = _segments(f"{symbol}_step", step_lines, L, real, work=work)
    step_body = "\n      ".join(step_calls)
    transform = ""
    if box_muller:
        pairs = []
        for k in range(ne_store // 2):
            a, b = 2 * k * L, (2 * k + 1) * L
            if work == "float":  # in float: 1 − a is exact for a float32 uniform, the rest within a few ulp
                pairs.append(
                    f'_Pragma("omp simd") for (j = 0; j < {L}; ++j) {{ float rr = sqrtf(-2.0f * logf(1.0f - e[{a} + j]));'
                    f" float th = 6.2831855f * e[{b} + j]; e[{a} + j] = rr * cosf(th); e[{b} + j] = rr * sinf(th); }}"
                )
                continue
            pairs.append(
                f'_Pragma("omp simd") for (j = 0; j < {L}; ++j) {{ double rr = sqrt(-2.0 * log(1.0 - (double)e[{a} + j]));'
                f" double th = 6.283185307179586 * (double)e[{b} + j]; e[{a} + j] = (float)(rr * cos(th));"
                f" e[{b} + j] = (float)(rr * sin(th)); }}"
            )
        transform = "\n      ".join(pairs)
    n_pairs = -(-ne // 2)
    if philox:
        transform = "\n      ".join(_philox_transform(ne, L))
    prologue = _philox4x32_block(ne, L) if philox4x32 else ""
    final_lines = _body(final, final_src, lambda o, k: f"r[{k * L} + j]", L, work)
    final_defs, final_calls = _segments(f"{symbol}_final", final_lines, L, real, e_arg=f"({real}*)0", work=work)
    final_body = "\n    ".join(final_calls)
    nw = max(1, step.sz_w(), final.sz_w())
    signature = f"void {symbol}(const double** arg, double** res, long groups, long steps"
    signature += ", const unsigned long long* ctl)" if philox or philox4x32 else ")"
    uniforms = f"double pa[{n_pairs}][{L}], pb[{n_pairs}][{L}];" if philox else ""
    return f"""/* generated by nspi_sym.codegen.lanes: fold of {step.name()} then {final.name()} */
{_header(portable, work)}{PHILOX_C if philox or philox4x32 else ""}{PHILOX4X32_C if philox4x32 else ""}{_PORTABLE_PRAGMAS if portable else ""}
#pragma GCC diagnostic ignored "-Wunused-variable"
#pragma GCC diagnostic ignored "-Wunused-parameter"
{step_defs}
{final_defs}
{signature} {{
  long g, t; int j, k;
  {uniforms}
  {work} w[{nw}][{L}] __attribute__((aligned(64)));
  {work} za[{nz}][{L}] __attribute__((aligned(64))), zb[{nz}][{L}] __attribute__((aligned(64)));
  for (g = 0; g < groups; ++g) {{
    {work} (*zi)[{L}] = za, (*zo)[{L}] = zb, (*zt)[{L}];
    const double* z0 = arg[0] + g * {nz * L};
    double* r = res[0] + g * {nz * L};
    for (k = 0; k < {nz}; ++k) for (j = 0; j < {L}; ++j) za[k][j] = z0[k * {L} + j];
    {prologue}
    for (t = 0; t < steps; ++t) {{
      {real}* e = (({real}*)arg[1]) + (g * steps + t) * {ne_store * L};
      {transform}
      {step_body}
      zt = zi; zi = zo; zo = zt;
    }}
    {final_body}
  }}
}}
"""


# built without -fopenmp-simd, GCC warns about every lane loop's pragma (-Wall)
_PORTABLE_PRAGMAS = '\n#pragma GCC diagnostic ignored "-Wunknown-pragmas"'


def _philox4x32_block(ne: int, L: int) -> str:
    """Statements drawing group g's normals of the block, e[(q − q₀)·L + lane] for q in [q₀, q₁) =
    [t₀·n_e, (t₀ + steps)·n_e), from the Philox4x32-10 stream (see :func:`emit_fold_c`)."""
    rounds = "\n          ".join(f"NSPI_P4X32_ROUND(c0, c1, c2, c3, kk[{r}][0], kk[{r}][1]);" for r in range(10))
    return f"""{{
      double* eg = ((double*)arg[1]) + g * steps * {ne * L};
      nspi_u64 q0 = ctl[4] * {ne}, q1 = q0 + (nspi_u64)steps * {ne}, c, q;
      nspi_u64 kk[10][2];
      double nv[4][{L}] __attribute__((aligned(64)));
      for (k = 0; k < 10; ++k) {{
        kk[k][0] = (nspi_u32)((nspi_u32)ctl[0] + (nspi_u32)k * 0x9E3779B9U);
        kk[k][1] = (nspi_u32)((nspi_u32)(ctl[0] >> 32) + (nspi_u32)k * 0xBB67AE85U);
      }}
      for (c = q0 / 4; 4 * c < q1; ++c) {{
        _Pragma("omp simd") for (j = 0; j < {L}; ++j) {{
          nspi_u64 c0 = c & 0xFFFFFFFFULL, c1 = (ctl[3] + (nspi_u64)(g * {L} + j)) & 0xFFFFFFFFULL;
          nspi_u64 c2 = ctl[2] & 0xFFFFFFFFULL, c3 = ctl[1] & 0xFFFFFFFFULL;
          double ra, rb;
          {rounds}
          ra = __builtin_sqrt(-2.0 * nspi_vlog(nspi_u01_32(c0)));
          rb = __builtin_sqrt(-2.0 * nspi_vlog(nspi_u01_32(c2)));
          nspi_cossin_2pi(nspi_u01_32(c1), &nv[0][j], &nv[1][j]);
          nspi_cossin_2pi(nspi_u01_32(c3), &nv[2][j], &nv[3][j]);
          nv[0][j] *= ra; nv[1][j] *= ra; nv[2][j] *= rb; nv[3][j] *= rb;
        }}
        for (k = 0; k < 4; ++k) {{
          q = 4 * c + (nspi_u64)k;
          if (q >= q0 && q < q1) for (j = 0; j < {L}; ++j) eg[(q - q0) * {L} + j] = nv[k][j];
        }}
      }}
    }}"""


def _philox_transform(ne: int, L: int) -> list[str]:
    """Statements drawing the standard normals e[i] of one step for the L lanes (see emit_fold_c)."""
    draw = [
        f"for (j = 0; j < {L}; ++j) {{ nspi_u64 cc[4], rr[4]; cc[0] = ctl[4] + (nspi_u64)t;"
        f" cc[1] = ctl[3] + (nspi_u64)(g * {L} + j); cc[2] = ctl[2];"
    ]
    for d in range(-(-ne // 4)):
        draw.append(f" cc[3] = {d}; nspi_philox4x64_10(cc, ctl[0], ctl[1], rr);")
        for q in range(2):
            if 4 * d + 2 * q < ne:
                draw.append(
                    f" pa[{2 * d + q}][j] = nspi_u01(rr[{2 * q}]); pb[{2 * d + q}][j] = nspi_u01(rr[{2 * q + 1}]);"
                )
    lines = ["".join(draw) + " }"]
    for pair in range(-(-ne // 2)):
        i = 2 * pair
        body = (
            f"double rr = sqrt(-2.0 * log(pa[{pair}][j])); double th = 6.283185307179586 * pb[{pair}][j];"
            f" e[{i * L} + j] = rr * cos(th);"
        )
        if i + 1 < ne:
            body += f" e[{(i + 1) * L} + j] = rr * sin(th);"
        lines.append(f'_Pragma("omp simd") for (j = 0; j < {L}; ++j) {{ {body} }}')
    return lines
