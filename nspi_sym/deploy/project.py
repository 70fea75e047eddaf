"""Write an exported controller's C project: generated sources, header, Makefile, CMakeLists.txt, example.

Layout of ``out_dir``:

* ``nspi_controller.h`` / ``nspi_controller.c``: the API (options, parameters by name, step,
  stats, status codes) and the hierarchy's input with the PD memory and input limits;
* ``nspi_model.h`` / ``nspi_model.c`` (generated): sizes, state/input names, the parameter
  table (names as in ``nspi show``, offsets, sizes), default parameter values, x₀, Δt, T;
* ``nspi_generated.c`` / ``.h``: CasADi's generated code of the hierarchy's functions
  (:mod:`.functions`) and of the external level's functions;
* ``nspi_level.h`` and one level implementation: ``nspi_level_none.c`` (PD only),
  ``nspi_level_pi.c`` (:mod:`.pi`) or ``nspi_level_ilqr.c`` (:mod:`.ilqr`);
* ``main.c``: the closed loop on the design model from x₀, CSV on standard output;
* ``Makefile`` (default target: ``example`` and the static and shared libraries) and
  ``CMakeLists.txt``.

It needs a C99 compiler and libm only.

``nspi-export-files.txt`` lists every file the export writes and every file its build makes
(``example``, the libraries, the object files), written before them. An existing ``out_dir``
must be empty or hold such a list: only the listed files are replaced or deleted (a file of
the earlier export that this one does not write, a stale build product); any other file in the
folder is kept. A non-empty folder without the list is refused, naming what it holds.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from .. import checks
from ..controller import parameter_values
from ..errors import ConfigError
from ..hierarchy import Hierarchy
from ..simulate import check_steps
from .functions import generate_c, hierarchy_functions, work_sizes

_CORE_TEMPLATES = ("nspi_controller.h", "nspi_controller.c", "nspi_level.h", "main.c")
_SIMD_MATH = ("sin", "cos", "tan", "exp", "log", "pow", "atan", "atan2", "tanh", "sinh", "cosh", "asin", "acos", "erf")


@dataclass
class Design:
    """What the exported controller is designed for: start state, times, parameters, method."""

    hierarchy: Hierarchy
    x0: np.ndarray
    T: float
    dt: float
    p: np.ndarray  # the full parameter vector (defaults of the exported library)
    method: str
    seed: int
    n_steps: int
    aliases: dict = field(default_factory=dict)  # other name -> hierarchy parameter name (set_param accepts both)
    # hierarchy parameter name -> (lower, upper, strict): set_param refuses a value < lower (<= if strict) or > upper
    bounds: dict = field(default_factory=dict)


@dataclass
class LevelCode:
    """The external level's part of the project (nothing for a PD-only hierarchy)."""

    sources: list[str] = field(default_factory=lambda: ["nspi_level_none.c"])  # templates to copy, compiled
    headers: list[str] = field(default_factory=list)  # templates to copy
    files: dict[str, str] = field(default_factory=dict)  # generated file name -> text
    functions: list[ca.Function] = field(default_factory=list)  # added to nspi_generated.c
    defines: dict[str, object] = field(default_factory=dict)  # added to nspi_model.h


def c_double(value: float) -> str:
    """A C literal of ``value`` that reads back to the same double."""
    value = float(value)
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "-INFINITY"
    return repr(value)


def c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def c_array(values) -> str:
    values = [c_double(v) for v in np.asarray(values, dtype=float).ravel()]
    return "{" + ", ".join(values or ["0.0"]) + "}"


def check_design(hierarchy, *, x0, T, dt, params=None, seed=0, method="euler", aliases=None, bounds=None) -> Design:
    """The checked export arguments (clear :class:`ConfigError` for each bad one); which level is
    written is the hierarchy's (:mod:`.levels`)."""
    if not isinstance(hierarchy, Hierarchy):
        raise ConfigError(f"export() needs a Hierarchy, got {type(hierarchy).__name__}")
    T, dt, n_steps = check_steps(T, dt, method)
    x = hierarchy.system.check_state(x0, "x0")
    p = parameter_values(hierarchy, params, dt)
    seed = checks.integer(seed, "seed", 0, maximum=2**64 - 1, hint=" (the exported controller's uint64 seed)")
    aliases = dict(aliases or {})
    for alias, target in aliases.items():
        if target not in hierarchy.params:
            raise ConfigError(
                f"aliases: {alias!r} -> {target!r}, which is not a parameter; they are {hierarchy.params.names}"
            )
        if alias in hierarchy.params and alias != target:
            raise ConfigError(f"aliases: {alias!r} is already the name of another parameter")
    checked = {}
    for name, bound in dict(bounds or {}).items():
        target = aliases.get(name, name)
        if target not in hierarchy.params:
            raise ConfigError(f"bounds: {name!r} is not a parameter (or alias); they are {hierarchy.params.names}")
        try:
            lower, upper, strict = float(bound[0]), float(bound[1]), bool(bound[2])
        except (TypeError, ValueError, IndexError):
            raise ConfigError(f"bounds[{name!r}] = {bound!r} must be (lower, upper, strict)") from None
        if math.isnan(lower) or math.isnan(upper) or lower > upper:
            raise ConfigError(f"bounds[{name!r}] = {bound!r}: need lower <= upper (±inf for none)")
        checked[target] = (lower, upper, strict)
    return Design(hierarchy, x, T, dt, p, method, seed, n_steps, aliases, checked)


def model_files(d: Design, level: LevelCode, sizes: dict[str, int]) -> tuple[str, str]:
    """nspi_model.h and nspi_model.c: sizes, names, parameter table and defaults."""
    h = d.hierarchy
    sysm = h.system
    defines = {
        "NSPI_NX": sysm.nx,
        "NSPI_NU": sysm.nu,
        "NSPI_NMEM": h.n_mem,
        "NSPI_NV": h.n_v,
        "NSPI_NP": h.params.size,
        "NSPI_NPARAMS": len(h.params) + sum(a != t for a, t in d.aliases.items()),
        "NSPI_DT": c_double(d.dt),
        "NSPI_T0": "0.0",
        "NSPI_T_FINAL": c_double(d.T),
        "NSPI_N_STEPS": d.n_steps,
        "NSPI_SEED": f"{d.seed}ULL",
        "NSPI_METHOD": c_string(d.method),
        **{f"NSPI_SZ_{k}": v for k, v in sizes.items()},
        **level.defines,
    }
    lines = [
        f"/* nspi_model.h: generated by nspi_sym.export for hierarchy {h.name!r} (do not edit). */",
        "#ifndef NSPI_MODEL_H",
        "#define NSPI_MODEL_H",
        "",
    ]
    lines += [f"#define {k} {v}" for k, v in defines.items()]
    lines += [
        "",
        "typedef struct {",
        "    const char *name;  /* as in `nspi show` */",
        "    int offset;        /* in p */",
        "    int size;",
        "    double lower;      /* bounds of every entry (the scenario's, as `nspi show` lists them) */",
        "    double upper;",
        "    int strict;        /* 1: every entry must be > lower */",
        "} nspi_param_info;",
        "",
        "extern const nspi_param_info nspi_params[];  /* NSPI_NPARAMS entries */",
        "extern const double nspi_p_default[];       /* NSPI_NP values */",
        "extern const double nspi_x0[];              /* NSPI_NX values: the scenario's start state */",
        "extern const char *const nspi_state_names[];",
        "extern const char *const nspi_input_names[];",
        "",
        "#endif",
        "",
    ]
    header = "\n".join(lines)
    table, off = [], 0
    where = {}

    def bounds(name: str) -> str:
        lower, upper, strict = d.bounds.get(name, (-math.inf, math.inf, False))
        return f"{c_double(lower)}, {c_double(upper)}, {int(strict)}"

    for par in h.params:
        table.append(f"    {{{c_string(par.name)}, {off}, {par.size}, {bounds(par.name)}}},")
        where[par.name] = (off, par.size)
        off += par.size
    for alias, target in d.aliases.items():
        if alias != target:
            at, size = where[target]
            table.append(f"    {{{c_string(alias)}, {at}, {size}, {bounds(target)}}},  /* = {target} */")
    if not table:
        table.append('    {"", 0, 0, 0.0, 0.0, 0},')
    source = "\n".join(
        [
            f"/* nspi_model.c: generated by nspi_sym.export for hierarchy {h.name!r} (do not edit). */",
            "#include <math.h>",
            '#include "nspi_model.h"',
            "",
            "const nspi_param_info nspi_params[] = {",
            *table,
            "};",
            f"const double nspi_p_default[] = {c_array(d.p)};",
            f"const double nspi_x0[] = {c_array(d.x0)};",
            f"const char *const nspi_state_names[] = {{{', '.join(c_string(s) for s in sysm.state_names)}}};",
            f"const char *const nspi_input_names[] = {{{', '.join(c_string(s) for s in sysm.input_names)}}};",
            "",
        ]
    )
    return header, source


def _template(name: str) -> str:
    return resources.files(__package__).joinpath("templates", name).read_text()


FILES_FILE = "nspi-export-files.txt"
_BUILT = ("example", "main.o", "libnspi_controller.a", "libnspi_controller.so")


def export_files(out_dir) -> list[str] | None:
    """The files an earlier export listed as its own in ``out_dir`` (None: no export's list there)."""
    try:
        text = (Path(out_dir) / FILES_FILE).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    return [line for line in text.splitlines() if line.strip() and "/" not in line and line not in ("..", ".")]


def check_export_directory(out_dir) -> list[str]:
    """The files of an earlier export that writing into ``out_dir`` replaces ([] for a new or empty
    folder); a :class:`ConfigError` for a file, or a non-empty folder no export wrote."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"out_dir={str(out)!r} exists and is not a directory; choose a directory")
    if not out.exists():
        return []
    owned = export_files(out)
    if owned is not None:
        return [name for name in owned if (out / name).is_file()]
    entries = sorted(e.name for e in out.iterdir())
    if entries:
        shown = ", ".join(entries[:8]) + (f" and {len(entries) - 8} more" if len(entries) > 8 else "")
        raise ConfigError(
            f"out_dir={str(out)!r} is not empty and no export wrote it (it holds {shown}; no {FILES_FILE}); "
            f"nothing was written: choose a new or empty directory"
        )
    return []


def _list_files(out: Path, names: list[str]) -> None:
    """Write the export's file list (before the files themselves), fsynced."""
    with open(out / FILES_FILE, "w", encoding="utf-8") as fh:
        fh.write("".join(f"{n}\n" for n in names))
        fh.flush()
        os.fsync(fh.fileno())


def write_project(d: Design, level: LevelCode, out_dir) -> Path:
    """Write the project into ``out_dir`` (created; see the module docstring for what is replaced)."""
    out = Path(out_dir)
    previous = check_export_directory(out)
    out.mkdir(parents=True, exist_ok=True)
    written = [
        "nspi_generated.c",
        "nspi_generated.h",
        "nspi_model.h",
        "nspi_model.c",
        *_CORE_TEMPLATES,
        *level.sources,
        *level.headers,
        *level.files,
        "Makefile",
        "CMakeLists.txt",
    ]
    built = [*_BUILT, *(n[:-2] + ".o" for n in written if n.endswith(".c") and n != "main.c")]
    names = list(dict.fromkeys([*written, *built]))
    _list_files(out, list(dict.fromkeys([*previous, *names])))  # a crash mid-write leaves every file listed
    for name in previous:  # the earlier export's files: rewritten below, or stale
        if name not in written and (out / name).is_file():
            (out / name).unlink()
    core = hierarchy_functions(d.hierarchy, d.method)
    generate_c(core + level.functions, out)
    header, source = model_files(d, level, work_sizes(core))
    (out / "nspi_model.h").write_text(header)
    (out / "nspi_model.c").write_text(source)
    for name in (*_CORE_TEMPLATES, *level.sources, *level.headers):
        (out / name).write_text(_template(name))
    for name, text in level.files.items():
        (out / name).write_text(text)
    level_sources = " ".join([*level.sources, *(n for n in level.files if n.endswith(".c"))])
    no_builtin = " ".join(f"-fno-builtin-{f}" for f in ("sincos", *_SIMD_MATH))
    (out / "Makefile").write_text(
        _template("Makefile.in").replace("@LEVEL_SOURCES@", level_sources).replace("@NO_BUILTIN@", no_builtin)
    )
    (out / "CMakeLists.txt").write_text(_template("CMakeLists.txt.in").replace("@LEVEL_SOURCES@", level_sources))
    for name in built:  # build products of an earlier design: never left to link against the new one
        if (out / name).is_file():
            (out / name).unlink()
    _list_files(out, names)
    return out
