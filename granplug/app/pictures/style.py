"""What every picture shares: resolution, sizes, colours, the unit scales, saving a figure."""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ...atomic import atomic_path
from ..observers import PICTURE_FORMATS, picture_format
from ..widths import WIDTHS as WIDTHS
from ..widths import Width as Width
from ..widths import inches as inches
from ..widths import width_ok as width_ok

DPI = 150
"""Default resolution of the pictures written here, dots per inch (a PNG's pixels; a PDF or
SVG is drawn in vectors, its embedded images at this resolution)."""

FORMATS = PICTURE_FORMATS
"""The picture formats :func:`save` writes, chosen by the path's suffix."""

PANEL_WIDTH = 3.0
"""Width of one snapshot panel, inches."""

COLORBAR_WIDTH = 1.2
"""Room for the snapshot figure's colour bar and its label, inches."""

LINE_FIGSIZE = (6.4, 4.0)
"""Size of the energy and front figures, inches."""

WALL_COLOR = "0.45"
STRIKER_COLOR = "tab:red"
_MM = 1e3
_MS = 1e3

PathLike = str | os.PathLike

Style = str | Mapping[str, Any] | None
"""A matplotlib style: a style's name (``"ggplot"``, ``"seaborn-v0_8-paper"``) or file, or a
dict of rcParams (``{"axes.grid": True}``), or a list of these applied in turn."""


def figure_size(default: tuple[float, float], width: Width | None) -> tuple[float, float]:
    """The size (inches) of a figure whose size is ``default`` when no ``width`` is asked
    for: ``width`` wide, as tall as ``default``'s proportions make it."""
    if width is None:
        return default
    w = inches(width)
    return w, w * default[1] / default[0]


@contextmanager
def styled(style: Style = None, font_size: float | None = None) -> Iterator[None]:
    """Within this block, matplotlib's settings are those of ``style`` (see :data:`Style`),
    with ``font_size`` (points) as the base font size; outside, they are as before. Every
    picture of this package draws (and writes its file) inside such a block: the labels,
    titles and tick labels get their sizes from it."""
    import matplotlib as mpl
    import matplotlib.style as mstyle

    if font_size is not None and not (math.isfinite(font_size) and font_size > 0):
        raise ValueError(f"font_size must be a positive number of points, not {font_size!r}")
    with mpl.rc_context():
        if style is not None:
            mstyle.use(dict(style) if isinstance(style, Mapping) else style)
        if font_size is not None:
            mpl.rcParams["font.size"] = float(font_size)
        yield


def picture(fn):
    """Decorator of a picture function taking ``style`` and ``font_size`` keywords: the
    function runs (draws, and writes its file) inside :func:`styled`."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, style: Style = None, font_size: float | None = None, **kw):
        with styled(style, font_size):
            return fn(*args, style=style, font_size=font_size, **kw)

    return wrapper


def freeze_ticks(fig: Figure) -> None:
    """Fix the tick labels' font sizes of ``fig``'s axes at today's settings: tick labels are
    made when a figure is drawn, so a figure drawn later, outside :func:`styled`, keeps the
    sizes it was built with."""
    import matplotlib as mpl

    for ax in fig.axes:
        for axis in ("x", "y"):
            ax.tick_params(axis=axis, which="both", labelsize=mpl.rcParams[f"{axis}tick.labelsize"])


def finish(fig: Figure, path: PathLike | None, *, dpi: float = DPI, **savefig: object) -> Figure:
    """The end of every picture: written to ``path`` by :func:`save` if a path is given;
    returns ``fig``."""
    freeze_ticks(fig)
    if path is not None:
        save(fig, path, dpi=dpi, **savefig)
    return fig


def check_path(path: PathLike | None) -> None:
    """An unknown suffix of ``path`` fails before anything is drawn (None: no file)."""
    if path is not None:
        picture_format(path)


def sig(x: float, digits: int = 3) -> str:
    """``x`` to ``digits`` significant figures as mathtext: 425.6 -> "426",
    1.03e-4 -> "1.03\\times10^{-4}" (to be put between ``$``), never rounded to a
    round number that hides its digits (1.03e-4 is not "0.0001")."""
    if not math.isfinite(x):
        return r"\mathrm{nan}" if math.isnan(x) else (r"\infty" if x > 0 else r"-\infty")
    if x == 0:
        return "0"
    exp = math.floor(math.log10(abs(x)))
    if -3 <= exp < 4:
        return f"{x:.{max(digits - 1 - exp, 0)}f}"
    mant = f"{x / 10**exp:.{digits - 1}f}"
    if float(mant) in (10.0, -10.0):  # 9.996e-5 to three figures is 1.00e-4
        exp += 1
        mant = f"{x / 10**exp:.{digits - 1}f}"
    return rf"{mant}\times10^{{{exp}}}"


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


_BASE7 = ["#0072b2", "#e69f00", "#009e73", "#d55e00", "#cc79a7", "#56b4e9", "#4d4d4d"]
"""Seven hues told apart also by readers with a colour-vision deficiency (Okabe and Ito's
palette without its yellow, with a dark grey for its black)."""

_SHADES = (0.0, -0.45, 0.5)
"""How each group of seven shifts its hues: as they are, darker (towards black), lighter
(towards white)."""

MARKERS = ("o", "s", "^", "D", "v", "P", "X")
"""The markers of the groups of seven series (:func:`series_styles`)."""


def _shade(color: str, amount: float) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    rgb = np.asarray(to_rgb(color))
    out = rgb * (1.0 + amount) if amount < 0 else rgb + (1.0 - rgb) * amount
    return tuple(float(c) for c in np.clip(out, 0.0, 1.0))


def _line_colors(n: int) -> list:
    """``n`` line colours of which neighbours are told apart: matplotlib's ten-colour
    qualitative cycle (tab10) for up to 10 lines; beyond, seven hues of a colour-blind-safe
    palette in groups of seven, each group a shade of its own (as they are, darker, lighter,
    then darker and lighter again by less), so that every colour differs from every other
    and neighbours never share a hue. :func:`series_styles` adds a line style and a marker
    per group, so that the groups differ in greyscale too."""
    n = max(n, 1)
    if n <= 10:
        return _TAB10[:n]
    out = []
    for k in range(n):
        group = k // 7
        amount = _SHADES[group % 3] * (0.6 ** (group // 3))
        out.append(_shade(_BASE7[k % 7], amount))
    return out


def _line_styles(n: int) -> list[str]:
    """A line style per line: solid for up to ten lines; beyond, one per group of seven
    (solid, dashed, dotted, dash-dotted, in turn), the groups of :func:`_line_colors`."""
    if n <= 10:
        return ["-"] * max(n, 1)
    return [("-", "--", ":", "-.")[(k // 7) % 4] for k in range(n)]


def series_styles(n: int) -> list[dict]:
    """Keyword arguments of ``Axes.plot`` for ``n`` series told apart by colour (see
    :func:`_line_colors`), and beyond ten series by line style and marker per group of seven
    too: a list of dicts with ``color``, ``linestyle`` and ``marker``."""
    colors, styles = _line_colors(n), _line_styles(n)
    markers = ["o"] * n if n <= 10 else [MARKERS[(k // 7) % len(MARKERS)] for k in range(n)]
    return [
        {"color": c, "linestyle": ls, "marker": m}
        for c, ls, m in zip(colors, styles, markers, strict=False)
    ]


def panel_letter(k: int) -> str:
    """The ``k``-th panel's letter, as papers print them: "(a)", "(b)", ... "(z)", "(aa)"."""
    letters = ""
    k += 1
    while k:
        k, r = divmod(k - 1, 26)
        letters = chr(ord("a") + r) + letters
    return f"({letters})"
