"""Where the benchmarks record their results: one JSON file each under benchmarks/results/."""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def write_results(path: Path | str, data: dict, trailing_newline: bool = False) -> Path:
    """Write ``data`` as indented JSON to ``path`` (its folder is created) and say where.

    ``data`` gains ``source``, the commit of the code that produced it (and whether the checkout
    had uncommitted changes), unless it names one itself.
    """
    from nspi_sym.campaigns.provenance import source_revision

    data = {**data, "source": data.get("source", source_revision())}
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=2) + ("\n" if trailing_newline else ""))
    print(f"wrote {out}")
    return out
