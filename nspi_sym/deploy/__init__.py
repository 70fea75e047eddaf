"""Export a controller designed in nspi_sym as a self-contained C99 project (no Python at run time).

    nspi_sym.export(hierarchy, out_dir, x0=..., T=..., dt=...)
    nspi export SCENARIO --controller pd|pi|ilqr --out DIR      # a scenario (nspi_sym.commands.export)

writes the project described in :mod:`.project`; ``make -C DIR`` builds ``DIR/example``, which
runs the closed loop from x₀ and prints the trajectory as CSV. What is written is read from the
hierarchy (:mod:`.levels`): PD levels are part of the hierarchy's generated code; a
path-integral level adds the lane-parallel rollout kernel and a Philox noise generator
(:mod:`.pi`), an iLQR level the generated backward and forward passes with the solver loop
(:mod:`.ilqr`), each found by the class of the level's controller in
:data:`~.levels.LEVEL_EXPORTERS`.

Imports the core, the code generation layer and the controllers whose levels it writes: it sits
above the controllers and below the public API.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from ..errors import ConfigError, NspiDeprecationWarning
from ..hierarchy import Hierarchy
from .levels import LEVEL_EXPORTERS, LevelExporter, check_kind, kinds, level_exporter
from .project import LevelCode, check_design, write_project

KINDS = kinds()  # "pd", "pi", "ilqr": what an export can be (the deprecated call's controller names)


def export(
    hierarchy,
    out_dir,
    *deprecated,
    x0,
    T: float,
    dt: float,
    params=None,
    seed: int | None = None,
    method: str = "euler",
    aliases=None,
    bounds=None,
) -> Path:
    """Write the C project of ``hierarchy`` into ``out_dir`` and return its path.

    The hierarchy says what is exported: every level PD, or one external level whose controller
    has a level exporter (a ``PathIntegral`` or an ``ILQR`` level; :mod:`.levels`). ``x0`` (the
    example's start state), ``T`` and ``dt`` (s; T = N·dt) and ``params`` (overrides by name)
    become the library's defaults (``nspi_options_default``, ``nspi_p_default``); ``seed`` is
    word 0 of a PI level's Philox key (default: the PathIntegral's ``seed``, else 0). ``method``
    ("euler" or "rk4") is the example's plant integrator. ``aliases`` maps other names (e.g. a
    scenario's parameter names, as ``nspi show`` lists them) to parameters of the hierarchy;
    ``nspi_controller_set_param`` accepts both. ``bounds`` maps a parameter (or alias) to
    ``(lower, upper, strict)``: ``nspi_controller_set_param`` returns ``NSPI_ERR_RANGE`` for a
    value below ``lower`` (at it if ``strict``) or above ``upper`` (``nspi export`` gives the
    bounds the scenario declares, the ones the command line checks).

    Deprecated: ``export(hierarchy, controller, out_dir, ...)`` with ``controller`` "pd", "pi"
    or "ilqr" still works for one release (a :class:`DeprecationWarning`); ``controller`` must
    match what the hierarchy exports as.
    """
    controller = None
    if deprecated:
        if len(deprecated) > 1:
            raise TypeError(
                f"export() takes (hierarchy, out_dir) and keyword options; got {2 + len(deprecated)} positional "
                f"arguments"
            )
        controller, out_dir = out_dir, deprecated[0]
        warnings.warn(
            f"export(hierarchy, {controller!r}, out_dir, ...) is deprecated; call export(hierarchy, out_dir, ...): "
            f"the hierarchy's levels say what is exported",
            NspiDeprecationWarning,
            stacklevel=2,
        )
    if not isinstance(hierarchy, Hierarchy):
        raise ConfigError(f"export() needs a Hierarchy, got {type(hierarchy).__name__}")
    exporter = level_exporter(hierarchy) if controller is None else check_kind(hierarchy, controller)
    if seed is None:
        seed = _seed_of(hierarchy)
    d = check_design(
        hierarchy,
        x0=x0,
        T=T,
        dt=dt,
        params=params,
        seed=seed,
        method=method,
        aliases=aliases,
        bounds=bounds,
    )
    return write_project(d, exporter.write(d), out_dir)


def export_kind(hierarchy: Hierarchy) -> str:
    """What ``hierarchy`` exports as: "pd", "pi" or "ilqr" (:mod:`.levels`), or a :class:`ConfigError`."""
    return level_exporter(hierarchy).kind


def _seed_of(hierarchy) -> int:
    """The Philox seed of the hierarchy's PI level, if it has one, else 0."""
    for e in hierarchy.external_levels:
        seed = getattr(e.controller, "seed", None)
        if seed is not None:
            return int(seed)
    return 0


__all__ = ["KINDS", "LEVEL_EXPORTERS", "LevelCode", "LevelExporter", "export", "export_kind"]
