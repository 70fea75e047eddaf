"""The controllers a trial runs: one registry, one entry per name of the command line.

Each entry of :data:`CONTROLLERS` says what the scenario builds for it (the controller of the
scenario's optimised level, one of :data:`~.scenario.LEVEL_KINDS`), how a trial runs it
against a plant and what it is. The names are the ones ``--controller(s)``, ``campaign.json``
and ``summary.json`` use:

* ``pd``, ``pi``, ``ilqr``: the scenario's hierarchy with PD, path-integral or iLQR on the goal
  level, stepped by :class:`nspi_sym.Controller` (:func:`nspi_sym.simulate`); ``nspi export``
  writes these;
* ``ilqr-whole``: receding-horizon iLQR on the whole problem, the tasks as costs, no hierarchy
  (:class:`~nspi_sym.controllers.whole_problem.WholeProblemController`), on the ``ilqr`` build
  (its goal level's horizon, iterations and costs); its per-step statistics are ``whole.*``;
* ``mppi``: plain MPPI on the whole system, the tasks as costs, no hierarchy
  (:class:`nspi_sym.Controller` on :func:`~nspi_sym.controllers.mppi.mppi_hierarchy`), on the
  ``pd`` build's tasks with the scenario's ``mppi_*`` values; its statistics are ``mppi.*``.

A new controller goes here: an entry with its build, its run function ``(setup, seed, plant)
-> SimulationResult`` and its doc; the command line, campaigns and reports take it from here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..controllers.whole_problem import simulate_whole_problem
from ..simulate import SimulationResult, simulate
from .sampling_options import mppi_setup_hierarchy, simulate_mppi_setup
from .scenario import LEVEL_KINDS, Setup


def run_hierarchy(setup: Setup, seed: int, plant) -> SimulationResult:
    """The scenario's hierarchy in closed loop with ``plant`` (None: the design model), its input
    filtered by ``setup.input_filter`` when the scenario set one (e.g. a ContactForceFilter)."""
    return simulate(
        setup.hierarchy, setup.x0, setup.T, setup.dt, params=setup.params, seed=seed, method=setup.method, plant=plant,
        input_filter=setup.input_filter,
    )  # fmt: skip


def run_whole_problem(setup: Setup, seed: int, plant) -> SimulationResult:
    """Whole-problem iLQR on ``setup`` in closed loop with ``plant``."""
    return simulate_whole_problem(setup, seed=seed, plant=plant)


def run_mppi(setup: Setup, seed: int, plant) -> SimulationResult:
    """MPPI with the scenario's ``mppi_*`` values in closed loop with ``plant``."""
    return simulate_mppi_setup(setup, seed, plant=plant)


def scenario_hierarchy(setup: Setup):
    return setup.hierarchy


@dataclass(frozen=True)
class ControllerKind:
    """A controller a trial runs: what the scenario builds for it, how it runs, what it is."""

    name: str
    builds: str  # what Scenario.build gives the scenario's optimised level: one of LEVEL_KINDS
    doc: str
    run: Callable[[Setup, int, object], SimulationResult]  # (setup, seed, plant or None) -> the closed loop
    # True: the trial steps the scenario's hierarchy (what `nspi export` writes); False: one
    # controller of the whole plant with the tasks as costs
    hierarchy: bool = True
    # the hierarchy whose path-integral levels a trial binds (the campaign records their sampler)
    sampled: Callable[[Setup], object] = scenario_hierarchy

    def __post_init__(self):
        assert self.builds in LEVEL_KINDS, f"controller {self.name!r} builds {self.builds!r}, not one of {LEVEL_KINDS}"


CONTROLLERS: dict[str, ControllerKind] = {
    c.name: c
    for c in (
        ControllerKind("pd", "pd", "PD on every level (the paper's baseline)", run_hierarchy),
        ControllerKind("pi", "pi", "path integral on the goal level, PD elsewhere", run_hierarchy),
        ControllerKind("ilqr", "ilqr", "receding-horizon iLQR on the goal level, PD elsewhere", run_hierarchy),
        ControllerKind(
            "ilqr-whole",
            "ilqr",
            "iLQR on the whole problem, no hierarchy (nspi_sym.controllers.whole_problem.simulate_whole_problem)",
            run_whole_problem,
            hierarchy=False,
        ),
        ControllerKind(
            "mppi",
            "pd",
            "plain MPPI on the whole system, tasks as costs, no hierarchy (nspi_sym.controllers.mppi)",
            run_mppi,
            hierarchy=False,
            sampled=mppi_setup_hierarchy,
        ),
    )
}


def exported() -> tuple[str, ...]:
    """The names whose trials step the scenario's hierarchy: what ``nspi export --controller`` takes."""
    return tuple(name for name, c in CONTROLLERS.items() if c.hierarchy)
