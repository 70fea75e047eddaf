"""Named parameter sets of a scenario: ``paper``, ``recommended`` and preset files.

A preset is a partial assignment of a scenario's parameters. Values resolve in the order

    scenario defaults  <  preset  <  ``--set NAME=VALUE``

so a preset changes only what it names and ``--set`` always wins. A scenario's presets are
data: one JSON file per preset, ``nspi_sym/scenarios/presets/<scenario>/<name>.json`` (shipped
with the package), read by :func:`load_presets` into the scenario's table: ``paper`` (the
paper's settings exactly, for the paper's two scenarios), ``recommended`` (the project's best
tested configuration) and ``realtime``. Such a file names, per controller, the result file
that backs it (``"measured": {"pi": "results/<campaign>/summary.json"}``, relative to the
repository) and the ``command`` that wrote it; ``nspi show`` reads the success counts from
those files. What a preset measured lives in its result files, never in the preset.

A preset may also be a PATH to a JSON file (UTF-8), as ``nspi tune`` writes it::

    {"scenario": "two-agents", "controller": "pi" or null, "values": {...}, "note": "...",
     "measured": {"pi": {"success_rate": 1.0, "ms_per_step": 0.49, "trials": 3, "seed": 0, "point": 11}}}

``controller`` names the controller the values were tuned for (null: all). The values are
scenario parameters, so they apply to every controller of a campaign; the controller is
recorded with the preset. ``measured`` (optional) is what the preset measured, per controller:
the path of a result file (a campaign's summary.json), a text or an object (a tuner's: success
rate, objective, trials, seed, point); it is shown by ``nspi show`` and recorded, never
applied. ``command`` (optional) is the command that measured it. ``name`` (optional) names the preset (default: the
file's stem). Tuner files written before ``measured`` existed kept ``success_rate`` and
``objective`` at the top level: they are read into ``measured``. A file for another scenario,
an unknown key or a value of the wrong type is an error naming it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..errors import ConfigError
from .parameter_names import canonical

DEFAULT_PRESET = "recommended"
NO_PRESET = "defaults"  # the scenario's own defaults, nothing changed


@dataclass(frozen=True)
class Preset:
    """A named partial assignment of a scenario's parameters.

    ``measured``: controller -> what this preset measured for it: the result file that backs
    it (``"results/two-agents/summary.json"``) or a tuner's numbers, shown next to the preset by
    ``nspi show`` (:func:`measured_text`). ``command``: the command that measured it.
    """

    name: str
    values: dict
    note: str
    measured: dict = field(default_factory=dict)
    controller: str | None = None
    source: str = "table"  # "table" (the scenario's) or the path of a preset file
    command: str = ""

    def describe(self) -> dict:
        out = {
            "values": dict(self.values),
            "note": self.note,
            "measured": dict(self.measured),
            "controller": self.controller,
            "source": self.source,
        }
        if self.command:
            out["command"] = self.command
        return out


PRESET_KEYS = ("scenario", "controller", "values", "note", "measured", "name", "command")
PACKAGED = Path(__file__).resolve().parents[1] / "scenarios" / "presets"  # <scenario>/<name>.json
REPOSITORY = Path(__file__).resolve().parents[2]  # what the "measured" paths of the packaged presets are relative to
LEGACY_MEASURED = ("success_rate", "objective")  # top-level keys of older tuner files, read into "measured"


def read_preset_json(path) -> dict:
    """The JSON object stored in the preset file ``path`` (UTF-8), or a :class:`ConfigError` naming the file."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"preset file {str(p)!r} does not exist") from None
    except OSError as exc:
        raise ConfigError(f"preset file {str(p)!r} cannot be read ({exc.strerror or exc}); give a JSON file") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"preset file {str(p)!r} is not UTF-8 text (byte {exc.start} is {raw[exc.start : exc.start + 1]!r}); "
            f"save it as UTF-8 JSON"
        ) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"preset file {str(p)!r} is not readable JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"preset file {str(p)!r} must hold a JSON object with 'scenario' and 'values'")
    return data


def load_preset_file(path, scenario: str) -> Preset:
    """The preset stored in the JSON file ``path`` (format in the module docstring), for ``scenario``."""
    p = Path(path)
    data = read_preset_json(p)
    unknown = sorted(set(data) - set(PRESET_KEYS) - set(LEGACY_MEASURED))
    if unknown:
        raise ConfigError(
            f"preset file {str(p)!r} has unknown key(s) {unknown}; expected {', '.join(PRESET_KEYS)} "
            f"(what a preset measured goes under 'measured')"
        )
    if data.get("scenario") != scenario:
        raise ConfigError(
            f"preset file {str(p)!r} is for scenario {data.get('scenario')!r}, not {scenario!r}; "
            f"use it with that scenario or write one for {scenario!r}"
        )
    values = data.get("values")
    if not isinstance(values, dict):
        raise ConfigError(f"preset file {str(p)!r}: 'values' must be an object NAME -> VALUE, got {values!r}")
    values = canonical(values, what=f"preset file {str(p)!r}: parameter")
    controller = data.get("controller")
    if controller is not None:
        from .controllers import CONTROLLERS

        if not isinstance(controller, str) or controller not in CONTROLLERS:
            raise ConfigError(
                f"preset file {str(p)!r}: controller {controller!r} must be one of {list(CONTROLLERS)} (a name) or null"
            )
    for key in ("note", "name", "command"):
        if data.get(key) is not None and not isinstance(data[key], str):
            raise ConfigError(f"preset file {str(p)!r}: {key!r} must be a text, got {data[key]!r}")
    measured = data.get("measured", {})
    if not isinstance(measured, dict):
        raise ConfigError(
            f"preset file {str(p)!r}: 'measured' must be an object CONTROLLER -> what it measured, got {measured!r}"
        )
    legacy = {k: data[k] for k in LEGACY_MEASURED if k in data}
    if legacy and (controller or "all") not in measured:
        measured = {**measured, controller or "all": legacy}
    return Preset(
        name=data.get("name") or p.stem,
        values=dict(values),
        note=data.get("note") or "",
        measured=dict(measured),
        controller=controller,
        source=str(p),
        command=data.get("command") or "",
    )


def load_presets(scenario: str, directory=None) -> dict[str, Preset]:
    """The presets of ``scenario``: every ``<name>.json`` in ``directory`` (default: the
    package's ``scenarios/presets/<scenario>/``), by name in alphabetical order, as the
    scenario's table (``source`` "table": ``--preset NAME`` reproduces them)."""
    folder = Path(directory) if directory is not None else PACKAGED / scenario
    out = {}
    for path in sorted(folder.glob("*.json")):
        preset = load_preset_file(path, scenario)
        out[preset.name] = replace(preset, source="table")
    return out


def measured_text(what, controller: str | None = None) -> str:
    """What a preset measured for one controller, as ``nspi show`` prints it.

    A result file (``results/<campaign>/summary.json``, relative to the repository or the
    working directory): ``controller``'s successes, trials and collisions (every controller's
    when it has none there), then the path; a file that is
    not there (an installed package without the results): the path alone. A tuner's numbers:
    ``name value, ...``. Anything else: as text.
    """
    if isinstance(what, dict):
        return ", ".join(f"{k} {v}" for k, v in what.items())
    text = str(what)
    if not text.endswith(".json"):
        return text
    for base in (REPOSITORY, Path.cwd()):
        try:
            summary = json.loads((base / text).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        return f"{_summary_line(summary, controller)} ({text})"
    return text


def _summary_line(summary: dict, controller: str | None) -> str:
    """``S/N, C collided`` of ``controller`` (or of each controller) in a campaign's summary.json."""
    per = summary.get("controllers")
    if not isinstance(per, dict):
        per = {summary.get("controller") or "?": summary}
    if controller in per:
        per = {controller: per[controller]}
    parts = []
    for name, s in per.items():
        if not isinstance(s, dict) or "successes" not in s:
            continue
        line = f"{s['successes']}/{s.get('trials', summary.get('trials'))}"
        if s.get("collisions"):
            line += f", {s['collisions']} collided"
        parts.append(f"{name} {line}" if len(per) > 1 else line)
    return "; ".join(parts) or "no success counts"


def is_preset_path(name: str) -> bool:
    """Whether ``name`` is meant as a preset file (a path to a .json file) rather than a table name."""
    return name.endswith(".json") or "/" in name or "\\" in name


def resolve_preset(scenario, name: str | None) -> Preset | None:
    """The :class:`Preset` called ``name`` of ``scenario`` (a Scenario), a preset file, or None.

    ``None`` or ``"defaults"``: no preset (the scenario's defaults). An unknown name is a
    :class:`ConfigError` listing the scenario's presets. The preset's values are checked
    against the scenario's parameters.
    """
    if name is None or name == NO_PRESET:
        return None
    if not isinstance(name, str) or not name:
        raise ConfigError(f"preset {name!r} must be a name or a path to a preset JSON file")
    table = getattr(scenario, "presets", {}) or {}
    if name in table:
        preset = table[name]
    elif is_preset_path(name):
        preset = load_preset_file(name, scenario.name)
    else:
        raise ConfigError(
            f"scenario {scenario.name!r} has no preset {name!r}; known presets: "
            f"{[NO_PRESET, *table]} (or a path to a preset JSON file)"
        )
    try:
        scenario.values(preset.values)
    except ConfigError as exc:
        raise ConfigError(f"preset {name!r} of scenario {scenario.name!r}: {exc}") from None
    return preset


def preset_record(preset: Preset | None) -> dict:
    """What summary.json and the report record about the preset that ran."""
    if preset is None:
        return {"name": NO_PRESET, "values": {}, "note": "the scenario's defaults", "controller": None}
    return {"name": preset.name, **preset.describe()}


def apply_preset(scenario, name: str | None, overrides: dict | None = None) -> tuple[dict, Preset | None]:
    """(preset values with ``overrides`` on top, the preset): what a campaign passes to ``Scenario.values``."""
    preset = resolve_preset(scenario, name)
    merged = dict(preset.values) if preset is not None else {}
    merged.update(scenario.canonical(overrides, merged))
    return merged, preset
