"""The test suite's own layout: folders mirror the package, test files import no other test file,
stay of a readable size and have unique names, the ``slow`` marker is registered, and nspi_sym's
deprecation warnings are errors.

``tests/<name>/`` holds the tests of ``nspi_sym/<name>/``; ``tests/core/`` those of the core
modules at the package's top (``nspi_sym/system.py`` ... ``nspi_sym/simulate.py``);
``tests/benchmarks/`` those of ``benchmarks/``; ``tests/`` itself the cross-cutting ones.
Helpers that several test files share live in ``tests/support/``, data files in ``tests/data/``.
"""

from __future__ import annotations

import ast
import tomllib
import warnings

import pytest

from nspi_sym.errors import NspiDeprecationWarning
from support import ROOT

TESTS = ROOT / "tests"
SUBPACKAGES = {p.parent.name for p in (ROOT / "nspi_sym").glob("*/__init__.py")}
FOLDERS = SUBPACKAGES | {"core", "benchmarks"}
NOT_TESTS = {"support", "data", "__pycache__"}
MAX_LINES = 550
TEST_FILES = sorted(p for p in TESTS.rglob("test_*.py") if not NOT_TESTS & set(p.relative_to(TESTS).parts))


def test_every_test_folder_mirrors_the_package():
    bad = [
        str(p.relative_to(ROOT))
        for p in TEST_FILES
        if len(p.relative_to(TESTS).parts) > 2 or (p.parent != TESTS and p.parent.name not in FOLDERS)
    ]
    assert not bad, f"test files outside tests/<subpackage>/, tests/core/, tests/benchmarks/ or tests/: {bad}"


def test_test_file_names_are_unique():
    names = [p.name for p in TEST_FILES]
    assert len(names) == len(set(names)), "two test files share a name (pytest imports them by name)"


@pytest.mark.parametrize("path", TEST_FILES, ids=lambda p: str(p.relative_to(TESTS)))
def test_a_test_file_imports_no_other_test_file_and_stays_readable(path):
    text = path.read_text(encoding="utf-8")
    lines = text.count("\n")
    assert lines <= MAX_LINES, f"{path.relative_to(ROOT)} has {lines} lines; split it by concern"
    imported = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            imported += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            imported.append(node.module)
    bad = [name for name in imported if name.split(".")[0].startswith(("test_", "conftest"))]
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}; shared helpers belong in tests/support/"


def test_the_slow_marker_is_registered():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    markers = config["tool"]["pytest"]["ini_options"]["markers"]
    assert any(m.startswith("slow:") for m in markers)
    assert "--strict-markers" in config["tool"]["pytest"]["ini_options"]["addopts"]


def test_nspi_sym_deprecations_are_errors_in_the_suite():
    """nspi_sym warns of every deprecated spelling with its NspiDeprecationWarning, and the suite's
    filterwarnings turns that into an error: a test that calls a deprecated spelling fails unless
    it expects the warning (``pytest.warns``), so the tests keep to the current API."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "error::nspi_sym.errors.NspiDeprecationWarning" in config["tool"]["pytest"]["ini_options"]["filterwarnings"]
    with pytest.raises(NspiDeprecationWarning):
        warnings.warn("f(old=...) is deprecated; use f(new=...)", NspiDeprecationWarning, stacklevel=1)
    bare = [
        f"{path.relative_to(ROOT)}:{node.lineno}"
        for path in sorted((ROOT / "nspi_sym").rglob("*.py"))
        if path.name != "errors.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
        if isinstance(node, ast.Name) and node.id == "DeprecationWarning"
    ]
    assert not bare, f"warn with nspi_sym.errors.NspiDeprecationWarning, not DeprecationWarning: {bare}"
