"""The figures' common ground: a headless Matplotlib figure, its PNG file, the controllers' colours.

Matplotlib through :class:`matplotlib.figure.Figure` and the Agg canvas only, never pyplot, so
nothing depends on (or changes) a display or the global backend.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

COLORS = {"pd": "tab:red", "pi": "tab:blue", "ilqr": "tab:green", "ilqr-whole": "tab:purple"}
DPI = 110  # dots per inch of every figure and its PNG


def new_figure(width: float = 7.0, height: float = 4.5, layout: str | None = "constrained") -> Figure:
    """A figure of ``width`` × ``height`` inches on its own Agg canvas."""
    fig = Figure(figsize=(width, height), dpi=DPI, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path) -> Path:
    """Write ``fig`` to ``path`` as a PNG (the folder made if missing); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=DPI)
    return path
