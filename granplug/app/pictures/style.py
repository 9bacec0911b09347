"""What every picture shares: resolution, sizes, colours, the unit scales, saving a figure."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ...atomic import atomic_path
from ..observers import PICTURE_FORMATS, picture_format

DPI = 150
"""Default resolution of the pictures written here, dots per inch (a PNG's pixels; a PDF or
SVG is drawn in vectors, its embedded images at this resolution)."""

FORMATS = PICTURE_FORMATS
"""The picture formats :func:`save` writes, chosen by the path's suffix."""

PANEL_WIDTH = 3.0
"""Width of one snapshot panel, inches."""

COLORBAR_WIDTH = 1.0
"""Room for the snapshot figure's colour bar and its label, inches."""

LINE_FIGSIZE = (6.4, 4.0)
"""Size of the energy and front figures, inches."""

WALL_COLOR = "0.45"
STRIKER_COLOR = "tab:red"
_MM = 1e3
_MS = 1e3

PathLike = str | os.PathLike


def _colormap(name: str):
    from matplotlib import colormaps

    return colormaps[name]


def _clean(ax: Axes) -> None:
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)


def save(fig: Figure, path: PathLike, *, dpi: float = DPI, **savefig: object) -> Path:
    """Write ``fig`` to ``path`` in the format its suffix names (``.png``, ``.pdf`` or
    ``.svg``; any other suffix is a ValueError, before anything is drawn) at ``dpi`` dots per
    inch, atomically (no half-written file is ever seen there), and return the path.
    ``savefig`` goes on to :meth:`matplotlib.figure.Figure.savefig` (``bbox_inches``, ...)."""
    path = Path(path)
    fmt = picture_format(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # no creation date in PDF and SVG metadata: the same figure gives the same bytes
    metadata = {"png": None, "pdf": {"CreationDate": None}, "svg": {"Date": None}}[fmt]
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=fmt, metadata=metadata, **savefig)
    return path


# Qualitative palettes: neighbouring entries differ in hue, so that adjacent rows' lines are
# told apart (a sequential colour map makes neighbours nearly identical).
_TAB10 = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
]  # fmt: skip


def _line_colors(n: int) -> list:
    """``n`` line colours of which neighbours are told apart: matplotlib's ten-colour
    qualitative cycle (tab10) for up to 10 lines; beyond, tab20's dark and light shades in
    turn, and for more than 20 lines an evenly spaced walk around the hue circle in steps of
    about 0.38 turns (the golden ratio's), so that consecutive lines never share a hue."""
    n = max(n, 1)
    if n <= 10:
        return _TAB10[:n]
    if n <= 20:
        tab20 = _colormap("tab20")
        return [tab20(k) for k in range(n)]
    from matplotlib.colors import hsv_to_rgb

    hues = (np.arange(n) * 0.381966) % 1.0
    values = np.where(np.arange(n) % 2, 0.6, 0.85)
    return [tuple(hsv_to_rgb((h, 0.75, v))) for h, v in zip(hues, values, strict=True)]


def _line_styles(n: int) -> list[str]:
    """A line style per line: solid for the first ten colours, then dashed, dotted and
    dash-dotted, so that lines whose colours repeat in print (greyscale) still differ."""
    return [("-", "--", ":", "-.")[(k // 10) % 4] for k in range(max(n, 1))]


def panel_letter(k: int) -> str:
    """The ``k``-th panel's letter, as papers print them: "(a)", "(b)", ... "(z)", "(aa)"."""
    letters = ""
    k += 1
    while k:
        k, r = divmod(k - 1, 26)
        letters = chr(ord("a") + r) + letters
    return f"({letters})"
