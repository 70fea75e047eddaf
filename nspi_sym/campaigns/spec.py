"""What a campaign computes: its spec, its identity (the key of its results) and its seeds.

A campaign runs ``trials`` seeded trials of each of its controllers on one scenario. Trial i's
seed is derived from the campaign seed S and the index alone, ``SeedSequence(S, spawn_key=(i,))``
(the i-th child of ``SeedSequence(S)``), so a trial's result does not depend on how many workers
run the campaign or in which order. The key is a hash of the kind, scenario, seed and every
parameter value that can change a result (:data:`RESULT_NEUTRAL` ones are left out).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from .. import checks
from ..errors import ConfigError
from .json_output import clean_json
from .parameter_names import canonical, legacy
from .trial import parse_controllers

FORMAT = 1
RESULT_NEUTRAL = ("sampler.threads",)


@dataclass
class CampaignSpec:
    """What a campaign computes. ``key`` identifies its results (scenario, parameters, seed, kind)."""

    kind: str  # "run" (one controller, flat summary) or "compare" (summary per controller)
    scenario: str
    controllers: list[str]
    trials: int
    seed: int
    overrides: dict = field(default_factory=dict)  # preset values with the --set ones on top
    values: dict = field(default_factory=dict)
    key: str = ""
    preset: dict = field(default_factory=dict)  # presets.preset_record of the preset that ran
    assignments: dict = field(default_factory=dict)  # the --set values alone

    def identity(self) -> dict:
        return {
            "kind": self.kind,
            "scenario": self.scenario,
            "seed": self.seed,
            # hashed under the names parameters had before their prefixes, so stored campaigns keep their keys
            "values": legacy({k: v for k, v in self.values.items() if k not in RESULT_NEUTRAL}),
        }

    def to_json(self) -> dict:
        return {
            "format": FORMAT,
            "kind": self.kind,
            "scenario": self.scenario,
            "controllers": self.controllers,
            "trials": self.trials,
            "seed": self.seed,
            "overrides": self.overrides,
            "values": self.values,
            "key": self.key,
            "preset": self.preset,
            "assignments": self.assignments,
        }


def make_spec(
    kind: str, scenario: str, controllers, trials, seed, overrides: dict | None = None, preset: str | None = None
) -> CampaignSpec:
    """A validated :class:`CampaignSpec`; every mistake is a :class:`ConfigError` naming it.

    ``preset`` (a name of the scenario's presets or a preset file, :mod:`.presets`; None: the
    scenario's defaults) is applied under ``overrides`` (the ``--set`` values).
    """
    from .. import scenarios
    from .presets import apply_preset, preset_record

    if kind not in ("run", "compare"):
        raise ConfigError(f"campaign kind {kind!r} must be 'run' or 'compare'")
    controllers = parse_controllers(controllers)
    if kind == "run" and len(controllers) != 1:
        raise ConfigError(f"a run has one controller, got {controllers}; use compare for several")
    trials = check_trials(trials)
    seed = check_seed(seed)
    scen = scenarios.get(scenario)
    assignments = dict(overrides or {})
    overrides, chosen = apply_preset(scen, preset, assignments)
    assignments = scen.canonical(assignments, chosen.values if chosen else None, warn=False)
    values = {
        k: v
        for k, v in clean_json(scen.values(overrides)).items()
        if not (scen.parameters[k].later and v == scen.parameters[k].default)
    }
    spec = CampaignSpec(
        kind,
        scenario,
        controllers,
        trials,
        seed,
        clean_json(overrides),
        values,
        preset=clean_json(preset_record(chosen)),
        assignments=clean_json(assignments),
    )
    spec.key = hashlib.sha256(json.dumps(spec.identity(), sort_keys=True).encode()).hexdigest()[:20]
    return spec


def describe_difference(old: dict, spec: CampaignSpec) -> str:
    """What differs between a stored campaign.json and ``spec``, for error messages."""
    diffs = []
    for name in ("kind", "scenario", "seed"):
        if old.get(name) != getattr(spec, name):
            diffs.append(f"{name} {old.get(name)!r} (stored) vs {getattr(spec, name)!r} (asked)")
    old_values = canonical(old.get("values"), warn=False)
    old_values = {k: v for k, v in old_values.items() if k not in RESULT_NEUTRAL}
    new_values = {k: v for k, v in spec.values.items() if k not in RESULT_NEUTRAL}
    changed = sorted(k for k in set(old_values) | set(new_values) if old_values.get(k) != new_values.get(k))
    if changed:
        shown = ", ".join(f"{k}: {old_values.get(k)!r} vs {new_values.get(k)!r}" for k in changed[:6])
        diffs.append(f"parameters {shown}" + (" ..." if len(changed) > 6 else ""))
    if old.get("controllers") != spec.controllers:
        diffs.append(f"controllers {old.get('controllers')} vs {spec.controllers}")
    if old.get("trials") != spec.trials:
        diffs.append(f"trials {old.get('trials')} vs {spec.trials}")
    old_preset = (old.get("preset") or {}).get("name")
    old_sets = old.get("assignments") or {}
    if changed and (old_preset != spec.preset.get("name") or old_sets != spec.assignments):
        # the usual cause: resuming without the --preset/--set the campaign was started with
        sets = " ".join(f"--set {k}={json.dumps(v)}" for k, v in sorted(old_sets.items()))
        diffs.append(f"it was started with --preset {old_preset}" + (f" {sets}" if sets else "") + "; pass the same")
    return "; ".join(diffs) if diffs else "nothing"


def check_trials(trials) -> int:
    return checks.integer(trials, "trials", hint=" (the number of seeds to run)")


def check_seed(seed) -> int:
    return checks.integer(seed, "seed", minimum=0)


def trial_seed(seed: int, index: int) -> int:
    """The seed of trial ``index`` of a campaign seeded ``seed``: a 64-bit integer drawn from
    ``SeedSequence(seed, spawn_key=(index,))``, independent of worker count and order."""
    ss = np.random.SeedSequence(check_seed(seed), spawn_key=(int(index),))
    return int(ss.generate_state(1, dtype=np.uint64)[0])
