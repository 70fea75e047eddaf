"""Can a campaign write its output folder? Checked before anything is written.

:func:`check_out_directory` turns the ways ``--out`` can be unusable into one
:class:`~nspi_sym.errors.ConfigError` that names the path and the cause: a parent that is a
file, a folder this process may not create or write into (permissions, a read-only mount), a
virtual file system (``/proc``, ``/sys``) where no regular file can be made.
"""

from __future__ import annotations

import errno
import shutil
import tempfile
from pathlib import Path

from ..errors import ConfigError


def check_out_directory(path) -> None:
    """Raise a :class:`ConfigError` unless a campaign can create and write ``path``.

    The nearest existing ancestor (``path`` itself if it exists) must be a directory in which
    this process can create a directory: that is tried with a temporary one, removed at once,
    so permissions, read-only mounts and virtual file systems all give the same clear error.
    """
    root = Path(path)
    if root.exists() and not root.is_dir():
        raise ConfigError(f"--out {root} exists and is not a directory; choose a directory")
    existing = root.absolute()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ConfigError(
            f"--out {root}: {existing} is a file, so no directory can be created under it; choose another --out"
        )
    try:
        probe = tempfile.mkdtemp(prefix=".nspi-write-test-", dir=existing)
    except OSError as exc:
        cause = {
            errno.EACCES: "permission denied",
            errno.EPERM: "operation not permitted",
            errno.EROFS: "a read-only file system",
            errno.ENOSPC: "no space left on the device",
            errno.ENOENT: "it refuses new entries: a virtual file system such as /proc?",
        }.get(exc.errno, exc.strerror or type(exc).__name__)
        raise ConfigError(
            f"--out {root}: cannot create files in {existing} ({cause}); choose a directory you can write"
        ) from None
    shutil.rmtree(probe, ignore_errors=True)
