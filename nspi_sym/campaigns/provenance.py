"""Provenance of a result: the software versions and the machine that produced it."""

from __future__ import annotations

import os
import platform
import sys

import numpy as np


def versions() -> dict:
    """Versions of the software that produced a result."""
    import casadi
    import matplotlib

    from .. import __version__

    out = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "casadi": casadi.__version__,
        "matplotlib": matplotlib.__version__,
        "nspi_sym": __version__,
    }
    try:
        import scipy

        out["scipy"] = scipy.__version__
    except ImportError:  # pragma: no cover - scipy is a dependency
        pass
    return out


def machine() -> dict:
    """The machine a campaign ran on (no user or network identifiers beyond the host name)."""
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "python_implementation": platform.python_implementation(),
        "executable": sys.executable,
    }
