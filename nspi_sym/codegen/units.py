"""Building a shared library from CasADi's generated C in several translation units, in parallel.

GCC's optimisation time and memory grow faster than linearly with the size of one C function,
and CasADi writes each SX function as one C function: iLQR's backward step on ``panda-reach``
is one function of about 3.7·10⁵ statements (9 MB of C), for which GCC needs minutes and
gigabytes even at -O1. :func:`split_units` cuts such a function into pieces of
:data:`PIECE_STATEMENTS` statements, each its own C function, and puts the pieces into
translation units of about :data:`UNIT_STATEMENTS` statements; :func:`build_library` compiles
the units at once (one compiler process per CPU) and links them. Compile time is then linear
in the size of the code, and the units build side by side.

The pieces run the function's statements in their order and with its operations: CasADi's
local work variables ``a0000 ...`` become the entries ``A[0] ...`` of one array that the
function passes to its pieces, so the code computes what the single function computed,
operation for operation. Only straight-line SX code is split (every statement an assignment
or ``if (res[i]!=0) res[i][j]=a...;``); anything else is compiled as CasADi wrote it.

Lane code (:mod:`.lane_source`) is already written as a chain of small segment functions;
:func:`split_segments` spreads them over units of about equal cost (their instruction loops),
unchanged, so it too builds on every CPU.

Every compiler process of this Python process, whichever library it belongs to, takes one of
:func:`build_jobs` slots (:func:`compiler_slot`): libraries built side by side (in background
threads, :func:`nspi_sym.codegen.background.compile_later`) share the CPUs instead of
oversubscribing them, and a free slot goes to the costliest waiting unit first (longest job
first), so the last unit to finish is a small one.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import os
import re
import subprocess
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from ..errors import CompileError

SPLIT_STATEMENTS = 100_000  # functions with more statements than this are split
PIECE_STATEMENTS = 2_000  # statements per piece (one C function)
UNIT_STATEMENTS = 40_000  # statements per translation unit

_FUNCTION = re.compile(
    r"^static int (casadi_f\d+)\(const casadi_real\*\* arg, casadi_real\*\* res, "
    r"casadi_int\* iw, casadi_real\* w, int mem\) \{$"
)
_DECLARATION = re.compile(r"^  casadi_real a\d+(, a\d+)*;$")
_STATEMENT = re.compile(r"^  (a\d+=[^{};]*|if \(res\[\d+\]!=0\) res\[\d+\]\[\d+\]=a\d+);$")
_VARIABLE = re.compile(r"\ba(\d+)\b")
_SEGMENT = re.compile(r"^static __attribute__\(\(noinline\)\) void (\w+)\((.*)\) \{$")
UNIT_SEGMENTS = 24  # lane code of more segment functions than this is built in several units ...
UNIT_LOOPS = 2_000  # ... of about this many instruction loops each (about 1.2 s at the lane flags)
_LOOP = '_Pragma("omp simd")'  # one per instruction of lane code
_PIECE_ARGS = "(casadi_real* restrict A, const casadi_real** restrict arg, casadi_real** restrict res)"
_HIDDEN = '__attribute__((visibility("hidden"))) void '


def split_units(source: str, prefix: str, split: int | None = None) -> tuple[str, list[str]]:
    """(main unit, other units) of CasADi's generated ``source``; no other units if no function
    has more than ``split`` (default :data:`SPLIT_STATEMENTS`) statements.

    The other units hold the pieces, named ``{prefix}{function}_{k}``, after the part of
    ``source`` that precedes its first function (macros, helpers, constants; without the
    exported entry points), which each unit compiles under its own symbol prefix
    (:func:`unit_defines`).
    """
    split = SPLIT_STATEMENTS if split is None else split
    lines = source.split("\n")
    first = next((i for i, line in enumerate(lines) if _FUNCTION.match(line)), None)
    if first is None:
        return source, []
    main: list[str] = []
    units: list[list[str]] = []
    unit: list[str] = []
    size = 0
    i = 0
    while i < len(lines):
        match = _FUNCTION.match(lines[i])
        if not match:
            main.append(lines[i])
            i += 1
            continue
        end = lines.index("}", i)
        body = lines[i + 1 : end]
        n_decl = next((k for k, line in enumerate(body) if not line.startswith("  casadi_real ")), len(body))
        decls, statements = body[:n_decl], body[n_decl:]
        if not (
            len(statements) - 1 > split
            and statements[-1] == "  return 0;"
            and all(_DECLARATION.match(line) for line in decls)
            and all(_STATEMENT.match(line) for line in statements[:-1])
        ):
            main.extend(lines[i : end + 1])
            i = end + 1
            continue
        n_vars = 1 + max(int(v) for line in decls for v in _VARIABLE.findall(line))
        statements = statements[:-1]
        names = []
        for k in range(0, len(statements), PIECE_STATEMENTS):
            name = f"{prefix}{match.group(1)}_{k // PIECE_STATEMENTS}"
            names.append(name)
            piece = [
                _VARIABLE.sub(lambda v: f"A[{int(v.group(1))}]", line) for line in statements[k : k + PIECE_STATEMENTS]
            ]
            unit.append(f"{_HIDDEN}{name}{_PIECE_ARGS} {{\n" + "\n".join(piece) + "\n}")
            size += len(piece)
            if size >= UNIT_STATEMENTS:
                units.append(unit)
                unit, size = [], 0
        main.extend(f"{_HIDDEN}{name}{_PIECE_ARGS};" for name in names)
        main.append(lines[i])
        main.append(f"  casadi_real A[{n_vars}];")
        main.extend(f"  {name}(A, arg, res);" for name in names)
        main.extend(["  return 0;", "}"])
        i = end + 1
    if unit:
        units.append(unit)
    if not units:
        return source, []
    preamble, exported = [], False
    for line in lines[:first]:
        exported = exported or line.startswith("CASADI_SYMBOL_EXPORT")
        if not exported:
            preamble.append(line)
        elif line == "}":
            exported = False
    head = "\n".join(preamble)
    return "\n".join(main), [head + "\n" + "\n".join(u) + "\n" for u in units]


def split_segments(source: str) -> tuple[str, list[str]]:
    """(main unit, other units) of lane code (:mod:`.lane_source`): its segment functions
    (``static __attribute__((noinline))``, called once each per step) go, in their order, into
    units of about equal cost (:func:`balanced_cuts` of their instruction loops, about
    :data:`UNIT_LOOPS` per unit) that begin with the code's header (declarations and inline
    helpers); the main unit keeps the header, their prototypes and the kernel. No other units
    if the code has at most :data:`UNIT_SEGMENTS` segments.

    Neither where the cuts fall nor whether the code is cut at all changes a bit: lane code is
    compiled without contracting products into multiply-adds (:data:`~.lanes.LANE_FLAGS`), so
    each unit computes its instructions' own operations (the two-agents PI kernel, 3 segments,
    gives the same inputs whole and in units). Whether to cut is decided by the number of
    segments, and the cut code's cache key names that rule."""
    lines = source.split("\n")
    starts = [i for i, line in enumerate(lines) if _SEGMENT.match(line)]
    if not starts:
        return source, []
    head = "\n".join(lines[: starts[0]])
    main = lines[: starts[0]]
    definitions, costs = [], []
    i = starts[0]
    while i < len(lines):
        match = _SEGMENT.match(lines[i])
        if not match:
            main.append(lines[i])
            i += 1
            continue
        end = lines.index("}", i)
        signature = f"{_HIDDEN}{match.group(1)}({match.group(2)})"
        main.append(signature + ";")
        definitions.append("\n".join([signature + " {", *lines[i + 1 : end + 1]]))
        costs.append(max(1, sum(line.count(_LOOP) for line in lines[i + 1 : end])))
        i = end + 1
    if len(definitions) <= UNIT_SEGMENTS:
        return source, []
    bounds = balanced_cuts(costs, -(-sum(costs) // UNIT_LOOPS))
    parts = [definitions[a:b] for a, b in itertools.pairwise(bounds)]
    return "\n".join(main), [head + "\n" + "\n".join(part) + "\n" for part in parts]


def balanced_cuts(costs: list[int], n: int) -> list[int]:
    """Boundaries 0 = b₀ < b₁ < ... = len(costs) of at most ``n`` runs of consecutive items whose
    costs sum to about total/n each: run k ends at the first item where the running sum reaches
    (k + 1)·total/n (or later, by one item, if that is closer)."""
    total = sum(costs)
    n = max(1, min(n, len(costs)))
    bounds, acc = [0], 0
    for i, cost in enumerate(costs):
        goal = len(bounds) * total / n
        if acc + cost >= goal and len(bounds) < n and i > bounds[-1]:
            # end the run before item i or after it, whichever lands nearer the goal
            cut = i if goal - acc <= acc + cost - goal else i + 1
            if cut > bounds[-1] and cut < len(costs):
                bounds.append(cut)
        acc += cost
    bounds.append(len(costs))
    return bounds


def unit_defines(prefix: str, k: int, lane_code: bool = False) -> list[str]:
    """Compiler options of unit k ≥ 1: hidden symbols and, in CasADi's code, the unit's own
    prefix for CasADi's internal symbols (each unit has its copy of the helpers)."""
    if lane_code:
        return ["-fvisibility=hidden"]
    return ["-DCASADI_CODEGEN_PREFIX", f"-DCODEGEN_PREFIX={prefix}u{k}_", "-fvisibility=hidden"]


def build_jobs() -> int:
    """Compiler processes run at once: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


class _Slots:
    """At most n holders at once; a freed slot goes to the waiter of the highest cost (ties:
    the earliest)."""

    def __init__(self, n: int):
        self.n = n
        self._free = n
        self._waiting: list[tuple[float, int]] = []
        self._order = itertools.count()
        self._cond = threading.Condition()

    @contextlib.contextmanager
    def hold(self, cost: float):
        with self._cond:
            ticket = (-float(cost), next(self._order))
            heapq.heappush(self._waiting, ticket)
            while not (self._free and self._waiting[0] == ticket):
                self._cond.wait()
            heapq.heappop(self._waiting)
            self._free -= 1
            self._cond.notify_all()  # another free slot may now go to the next waiter
        try:
            yield
        finally:
            with self._cond:
                self._free += 1
                self._cond.notify_all()


_slots: _Slots | None = None
_slots_lock = threading.Lock()


def compiler_slot(cost: float):
    """Context holding one of this process's :func:`build_jobs` compiler slots (waits for one);
    ``cost`` (e.g. bytes of C) orders the waiters, costliest first."""
    global _slots
    with _slots_lock:
        if _slots is None or _slots.n != build_jobs():
            _slots = _Slots(build_jobs())
        slots = _slots
    return slots.hold(cost)


def build_library(
    src: Path,
    out: Path,
    compiler: str,
    flags,
    what: str,
    split: int | None = None,
    libs=("-lm",),
) -> None:
    """Compile the C file ``src`` (CasADi's or lane code) into the shared library ``out`` with
    ``flags`` and ``libs``: one compiler call, or units compiled in parallel and linked (CasADi
    functions over ``split`` statements, lane code of many segments). Raises CompileError with
    the compiler's message."""
    prefix = f"{out.stem}_"
    text = src.read_text(encoding="utf-8")
    main, parts = split_units(text, prefix, split)
    lane_code = not parts
    if lane_code:
        main, parts = split_segments(text)
    flags = list(flags)

    def run(cmd, cost: float = 0.0):
        with compiler_slot(cost):
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0 and "-march=native" in cmd:
                # some compilers (or emulated CPUs) reject -march=native; retry portably
                cmd = [c for c in cmd if c != "-march=native"]
                proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise CompileError(
                f"compiling {what} failed with {' '.join(cmd[:3])}...:\n{proc.stderr[-2000:]}\n"
                f"set NSPI_SYM_NO_COMPILE=1 to use CasADi's interpreted evaluation instead"
            )

    # -pipe: the assembler reads the compiler's output as it is written (no temporary file, the
    # same object)
    flags = [*flags, "-pipe"]
    if not parts:
        run([compiler, *flags, "-fPIC", "-shared", str(src), "-o", str(out), *libs], len(text))
        return
    sources = [src.with_name(f"{src.stem}_main.c")] + [
        src.with_name(f"{src.stem}_u{k}.c") for k in range(1, len(parts) + 1)
    ]
    for path, text in zip(sources, [main, *parts]):
        path.write_text(text, encoding="utf-8")
    objects = [path.with_suffix(".o") for path in sources]
    commands = [
        [compiler, *flags, "-fPIC", "-c", *(unit_defines(prefix, k, lane_code) if k else []), str(path), "-o", str(obj)]
        for k, (path, obj) in enumerate(zip(sources, objects))
    ]
    costs = [len(t) for t in (main, *parts)]
    # one thread per unit: the slots decide how many compile at once and in which order
    with ThreadPoolExecutor(max_workers=len(commands)) as pool:
        list(pool.map(run, commands, costs))  # re-raises the first failure
    run([compiler, "-shared", *map(str, objects), "-o", str(out), *libs], float("inf"))  # short: first in line
