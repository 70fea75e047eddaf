"""Render the numbers of README.md and docs/*.md from the stored result files.

A page holds its numbers in *render blocks*: an HTML comment with the block's template,
then the rendered text, then an end marker::

    <!-- render
    | controller | success |
    | --- | --- |
    | PD {{@ two-agents controllers.pd }}| {{ .successes }}/{{ .trials }} |
    -->

    | controller | success |
    | --- | --- |
    | PD | 0/100 |

    <sub>From ... (commit ..., machine ...).</sub>

    <!-- end render -->

Placeholders in a template:

* ``{{ RUN KEY | FORMAT }}``: the value at the dotted KEY (``controllers.pi.final_error.mean``;
  integers index lists) of the file RUN. RUN is a folder name of results/ (``two-agents`` is
  ``results/two-agents/summary.json``) or a path from the repository root ending in ``.json``
  (``benchmarks/results/pi_step.json``). FORMAT is a Python format spec (``.2f``, ``d``, ``.3g``)
  or one of the named formats of :data:`FORMATS`; without one the value is printed as is.
* ``{{@ RUN PREFIX }}`` prints nothing and sets RUN and the key PREFIX for the placeholders after
  it on the same line written ``{{ .KEY | FORMAT }}`` (one table row per run and controller).
* ``{{* RUN KEY }}`` repeats its line once per element of the list at KEY, each copy as if it
  began with ``{{@ RUN KEY.i }}`` (a table with one row per stored row).
* ``{{ RUN | run }}`` is a link to the file named by the commit it ran at. A missing value
  (JSON null) prints as "–".

Each block ends with one line naming every file its numbers come from, with the commit and the
machine of the run (the machine from the file, or from the campaign.json beside a summary.json).
Editing a result file without re-rendering makes ``tests/test_docs.py`` fail.

    python tools/render_docs.py          # rewrite the pages
    python tools/render_docs.py --check  # exit 1 and name the pages that differ
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"<!-- render\n(?P<template>.*?)\n-->\n(?P<body>.*?)<!-- end render -->", re.S)
PLACEHOLDER = re.compile(r"\{\{(?P<ctx>@)?\s*(?P<expr>.*?)\s*\}\}")
ROWS = re.compile(r"\{\{\*\s*(?P<run>\S+)\s+(?P<key>\S+)\s*\}\}")


class RenderError(ValueError):
    """A template that names a missing file, key or format."""


def pages(root: Path = ROOT) -> list[Path]:
    """The pages that may hold render blocks: README.md and every Markdown file of docs/."""
    return [root / "README.md", *sorted((root / "docs").rglob("*.md"))]


def _sig(value: float, digits: int = 3) -> str:
    """``value`` to ``digits`` significant digits, without an exponent for 1e-4 ≤ |value| < 1e6."""
    if value == 0:
        return "0"
    text = f"{value:.{digits}g}"
    if "e" in text and 1 <= abs(value) < 1e6:  # 1145.3 → 1150, not 1.15e+03
        decimals = digits - 1 - math.floor(math.log10(abs(value)))
        text = f"{round(value, decimals):.0f}"
    return text


def _thousands(value: float) -> str:
    return f"{int(value):,}".replace(",", " ")


FORMATS = {
    "pct": lambda v: f"{_sig(100 * v, 2)} %",  # a rate in [0, 1] as a percentage, two significant digits
    "sig3": lambda v: _sig(v, 3),  # three significant digits
    "sig2": lambda v: _sig(v, 2),
    "thousands": _thousands,  # 10 000
    "mm1": lambda v: f"{1e3 * v:.1f}",  # metres as millimetres, one decimal
    "us": lambda v: f"{1e3 * v:.0f}",  # milliseconds as whole microseconds
}


def _format(value, spec: str, where: str) -> str:
    if value is None:
        return "–"
    if not spec:
        return str(value)
    if spec.startswith("pm"):  # a {mean, std} dict as "mean ± std" in the format after "pm"
        inner = spec[2:]
        return f"{_format(value['mean'], inner, where)} ± {_format(value['std'], inner, where)}"
    if spec in FORMATS:
        return FORMATS[spec](value)
    try:
        return format(value, spec)
    except (TypeError, ValueError) as exc:
        raise RenderError(f"{where}: cannot format {value!r} with {spec!r}: {exc}") from None


class Results:
    """The result files a rendering reads, loaded once each, relative to ``root``."""

    def __init__(self, root: Path = ROOT):
        self.root = root
        self._cache: dict[str, dict] = {}

    def path(self, run: str) -> Path:
        return self.root / (run if run.endswith(".json") else f"results/{run}/summary.json")

    def load(self, run: str, where: str) -> dict:
        if run not in self._cache:
            path = self.path(run)
            if not path.is_file():
                raise RenderError(f"{where}: no result file {path.relative_to(self.root)}")
            self._cache[run] = json.loads(path.read_text(encoding="utf-8"))
        return self._cache[run]

    def value(self, run: str, key: str, where: str):
        node = self.load(run, where)
        parts = key.split(".")
        while parts:  # the longest run of parts that names a key: keys may hold dots ("p99.9")
            for n in range(len(parts), 0, -1):
                name = ".".join(parts[:n])
                if isinstance(node, dict) and name in node:
                    node, parts = node[name], parts[n:]
                    break
                if isinstance(node, list) and n == 1 and name.isdigit() and int(name) < len(node):
                    node, parts = node[int(name)], parts[1:]
                    break
            else:
                raise RenderError(f"{where}: {self.path(run).relative_to(self.root)} has no {key!r}")
        return node

    def _campaign(self, run: str) -> dict:
        path = self.path(run).with_name("campaign.json")
        return json.loads(path.read_text(encoding="utf-8")) if path.is_file() and not run.endswith(".json") else {}

    def commit(self, run: str, where: str) -> str | None:
        data = self.load(run, where)
        source = data.get("source") or self._campaign(run).get("source")
        if not source and isinstance(data.get("controllers"), dict):
            found = {(c.get("source") or {}).get("commit") for c in data["controllers"].values()}
            source = {"commit": found.pop()} if len(found) == 1 and None not in found else None
        if not source or not source.get("commit"):
            return None
        return source["commit"][:7] + ("+" if source.get("dirty") else "")

    def machine(self, run: str, where: str) -> str:
        machine = self.load(run, where).get("machine") or self._campaign(run).get("machine")
        if not machine:
            return "machine not recorded"
        cpus = machine.get("cpu_count", machine.get("cpus"))
        parts = [machine.get("cpu") or machine.get("machine"), f"{cpus} CPUs" if cpus else None]
        platform = machine.get("platform", "")
        if platform:
            parts.append(platform.split("-with-")[0])
        return ", ".join(p for p in parts if p)

    def link(self, run: str, page: Path) -> str:
        return os.path.relpath(self.path(run), page.parent).replace(os.sep, "/")


def _expand_rows(template: str, results: Results, where: str) -> list[str]:
    """Each line with ``{{* RUN KEY }}`` repeated once per element of the list at KEY, each copy with
    ``{{@ RUN KEY.i }}`` in its place."""
    lines = []
    for line in template.split("\n"):
        match = ROWS.search(line)
        if match is None:
            lines.append(line)
            continue
        rows = results.value(match["run"], match["key"], where)
        if not isinstance(rows, list):
            raise RenderError(f"{where}: {match[0]} names no list")
        for i in range(len(rows)):
            lines.append(line[: match.start()] + f"{{{{@ {match['run']} {match['key']}.{i} }}}}" + line[match.end() :])
    return lines


def _render_template(template: str, results: Results, page: Path, where: str) -> tuple[str, list[str]]:
    used: list[str] = []
    lines = []
    for line in _expand_rows(template, results, where):
        context: tuple[str, str] | None = None

        def substitute(match: re.Match) -> str:
            nonlocal context
            expr, fmt = (match["expr"].split("|", 1) + [""])[:2]
            expr, fmt = expr.strip(), fmt.strip()
            if match["ctx"]:
                run, _, prefix = expr.partition(" ")
                context = (run, prefix.strip())
                results.load(run, where)
                used.append(run)
                return ""
            if expr.startswith("."):
                if context is None:
                    raise RenderError(f"{where}: {match[0]} needs a {{{{@ RUN PREFIX }}}} before it on its line")
                run, key = context[0], ".".join(p for p in (context[1], expr[1:]) if p)
            else:
                run, _, key = expr.partition(" ")
                key = key.strip()
            used.append(run)
            if fmt == "run":
                commit = results.commit(run, where) or run
                return f"[{commit}]({results.link(run, page)})"
            return _format(results.value(run, key, where), fmt, f"{where}, {match[0]}")

        lines.append(PLACEHOLDER.sub(substitute, line))
    return "\n".join(lines), list(dict.fromkeys(used))


def _provenance(runs: list[str], results: Results, page: Path, where: str) -> str:
    parts = []
    for run in runs:
        commit = results.commit(run, where)
        name = run if not run.endswith(".json") else Path(run).name
        parts.append(
            f"[{name}]({results.link(run, page)}) "
            f"({'commit ' + commit if commit else 'commit not recorded'}; {results.machine(run, where)})"
        )
    return "<sub>From " + "; ".join(parts) + ".</sub>"


def render(text: str, page: Path, results: Results | None = None) -> str:
    """``text`` (the content of ``page``) with every render block's body rendered anew."""
    results = results or Results()
    name = page.relative_to(results.root) if page.is_relative_to(results.root) else page
    errors = []

    def block(match: re.Match) -> str:
        line = text.count("\n", 0, match.start()) + 1
        where = f"{name}:{line}"
        template = match["template"]
        try:
            body, runs = _render_template(template, results, page, where)
            tail = f"\n\n{_provenance(runs, results, page, where)}" if runs else ""
        except RenderError as exc:  # every block is tried: one run says every missing file and key
            errors.append(str(exc))
            return match[0]
        return f"<!-- render\n{template}\n-->\n\n{body.strip()}{tail}\n\n<!-- end render -->"

    out = BLOCK.sub(block, text)
    if errors:
        raise RenderError("\n".join(errors))
    return out


def render_all(root: Path = ROOT) -> dict[Path, tuple[str, str]]:
    """Every page with render blocks: its path → (its text, its rendering). A RenderError names
    every block, of every page, that cannot be rendered."""
    results = Results(root)
    out, errors = {}, []
    for page in pages(root):
        text = page.read_text(encoding="utf-8")
        if "<!-- render\n" in text:
            try:
                out[page] = (text, render(text, page, results))
            except RenderError as exc:
                errors.append(str(exc))
    if errors:
        raise RenderError("\n".join(errors))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only say which pages differ from their rendering")
    args = parser.parse_args(argv)
    try:
        rendered = render_all()
    except RenderError as exc:
        for line in str(exc).splitlines():
            print(f"render_docs: {line}", file=sys.stderr)
        return 2
    stale = [page for page, (text, new) in rendered.items() if text != new]
    for page in stale:
        rel = page.relative_to(ROOT)
        if args.check:
            print(f"{rel} differs from its rendering (run python tools/render_docs.py)", file=sys.stderr)
        else:
            page.write_text(rendered[page][1], encoding="utf-8")
            print(f"rendered {rel}")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
