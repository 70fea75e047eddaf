"""Lane-parallel C code for an SX function: evaluate it on L samples at once with SIMD.

CasADi's generated code evaluates a mapped function one sample after another with scalar
instructions, so every sample pays for its own sin, cos, sqrt and division. Here C code is
emitted from the SX function's own algorithm (``Function.instruction_id`` /
``instruction_input`` / ``instruction_output``): every work variable holds L lanes and every
instruction becomes a loop over the lanes, which the compiler turns into vector instructions;
sin, cos, exp, log... use glibc's vector math library (libmvec) through SIMD declarations.
The arithmetic is the function's own, in the same order, so results agree with CasADi's to
rounding (libmvec's transcendental functions are within 4 ulp).

Data layout ("lane-major"): a mapped input with n numbers per sample is stored for G groups
of L samples as an array of shape (G, n, L) (C order); a shared input is one vector for all.

:func:`lane_kernel` returns a :class:`LaneKernel`, or None (with one warning) when no C
compiler or vector math library is available; callers then fall back to CasADi's code.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
import threading
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import ConfigError
from . import cache
from .compile import cache_dir, find_compiler, toolchain_identity
from .philox import PHILOX_C

_SIMD_MATH = ("sin", "cos", "tan", "exp", "log", "pow", "atan", "atan2", "tanh", "sinh", "cosh", "asin", "acos", "erf")
# -fno-builtin-*: GCC would otherwise treat these as its own builtins (and fuse sin and cos into a
# scalar sincos) instead of calling libmvec's vector variants declared in the generated header.
LANE_FLAGS = (
    "-O3",
    "-march=native",
    "-fno-math-errno",
    "-fno-trapping-math",
    "-fopenmp-simd",
    "-fno-builtin-sincos",
    *(f"-fno-builtin-{f}" for f in _SIMD_MATH),
)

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
_EMITTER_VERSION = 7  # part of the cache key: bump when the emitted code changes
MAX_INSTRUCTIONS = 50_000  # larger step functions use CasADi's generated code (compile time, see _segments)
_warned = False
_lock = threading.Lock()
_loaded: dict[str, ctypes.CDLL] = {}


def _body(fn: ca.Function, source, target, L: int) -> list[str]:
    """C statements evaluating ``fn`` on L lanes: one ``omp simd`` loop over the lanes per
    instruction, work variable k in ``w[k][0..L)``. ``source(i, nz)`` / ``target(o, nz)`` give
    the C rvalue / lvalue (indexed by the lane j) of input i and output o at nonzero nz.

    One loop per instruction vectorises reliably and ran 2-3x faster than one loop around
    the whole body. Long bodies are compiled in pieces (:func:`_segments`); compile time is
    then about 1-2 ms per instruction, and :func:`lane_fold_kernel` takes functions up to
    ``MAX_INSTRUCTIONS``.
    """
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
            lit = repr(c) if np.isfinite(c) else ("(1.0/0.0)" if c > 0 else ("(-1.0/0.0)" if c < 0 else "(0.0/0.0)"))
            lines.append(f"{loop} w[{outs[0]}][j] = {lit};")
        elif op in _BINARY:
            lines.append(f"{loop} w[{outs[0]}][j] = {_BINARY[op].format(f'w[{ins[0]}][j]', f'w[{ins[1]}][j]')};")
        elif op in _UNARY:
            lines.append(f"{loop} w[{outs[0]}][j] = {_UNARY[op].format(f'w[{ins[0]}][j]')};")
        else:
            raise ConfigError(f"{fn.name()}: operation {op} is not supported in lane code")
    return lines


SEGMENT = 256  # instructions per generated C function


def _segments(prefix: str, lines: list[str], L: int, real: str, e_arg: str = "e") -> tuple[str, list[str]]:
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
            f"static __attribute__((noinline)) void {name}(double (*restrict w)[{L}], const double (*restrict zi)[{L}], "
            f"double (*restrict zo)[{L}], {real}* restrict e, double* restrict r, const double** arg, long t) {{\n"
            f"  int j;\n  {body}\n}}"
        )
        calls.append(f"{name}(w, (const double (*)[{L}])zi, zo, {e_arg}, r, arg, t);")
    return "\n".join(defs), calls


def _header(portable: bool = False) -> str:
    """Declarations: libmvec's SIMD variants (declared const so the lane loop stays vectorisable).

    ``portable``: only with ``NSPI_LIBMVEC`` defined; otherwise ``<math.h>`` (any C library).
    """
    simd = "\n".join(
        f'__attribute__((simd("notinbranch"), const)) double {f}(double);'
        for f in _SIMD_MATH
        if f not in ("pow", "atan2")
    )
    simd += '\n__attribute__((simd("notinbranch"), const)) double pow(double, double);'
    simd += '\n__attribute__((simd("notinbranch"), const)) double atan2(double, double);'
    simd += """
double sqrt(double); double fabs(double); double copysign(double, double); double fmod(double, double);
double floor(double); double ceil(double);"""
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
    )


def emit_fold_c(
    step: ca.Function,
    final: ca.Function,
    lanes: int,
    symbol: str,
    box_muller: bool = False,
    philox: bool = False,
    portable: bool = False,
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
    """
    if box_muller and philox:
        raise ConfigError("fold: box_muller and philox are two noise sources; choose one")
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

    step_defs, step_calls = _segments(f"{symbol}_step", _body(step, step_src, lambda o, k: f"zo[{k}][j]", L), L, real)
    step_body = "\n      ".join(step_calls)
    transform = ""
    if box_muller:
        pairs = []
        for k in range(ne_store // 2):
            a, b = 2 * k * L, (2 * k + 1) * L
            pairs.append(
                f'_Pragma("omp simd") for (j = 0; j < {L}; ++j) {{ double rr = sqrt(-2.0 * log(1.0 - (double)e[{a} + j]));'
                f" double th = 6.283185307179586 * (double)e[{b} + j]; e[{a} + j] = (float)(rr * cos(th));"
                f" e[{b} + j] = (float)(rr * sin(th)); }}"
            )
        transform = "\n      ".join(pairs)
    n_pairs = -(-ne // 2)
    if philox:
        transform = "\n      ".join(_philox_transform(ne, L))
    final_defs, final_calls = _segments(
        f"{symbol}_final", _body(final, final_src, lambda o, k: f"r[{k * L} + j]", L), L, real, e_arg=f"({real}*)0"
    )
    final_body = "\n    ".join(final_calls)
    nw = max(1, step.sz_w(), final.sz_w())
    signature = f"void {symbol}(const double** arg, double** res, long groups, long steps"
    signature += ", const unsigned long long* ctl)" if philox else ")"
    uniforms = f"double pa[{n_pairs}][{L}], pb[{n_pairs}][{L}];" if philox else ""
    return f"""/* generated by nspi_sym.codegen.lanes: fold of {step.name()} then {final.name()} */
{_header(portable)}{PHILOX_C if philox else ""}{_PORTABLE_PRAGMAS if portable else ""}
#pragma GCC diagnostic ignored "-Wunused-variable"
#pragma GCC diagnostic ignored "-Wunused-parameter"
{step_defs}
{final_defs}
{signature} {{
  long g, t; int j, k;
  {uniforms}
  double w[{nw}][{L}] __attribute__((aligned(64)));
  double za[{nz}][{L}] __attribute__((aligned(64))), zb[{nz}][{L}] __attribute__((aligned(64)));
  for (g = 0; g < groups; ++g) {{
    double (*zi)[{L}] = za, (*zo)[{L}] = zb, (*zt)[{L}];
    const double* z0 = arg[0] + g * {nz * L};
    double* r = res[0] + g * {nz * L};
    for (k = 0; k < {nz}; ++k) for (j = 0; j < {L}; ++j) za[k][j] = z0[k * {L} + j];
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


class LaneKernel:
    """A compiled lane-parallel fold: ``kernel(args, outs, groups, steps)`` on lane-major arrays.

    ``args`` and ``outs`` are float64 C-contiguous arrays (mapped ones of shape (G, n, L) or any
    shape with G·n·L numbers; shared ones of n numbers). The call releases the GIL.
    """

    def __init__(self, lib: ctypes.CDLL, symbol: str, lanes: int, philox: bool = False):
        self.lanes = lanes
        self.philox = philox
        self._call = getattr(lib, symbol)
        self._call.restype = None
        self._call.argtypes = [
            ctypes.POINTER(ctypes.c_void_p),
            ctypes.POINTER(ctypes.c_void_p),
            ctypes.c_long,
            ctypes.c_long,
        ] + ([ctypes.c_void_p] if philox else [])

    def pointers(self, arrays) -> ctypes.Array:
        """A reusable pointer table for ``arrays`` (keep the arrays alive while it is used)."""
        table = (ctypes.c_void_p * len(arrays))()
        for i, a in enumerate(arrays):
            if a.dtype not in (np.float64, np.float32) or not a.flags.c_contiguous:
                raise ConfigError("lane kernel arrays must be C-contiguous float64 (float32 for Box–Muller uniforms)")
            table[i] = a.ctypes.data
        return table

    def __call__(self, arg_table, res_table, groups: int, steps: int, ctl: np.ndarray | None = None) -> None:
        """``ctl``: the philox kernel's (k₀, k₁, n, j₀, t₀) as a uint64 array (see :func:`emit_fold_c`)."""
        if self.philox:
            if ctl is None or ctl.dtype != np.uint64 or ctl.size != 5 or not ctl.flags.c_contiguous:
                raise ConfigError("a philox lane kernel needs ctl: 5 contiguous uint64 (k0, k1, n, j0, t0)")
            self._call(arg_table, res_table, groups, steps, ctl.ctypes.data)
        else:
            self._call(arg_table, res_table, groups, steps)


def lane_fold_kernel(
    step: ca.Function, final: ca.Function, lanes: int = 8, box_muller: bool = False, philox: bool = False
) -> LaneKernel | None:
    """Compile (or load from the cache) the lane-parallel fold of ``step`` then ``final``.

    Returns None (after one warning) when lane code cannot be built here; see :func:`emit_fold_c`.
    Every call records its outcome (the backend and why), read with :func:`take_outcomes`. A
    cached library is loaded only once verified (:mod:`.cache`); a damaged one is rebuilt, so a
    damaged cache never switches the sampler to CasADi's code.
    """
    backend, why = lanes_policy()
    if backend != "lanes":
        return _outcome(None, why)
    if step.n_instructions() + final.n_instructions() > MAX_INSTRUCTIONS:
        # compile time would be minutes; CasADi's code compiles in seconds
        return _outcome(None, f"more than {MAX_INSTRUCTIONS} instructions")
    compiler = find_compiler()
    h = hashlib.sha256()
    h.update(step.serialize().encode())
    h.update(final.serialize().encode())
    h.update(
        repr(
            (_EMITTER_VERSION, SEGMENT, lanes, box_muller, LANE_FLAGS, ca.__version__, toolchain_identity(compiler))
        ).encode()
    )
    if philox:  # the generator's C source is part of the emitted code
        h.update(PHILOX_C.encode())
    key = h.hexdigest()[:24]
    symbol = f"nspi_fold_{key}"
    with _lock:
        known = _loaded.get(key)
    if known is not None:
        return _outcome(LaneKernel(known, symbol, lanes, philox), "")
    lib_path = cache_dir() / f"{symbol}.so"
    failure: list[str] = []

    def build() -> bool:
        try:
            source = emit_fold_c(step, final, lanes, symbol, box_muller, philox)
        except ConfigError as exc:
            failure.append(f"{exc}")
            return False
        with tempfile.TemporaryDirectory(dir=lib_path.parent, prefix=".lanes-") as tmp:
            src = Path(tmp) / f"{symbol}.c"
            src.write_text(source)
            out = Path(tmp) / f"{symbol}.so"
            cmd = [compiler, *LANE_FLAGS, "-fPIC", "-shared", str(src), "-o", str(out), "-lmvec", "-lm"]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:  # some compilers or emulated CPUs reject -march=native
                cmd = [c for c in cmd if c != "-march=native"]
                proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                failure.append(f"compiling lane code failed ({proc.stderr.strip()[-300:]})")
                return False
            cache.publish(out, lib_path)
        return True

    if not cache.ensure(lib_path, build):
        reason = failure[0] if failure else f"the cached library {lib_path} could not be verified"
        _warn_once(f"{reason}; using CasADi's generated code instead")
        return _outcome(None, reason)
    try:
        lib = ctypes.CDLL(str(lib_path))
    except OSError as exc:  # e.g. built elsewhere against a vector math library missing here
        _warn_once(f"loading lane code failed ({exc}); using CasADi's generated code")
        return _outcome(None, f"loading lane code failed ({exc})")
    with _lock:
        _loaded[key] = lib
    return _outcome(LaneKernel(lib, symbol, lanes, philox), "")


def lanes_policy() -> tuple[str, str]:
    """("lanes", "") if this process will try lane kernels, else ("casadi", why not)."""
    for name in ("NSPI_SYM_NO_COMPILE", "NSPI_SYM_NO_LANES"):
        if os.environ.get(name) == "1":
            return "casadi", f"environment variable {name}=1"
    if find_compiler() is None:
        return "casadi", "no C compiler"
    return "lanes", ""


_outcomes: list[tuple[str, str]] = []


def _outcome(kernel: LaneKernel | None, why: str) -> LaneKernel | None:
    with _lock:
        _outcomes.append(("lanes", "") if kernel is not None else ("casadi", why))
    return kernel


def take_outcomes() -> list[tuple[str, str]]:
    """The (backend, why) of every :func:`lane_fold_kernel` call since the last call; clears them."""
    with _lock:
        out = list(_outcomes)
        _outcomes.clear()
    return out


def _warn_once(message: str) -> None:
    global _warned
    if not _warned:
        warnings.warn(f"nspi_sym: {message}", RuntimeWarning, stacklevel=3)
        _warned = True
