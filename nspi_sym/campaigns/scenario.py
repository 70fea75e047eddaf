"""Scenarios: named, parameterised problem set-ups that the CLI and campaigns run.

A :class:`Scenario` declares its parameters (name, default, unit, doc) and a ``build``
function that turns parameter values and a level kind (:data:`LEVEL_KINDS`: the controller of
its optimised level, "pd", "pi" or "ilqr") into a :class:`Setup`: the hierarchy, the start
state, the horizon and what counts as success. Which build each controller a trial runs uses is
its entry in :data:`nspi_sym.campaigns.controllers.CONTROLLERS`.
The paper's scenarios live in ``nspi_sym/scenarios/`` (installed as ``nspi_sym.scenarios``); the
parameter sets and levels they share are in :mod:`nspi_sym.campaigns.scenario_blocks`.
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..codegen.derived import build_recipe, recording_inputs
from ..errors import ConfigError
from ..hierarchy import Hierarchy
from ..simulate import check_run
from .parameter_names import canonical

# what a scenario's optimised level can be: PD, path integral or iLQR (level_controller); each
# controller of nspi_sym.campaigns.controllers.CONTROLLERS names the one it builds
LEVEL_KINDS = ("pd", "pi", "ilqr")
PACKAGE = __name__.split(".")[0]
PACKAGE_ROOT = Path(__file__).resolve().parents[1]  # the package's folder, whose source a build's recipe covers


@dataclass(frozen=True)
class ScenarioParam:
    """One scenario parameter: its default (which fixes its type), unit and meaning.

    ``minimum``/``maximum`` bound a number (or every entry of a list) inclusively; ``positive``
    requires it to be > 0. They are checked with the type, before anything is built. ``none``:
    the parameter's 0 means "none" (no receding horizon, all cores, no adaptive temperature), and
    None is accepted as its other spelling (``--set pi.horizon=None``), read as 0, so stored
    campaigns, presets and summaries keep the number. ``later``: the parameter came after
    campaigns of its scenario were stored, which ran as its default does; at its default it is
    left out of a campaign's values and key (:func:`~.spec.make_spec`), so theirs stay.
    """

    default: object
    doc: str
    unit: str = ""
    choices: tuple | None = None
    minimum: float | None = None
    maximum: float | None = None
    positive: bool = False
    none: bool = False
    later: bool = False

    def check(self, name: str, value):
        """``value`` converted to this parameter's type and checked against its range, or a clear :class:`ConfigError`."""
        if value is None and self.none:
            value = type(self.default)(0)
        out = self._typed(name, value)
        numbers = out if isinstance(out, list) else [out] if isinstance(out, (int, float)) else []
        unit = f" {self.unit}" if self.unit else ""
        for v in numbers:
            if isinstance(v, bool):
                continue
            if self.positive and not v > 0:
                raise ConfigError(f"parameter {name!r} = {value!r} must be > 0{unit} ({self.doc})")
            if self.minimum is not None and v < self.minimum:
                raise ConfigError(f"parameter {name!r} = {value!r} must be >= {self.minimum:g}{unit} ({self.doc})")
            if self.maximum is not None and v > self.maximum:
                raise ConfigError(
                    f"parameter {name!r} = {value!r} is above its limit {self.maximum:g}{unit} ({self.doc}); "
                    f"larger values overflow or cannot run on one machine"
                )
        return out

    def _typed(self, name: str, value):
        d = self.default
        if self.choices is not None and value not in self.choices:
            raise ConfigError(f"parameter {name!r} = {value!r} must be one of {list(self.choices)}")
        if isinstance(d, bool):
            if isinstance(value, bool) or value in (0, 1):
                return bool(value)
            raise ConfigError(f"parameter {name!r} must be True or False, got {value!r}")
        if isinstance(d, int):
            if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
                return int(value)
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"parameter {name!r} must be an integer, got {value!r}")
        if isinstance(d, float):
            if isinstance(value, (int, float, np.number)) and not isinstance(value, bool) and np.isfinite(value):
                return float(value)
            raise ConfigError(f"parameter {name!r} must be a finite number, got {value!r}")
        if isinstance(d, str):
            if isinstance(value, str):
                return value
            raise ConfigError(f"parameter {name!r} must be a string, got {value!r}")
        if isinstance(d, (list, tuple)):
            if not isinstance(value, (list, tuple)) or len(value) != len(d):
                raise ConfigError(
                    f"parameter {name!r} must be a list of {len(d)} numbers like {list(d)}, got {value!r}"
                )
            try:
                out = [float(v) for v in value]
            except (TypeError, ValueError):
                raise ConfigError(f"parameter {name!r} must be a list of numbers, got {value!r}") from None
            if not all(np.isfinite(out)):
                raise ConfigError(f"parameter {name!r} must be finite, got {value!r}")
            return out
        return value


@dataclass
class Setup:
    """Everything needed to simulate one scenario with one controller kind."""

    hierarchy: Hierarchy
    x0: np.ndarray
    T: float
    dt: float
    tolerance: float  # m: success when the goal task's error at T is within it (and no collision)
    goal_level: str  # name of the task whose error decides success
    obstacles: list[tuple[tuple[float, float], float]] = field(default_factory=list)  # (centre, radius), m
    goal: tuple[float, float] | None = None
    agent_positions: list[list[int]] = field(default_factory=list)  # state indices of each agent's (px, py)
    params: dict = field(default_factory=dict)  # hierarchy parameter overrides
    method: str = "euler"
    spacing_pairs: list[tuple[int, int]] = field(default_factory=list)  # agent index pairs to report distances of
    # Optional casadi.Function x -> (2 × P) planar points drawn joined by lines (an arm's base,
    # joints and end effector) in plots and animations; the path of its last point is drawn.
    chain: object = None
    values: dict = field(default_factory=dict)  # the scenario values it was built from (set by Scenario.build)
    # 3-D scenes (robots): axis-aligned boxes (centre, half-extents), m, drawn with the paths.
    boxes: list[tuple[tuple[float, float, float], tuple[float, float, float]]] = field(default_factory=list)
    # Named casadi.Functions x -> vector of signed margins (negative = violated, e.g. distance to
    # a joint limit); each becomes the trial metrics min_<name> and <name>_violated. A Function of
    # (x, u) (two inputs, e.g. a contact force's friction-cone margin) is evaluated at each control
    # step's state and input.
    margins: dict = field(default_factory=dict)
    # Named casadi.Functions of x or of (x, u) -> vector, stored per trial as signal_<name> (one row
    # per state, or per control step for (x, u)), for figures (e.g. contact forces, the CoM)
    signals: dict = field(default_factory=dict)
    # Optional callable (setup, trials by controller, directory) -> [(name, png path, caption)]:
    # figures of the scenario's own kind, added to the report's
    figures: object = None
    # (lower, upper, names) of the robot's joint positions, for the joint-limit figure
    joint_limits: tuple | None = None
    # plants a trial may run on besides the design model: name -> factory(setup) -> Plant
    plants: dict = field(default_factory=dict)
    noise_groups: tuple = ()  # the state groups with a plant.noise.<group> value
    # Optional object with filter(x, u) -> u (e.g. a controllers.ContactForceFilter) that changes a
    # trial's composed input last, at each control step (Controller/simulate input_filter=)
    input_filter: object = None

    @classmethod
    def of(cls, hierarchy: Hierarchy, values: dict, goal_level: str, **fields) -> Setup:
        """A set-up whose start state, T, Δt and tolerance are the scenario values ``start``,
        ``T``, ``dt`` and ``tolerance``; ``fields`` the rest."""
        return cls(
            hierarchy=hierarchy,
            x0=np.array(values["start"]),
            T=values["T"],
            dt=values["dt"],
            tolerance=values["tolerance"],
            goal_level=goal_level,
            **fields,
        )


@dataclass
class Scenario:
    """A named scenario: ``build(values, controller) -> Setup``."""

    name: str
    description: str
    parameters: dict[str, ScenarioParam]
    build_fn: Callable[[dict, str], Setup]
    presets: dict = field(default_factory=dict)  # name -> presets.Preset (``paper``, ``recommended``)
    # plants besides the design model: name -> factory(setup) -> nspi_sym.plant.Plant
    plants: dict = field(default_factory=dict)
    # state groups (system.groups names, a bare name covering every agent's) -> unit, each with a
    # plant.noise.<group> parameter: the standard deviation of its measurement noise
    noise_groups: dict = field(default_factory=dict)

    def __post_init__(self):
        self.parameters = {**self.parameters, **plant_parameters(self.noise_groups, ("design", *self.plants))}

    def defaults(self) -> dict:
        """Every parameter's default value."""
        return {
            k: (list(p.default) if isinstance(p.default, (list, tuple)) else p.default)
            for k, p in self.parameters.items()
        }

    def canonical(
        self, overrides: Mapping[str, object] | None, under: Mapping[str, object] | None = None, **kw
    ) -> dict:
        """``overrides`` under the current parameter names (:func:`.parameter_names.canonical`), the
        values ``under`` them (a preset's) and the defaults supplying the ŝ² a deprecated λ needs."""
        kw.setdefault("what", f"scenario {self.name!r}: parameter")
        return canonical(overrides, {**self.defaults(), **canonical(under, warn=False)}, **kw)

    def values(self, overrides: Mapping[str, object] | None = None) -> dict:
        """Defaults with ``overrides`` applied, each checked against its declared type (deprecated
        names are accepted with a warning naming the current one)."""
        overrides = self.canonical(overrides)
        unknown = sorted(set(overrides) - set(self.parameters))
        if unknown:
            raise ConfigError(
                f"scenario {self.name!r} has no parameter(s) {unknown}; valid names: {sorted(self.parameters)}"
            )
        out = self.defaults()
        for k, v in overrides.items():
            out[k] = self.parameters[k].check(k, v)
        return out

    def build(self, controller: str = "pd", overrides: Mapping[str, object] | None = None) -> Setup:
        if controller not in LEVEL_KINDS:
            raise ConfigError(f"controller {controller!r} is not one of {list(LEVEL_KINDS)}")
        values = self.values(overrides)
        recipe = self.recipe(values, controller)
        with recording_inputs(recipe) as read:  # the URDF texts the build parses
            setup = self.build_fn(values, controller)
        setup.hierarchy.recipe = None if recipe is None else b"|".join([recipe, *read, b"hierarchy"])
        setup.values = values
        setup.plants, setup.noise_groups = dict(self.plants), tuple(self.noise_groups)
        # everything a trial needs, checked now: a bad value fails before the first trial starts
        check_run(setup.hierarchy, setup.x0, setup.T, setup.dt, setup.method, setup.params)
        return setup

    def recipe(self, values: dict, controller: str) -> bytes | None:
        """What determines a build before it reads any data (:func:`nspi_sym.codegen.derived.build_recipe`):
        the package's source, this scenario's name, ``controller`` and ``values``; with the
        digests of the data files the build reads, its hierarchy's recipe. None for a build
        function outside the package (its code is not covered)."""
        if not getattr(self.build_fn, "__module__", "").startswith(PACKAGE + "."):
            return None
        return build_recipe(f"scenario {self.name}", {"controller": controller, "values": values}, PACKAGE_ROOT, [])

    def describe(self) -> dict:
        return {
            "name": self.name,
            "description": self.description,
            "parameters": {
                k: {
                    "value": p.default if not isinstance(p.default, tuple) else list(p.default),
                    "unit": p.unit,
                    "doc": p.doc,
                }
                for k, p in self.parameters.items()
            },
            "presets": {name: preset.describe() for name, preset in self.presets.items()},
            "plants": ["design", *self.plants],
        }


def plant_parameters(noise_groups: Mapping[str, str], plants: tuple) -> dict[str, ScenarioParam]:
    """What a trial's input drives and how the loop around it differs from the design model:
    the plant, a delay of whole control periods, actuator saturation and measurement noise per
    state group (see :class:`nspi_sym.plant.Disturbed`), and the controller's compensation of
    the delay (:class:`nspi_sym.plant.Predicted`); all off by default."""
    out = {
        "plant": ScenarioParam(
            "design",
            f"what the input drives: {', '.join(plants)} (design: the controller's own model)",
            choices=tuple(plants),
        ),
        "plant.delay": ScenarioParam(
            0, "control periods between measurement and actuation", "steps", minimum=0, maximum=10_000
        ),
        "plant.saturation": ScenarioParam(
            0.0, "actuator saturation |u_j| <= s unknown to the controller (0 = none)", "input units", minimum=0.0
        ),
        "controller.delay_compensation": ScenarioParam(
            False,
            "the controller acts on the design model's prediction of the state over the plant.delay periods of "
            "inputs already sent (a Smith predictor, nspi_sym.plant.Predicted)",
            later=True,
        ),
    }
    for group, unit in noise_groups.items():
        out[f"plant.noise.{group}"] = ScenarioParam(
            0.0, f"measurement noise: standard deviation on the {group} states", unit, minimum=0.0, maximum=1e6
        )
    return out


def parse_assignment(text: str) -> tuple[str, object]:
    """Parse ``NAME=VALUE`` with VALUE a Python literal (number, list, True/False, string).

    Values are read with :func:`ast.literal_eval`, never evaluated as code; a bare word that
    is not a literal is taken as a string.
    """
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected NAME=VALUE, e.g. --set goal=[40,0]")
    name, raw = text.split("=", 1)
    name, raw = name.strip(), raw.strip()
    if not name:
        raise ConfigError(f"--set {text!r}: the name before '=' is empty")
    try:
        value = ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        if raw.replace("_", "").replace("-", "").isalnum():
            value = raw
        else:
            raise ConfigError(f"--set {name}: {raw!r} is not a literal (number, list, True/False or a word)") from None
    return name, value
