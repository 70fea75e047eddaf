"""``nspi export SCENARIO --controller pd|pi|ilqr [--preset P] [--set ...] --out DIR``: a C project.

Writes the self-contained C99 project of :mod:`nspi_sym.deploy` (``make -C DIR``
builds ``DIR/example``, which prints the closed loop as CSV). ``--preset`` picks the scenario's
parameter set as for ``nspi run`` (default ``recommended``; ``paper`` for the paper's settings,
or a preset file); ``--set`` overrides scenario parameters. An exported PI level draws the Philox noise of ``Sampler(rng="philox")``.
"""

from __future__ import annotations

import numpy as np

from nspi_sym import scenarios
from nspi_sym.campaigns.controllers import CONTROLLERS, exported
from nspi_sym.errors import ConfigError, NspiError

from ._common import add_preset_option, add_set_option, preset_overrides


def register(sub) -> None:
    p = sub.add_parser("export", help="write a scenario's controller as a self-contained C project")
    p.add_argument("scenario", help=f"one of {scenarios.names()}")
    p.add_argument(
        "--controller",
        required=True,
        choices=exported(),
        help="the controller whose build of the scenario is exported (its hierarchy says what the C project runs)",
    )
    add_preset_option(p)
    add_set_option(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.set_defaults(func=main)


def export_scenario(scenario: str, controller: str, out_dir, overrides=None):
    """Export ``scenario`` (a name of :mod:`nspi_sym.scenarios`) built for ``controller`` (a name of
    :func:`~nspi_sym.campaigns.controllers.exported`) with ``overrides``; returns the project's
    path. The scenario's parameter names that set one run-time parameter become aliases of it
    (:func:`scenario_aliases`)."""
    from nspi_sym.deploy import export

    if controller not in exported():
        raise ConfigError(f"controller {controller!r}: the export writes one of {list(exported())}")
    scen = scenarios.get(scenario)
    builds = CONTROLLERS[controller].builds
    setup = scen.build(builds, overrides)
    aliases = scenario_aliases(scen, builds, overrides, setup.hierarchy)
    return export(
        setup.hierarchy,
        out_dir,
        x0=setup.x0,
        T=setup.T,
        dt=setup.dt,
        params=setup.params,
        method=setup.method,
        aliases=aliases,
        bounds=scenario_bounds(scen, aliases),
    )


def scenario_bounds(scen, aliases: dict[str, str]) -> dict[str, tuple[float, float, bool]]:
    """Scenario parameter name -> (lower, upper, strict) of the bounds it declares (``minimum``,
    ``maximum``, ``positive`` of its :class:`~nspi_sym.campaigns.scenario.ScenarioParam`), for each
    one that is an alias: the exported ``nspi_controller_set_param`` refuses what ``--set`` refuses."""
    out = {}
    for name in aliases:
        spec = scen.parameters[name]
        if spec.minimum is None and spec.maximum is None and not spec.positive:
            continue
        lower = -np.inf if spec.minimum is None else float(spec.minimum)
        if spec.positive:
            lower = max(lower, 0.0)
        upper = np.inf if spec.maximum is None else float(spec.maximum)
        out[name] = (lower, upper, spec.positive and lower == 0.0)
    return out


def scenario_aliases(scen, controller: str, overrides, hierarchy) -> dict[str, str]:
    """Scenario parameter name -> the hierarchy parameter it sets (``controller``: the level kind
    the scenario was built for, :data:`~nspi_sym.campaigns.scenario.LEVEL_KINDS`).

    Each numeric scenario parameter is perturbed (+0.125 on every entry) and the scenario
    rebuilt: when the hierarchy has the same parameters and exactly one of them changed, to the
    perturbed value, the scenario name is an alias of that parameter (``goal`` -> ``goal.goal``,
    ``goal_kp`` -> ``goal.kp``). Parameters that change the structure (activation, horizon,
    samples, ...) or several values at once have no alias: they need a new export.
    """
    values = scen.values(overrides)
    base = {par.name: par.default for par in hierarchy.params}
    out = {}
    for name, spec in scen.parameters.items():
        value = values[name]
        if isinstance(spec.default, bool) or not isinstance(spec.default, (float, list, tuple)):
            continue
        moved = (np.asarray(value, dtype=float) + 0.125).tolist()
        try:
            other = scen.build(controller, {**(overrides or {}), name: moved}).hierarchy
        except NspiError:
            continue
        changed = [par for par in other.params if par.name in base and not np.array_equal(par.default, base[par.name])]
        if (
            set(other.params.names) == set(base)
            and len(changed) == 1
            and np.array_equal(changed[0].default, np.atleast_1d(moved))
        ):
            out[name] = changed[0].name
    return out


def main(args) -> int:
    from nspi_sym.campaigns.outdir import check_out_directory
    from nspi_sym.deploy.project import FILES_FILE, check_export_directory

    check_out_directory(args.out)  # a file in the way, a read-only or unwritable folder: named, nothing written
    replaced = check_export_directory(args.out)  # a folder of other files: refused, listing them
    try:
        out = export_scenario(args.scenario, args.controller, args.out, preset_overrides(args.scenario, args))
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        raise ConfigError(
            f"--out {args.out}: writing the project failed: {exc.strerror or exc}{where}; free space or choose "
            f"another directory, then export again"
        ) from None
    if replaced:
        print(f"replaced the earlier export in {out}/ ({len(replaced)} files listed in its {FILES_FILE}; others kept)")
    print(f"wrote {out}/; build with `make -C {out}` and run `{out}/example` (CSV on standard output)")
    return 0
