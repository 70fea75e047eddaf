"""What an export writes is read from the hierarchy: level exporters by controller class, the deprecated call."""

from __future__ import annotations

import pytest

import nspi_sym as ns
from nspi_sym import scenarios
from nspi_sym.controllers.base import ExternalController
from nspi_sym.deploy import KINDS, LEVEL_EXPORTERS, export, export_kind
from nspi_sym.deploy.levels import exporter_of

TINY = {"T": 0.2}


def setup_of(kind: str, **overrides):
    return scenarios.get("single-agent").build(kind, {**TINY, **overrides})


def test_the_hierarchy_says_what_it_exports_as():
    assert KINDS == ("pd", "pi", "ilqr")
    for kind in KINDS:
        assert export_kind(setup_of(kind).hierarchy) == kind


def test_the_new_call_writes_the_level_of_the_hierarchy(tmp_path):
    setup = setup_of("pi", **{"pi.samples": 64})
    out = export(setup.hierarchy, tmp_path / "c", x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)
    assert (out / "nspi_level_pi.c").exists() and not (out / "nspi_level_none.c").exists()
    assert "#define NSPI_PI_SAMPLES 64" in (out / "nspi_model.h").read_text()


def test_the_old_call_warns_and_writes_the_same_project(tmp_path):
    setup = setup_of("pd")
    new = export(setup.hierarchy, tmp_path / "new", x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)
    with pytest.warns(DeprecationWarning, match=r"call export\(hierarchy, out_dir, \.\.\.\)"):
        old = export(setup.hierarchy, "pd", tmp_path / "old", x0=setup.x0, T=setup.T, dt=setup.dt, params=setup.params)
    for name in ("nspi_model.h", "nspi_model.c", "nspi_generated.c", "Makefile"):
        assert (old / name).read_text() == (new / name).read_text()


def test_the_old_call_checks_its_controller_against_the_hierarchy(tmp_path):
    setup = setup_of("ilqr")
    with pytest.warns(DeprecationWarning), pytest.raises(ns.ConfigError, match="controlled by ILQR.*exports as 'ilqr'"):
        export(setup.hierarchy, "pi", tmp_path, x0=setup.x0, T=setup.T, dt=setup.dt)


def test_a_subclass_exports_as_its_base_and_an_unknown_controller_is_refused(tmp_path):
    class MyPathIntegral(ns.PathIntegral):
        pass

    assert exporter_of(object.__new__(MyPathIntegral)) is LEVEL_EXPORTERS[ns.PathIntegral]

    class Planner(ExternalController):
        pass

    system = ns.models.unicycle()
    h = ns.Hierarchy(system, [(ns.tasks.position(system, target=(1.0, 0.0)), Planner())])
    with pytest.raises(ns.ConfigError, match="Planner, which has no level exporter.*PathIntegral \\('pi'\\)"):
        export(h, tmp_path, x0=[0, 0, 1, 0], T=0.1, dt=0.01)
    assert not any(tmp_path.iterdir())


def test_too_many_positional_arguments_are_refused(tmp_path):
    setup = setup_of("pd")
    with pytest.raises(TypeError, match="takes \\(hierarchy, out_dir\\)"):
        export(setup.hierarchy, "pd", tmp_path, "extra", x0=setup.x0, T=setup.T, dt=setup.dt)
