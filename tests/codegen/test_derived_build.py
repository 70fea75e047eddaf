"""A scenario build's compiled functions found by the build's recipe (nspi_sym.codegen.derived).

* an identical rebuild finds the control function's library by the recipe's record without
  serialising the function (in this process with the in-memory table cleared), and computes what
  the first build's library computes;
* a changed task parameter default, a changed structure (another projector) and a changed
  source file of the package each change the recipe, so the record is not followed: the function
  is found by its serialisation (the same library when the function is the same, a new one
  when it is not);
* a record of a function with another instruction count (a module changed while the process
  runs) is not followed;
* the recipe covers the URDF texts the build parses (an edited copy of panda-reach's URDF
  changes it), and a build function outside the package gets no recipe (its code is not
  covered);
* :func:`build_recipe` has no recipe for arguments without an exact text (an array);
* the closed-loop steps and the diagnostics of a build are found by its recipe too;
* a function made during a recorded build (a rollout model's input map) has the recipe of the
  build so far: the data read until then and the how-many-th function of its tag it is.
"""

from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pytest

from nspi_sym.campaigns import scenario as scenario_mod
from nspi_sym.codegen import compile as compile_mod
from nspi_sym.codegen.background import compile_later
from nspi_sym.codegen.compile import compile_function, find_compiler
from nspi_sym.codegen.derived import (
    RECORD_PREFIX,
    Recipe,
    build_recipe,
    note_input,
    package_source,
    recipe_of,
    recipe_so_far,
    recording_inputs,
)
from nspi_sym.controller import closed_loop_step_function
from nspi_sym.robots.urdf import parse_urdf
from nspi_sym.scenarios import get

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
URDF = """<robot name="one"><link name="base"/><link name="tip"/>
<joint name="j" type="revolute"><parent link="base"/><child link="tip"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""


def _records(cache):
    return sorted(cache.glob(f"{RECORD_PREFIX}*.json"))


def _control(overrides=None):
    return get("planar-arm").build("pd", overrides or {}).hierarchy.control_function()


def _no_serialising(monkeypatch):
    def refuse(fn, flags):
        raise AssertionError(f"{fn.name()} was serialised for its key")

    monkeypatch.setattr(compile_mod, "function_key", refuse)


def _point(fn):
    rng = np.random.default_rng(3)
    return [rng.uniform(-1, 1, fn.nnz_in(i)) for i in range(fn.n_in())]


def test_an_identical_rebuild_finds_the_library_by_the_recipe(empty_cache, monkeypatch):
    first = compile_function(_control())
    (record,) = _records(empty_cache)
    assert json.loads(record.read_text())["instructions"] == _control().n_instructions()
    monkeypatch.setattr(compile_mod, "_loaded", {})
    _no_serialising(monkeypatch)
    fn = _control()
    again = compile_function(fn)
    args = _point(fn)
    for a, b, c in zip(again(*args), first(*args), fn(*args)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        np.testing.assert_allclose(np.asarray(a), np.asarray(c), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    "change",
    [{"target": [1.1, 0.4]}, {"projector": "augmented"}],
    ids=["task parameter default", "structure"],
)
def test_a_changed_build_misses(empty_cache, monkeypatch, change):
    base = _control()
    compile_function(base)
    fn = _control(change)
    assert recipe_of(fn) != recipe_of(base)
    assert Recipe(recipe_of(fn)).follow(fn, compile_mod.DEFAULT_FLAGS) is None
    keys = []
    real = compile_mod.function_key
    monkeypatch.setattr(compile_mod, "function_key", lambda f, flags: keys.append(real(f, flags)) or keys[-1])
    compiled = compile_function(fn)
    same = fn.serialize() == base.serialize()
    assert len(keys) == 1 and (keys[0] == real(base, compile_mod.DEFAULT_FLAGS)) == same
    assert len(_records(empty_cache)) == 2  # the changed build's record, written once its library was found
    args = _point(fn)
    np.testing.assert_allclose(np.asarray(compiled(*args)[0]), np.asarray(fn(*args)[0]), rtol=1e-12, atol=1e-12)


def test_a_changed_source_file_misses(empty_cache, monkeypatch, tmp_path):
    fn = _control()
    compile_function(fn)
    copy = tmp_path / "nspi_sym"
    shutil.copytree(scenario_mod.PACKAGE_ROOT, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert package_source(copy) == package_source(scenario_mod.PACKAGE_ROOT)
    (copy / "linalg.py").write_text((copy / "linalg.py").read_text() + "\n# edited\n")
    assert package_source(copy) != package_source(scenario_mod.PACKAGE_ROOT)
    monkeypatch.setattr(scenario_mod, "PACKAGE_ROOT", copy)
    edited = _control()
    assert recipe_of(edited) != recipe_of(fn)
    assert Recipe(recipe_of(edited)).follow(edited, compile_mod.DEFAULT_FLAGS) is None


def test_a_record_of_another_function_is_not_followed(empty_cache, monkeypatch):
    fn = _control()
    compile_function(fn)
    (record,) = _records(empty_cache)
    entry = json.loads(record.read_text())
    record.write_text(json.dumps({**entry, "instructions": entry["instructions"] + 1}))
    monkeypatch.setattr(compile_mod, "_loaded", {})
    assert Recipe(recipe_of(fn)).follow(fn, compile_mod.DEFAULT_FLAGS) is None
    compile_function(_control())  # found by its serialisation; the record is written anew
    assert json.loads(record.read_text())["instructions"] == entry["instructions"]


def test_the_recipe_covers_the_urdf_texts_read(tmp_path):
    path = tmp_path / "one.urdf"
    path.write_text(URDF)
    with recording_inputs() as read:
        parse_urdf(str(path))
        parse_urdf(URDF.replace("-1", "-2"))
    assert read == [hashlib.sha256(URDF.encode()).digest(), hashlib.sha256(URDF.replace("-1", "-2").encode()).digest()]
    note_input(b"outside a recording: noted nowhere")
    root = scenario_mod.PACKAGE_ROOT
    assert build_recipe("b", {"a": 1.0}, root, read[:1]) != build_recipe("b", {"a": 1.0}, root, read[1:])


def test_a_build_function_outside_the_package_gets_no_recipe():
    arm = get("planar-arm")
    outside = scenario_mod.Scenario(
        "outside", "a copy built from here", arm.parameters, lambda v, c: arm.build_fn(v, c)
    )
    assert outside.build("pd").hierarchy.recipe is None
    assert arm.build("pd").hierarchy.recipe is not None


def test_arguments_without_an_exact_text_have_no_recipe():
    root = scenario_mod.PACKAGE_ROOT
    assert build_recipe("b", {"a": np.zeros(3)}, root, []) is None
    assert build_recipe("b", {"a": [1.0, (2, "x")]}, root, []) is not None
    assert build_recipe("b", {"a": 0.1}, root, []) != build_recipe("b", {"a": float(np.nextafter(0.1, 1))}, root, [])
    assert build_recipe("b", {"a": (1,)}, root, []) != build_recipe("b", {"a": [1]}, root, [])


def test_the_closed_loop_step_and_diagnostics_are_found_by_the_recipe(empty_cache, monkeypatch):
    def functions():
        h = get("planar-arm").build("pd").hierarchy
        return [closed_loop_step_function(h, "euler"), closed_loop_step_function(h, "rk4"), h.diagnostics_function()]

    first = [compile_later(fn).result() for fn in functions()]
    assert len(_records(empty_cache)) == 3
    monkeypatch.setattr(compile_mod, "_loaded", {})
    _no_serialising(monkeypatch)
    for fn, before in zip(functions(), first):
        again = compile_later(fn).result()
        args = _point(fn)
        for a, b in zip(again(*args), before(*args)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_a_function_made_during_a_build_has_the_recipe_of_the_build_so_far():
    assert recipe_so_far("map") is None  # no build recorded
    with recording_inputs(None):
        assert recipe_so_far("map") is None  # a build the recipe does not cover
    with recording_inputs(b"build") as read:
        first, second = recipe_so_far("map"), recipe_so_far("map")
        note_input(b"a URDF")
        after, other = recipe_so_far("map"), recipe_so_far("other map")
        with recording_inputs(b"inner build") as inner:
            note_input(b"another URDF")  # read for the inner build, and so for this one
        assert len(inner) == 1 and len(read) == 2
    assert len({first, second, after, other}) == 4
    with recording_inputs(b"build"):
        assert recipe_so_far("map") == first and recipe_so_far("map") == second
        note_input(b"a URDF")
        assert recipe_so_far("map") == after


def test_a_changed_urdf_file_changes_the_build_recipe(tmp_path, monkeypatch):
    from nspi_sym.errors import ConfigError
    from nspi_sym.scenarios import panda_reach

    try:
        robots = panda_reach.robots_directory()
    except ConfigError as exc:
        pytest.skip(f"{exc}")
    text = (robots / panda_reach.URDF).read_text()
    copy = tmp_path / panda_reach.URDF
    copy.parent.mkdir(parents=True)
    copy.write_text(text)
    monkeypatch.setattr(panda_reach, "robots_directory", lambda: tmp_path)
    same = get("panda-reach").build("pd").hierarchy.recipe
    copy.write_text(text.replace("<robot", "<!-- an edited copy --><robot", 1))
    edited = get("panda-reach").build("pd").hierarchy.recipe
    monkeypatch.undo()
    original = get("panda-reach").build("pd").hierarchy.recipe
    assert same == original and edited != original
