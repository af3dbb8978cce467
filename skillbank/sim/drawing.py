"""Small numpy drawing helpers for ``rgb_array`` rendering (no graphics dependency)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

CELL_PX = 24
BACKGROUND = (245, 245, 240)
GRID_LINE = (170, 170, 170)
AGENT = (30, 30, 30)


def draw_grid(
    width: int,
    height: int,
    masks: Mapping[str, NDArray[np.bool_]],
    colors: Mapping[str, tuple[int, int, int]],
    agent: tuple[int, int],
    cell_px: int = CELL_PX,
) -> NDArray[np.uint8]:
    """Draw a ``width x height`` grid, cells of each mask filled with its colour, the agent as a
    disc. Cell ``s = y * width + x``; ``y`` grows upwards in the picture."""
    img = np.empty((height * cell_px, width * cell_px, 3), dtype=np.uint8)
    img[:] = BACKGROUND
    for name, mask in masks.items():
        for s in np.flatnonzero(mask):
            _fill_cell(img, int(s) % width, int(s) // width, height, colors[name], cell_px)
    img[::cell_px, :] = GRID_LINE
    img[:, ::cell_px] = GRID_LINE
    img[-1, :] = GRID_LINE
    img[:, -1] = GRID_LINE
    ax, ay = agent
    row0 = (height - 1 - ay) * cell_px
    col0 = ax * cell_px
    yy, xx = np.mgrid[0:cell_px, 0:cell_px]
    centre = (cell_px - 1) / 2.0
    disc = (yy - centre) ** 2 + (xx - centre) ** 2 <= (0.33 * cell_px) ** 2
    block = img[row0 : row0 + cell_px, col0 : col0 + cell_px]
    block[disc] = AGENT
    return img


def _fill_cell(
    img: NDArray[np.uint8],
    x: int,
    y: int,
    height: int,
    color: tuple[int, int, int],
    cell_px: int,
) -> None:
    row0 = (height - 1 - y) * cell_px
    img[row0 : row0 + cell_px, x * cell_px : (x + 1) * cell_px] = color
