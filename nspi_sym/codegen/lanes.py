"""Lane-parallel kernels: compile (or load from the cache) the C of :mod:`.lane_source` and call it.

:func:`lane_fold_kernel` returns a :class:`LaneKernel`, or None (with one warning) when no C
compiler or vector math library is available; callers then fall back to CasADi's code.
:func:`recorded_fold_kernel` finds a kernel built before by a *recipe* (bytes that determine
the step and final functions, :mod:`.derived`), without building those functions.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import tempfile
import threading
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import CompileError, ConfigError
from . import cache, derived, lane_source, units
from .compile import cache_dir, find_compiler, toolchain_identity
from .lane_source import PRECISIONS, SEGMENT, SIMD_MATH, emit_fold_c
from .philox import PHILOX4X32_C, PHILOX_C

__all__ = ["LANE_FLAGS", "PRECISIONS", "LaneKernel", "emit_fold_c", "lane_fold_kernel", "lanes_policy", "take_outcomes"]

# -O1 with -ffp-contract=off: every lane loop is still vectorised (``omp simd`` forces it) and the
# kernels run about as fast as at -O3, but GCC compiles them about 3x faster
# (benchmarks/bench_lane_flags.py), and no product is fused into a multiply-add: at -O3 GCC forwarded some
# work variables from one instruction's loop to the next and contracted there, so results depended
# on which stores it forwarded (and on where the code was cut into units), not only on the SX
# algorithm. Now the arithmetic is the function's own, operation for operation.
# -fno-builtin-*: GCC would otherwise treat these as its own builtins (and fuse sin and cos into a
# scalar sincos) instead of calling libmvec's vector variants declared in the generated header.
LANE_FLAGS = (
    "-O1",
    "-ffp-contract=off",
    "-march=native",
    "-fno-math-errno",
    "-fno-trapping-math",
    "-fopenmp-simd",
    "-fno-builtin-sincos",
    *(f"-fno-builtin-{f}" for f in SIMD_MATH),
    "-fno-builtin-sincosf",
    *(f"-fno-builtin-{f}f" for f in SIMD_MATH),
)

_EMITTER_VERSION = 8  # part of the cache key: bump when the emitted code changes
MAX_INSTRUCTIONS = 50_000  # larger step functions use CasADi's generated code (compile time, see _segments)
_warned = False
_lock = threading.Lock()
_loaded: dict[str, ctypes.CDLL] = {}


class LaneKernel:
    """A compiled lane-parallel fold: ``kernel(args, outs, groups, steps)`` on lane-major arrays.

    ``philox``: the kernel draws its own noise (rng "philox" or "philox4x32") and takes ``ctl``.
    ``args`` and ``outs`` are float64 C-contiguous arrays (mapped ones of shape (G, n, L) or any
    shape with G·n·L numbers; shared ones of n numbers). The call releases the GIL.
    """

    def __init__(self, lib: ctypes.CDLL, symbol: str, lanes: int, philox: bool = False):
        self.lanes, self.philox, self.symbol = lanes, philox, symbol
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
            self._check_ctl(ctl)
            self._call(arg_table, res_table, groups, steps, ctl.ctypes.data)
        else:
            self._call(arg_table, res_table, groups, steps)

    def bound(self, ctl: np.ndarray | None = None):
        """``call(arg_table, res_table, groups, steps)``: this kernel with ``ctl`` checked once and its
        address bound (the caller keeps ``ctl`` alive and rewrites it in place between calls), for
        loops that call it hundreds of times a control step."""
        if not self.philox:
            return self._call
        self._check_ctl(ctl)
        address, call = ctypes.c_void_p(ctl.ctypes.data), self._call
        return lambda arg_table, res_table, groups, steps: call(arg_table, res_table, groups, steps, address)

    @staticmethod
    def _check_ctl(ctl) -> None:
        if ctl is None or ctl.dtype != np.uint64 or ctl.size != 5 or not ctl.flags.c_contiguous:
            raise ConfigError("a philox lane kernel needs ctl: 5 contiguous uint64 (k0, k1, n, j0, t0)")


def lane_fold_kernel(
    step: ca.Function,
    final: ca.Function,
    lanes: int = 8,
    box_muller: bool = False,
    philox: bool = False,
    precision: str = "float64",
    philox4x32: bool = False,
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
            + (units.UNIT_SEGMENTS,)  # whether the code is cut into units (see units.split_segments)
        ).encode()
    )
    if philox:  # the generator's C source is part of the emitted code
        h.update(PHILOX_C.encode())
    if philox4x32:
        h.update(b"philox4x32" + PHILOX4X32_C.encode())
    if precision != "float64":
        h.update(precision.encode())
    key = h.hexdigest()[:24]
    symbol = f"nspi_fold_{key}"
    with _lock:
        known = _loaded.get(key)
    if known is not None:
        return _outcome(LaneKernel(known, symbol, lanes, philox or philox4x32), "")
    lib_path = _library_path(symbol)
    failure: list[str] = []

    def build() -> bool:
        try:
            source = emit_fold_c(
                step, final, lanes, symbol, box_muller, philox, precision=precision, philox4x32=philox4x32
            )
        except ConfigError as exc:
            failure.append(f"{exc}")
            return False
        with tempfile.TemporaryDirectory(dir=lib_path.parent, prefix=".lanes-") as tmp:
            src = Path(tmp) / f"{symbol}.c"
            src.write_text(source)
            out = Path(tmp) / f"{symbol}.so"
            try:  # its segments in several units, compiled side by side (units.py)
                units.build_library(src, out, compiler, LANE_FLAGS, symbol, libs=("-lmvec", "-lm"))
            except CompileError as exc:
                failure.append(f"compiling lane code failed ({str(exc).strip()[-300:]})")
                return False
            cache.publish(out, lib_path)
        return True

    if not cache.ensure(lib_path, build):
        reason = failure[0] if failure else f"the cached library {lib_path} could not be verified"
        _warn_once(f"{reason}; using CasADi's generated code instead")
        return _outcome(None, reason)
    try:
        lib = _load(key, lib_path)
    except OSError as exc:  # e.g. built elsewhere against a vector math library missing here
        _warn_once(f"loading lane code failed ({exc}); using CasADi's generated code")
        return _outcome(None, f"loading lane code failed ({exc})")
    return _outcome(LaneKernel(lib, symbol, lanes, philox or philox4x32), "")


def recorded_fold_kernel(
    recipe: bytes, functions, lanes: int = 8, **options
) -> tuple[LaneKernel | None, tuple[ca.Function, ca.Function] | None]:
    """(kernel, None) when a kernel was built before for ``recipe``, loaded without building its
    functions; otherwise (:func:`lane_fold_kernel` ``(*functions(), lanes, **options)``, the
    functions), the kernel recorded under the recipe once it is built.

    ``recipe``: bytes that determine ``functions()`` completely (the serialised expressions they
    are made of and the source of the code that makes them, :mod:`.derived`); the record's key
    also covers the options, the lane code's emitter and flags and the toolchain, and it names
    the kernel by its own key, so a record is followed only to a kernel of this emitter, built
    with these flags. ``functions``: a callable returning (step, final)."""
    found = record = None
    if lanes_policy()[0] == "lanes":
        what = repr((_EMITTER_VERSION, SEGMENT, lanes, sorted(options.items()), units.UNIT_SEGMENTS))
        record = derived.record_path(
            derived.recipe_key(recipe + what.encode() + derived.module_source(lane_source), LANE_FLAGS)
        )
        found = _follow(record, lanes, options)
    if found is not None:
        return _outcome(found, ""), None
    step, final = functions()
    kernel = lane_fold_kernel(step, final, lanes, **options)
    if kernel is not None and record is not None and cache.check(_library_path(kernel.symbol)) is None:
        derived.write_record(record, kernel.symbol.removeprefix("nspi_fold_"), kernel.symbol)
    return kernel, (step, final)


def _library_path(symbol: str) -> Path:
    return cache_dir() / f"{symbol}.so"


def _load(key: str, lib_path: Path) -> ctypes.CDLL:
    with _lock:
        known = _loaded.get(key)
    if known is not None:
        return known
    lib = ctypes.CDLL(str(lib_path))
    with _lock:
        _loaded[key] = lib
    return lib


def _follow(record: Path, lanes: int, options: dict) -> LaneKernel | None:
    """The verified kernel a record names, loaded; None if there is no usable one."""
    entry = derived.read_record(record)
    if entry is None or not entry[1].startswith("nspi_fold_"):
        return None
    key, symbol = entry
    lib_path = _library_path(symbol)
    if cache.check(lib_path) is not None:
        return None
    try:
        lib = _load(key, lib_path)
    except OSError:
        return None
    return LaneKernel(lib, symbol, lanes, bool(options.get("philox") or options.get("philox4x32")))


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
