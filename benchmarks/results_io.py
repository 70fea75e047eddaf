"""Where the benchmarks record their results: one JSON file each under benchmarks/results/."""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def write_results(path: Path | str, data: dict, trailing_newline: bool = False) -> Path:
    """Write ``data`` as indented JSON to ``path`` (its folder is created) and say where."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=2) + ("\n" if trailing_newline else ""))
    print(f"wrote {out}")
    return out
