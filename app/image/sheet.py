"""Contact sheets: equal tiles laid out in a grid, separated by the background colour."""

from __future__ import annotations

import numpy as np

from app.image.tone import quantize, tone_map
from app.scene import Output


def background_pixel(output: Output) -> np.ndarray:
    """The pixel an uncovered point gets under ``output`` (background, alpha, sRGB, bits)."""
    return quantize(tone_map(np.zeros((1, 1, 3)), np.zeros((1, 1)), output), output.bits)[0, 0]


def compose_sheet(tiles: list[np.ndarray], columns: int, gap: int, output: Output) -> np.ndarray:
    """One image of ``tiles`` (all (h, w, c) of one dtype), ``columns`` per row, row by row."""
    empty = background_pixel(output)
    h, w, _ = tiles[0].shape
    rows = -(-len(tiles) // columns)
    sheet = np.empty(
        (rows * h + (rows - 1) * gap, columns * w + (columns - 1) * gap, empty.shape[0]), empty.dtype
    )
    sheet[...] = empty
    for i, tile in enumerate(tiles):
        y, x = (i // columns) * (h + gap), (i % columns) * (w + gap)
        sheet[y : y + h, x : x + w] = tile
    return sheet
