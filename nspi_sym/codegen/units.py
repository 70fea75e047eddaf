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
:func:`split_segments` spreads them over units, unchanged, so it too builds on every CPU.
"""

from __future__ import annotations

import os
import re
import subprocess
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
UNIT_SEGMENTS = 24  # lane code: segment functions per translation unit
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
    (``static __attribute__((noinline))``, called once each per step) go, :data:`UNIT_SEGMENTS`
    at a time, into units that begin with the code's header (declarations and inline helpers);
    the main unit keeps the header, their prototypes and the kernel. No other units if the code
    has at most :data:`UNIT_SEGMENTS` segments."""
    lines = source.split("\n")
    starts = [i for i, line in enumerate(lines) if _SEGMENT.match(line)]
    if len(starts) <= UNIT_SEGMENTS:
        return source, []
    head = "\n".join(lines[: starts[0]])
    main = lines[: starts[0]]
    definitions = []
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
        i = end + 1
    parts = [definitions[k : k + UNIT_SEGMENTS] for k in range(0, len(definitions), UNIT_SEGMENTS)]
    return "\n".join(main), [head + "\n" + "\n".join(part) + "\n" for part in parts]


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


def build_library(
    src: Path, out: Path, compiler: str, flags, what: str, split: int | None = None, libs=("-lm",)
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

    def run(cmd):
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

    if not parts:
        run([compiler, *flags, "-fPIC", "-shared", str(src), "-o", str(out), *libs])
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
    with ThreadPoolExecutor(max_workers=min(build_jobs(), len(commands))) as pool:
        list(pool.map(run, commands))  # re-raises the first failure
    run([compiler, "-shared", *map(str, objects), "-o", str(out), *libs])
