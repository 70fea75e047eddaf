"""Animated GIFs from rendered frames, written atomically."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from PIL import Image


def write_gif(render: Callable[[int], Image.Image], frames: Sequence[int], path, fps: int) -> Path:
    """Write the frames ``render(k)`` for ``k`` in ``frames`` as a looping GIF at ``fps`` to ``path``.

    One palette for all frames, from the last one (it shows every path): quantising each frame
    on its own costs most of the time and makes colours flicker. The file appears only when complete.
    """
    palette = render(frames[-1]).quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    images = [render(k).quantize(palette=palette, dither=Image.Dither.NONE) for k in frames]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    images[0].save(
        tmp, format="GIF", save_all=True, append_images=images[1:], duration=max(20, int(1000 / fps)), loop=0
    )
    tmp.replace(path)
    return path
