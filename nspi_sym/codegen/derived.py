"""Compiled functions found in the cache by what they are derived from, before deriving them.

:func:`~.compile.compile_function` keys a library by the function's own serialisation, so the
function has to be derived before the cache can be asked. For some functions the derivation is
most of a cached run: iLQR's backward pass on ``panda-reach`` differentiates the dynamics and
costs, unrolls a box QP and serialises a function of about 3.7·10⁵ instructions, about 1 s of
Python and CasADi before a 10 ms library load. :func:`compile_derived` keys the library instead by
a *recipe*: bytes that determine the derived function completely (typically the serialisation
of the derivation's inputs, its parameters and the source code of the module that derives it,
:func:`module_source`). A small record ``nspi_recipe_<hash>.json`` in the cache, written once the
library has been built and published, names the library and the function; a later process whose
recipe hashes the same loads that library, verified as every cached library is
(:mod:`.cache`), without deriving anything.

The hash also covers what the library key covers besides the function (the flags, the source
of the modules whose rules turn a function into a library, CasADi's version, the compiler and
CPU), and the record names the library by its key, so a record is only followed to a library
built for this toolchain under these rules. A recipe that misses an input of the
derivation could hand back a library of other inputs: recipes therefore hash inputs as
serialised CasADi expressions (exact) and the deriving code as whole source files, not a
version number someone must remember to bump.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path

import casadi as ca

from . import compile, units
from .background import compile_later

RECORD_PREFIX = "nspi_recipe_"


def module_source(module) -> bytes:
    """The source file of ``module`` (bytes), for a recipe: any edit of it changes the recipe."""
    return Path(module.__file__).read_bytes()


def recipe_key(recipe: bytes, flags) -> str:
    """Hash of ``recipe`` with what a library depends on besides its function (see
    :func:`.compile.function_key`)."""
    h = hashlib.sha256()
    h.update(recipe)
    h.update(repr(tuple(flags)).encode())
    # the rules that turn a function into a library (flags by size, pieces, units): their code
    h.update(module_source(compile))
    h.update(module_source(units))
    h.update(ca.__version__.encode())
    h.update(compile.toolchain_identity(compile.find_compiler()).encode())
    return h.hexdigest()[:24]


def record_path(key: str) -> Path:
    return compile.cache_dir() / f"{RECORD_PREFIX}{key}.json"


def compile_derived(recipe: bytes, derive: Callable[[], ca.Function], flags=compile.DEFAULT_FLAGS) -> compile.Compiling:
    """:func:`~.background.compile_later` of ``derive()``, or, when a library was built before for
    the same ``recipe`` (bytes that determine ``derive()`` completely), that library, loaded
    without calling ``derive``. The returned :class:`~.compile.Compiling`'s ``symbolic`` is then
    the loaded function (same inputs, outputs and name as ``derive()``'s)."""
    if os.environ.get("NSPI_SYM_NO_COMPILE") == "1" or compile.find_compiler() is None:
        return compile_later(derive(), flags)
    key = recipe_key(recipe, flags)
    record = record_path(key)
    found = _follow(record)
    if found is not None:
        done: Future = Future()
        done.set_result(found)
        return compile.Compiling(found, done)
    pending = compile_later(derive(), flags)
    if pending.key is None:
        return pending
    recorded: Future = Future()  # done once the record is written too

    def finish(built: Future) -> None:
        if built.exception() is not None:
            recorded.set_exception(built.exception())
            return
        write_record(record, pending.key, pending.symbolic.name())
        recorded.set_result(built.result())

    pending.add_done_callback(finish)
    return compile.Compiling(pending.symbolic, recorded, pending.key)


def _follow(record: Path) -> ca.Function | None:
    """The verified library a record names, loaded; None if there is no usable one."""
    entry = read_record(record)
    return None if entry is None else compile.load_cached(*entry)


def read_record(record: Path) -> tuple[str, str] | None:
    """(key, function) of a record, or None if it is absent or unreadable."""
    try:
        entry = json.loads(record.read_text(encoding="utf-8"))
        return str(entry["key"]), str(entry["function"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def write_record(record: Path, key: str, name: str) -> None:
    """Write the record atomically (a reader sees the whole record or none)."""
    tmp = record.with_name(f".{record.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump({"key": key, "function": name}, fh)
        os.replace(tmp, record)
    except OSError:
        pass  # an unwritable cache: the next run derives again, which is only slower
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
