"""Path-integral control of one hierarchy level (the paper's Section IV).

Level k sees the rest of the hierarchy as drift: dx = f̃ dt + G̃ (ũ dt + ŝ dw) with
f̃ = f + Σ_{i≠k} G N_i u_i and G̃ = G N_k. With λ = α ŝ², the optimal input of
min E[φ(x_T) + ∫ (L(x) + α/2 ‖ũ‖²) dt] is estimated from M rollouts of the uncontrolled
dynamics (the paper's eq. (u after discretization)):

    ũ_t = (ŝ / √Δt) · 𝒢 G̃ · Σ_j w_j ε_{j,0} / Σ_j w_j,   w_j = exp(−(S_j − min S)/λ),
    S_j = φ(x_τ) + Σ_{i=0}^{τ−1} L(x_i) Δt   (the iLQR cost's timing: x_i charged over [t_i, t_{i+1}]),

where ε_{j,0} is sample j's first-step noise and 𝒢 = G̃⁽²⁾⁺ (a pseudo-inverse: N_k is rank
deficient while a higher task is active); 𝒢 G̃⁽²⁾ projects onto the row space of G̃⁽²⁾, the
rows of G̃ that the input drives. The rollouts re-evaluate every other level's PD controller,
activation and projector at every step: one rollout step *is* one Euler step of the closed
loop with this level's input set to ū_t + ŝ ε_t / √Δt.

Importance sampling (``importance_sampling=True``): rollouts are sampled around a nominal
input sequence ū (warm-started from the previous control step, shifted by one step). By
Girsanov's theorem the uncontrolled path measure P and the sampling measure Q_ū differ by
dP/dQ = exp(−Σ (ū_t/ŝ)·ε_t √Δt − ½ Σ ‖ū_t/ŝ‖² Δt), so the unbiased weights use

    S̃_j = S_j + Σ_t (α ŝ ū_t·ε_{j,t} √Δt + (α/2) ‖ū_t‖² Δt),

and the update is ū_t ← ū_t + (ŝ/√Δt) Σ_j w_j ε_{j,t} / Σ_j w_j for every t of the horizon.

Adaptive temperature (``ess_target=q``, a departure from the paper's λ = α ŝ²): at each control
step the weights use the λ_t at which the effective sample size ESS(λ) = (Σ_j w_j)²/Σ_j w_j² of
the weights equals q·M (:func:`~nspi_sym.controllers.pi_sampler.temperature_for_ess`: bisection
on log λ, λ_t within a factor √(1 + 10⁻³) of the root; ESS is non-decreasing in λ). Only the
temperature of the softmax changes: the costs S_j, and with importance sampling S̃_j, keep the
configured α, whose correction α ŝ ū·ε √Δt + (α/2)‖ū‖²Δt is the control cost (α/2)‖ū + ŝε/√Δt‖²Δt
of the sampled input less its noise-only part (α/2)‖ŝε/√Δt‖²Δt. So w_j = exp(−(S̃_j − min S̃)/λ_t):
at λ_t = α ŝ² this is Girsanov's exact reweighting, otherwise the correction enters the exponent
with α/λ_t instead of 1/ŝ², i.e. the weights are the Gibbs weights at temperature λ_t of the
objective with control cost α. The update and ũ are unchanged (they use the weights only).

Rollout model (``rollout=RolloutModel(...)``): the rollouts run on another hierarchy than the
one the level belongs to (a reduced model: e.g. a humanoid's upper body as a fixed-base chain),
at the state x_r = s(x) of the state map s; the estimate ũ_r is an input of that hierarchy's
level, and the level's input in its own hierarchy is v_k = m(x, ũ_r) (the input map m, e.g. the
task acceleration the reduced model predicts for ũ_r, executed by the whole-body hierarchy).
A parameter map π gives the rollout hierarchy's parameters p_r = π(x) at each control step (the
reduced model follows the state, e.g. the world geometry in a moving frame of the robot).
With the identity maps and the level's own hierarchy this is the PI step above, bit for bit.

Horizons: ``horizon=None`` is the paper's shrinking horizon (each step rolls out from t to
the final time T); an integer H is a fixed receding horizon (MPPI-style).

How the rollouts run (backend, precision, lanes, threads, random streams, block and chunk
sizes) is a :class:`Sampler`, ``PathIntegral(..., sampler=Sampler(threads=2))``; the sampler
itself (compiled rollouts, threads, random streams) is
:class:`~nspi_sym.controllers.pi_sampler.PathIntegralPolicy`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, fields

import casadi as ca
import numpy as np

from .. import checks
from ..codegen.lanes import PRECISIONS
from ..errors import ConfigError, NspiDeprecationWarning
from ..params import ParameterSet
from .base import ExternalController, scalar_cost
from .pi_sampler import PathIntegralPolicy, normalised_weights, rollout_limits, temperature_for_ess
from .smoothing import Smoothing

__all__ = [
    "PathIntegral",
    "PathIntegralPolicy",
    "RolloutModel",
    "Sampler",
    "normalised_weights",
    "rollout_limits",
    "temperature_for_ess",
]

# which states the running cost charges over a horizon of H steps: "start", L(x_t) for t < H
# (the iLQR and MPPI cost's timing); "end", L(x_{t+1}) for t < H (the paper's Σ_{i=1}^{τ} L(x_i))
COST_TIMINGS = ("start", "end")
BACKENDS = ("auto", "lanes", "casadi")
RNGS = ("numpy", "philox", "philox4x32")
MAX_NOISE_VARIANCE = 1e100  # beyond this, squared rollout states overflow float64


@dataclass
class Sampler:
    """How a :class:`PathIntegral` level runs its rollouts: execution, not estimation.

    None of these change what the estimator estimates; ``backend``, ``lanes``, ``rng`` and
    ``seed`` change which random draws a seed gives, ``precision`` the rounding.

    Parameters
    ----------
    backend : "lanes" (SIMD code over ``lanes`` samples at once, :mod:`nspi_sym.codegen.lanes`),
        "casadi" (CasADi's generated code of the mapped block) or "auto" (lanes when they
        compile). Results are reproducible for a given seed and backend; the backends lay
        the noise out differently, so the same seed gives different draws on each.
    precision : "float64" (default) or "float32": the arithmetic of the lanes backend's rollouts
        (the weights and the update stay float64). With the same seed and L, float32 rollouts
        see the float64 run's normals to a few float32 ulp, and their costs differ from float64's
        by rounding (relative ~1e-6 over 100 steps): nearby numbers, not equal ones. They cost
        about half (twice the lanes per vector instruction; cheaper division and square root);
        ``lanes=16`` fills two vectors per instruction and is a little faster still. Needs the
        lanes backend.
    lanes : L, samples per lane group of the lanes backend; None (default) is 8, or 16 with
        ``rng="philox4x32"`` (two vectors per instruction: the float64 step is latency-bound at 8,
        and that stream does not depend on L). With NumPy's noise the noise of sample j depends
        on L, so the same seed gives other draws for another L.
    threads : sampler threads; None (default) uses all cores.
    rng : "numpy" (default: NumPy's streams per chunk) or "philox": the counter-based Philox4x64-10
        stream of :mod:`nspi_sym.codegen.philox`, drawn inside the lane kernel, which exported C
        controllers reproduce (needs the lanes backend); or "philox4x32": the Philox4x32-10 stream of
        that module, drawn in the kernel's vector code (the fastest float64 sampler; not exported).
    seed : with ``rng="philox"`` or ``"philox4x32"``, the first 64 bits of the Philox key (an
        integer in [0, 2⁶⁴)); None takes it from the simulation's seed stream.
    block : B, rollout steps folded into one compiled call.
    chunk : samples per compiled call (fixed, so results do not depend on ``threads``).
    keep_noise : keep every rollout's whole noise sequence after each step (``policy.noise``),
        for inspection; always on with importance sampling, which needs it for the update.
    """

    backend: str = "auto"
    precision: str = "float64"
    lanes: int | None = None
    threads: int | None = None
    rng: str = "numpy"
    seed: int | None = None
    block: int = 20
    chunk: int = 256
    keep_noise: bool = False

    def __post_init__(self):
        checks.choice(self.backend, "backend", BACKENDS)
        checks.choice(self.precision, "precision", PRECISIONS)
        if self.precision != "float64" and self.backend == "casadi":
            raise ConfigError(
                f"precision={self.precision!r} is an option of the lanes backend; use backend='lanes' or 'auto'"
            )
        if self.lanes is None:
            self.lanes = 16 if self.rng == "philox4x32" else 8
        self.lanes = checks.integer(self.lanes, "lanes")
        self.threads = checks.optional_integer(self.threads, "threads", none="all cores")
        checks.choice(self.rng, "rng", RNGS)
        if self.rng != "numpy" and self.backend == "casadi":
            raise ConfigError(f"rng={self.rng!r} draws its noise in the lane kernel; use backend='lanes' or 'auto'")
        if self.seed is not None and (not checks.is_integer(self.seed) or not 0 <= self.seed < 2**64):
            raise ConfigError(f"seed={self.seed!r} must be None or an integer in [0, 2⁶⁴) (word 0 of the Philox key)")
        self.seed = None if self.seed is None else int(self.seed)
        self.block = checks.integer(self.block, "block")
        self.chunk = checks.integer(self.chunk, "chunk")
        self.keep_noise = bool(self.keep_noise)


@dataclass
class RolloutModel:
    """The model a :class:`PathIntegral` level rolls out on, when it is not the level's own hierarchy.

    Parameters
    ----------
    hierarchy : the rollout hierarchy (a :class:`nspi_sym.hierarchy.Hierarchy`); its level
        ``level`` is controlled by an external controller (normally this same PathIntegral: its
        ``task_space`` decides that level's input), and the running and terminal costs are
        expressions of *its* state and parameters.
    level : that level, by index or task name.
    state_map : s, a ``casadi.Function`` x ↦ x_r from the state of the level's own hierarchy
        (n_x) to the rollout hierarchy's (n_x,r); None: the identity (equal state sizes).
    input_map : m, a ``casadi.Function`` (x, ũ_r) ↦ v_k from that state and the rollout level's
        input (n_u,r) to the level's input in its own hierarchy (n_u); None: the identity (equal
        input sizes). m may be nonlinear in x; it is evaluated once per control step.
    params : the rollout hierarchy's parameter vector; None: its parameters' values
        (``hierarchy.parameter_vector()``), or, when ``hierarchy`` is the level's own hierarchy,
        the simulation's p.
    params_map : π, a ``casadi.Function`` x ↦ p_r from the state of the level's own hierarchy to
        the rollout hierarchy's whole parameter vector (n_p,r), evaluated once per control step
        before the rollouts: a reduced model that follows the state (e.g. the world geometry
        expressed in a moving frame of the robot). None (default): the parameters of ``params``
        for every step. A constant π equal to them is the same step to the last bit. Not with
        ``params`` (π gives every entry).
    dt : Δt_r (s), the rollouts' Euler step, when it is not the control period Δt: a horizon of H
        steps then looks H·Δt_r ahead. Δt_r ≥ Δt, with a fixed horizon. The noise is ŝ ε/√Δt_r per
        rollout step, and after each control step the nominal sequence ū advances by Δt/Δt_r of a
        rollout step (ū_i ← (1 − r) ū_i + r ū_{i+1}, r = Δt/Δt_r, ū_H = 0: linear between steps).
        None (default): Δt; Δt_r = Δt is the same step to the last bit.
    input_limits : (u_min, u_max) of the rollout hierarchy's input, clipped in the rollouts as
        :func:`nspi_sym.simulate` clips u; None: none, or the simulation's when ``hierarchy`` is
        the level's own.

    The rollout hierarchy's other external levels (if any) are held at v = 0, and its memory
    starts each step at ``hierarchy.initial_memory(x_r, params)`` (the simulation's memory when
    ``hierarchy`` is the level's own). A policy with a rollout model cannot be exported
    (:mod:`nspi_sym.deploy`): the exported C step has no maps.
    """

    hierarchy: object
    level: int | str
    state_map: ca.Function | None = None
    input_map: ca.Function | None = None
    params: object = None
    input_limits: tuple | None = None
    params_map: ca.Function | None = None
    dt: float | None = None

    def __post_init__(self):
        levels = getattr(self.hierarchy, "levels", None)
        if levels is None:
            raise ConfigError(f"RolloutModel: hierarchy={self.hierarchy!r} must be a nspi_sym Hierarchy")
        try:
            entry = self.hierarchy.level(self.level)
        except (ConfigError, IndexError, KeyError):
            names = [e.task.name for e in levels]
            raise ConfigError(
                f"RolloutModel: level={self.level!r} is not a level of the rollout hierarchy; give an index "
                f"0..{len(levels) - 1} or one of {names}"
            ) from None
        if entry is None:
            raise ConfigError(f"RolloutModel: level={self.level!r} is not a level of the rollout hierarchy")
        if entry.external_slice is None:
            raise ConfigError(
                f"RolloutModel: level {self.level!r} ({entry.task.name}) of the rollout hierarchy has controller "
                f"{entry.controller!r}; it must be external (the PathIntegral whose rollouts it runs)"
            )
        self.index = entry.index
        system = self.hierarchy.system
        maps = (
            ("state_map", self.state_map, system.nx, "x -> x_r", "state"),
            ("input_map", self.input_map, None, "(x, u_r) -> v_k", None),
            ("params_map", self.params_map, self.hierarchy.params.size, "x -> p_r", "parameter vector"),
        )
        for name, fn, n_out, signature, what in maps:
            if fn is None:
                continue
            if not isinstance(fn, ca.Function):
                none = "the identity" if name != "params_map" else "the fixed params"
                raise ConfigError(f"RolloutModel: {name}={fn!r} must be a casadi.Function or None ({none})")
            want_in = 2 if name == "input_map" else 1
            if fn.n_in() != want_in or fn.n_out() != 1:
                raise ConfigError(
                    f"RolloutModel: {name} has {fn.n_in()} inputs and {fn.n_out()} outputs; it must be {signature}"
                )
            if n_out is not None and fn.numel_out(0) != n_out:
                raise ConfigError(
                    f"RolloutModel: {name} gives {fn.numel_out(0)} numbers; the rollout hierarchy's {what} has {n_out}"
                )
        if self.dt is not None:
            self.dt = checks.positive(self.dt, "dt", owner="RolloutModel: ", hint=" (s, the rollouts' Euler step Δt_r)")
        if self.params_map is not None and self.params is not None:
            raise ConfigError(
                "RolloutModel: params and params_map both given; params_map gives the whole parameter vector at "
                "every control step, so leave params=None"
            )
        if self.input_map is not None and self.input_map.numel_in(1) != system.nu:
            raise ConfigError(
                f"RolloutModel: input_map's second input has {self.input_map.numel_in(1)} numbers; the rollout "
                f"hierarchy's input has {system.nu}"
            )
        if self.params is not None:
            self.params = np.asarray(self.params, dtype=float).ravel()
            if self.params.size != self.hierarchy.params.size:
                raise ConfigError(
                    f"RolloutModel: params has {self.params.size} entries; the rollout hierarchy has "
                    f"{self.hierarchy.params.size} parameters"
                )

    def run_values(self, p, input_limits, same_model: bool):
        """The rollouts' (p, input limits) from the simulation's: ``params`` (default: the rollout
        hierarchy's values, or the simulation's p on the level's own hierarchy) and, on another
        hierarchy, ``input_limits``."""
        if self.params is not None or not same_model:
            p = self.hierarchy.parameter_vector() if self.params is None else self.params
        return p, (input_limits if same_model else self.input_limits)

    def rollout_step(self, dt: float, horizon: int | None) -> float:
        """Δt_r, the rollouts' Euler step, for the control period ``dt`` (s) and the level's ``horizon``."""
        if self.dt is None:
            return dt
        if horizon is None:
            raise ConfigError(
                f"RolloutModel: dt={self.dt:g} s needs a fixed horizon (H steps of Δt_r); the shrinking horizon "
                f"counts control steps of Δt = {dt:g} s. Give the PathIntegral horizon=H"
            )
        if self.dt < dt * (1 - 1e-12):
            raise ConfigError(
                f"RolloutModel: dt={self.dt:g} s is shorter than the control period Δt = {dt:g} s; give dt >= Δt"
                f" or None"
            )
        return self.dt

    def start(self, x, p: np.ndarray) -> np.ndarray:
        """The rollouts' start x_r = s(x) of one control step; with a ``params_map`` π, the
        rollouts' parameter vector ``p`` is set to π(x) in place first."""
        if self.params_map is not None:
            p[:] = np.asarray(self.params_map(x), dtype=float).ravel()
        return x if self.state_map is None else np.asarray(self.state_map(x), dtype=float).ravel()

    def check_outer(self, hierarchy, level_index: int) -> None:
        """Whether the maps fit the level ``level_index`` of ``hierarchy`` (the level's own)."""
        nx, nu = hierarchy.system.nx, hierarchy.system.nu
        inner = self.hierarchy.system
        sm, im, pm = self.state_map, self.input_map, self.params_map
        if pm is not None and pm.numel_in(0) != nx:
            raise ConfigError(
                f"RolloutModel: params_map takes {pm.numel_in(0)} numbers; the hierarchy's state has {nx}"
            )
        if sm is None and inner.nx != nx:
            raise ConfigError(
                f"RolloutModel: without a state_map the rollout state ({inner.nx}) must have the size of the "
                f"hierarchy's ({nx}); give state_map = casadi.Function x -> x_r"
            )
        if sm is not None and sm.numel_in(0) != nx:
            raise ConfigError(f"RolloutModel: state_map takes {sm.numel_in(0)} numbers; the hierarchy's state has {nx}")
        if im is None and inner.nu != nu:
            raise ConfigError(
                f"RolloutModel: without an input_map the rollout input ({inner.nu}) must have the size of the "
                f"hierarchy's ({nu}); give input_map = casadi.Function (x, u_r) -> v_k"
            )
        if im is not None and (im.numel_in(0) != nx or im.numel_out(0) != nu):
            raise ConfigError(
                f"RolloutModel: input_map is ({im.numel_in(0)}, {im.numel_in(1)}) -> {im.numel_out(0)}; the level "
                f"{level_index + 1} needs (x: {nx}, u_r: {inner.nu}) -> v_k: {nu}"
            )


SAMPLER_OPTIONS = tuple(f.name for f in fields(Sampler))


def _sampler_property(name: str) -> property:
    """``PathIntegral.<name>``: the option of its :class:`Sampler` (read and set)."""

    def get(self):
        return getattr(self.sampler, name)

    def set_(self, value):
        setattr(self.sampler, name, value)

    return property(get, set_, doc=f"``sampler.{name}`` (see :class:`Sampler`).")


class PathIntegral(ExternalController):
    """Path-integral controller for one hierarchy level: the estimator's options, and how its
    rollouts run in ``sampler``.

    The estimator has three quantities tied by λ = α ŝ²: the noise variance ŝ² (``noise_variance``),
    the control cost weight α (``alpha``) and the temperature λ (``lam``). The parameterisation
    is (``noise_variance``, ``alpha``), as the scenarios' ``noise_variance`` and ``alpha``;
    ``lam`` is then α ŝ². Any other two of (ŝ², α, λ) fix the third (MPPI gives ŝ² and λ);
    giving all three inconsistently is an error. ``controller.noise`` is ŝ = √ŝ², the diffusion
    coefficient; ``noise=ŝ`` as an argument is deprecated (a fourth name for the first quantity).

    Parameters
    ----------
    samples : M, Monte Carlo rollouts per control step (≥ 1).
    noise_variance : ŝ² > 0, the noise variance (input units² per s).
    alpha : α > 0, weight of the control cost (α/2)‖ũ‖².
    lam : λ > 0, the temperature of the weights; by default α ŝ².
    running_cost : L(x), a scalar SX expression of the system's state (and parameters), 1/s.
    terminal_cost : φ(x_T), a scalar SX expression (default 0).
    horizon : None (shrinking to T, the paper's) or H ≥ 1 steps (receding).
    importance_sampling : sample around the warm-started nominal sequence (see module doc).
    params : extra parameters the costs use (e.g. a cost weight), as Parameters.
    task_space : act only in the row space of the level's own task: the level's input is
        u_k = Λ_k⁺Λ_k v instead of v (Λ_k activation-scaled as for a PD level; with damping
        Λ_μ⁺Λ_k v), as a PD level's u_k = Λ_k⁺(…) is; the estimator uses G̃ = G N_k ∂u_k/∂v.
        The paper's ũ also has components that do not move σ_k; they only disturb the levels
        below (two agents: the spacing drifts). Default False (the paper's).
    smoothing : a :class:`~nspi_sym.controllers.smoothing.Smoothing` of the applied sequence
        (Savitzky–Golay or low-pass), applied to this level's own input before the hierarchy
        projects it, so strict priority holds; None (default) applies the raw estimate.
    cost_timing : "start" (default) charges L(x_t) for t < H, as the iLQR and MPPI costs do;
        "end" charges L(x_{t+1}), the paper's S ≈ φ(x_T) + Σ_{i=1}^{τ} L(x_i) Δt (the ``paper`` presets).
    ess_target : None (default: λ fixed at α ŝ², the paper's) or q in (0, 1]: adaptive temperature,
        λ_t chosen each step so that the weights' effective sample size is q·M (see the module
        doc; the importance-sampling correction keeps the configured α). Recorded per step in
        ``stats["lam"]`` (λ_t; λ when off) and ``stats["ess"]``.
    rollout : a :class:`RolloutModel`: the rollouts run on that hierarchy through its state and
        input maps (a reduced model); None (default) rolls out the level's own hierarchy.
    sampler : a :class:`Sampler`: backend, precision, lanes, threads, rng, seed, block, chunk,
        keep_noise (default ``Sampler()``). The controller keeps its own copy; its options read
        and set as attributes (``controller.threads``).

    The sampler's options as keyword arguments (``PathIntegral(threads=2)``) are deprecated: they
    work for one release, with a :class:`DeprecationWarning` naming the new spelling.
    """

    def __init__(
        self,
        samples: int = 10_000,
        noise: float | None = None,
        noise_variance: float | None = None,
        alpha: float | None = None,
        lam: float | None = None,
        running_cost=None,
        terminal_cost=None,
        horizon: int | None = None,
        importance_sampling: bool = False,
        params=(),
        *,
        task_space: bool = False,
        smoothing: Smoothing | None = None,
        cost_timing: str = "start",
        ess_target: float | None = None,
        sampler: Sampler | None = None,
        rollout: RolloutModel | None = None,
        **sampler_options,
    ):
        unknown = sorted(set(sampler_options) - set(SAMPLER_OPTIONS))
        if unknown:
            raise TypeError(f"PathIntegral() got unexpected keyword argument(s) {unknown}")
        if sampler is not None and not isinstance(sampler, Sampler):
            raise ConfigError(f"sampler={sampler!r} must be None or a nspi_sym.controllers.path_integral.Sampler")
        if sampler_options:
            given = ", ".join(f"{k}={v!r}" for k, v in sampler_options.items())
            if sampler is not None:
                raise ConfigError(
                    f"PathIntegral({given}) and sampler=: give the sampler's options in Sampler(...) only"
                )
            warnings.warn(
                f"PathIntegral({given}) is deprecated; use PathIntegral(sampler=Sampler({given}))",
                NspiDeprecationWarning,
                stacklevel=2,
            )
            sampler = Sampler(**sampler_options)
        # the controller's own copy, checked (a Sampler set up by attribute is checked here too)
        self.sampler = Sampler(**{f: getattr(sampler or Sampler(), f) for f in SAMPLER_OPTIONS})
        samples = checks.integer(samples, "samples", hint=" (M, the number of rollouts)")
        if noise is not None:
            warnings.warn(
                f"PathIntegral(noise={noise!r}) is deprecated; use PathIntegral(noise_variance=...), ŝ² = noise²",
                NspiDeprecationWarning,
                stacklevel=2,
            )
        if noise is not None and noise_variance is not None:
            if not math.isclose(noise**2, noise_variance, rel_tol=1e-12):
                raise ConfigError(
                    f"noise={noise} and noise_variance={noise_variance} disagree (ŝ² must equal the variance)"
                )
        if noise_variance is not None:
            noise = math.sqrt(checks.positive(noise_variance, "noise_variance", hint=" (ŝ²)"))
        for name, value in (("noise", noise), ("alpha", alpha), ("lam", lam)):
            if value is not None:
                checks.positive(value, name)
        if noise is not None and noise**2 > MAX_NOISE_VARIANCE:
            raise ConfigError(
                f"noise variance ŝ² = {noise**2:.3g} is above {MAX_NOISE_VARIANCE:.0e}: the rollouts' squared states "
                f"and costs would overflow to inf; ŝ is in input units per √s, choose a noise of the inputs' scale"
            )
        given = sum(v is not None for v in (noise, alpha, lam))
        if given < 2:
            raise ConfigError("give two of noise_variance (ŝ²), alpha (α), lam (λ); λ = α ŝ²")
        if noise is None:
            noise = math.sqrt(lam / alpha)
        elif alpha is None:
            alpha = lam / noise**2
        elif lam is None:
            lam = alpha * noise**2
        elif not math.isclose(lam, alpha * noise**2, rel_tol=1e-9):
            raise ConfigError(
                f"lam={lam} must equal alpha·noise² = {alpha * noise**2} (λ = α ŝ²); give only two of them"
            )
        horizon = checks.optional_integer(horizon, "horizon", none="shrinking to T", hint=" (steps)")
        if running_cost is None:
            raise ConfigError("running_cost is required: a scalar SX expression L(x) of the system's state")
        self.samples = int(samples)
        self.noise = float(noise)
        self.alpha = float(alpha)
        self.lam = float(lam)
        self.running_cost = scalar_cost(running_cost, "running_cost")
        self.terminal_cost = scalar_cost(0 if terminal_cost is None else terminal_cost, "terminal_cost")
        self.horizon = horizon
        self.importance_sampling = bool(importance_sampling)
        self.params = params if isinstance(params, ParameterSet) else ParameterSet(params)
        self.task_space = bool(task_space)
        self.cost_timing = checks.choice(cost_timing, "cost_timing", COST_TIMINGS)
        if smoothing is not None and not isinstance(smoothing, Smoothing):
            raise ConfigError(f"smoothing={smoothing!r} must be None or a nspi_sym.controllers.smoothing.Smoothing")
        self.smoothing = smoothing
        if ess_target is not None and (
            not checks.is_number(ess_target) or not (math.isfinite(ess_target) and 0 < ess_target <= 1)
        ):
            raise ConfigError(
                f"ess_target={ess_target!r} must be None (λ = α ŝ² fixed) or a number in (0, 1] "
                f"(the effective sample size to hold, as a fraction of samples M)"
            )
        self.ess_target = None if ess_target is None else float(ess_target)
        if rollout is not None and not isinstance(rollout, RolloutModel):
            raise ConfigError(f"rollout={rollout!r} must be None or a nspi_sym.controllers.path_integral.RolloutModel")
        self.rollout = rollout

    backend = _sampler_property("backend")
    precision = _sampler_property("precision")
    lanes = _sampler_property("lanes")
    threads = _sampler_property("threads")
    rng = _sampler_property("rng")
    seed = _sampler_property("seed")
    block = _sampler_property("block")
    chunk = _sampler_property("chunk")
    keep_noise = _sampler_property("keep_noise")

    @property
    def noise_variance(self) -> float:
        return self.noise**2

    def __repr__(self) -> str:
        hz = "shrinking" if self.horizon is None else self.horizon
        return (
            f"PathIntegral(M={self.samples}, ŝ²={self.noise_variance:g}, α={self.alpha:g}, λ={self.lam:g}, "
            f"horizon={hz}, importance_sampling={self.importance_sampling}"
            + (", task_space=True" if self.task_space else "")
            + (f", ess_target={self.ess_target:g}" if self.ess_target is not None else "")
            + (f", precision={self.precision!r}" if self.precision != "float64" else "")
            + (f", rollout={self.rollout.hierarchy.name!r}" if self.rollout is not None else "")
            + (f", smoothing={self.smoothing!r})" if self.smoothing is not None else ")")
        )

    def bind(self, hierarchy, level_index: int) -> PathIntegralPolicy:
        return PathIntegralPolicy(self, hierarchy, level_index)
