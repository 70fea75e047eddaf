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

A function that :func:`~.compile.compile_function` is handed (not derived through
:func:`compile_derived`) can carry its recipe too (:func:`attach_recipe`): the function is then
built (cheap) but its library is found by the recipe's record instead of by its serialisation
(for the whole-body control function of ``humanoid-reach``, 4·10⁵ instructions, 0.45 s). The
record also holds the function's name and instruction count, compared with the function in hand
before the record is followed. The recipe of a whole build (:func:`build_recipe`) is what
determines a scenario's hierarchy: the source of every file of the package, the arguments of the
build and the data files it read (URDF texts, noted by their readers with :func:`note_input`
while :func:`recording_inputs` is open), with the versions of Python and NumPy. A function
compiled in the middle of such a build (a rollout model's input map) has the recipe of what the
build has done so far (:func:`recipe_so_far`): the data it depends on was read before it was made.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import json
import os
import platform
import sys
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path

import casadi as ca
import numpy as np

from . import compile, units
from .background import compile_later

RECORD_PREFIX = "nspi_recipe_"


class _Recording:
    """A build being recorded: its recipe before any data was read (None: not covered), the
    digests of the data read so far, how often each tag asked for its recipe so far, the
    recording around it (whose build reads what this one reads)."""

    def __init__(self, prefix: bytes | None, outer: _Recording | None):
        self.prefix, self.outer = prefix, outer
        self.read: list[bytes] = []
        self.tags: dict[str, int] = {}


_recording: contextvars.ContextVar[_Recording | None] = contextvars.ContextVar("nspi_sym_build", default=None)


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


def _record_instructions(record: Path) -> int | None:
    """The instruction count a record holds (:func:`write_record`'s ``instructions``), or None."""
    try:
        return int(json.loads(record.read_text(encoding="utf-8"))["instructions"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def write_record(record: Path, key: str, name: str, instructions: int | None = None) -> None:
    """Write the record atomically (a reader sees the whole record or none); ``instructions``,
    the function's instruction count, is checked by :meth:`Recipe.follow`."""
    tmp = record.with_name(f".{record.name}.tmp-{os.getpid()}")
    entry: dict = {"key": key, "function": name}
    if instructions is not None:
        entry["instructions"] = instructions
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(entry, fh)
        os.replace(tmp, record)
    except OSError:
        pass  # an unwritable cache: the next run derives again, which is only slower
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def attach_recipe(fn: ca.Function, recipe: bytes) -> ca.Function:
    """``fn`` marked as determined completely by ``recipe`` (bytes): :func:`~.compile.compile_function`
    and :func:`~.background.compile_later` then find its library by the recipe's record
    (:meth:`Recipe.follow`) without serialising ``fn``. A recipe that misses an input of ``fn``
    could hand back the library of another function: attach only recipes that cover everything
    ``fn`` is built from (:func:`build_recipe`). Returns ``fn``."""
    setattr(fn, compile.RECIPE_ATTRIBUTE, Recipe(bytes(recipe)))
    return fn


def recipe_of(fn: ca.Function) -> bytes | None:
    """The recipe :func:`attach_recipe` gave ``fn``, or None."""
    found = getattr(fn, compile.RECIPE_ATTRIBUTE, None)
    return None if found is None else found.recipe


def _instructions(fn: ca.Function) -> int:
    return int(fn.n_instructions()) if fn.is_a("SXFunction") else -1


class Recipe:
    """The recipe of a function in hand (:func:`attach_recipe`) and its record in the cache."""

    def __init__(self, recipe: bytes):
        self.recipe = recipe

    def follow(self, fn: ca.Function, flags) -> tuple[ca.Function, str] | None:
        """(the loaded library, its key) when the record names a verified library of a function
        with ``fn``'s name and instruction count; None otherwise (no record, a record of another
        function or of a missing or damaged library)."""
        record = record_path(recipe_key(self.recipe, flags))
        entry = read_record(record)
        if entry is None or entry[1] != fn.name() or _record_instructions(record) != _instructions(fn):
            return None
        found = compile.load_cached(*entry)
        return None if found is None else (found, entry[0])

    def remember(self, fn: ca.Function, flags, key: str) -> None:
        """Write the record naming ``fn``'s library ``key``."""
        write_record(record_path(recipe_key(self.recipe, flags)), key, fn.name(), _instructions(fn))


@contextlib.contextmanager
def recording_inputs(prefix: bytes | None = None):
    """Collect what readers of model data note (:func:`note_input`) while the block runs;
    yields the list of their SHA-256 digests, in the order read. ``prefix``: the recipe of the
    build before it read anything (:func:`build_recipe` with no inputs), for :func:`recipe_so_far`."""
    recording = _Recording(prefix, _recording.get())
    token = _recording.set(recording)
    try:
        yield recording.read
    finally:
        _recording.reset(token)


def note_input(data: bytes) -> None:
    """Called by every reader of a build's data files (the URDF parser) with the bytes it read:
    part of the recipe of the builds being recorded (:func:`recording_inputs`), if any."""
    recording = _recording.get()
    digest = hashlib.sha256(data).digest()
    while recording is not None:
        recording.read.append(digest)
        recording = recording.outer


def recipe_so_far(tag: str) -> bytes | None:
    """The recipe of a function a build makes while it is recorded (with a ``prefix``), for
    :func:`attach_recipe`: what the build has computed so far is determined by its recipe before
    it read anything and the data it has read since, and the function by ``tag`` (the caller's
    name for it) and how many functions of that tag the build made before. None outside such a
    recording."""
    recording = _recording.get()
    if recording is None or recording.prefix is None:
        return None
    n = recording.tags[tag] = recording.tags.get(tag, 0) + 1
    return b"|".join([recording.prefix, b"".join(recording.read), f"{tag} #{n}".encode()])


def package_source(root: Path) -> bytes:
    """SHA-256 of every file under ``root`` (a package's folder; its relative path and bytes,
    in sorted order, ``__pycache__`` left out): any edit of the package changes it."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            h.update(path.relative_to(root).as_posix().encode() + b"\0")
            h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.digest()


def _canonical(value) -> str | None:
    """An exact text of ``value`` (None, bool, int, float, str and lists, tuples and str-keyed
    dicts of them; floats by their shortest round-trip repr), or None for anything else."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return f"{type(value).__name__}:{value!r}"
    if isinstance(value, (list, tuple)):
        items = [_canonical(v) for v in value]
        return None if None in items else f"{type(value).__name__}[{','.join(items)}]"
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        items = [(k, _canonical(value[k])) for k in sorted(value)]
        return None if any(v is None for _, v in items) else "dict{" + ",".join(f"{k!r}:{v}" for k, v in items) + "}"
    return None


def build_recipe(what: str, arguments, root: Path, inputs: list[bytes]) -> bytes | None:
    """The recipe of a build by the code under ``root`` (a package's folder) from ``arguments``
    (plain values, :func:`_canonical`) and the data ``inputs`` it read (digests noted while
    :func:`recording_inputs` was open), with the versions of Python and NumPy; None when an
    argument has no exact text."""
    args = _canonical(arguments)
    if args is None:
        return None
    versions = (sys.version, np.__version__, platform.libc_ver())
    return b"|".join([what.encode(), args.encode(), package_source(root), b"".join(inputs), repr(versions).encode()])
