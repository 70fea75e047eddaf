"""Scenarios: named, parameterised problem set-ups that the CLI and campaigns run.

A :class:`Scenario` declares its parameters (name, default, unit, doc) and a ``build``
function that turns parameter values and a level kind (:data:`LEVEL_KINDS`: the controller of
its optimised level, "pd", "pi" or "ilqr") into a :class:`Setup`: the hierarchy, the start
state, the horizon and what counts as success. Which build each controller a trial runs uses is
its entry in :data:`nspi_sym.campaigns.controllers.CONTROLLERS`.
The paper's scenarios live in ``nspi_sym/scenarios/`` (installed as ``nspi_sym.scenarios``).
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..codegen.lanes import PRECISIONS
from ..controllers.ilqr import ILQR
from ..controllers.path_integral import PathIntegral, Sampler
from ..controllers.pd import PD
from ..controllers.smoothing import Smoothing
from ..errors import ConfigError
from ..hierarchy import Hierarchy
from ..params import parameter
from ..simulate import check_run
from .parameter_names import canonical

# what a scenario's optimised level can be: PD, path integral or iLQR (level_controller); each
# controller of nspi_sym.campaigns.controllers.CONTROLLERS names the one it builds
LEVEL_KINDS = ("pd", "pi", "ilqr")
MAX_WEIGHT = 1e12  # cost weights above this overflow the rollouts' costs (‖e‖² ~ 1e3, summed over 1e5 steps)
MAX_SAMPLES = 10**9  # 10⁹ rollouts need ≥ 12 GB for their costs and first-step noise alone
MAX_STEPS = 10**7  # rollout horizons, in steps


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
    # a joint limit); each becomes the trial metrics min_<name> and <name>_violated.
    margins: dict = field(default_factory=dict)
    # (lower, upper, names) of the robot's joint positions, for the joint-limit figure
    joint_limits: tuple | None = None
    # plants a trial may run on besides the design model: name -> factory(setup) -> Plant
    plants: dict = field(default_factory=dict)
    noise_groups: tuple = ()  # the state groups with a plant.noise.<group> value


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
        setup = self.build_fn(values, controller)
        setup.values = values
        setup.plants, setup.noise_groups = dict(self.plants), tuple(self.noise_groups)
        # everything a trial needs, checked now: a bad value fails before the first trial starts
        check_run(setup.hierarchy, setup.x0, setup.T, setup.dt, setup.method, setup.params)
        return setup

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


UNICYCLE_NOISE = {"position": "m", "speed": "m/s", "heading": "rad"}  # noise groups of unicycle agents
JOINT_NOISE = {"joints": "rad", "joint_rates": "rad/s"}  # noise groups of a robot arm (q, v)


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


def level_controller(kind: str, pd: PD, values: dict, running_cost: ca.SX, terminal_cost: ca.SX | None, cost_params=()):
    """The controller of a scenario's optimised level for ``kind``.

    ``pd`` is its PD controller; the path-integral and iLQR controllers minimise the scenario's
    running cost L(x) and terminal cost φ(x) with the scenario's sampling/solver values
    (``pi.*``, ``ilqr.*``, ``sampler.*``, ``smoothing.*`` and the control cost weight ``cost.alpha``).
    """
    if kind == "pd":
        return pd
    if kind == "pi":
        return PathIntegral(
            samples=values["pi.samples"],
            noise_variance=values["pi.noise_variance"],
            alpha=values["cost.alpha"],
            running_cost=running_cost,
            terminal_cost=terminal_cost,
            horizon=None if values["pi.horizon"] == 0 else values["pi.horizon"],
            importance_sampling=values["pi.importance_sampling"],
            task_space=values.get("pi.task_space", False),
            smoothing=smoothing_from(values),
            cost_timing=values.get("pi.cost_timing", "start"),
            params=cost_params,
            ess_target=ess_target_from(values, "pi.ess_target"),
            sampler=Sampler(
                threads=values.get("sampler.threads") or None, precision=values.get("sampler.precision", "float64")
            ),
        )
    if kind == "ilqr":
        return ILQR(
            horizon=values["ilqr.horizon"],
            alpha=values["cost.alpha"],
            running_cost=running_cost,
            terminal_cost=terminal_cost,
            max_iterations=values["ilqr.max_iterations"],
            params=cost_params,
            initial_noise=values.get("ilqr.initial_noise", 0.0),
        )
    raise ConfigError(f"controller {kind!r} is not one of {list(LEVEL_KINDS)}")


def pd_controller(values: dict, kp, kd) -> PD:
    """A PD level with the scenario's ``derivative`` and (reference code) ``fd_kick`` values."""
    start = "zero" if values.get("fd_kick") else "current"
    if start == "zero" and values["derivative"] != "finite_difference":
        raise ConfigError("fd_kick=True needs derivative='finite_difference' (the kick is the first finite difference)")
    return PD(kp, kd, values["derivative"], start)


def goal_costs(error: ca.SX, obstacle, values: dict):
    """Running and terminal costs of a goal level and their parameters.

    L = w ‖e‖² + w_c Σ_i max(0, d_on − d_i)², φ = w_T ‖e‖², with w = ``cost.weight``,
    w_T = ``cost.terminal_weight`` (the paper's φ = L(x_T) when w_T = w and w_c = 0) and
    w_c = ``cost.clearance_weight`` penalising rollouts that enter the obstacle task's activation
    zone (d_i < d_on, the obstacle task's threshold). Returns (L, φ, [parameters]).
    """

    w = parameter("cost.weight", values["cost.weight"])
    w_T = parameter("cost.terminal_weight", values["cost.terminal_weight"])
    w_c = parameter("cost.clearance_weight", values["cost.clearance_weight"])
    d_on = obstacle.params[f"{obstacle.name}.threshold"].symbol
    intrusion = ca.fmax(0, d_on - obstacle.h)
    running = w.symbol * ca.sumsqr(error) + w_c.symbol * ca.sumsqr(intrusion)
    terminal = w_T.symbol * ca.sumsqr(error)
    return running, terminal, [w, w_T, w_c]


def obstacle_parameters(
    centre=(20.0, 0.0),
    radius: float = 8.0,
    safe_distance: float = 12.0,
    threshold: float = 10.0,
    approach: str = "heading",
    kp: float = 3.0,
    kd: float = 0.0,
) -> dict[str, ScenarioParam]:
    """The obstacle task's parameters (defaults: the paper's scenarios)."""
    return {
        "obstacle_centre": ScenarioParam(list(centre), "obstacle centre c", "m"),
        "obstacle_radius": ScenarioParam(radius, "obstacle radius r", "m", positive=True),
        "safe_distance": ScenarioParam(safe_distance, "desired distance σ₁,d from the centre", "m", positive=True),
        "threshold": ScenarioParam(
            threshold, "obstacle task active within this distance (and moving toward it)", "m", positive=True
        ),
        "activation": ScenarioParam("hard", "obstacle task activation", choices=("hard", "smooth")),
        "approach": ScenarioParam(
            approach,
            "'moving toward the obstacle' tested on the heading (reference code) or the velocity (safe when reversing)",
            choices=("heading", "velocity"),
        ),
        "obstacle_kp": ScenarioParam(kp, "obstacle task K_p", "1/s²", minimum=0.0),
        "obstacle_kd": ScenarioParam(kd, "obstacle task K_d", "1/s", minimum=0.0),
    }


def hierarchy_parameters(damping: float = 0.0) -> dict[str, ScenarioParam]:
    """How the hierarchy is built: PD error rate, pseudo-inverse damping, projector."""
    return {
        "derivative": ScenarioParam("analytic", "PD error rate", choices=("analytic", "finite_difference")),
        "fd_kick": ScenarioParam(
            False,
            "finite-difference rate starts from a previous error of 0, a first-step kick K_d·e₀/Δt "
            "(the authors' reference code; needs derivative=finite_difference)",
        ),
        "damping": ScenarioParam(
            damping, "pseudo-inverse damping μ (0 = exact rank-revealing, the paper's)", minimum=0.0, maximum=1e6
        ),
        "projector": ScenarioParam("successive", "null-space projector", choices=("successive", "augmented")),
    }


def cost_parameters(weight: float, error: str = "e") -> dict[str, ScenarioParam]:
    """The goal level's cost weights used by :func:`goal_costs` (defaults: the paper's φ = L(x_T))."""
    return {
        "cost.weight": ScenarioParam(
            weight, f"running cost L = w‖{error}‖²", "1/(m² s)", minimum=0.0, maximum=MAX_WEIGHT
        ),
        "cost.terminal_weight": ScenarioParam(
            weight,
            "terminal cost φ = w_T‖e‖² (w_T = cost.weight: the paper's φ = L(x_T))",
            "1/m²",
            minimum=0.0,
            maximum=MAX_WEIGHT,
        ),
        "cost.clearance_weight": ScenarioParam(
            0.0,
            "running cost + w_c Σ max(0, threshold − d_i)²: rollouts entering the obstacle zone",
            "1/(m² s)",
            minimum=0.0,
            maximum=MAX_WEIGHT,
        ),
    }


def sampling_parameters(
    samples: int = 10_000, noise_variance: float = 0.1, alpha: float = 10.0, horizon: int = 0, task_space: bool = False
) -> dict[str, ScenarioParam]:
    """The parameters every scenario with a path-integral / iLQR level shares."""
    return {
        "pi.samples": ScenarioParam(
            samples, "path integral: Monte Carlo samples M per control step", minimum=1, maximum=MAX_SAMPLES
        ),
        "pi.noise_variance": ScenarioParam(
            noise_variance, "path integral: noise variance ŝ² (ŝ = diffusion coefficient)", positive=True, maximum=1e6
        ),
        "cost.alpha": ScenarioParam(
            alpha,
            "PI and iLQR: control cost weight α of (α/2)‖ũ‖²; PI's temperature λ = α ŝ²",
            positive=True,
            maximum=MAX_WEIGHT,
        ),
        "pi.horizon": ScenarioParam(
            horizon,
            "path integral: rollout steps H; 0 or None = shrinking horizon to T (the paper's)",
            "steps",
            minimum=0,
            maximum=MAX_STEPS,
            none=True,
        ),
        "pi.importance_sampling": ScenarioParam(False, "path integral: sample around the warm-started nominal input"),
        "pi.ess_target": ess_target_parameter(0.0, "path integral"),
        "pi.cost_timing": ScenarioParam(
            "start",
            "path integral: which states the running cost charges, 'start' L(x_t) for t < H (as iLQR and MPPI) or "
            "'end' L(x_{t+1}) (the paper's Σ_{i=1}^τ L(x_i))",
            choices=("start", "end"),
        ),
        "pi.task_space": ScenarioParam(
            task_space,
            "path integral: act only in the row space of the level's task "
            "(u_k = Λ⁺Λ v), leaving the rest to the levels below",
        ),
        "sampler.threads": ScenarioParam(
            0, "path integral: sampler threads (0 or None = all cores)", minimum=0, maximum=4096, none=True
        ),
        "sampler.precision": ScenarioParam(
            "float64",
            "PI and MPPI: arithmetic of the compiled rollouts; 'float32' costs about half, its numbers differ "
            "from float64's by rounding",
            choices=PRECISIONS,
        ),
        "ilqr.horizon": ScenarioParam(100, "iLQR: receding horizon H", "steps", minimum=1, maximum=MAX_STEPS),
        "ilqr.max_iterations": ScenarioParam(20, "iLQR: iterations per control step", minimum=1, maximum=100_000),
        "ilqr.initial_noise": ScenarioParam(
            0.0, "iLQR: std of the noise in the first initial guess (0 = zeros)", minimum=0.0, maximum=1e6
        ),
        "smoothing": ScenarioParam(
            "none",
            "PI and MPPI: smooth the sampled level input before projection (Savitzky–Golay or first-order low-pass)",
            choices=("none", "savgol", "lowpass"),
        ),
        "smoothing.window": ScenarioParam(
            9, "Savitzky–Golay window (odd, >= 3)", "steps", minimum=3, maximum=MAX_STEPS
        ),
        "smoothing.order": ScenarioParam(2, "Savitzky–Golay polynomial order (< window)", minimum=0),
        "smoothing.beta": ScenarioParam(0.8, "low-pass y_t = β y_{t−1} + (1 − β) s_t, β in [0, 1)", minimum=0.0),
    }


def ess_target_parameter(default: float, who: str) -> ScenarioParam:
    """A sampler's adaptive temperature: the ESS held, as a fraction of M (0 = off, λ fixed)."""
    return ScenarioParam(
        default,
        f"{who}: adaptive temperature, λ_t chosen each step so that the weights' effective sample size is "
        f"this fraction of M, in (0, 1]; 0 or None = off (λ fixed; a departure from λ = αŝ² when on)",
        minimum=0.0,
        maximum=1.0,
        none=True,
    )


def ess_target_from(values: dict, name: str) -> float | None:
    """The ``ess_target`` of a sampler from the scenario value ``name`` (0 or absent: None, off)."""
    return values.get(name) or None


def smoothing_from(values: dict) -> Smoothing | None:
    """The :class:`~nspi_sym.controllers.smoothing.Smoothing` the values ask for (None: "none")."""
    kind = values.get("smoothing", "none")
    if kind == "none":
        return None
    return Smoothing(kind, values["smoothing.window"], values["smoothing.order"], values["smoothing.beta"])
