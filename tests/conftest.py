"""Fixtures shared by test modules."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="module")
def interpreted():
    """NSPI_SYM_NO_COMPILE=1 for a module: CasADi's interpreter instead of compiled C (large
    robot hierarchies compile for longer than their reduced tests run)."""
    old = os.environ.get("NSPI_SYM_NO_COMPILE")
    os.environ["NSPI_SYM_NO_COMPILE"] = "1"
    yield
    if old is None:
        del os.environ["NSPI_SYM_NO_COMPILE"]
    else:
        os.environ["NSPI_SYM_NO_COMPILE"] = old
