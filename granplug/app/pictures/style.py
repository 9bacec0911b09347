"""What every picture shares: resolution, sizes, colours, the unit scales, saving a figure."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ...atomic import atomic_path

DPI = 150
"""Resolution of every PNG written here, dots per inch."""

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


def save(fig: Figure, path: PathLike) -> Path:
    """Write ``fig`` to ``path`` as a PNG at :data:`DPI` (atomically: no half-written file is
    ever seen there) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")
    return path


def _line_colors(n: int) -> np.ndarray:
    """``n`` distinguishable line colours, dark to light along viridis."""
    return _colormap("viridis")(np.linspace(0.0, 0.85, max(n, 1)))
