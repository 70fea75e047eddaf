"""The on-disk library cache's integrity: publish a built library, verify it before loading.

Every cached library ``NAME.so`` has a checksum file ``NAME.so.sha256`` (JSON: size in bytes
and SHA-256 of the library). Protocol:

* a builder holds an exclusive lock on ``NAME.so.lock`` (``fcntl.flock``), so two processes
  never build or repair one entry at once; it writes the library to a temporary name, fsyncs
  it, renames it into place (``os.replace``: atomic), then writes the checksum file the same
  way, last;
* a reader loads ``NAME.so`` only if its checksum file parses and the library has that size and
  hash (:func:`check`). A library without a valid checksum file is treated as absent: it is
  either being published right now or was written by an older version, and either way it is
  rebuilt (under the lock) rather than trusted. A library whose bytes differ from its checksum
  (truncated, patched, a full disk) is reported once (:func:`warn_damaged`) and rebuilt.

Readers therefore only ever load complete files that some builder vouched for, and a damaged
cache repairs itself on the next run; rebuilding compiles the same source with the same flags,
so the numbers are the same as before the damage.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import warnings
from collections.abc import Callable
from pathlib import Path

from ..errors import CompileError

CHECKSUM_SUFFIX = ".sha256"


def checksum_path(lib: Path) -> Path:
    return lib.with_name(lib.name + CHECKSUM_SUFFIX)


def _digest(path: Path) -> tuple[int, str]:
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return size, h.hexdigest()


def check(lib: Path) -> str | None:
    """None if ``lib`` may be loaded, else why not: "absent", "no checksum" or "damaged: ..."."""
    if not lib.exists():
        return "absent"
    try:
        record = json.loads(checksum_path(lib).read_text(encoding="utf-8"))
        size, digest = int(record["bytes"]), str(record["sha256"])
    except (OSError, ValueError, KeyError, TypeError):
        return "no checksum"
    try:
        got_size, got_digest = _digest(lib)
    except OSError as exc:
        return f"damaged: unreadable ({exc})"
    if got_size != size:
        return f"damaged: {got_size} bytes, its checksum file says {size}"
    if got_digest != digest:
        return "damaged: SHA-256 differs from its checksum file"
    return None


def _fsync_dir(directory: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def publish(built: Path, lib: Path) -> None:
    """Move the finished library ``built`` to ``lib``, then write its checksum file (last)."""
    with open(built, "rb") as fh:
        os.fsync(fh.fileno())
    size, digest = _digest(built)
    os.replace(built, lib)
    target = checksum_path(lib)
    tmp = target.with_name(f".{target.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump({"bytes": size, "sha256": digest, "file": lib.name}, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    _fsync_dir(lib.parent)


@contextlib.contextmanager
def build_lock(lib: Path):
    """Exclusive lock on the cache entry ``lib`` (blocks until other builders are done)."""
    import fcntl

    fh = open(lib.with_name(lib.name + ".lock"), "a+")
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        yield
    finally:
        fh.close()


def warn_damaged(lib: Path, why: str, stacklevel: int = 3) -> None:
    warnings.warn(
        f"nspi_sym: the cached library {lib} is {why}; rebuilding it",
        RuntimeWarning,
        stacklevel=stacklevel,
    )


def ensure(lib: Path, build: Callable[[], bool]) -> bool:
    """Make ``lib`` a verified library, building it with ``build()`` if it is not one.

    ``build()`` must publish the library with :func:`publish` and return True, or return False
    if it could not be built. A damaged library gives one warning. Returns whether ``lib`` is
    now verified.
    """
    why = check(lib)
    if why is None:
        return True
    with build_lock(lib):
        why = check(lib)  # another process may have built or repaired it while we waited
        if why is None:
            return True
        if why.startswith("damaged"):
            warn_damaged(lib, why)
        # The damaged file stays until the rebuilt one replaces it: a process that has it mapped
        # keeps its (unlinked) copy, and a reader finds no valid checksum for it meanwhile.
        try:
            built = bool(build())
        except OSError as exc:  # a full disk or a read-only cache: nothing half-written is ever trusted
            raise CompileError(
                f"writing the cached library {lib} failed ({type(exc).__name__}: {exc}); free space in "
                f"{lib.parent} or point NSPI_SYM_CACHE at a writable directory"
            ) from None
        return built and check(lib) is None
