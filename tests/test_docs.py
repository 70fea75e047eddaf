"""The docs agree with their result files, the README stays short, and every link resolves.

Every number of README.md and docs/*.md sits in a render block of ``tools/render_docs.py``;
these tests re-render the pages in memory and compare them with the committed ones, so editing a
result file (or a number by hand) without ``make docs`` fails here.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import subprocess
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("render_docs", ROOT / "tools" / "render_docs.py")
render_docs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(render_docs)

README_MAX_LINES = 150
FOLDER = "shared" + "/"  # the steering folder beside a clone: no file may name it
LINK = re.compile(r"!?\[(?:[^\]]*)\]\(([^)\s]+)\)")
LINKED_PAGES = [
    ROOT / "README.md",
    ROOT / "CHANGELOG.md",
    ROOT / "examples" / "README.md",
    *sorted((ROOT / "docs").rglob("*.md")),
]


def _first_difference(a: str, b: str) -> str:
    for number, (x, y) in enumerate(zip(a.splitlines(), b.splitlines()), start=1):
        if x != y:
            return f"line {number}:\n  page:      {x}\n  rendering: {y}"
    return "the pages differ in length"


def test_every_page_equals_its_rendering():
    rendered = render_docs.render_all(ROOT)
    assert ROOT / "README.md" in rendered and ROOT / "docs" / "results.md" in rendered
    for page, (text, new) in rendered.items():
        assert text == new, (
            f"{page.relative_to(ROOT)} differs from the rendering of its result files "
            f"(run `make docs` or `python tools/render_docs.py`); {_first_difference(text, new)}"
        )


def _copy_of_the_repository(tmp_path: Path) -> Path:
    root = tmp_path / "repo"
    for folder in ("docs", "results", "benchmarks/results"):
        shutil.copytree(ROOT / folder, root / folder)
    shutil.copy(ROOT / "README.md", root / "README.md")
    return root


def test_editing_a_result_file_makes_its_pages_stale(tmp_path):
    root = _copy_of_the_repository(tmp_path)
    assert all(text == new for text, new in render_docs.render_all(root).values())
    summary = root / "results" / "two-agents-options" / "summary.json"
    data = json.loads(summary.read_text())
    data["controllers"]["pi"]["successes"] -= 1
    summary.write_text(json.dumps(data))
    stale = {p.relative_to(root).as_posix() for p, (text, new) in render_docs.render_all(root).items() if text != new}
    assert {"README.md", "docs/results.md"} <= stale


def test_editing_a_rendered_number_by_hand_is_caught(tmp_path):
    root = _copy_of_the_repository(tmp_path)
    page = root / "docs" / "results.md"
    text = page.read_text()
    body = text.index("-->\n", text.index("<!-- render"))
    edited = text[:body] + text[body:].replace("100/100", "99/100", 1)
    assert edited != text
    page.write_text(edited)
    text, new = render_docs.render_all(root)[page]
    assert text != new


def test_a_missing_key_names_the_page_and_the_key(tmp_path):
    page = tmp_path / "page.md"
    text = "<!-- render\n{{ two-agents controllers.pi.no_such_metric }}\n-->\n\n<!-- end render -->\n"
    with pytest.raises(render_docs.RenderError, match="no_such_metric"):
        render_docs.render(text, page, render_docs.Results(ROOT))


def test_every_missing_file_is_named_in_one_run(tmp_path):
    root = _copy_of_the_repository(tmp_path)
    shutil.rmtree(root / "results" / "two-agents-options")
    (root / "benchmarks" / "results" / "crocoddyl.json").unlink()
    with pytest.raises(render_docs.RenderError) as raised:
        render_docs.render_all(root)
    message = str(raised.value)
    assert "results/two-agents-options" in message and "crocoddyl.json" in message
    assert "README.md" in message and "docs/results.md" in message


def test_each_block_names_the_commit_and_machine_of_its_files():
    text = (ROOT / "docs" / "results.md").read_text()
    blocks = render_docs.BLOCK.findall(text)
    assert len(blocks) >= 8
    for _template, body in blocks:
        assert "<sub>From [" in body and "commit" in body


def test_the_readme_is_short():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines; at most {README_MAX_LINES}"


def test_the_readme_says_where_each_concept_is_explained():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for section in ("## Install", "## Two commands", "## A first example", "## Where to go next"):
        assert section in text
    assert "make demo" in text and "make test" in text and "arxiv.org" in text
    for page in ("hierarchy", "derivations", "path_integral", "ilqr", "mppi", "robots", "export", "presets", "tuning"):
        assert f"(docs/{page}.md)" in text, f"README.md does not link docs/{page}.md"


def _slug(heading: str) -> str:
    """The anchor Python-Markdown's toc extension gives a heading."""
    text = re.sub(r"[`*]|\[([^\]]*)\]\([^)]*\)", r"\1", heading)
    text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    text = re.sub(r"[^\w\s-]", "", text).strip().lower()
    return re.sub(r"[-\s]+", "-", text)


def _anchors(page: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
    return {_slug(m[1]) for m in re.finditer(r"^#{1,6}\s+(.*?)\s*#*$", text, flags=re.M)}


def _links(page: Path):
    text = page.read_text(encoding="utf-8")
    text = re.sub(r"```.*?```", "", text, flags=re.S)  # code blocks hold no links
    text = re.sub(r"<!-- render\n.*?\n-->", "", text, flags=re.S)  # templates: their renderings hold the links
    for match in LINK.finditer(text):
        yield match[1]


@pytest.mark.parametrize("page", LINKED_PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_resolves(page):
    assert page.is_file(), f"{page.relative_to(ROOT)} is missing"
    broken = []
    for target in _links(page):
        if "://" in target or target.startswith("mailto:"):
            continue
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        if not resolved.exists():
            broken.append(target)
        elif anchor and resolved.suffix == ".md" and anchor not in _anchors(resolved):
            broken.append(target)
    assert not broken, f"{page.relative_to(ROOT)}: links that do not resolve: {broken}"


def _tracked_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / line for line in out.splitlines() if line]


# Words about how the work was organised rather than about the project (also across a line break).
OFF_TOPIC = re.compile(r"(previous|this)\s+st" + r"op\b|st" + r"op's|sess" + r"ion", re.I)


def test_the_project_speaks_of_itself_only():
    for path in [ROOT / "README.md", *(ROOT / "docs").rglob("*.md"), *(ROOT / "nspi_sym").rglob("*.py")]:
        text = path.read_text(encoding="utf-8")
        for match in OFF_TOPIC.finditer(text):
            number = text.count("\n", 0, match.start()) + 1
            raise AssertionError(f"{path.relative_to(ROOT)}:{number}: {match[0]!r}")


def test_no_tracked_file_names_a_folder_outside_the_repository():
    for path in _tracked_files():
        if path.suffix in {".png", ".npz", ".gif"} or not path.is_file():
            continue
        text = path.read_text(encoding="utf-8", errors="ignore")
        assert FOLDER not in text, f"{path.relative_to(ROOT)} names {FOLDER}"


def test_no_run_litter_is_committed():
    litter = [p for p in _tracked_files() if p.name in {".nspi-lock", "nspi-files.txt"}]
    assert not litter, f"run litter committed: {[str(p.relative_to(ROOT)) for p in litter]}"
