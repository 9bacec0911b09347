"""A run's crystal at chosen times: the snapshot panels and the animated GIF, coloured by |v|."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ...atomic import atomic_path
from . import style
from .crystal import OUTLINE_COLOR, OUTLINE_WIDTH, _extent, draw_crystal, draw_outlines
from .style import _MM, _MS, COLORBAR_WIDTH, DPI, PANEL_WIDTH, PathLike


def time_label(t: float) -> str:
    """``t`` (s) as the paper writes it in panel titles: "t = 0.275 ms", "t = 10.0 ms", with
    more digits where three would round the time (10.275 ms stays 10.275, not 10.3)."""
    ms = t * _MS
    if ms == 0:
        return "t = 0 ms"
    text = f"{ms:.0f}" if abs(ms) >= 1000 else f"{ms:#.3g}".rstrip(".")
    if abs(float(text) - ms) > 1e-9 * abs(ms):
        text = f"{ms:.6f}".rstrip("0").rstrip(".")
    return f"t = {text} ms"


def snapshot_figsize(
    sites: np.ndarray,
    radius: float | np.ndarray,
    n_panels: int,
    ncols: int = 3,
    *,
    walls: Iterable[Any] = (),
    strikers: Iterable[Any] = (),
    title: bool = False,
    scale: str = "shared",
    dpi: float = DPI,
) -> tuple[float, float]:
    """Size (width, height) in inches of :func:`snapshot_panels`' figure, in whole pixels at
    ``dpi``: ``ncols`` panels of ``PANEL_WIDTH`` to a row, each as tall as the crystal drawn
    with its ``walls`` and ``strikers`` (``sites`` and ``radius``, one or one per bead, in m)
    asks for, plus room for
    the panel titles, tick labels, the colour bar (one for the figure with ``scale="shared"``,
    one beside each panel with ``scale="panel"``) and the figure ``title`` if there is one."""
    xy = np.asarray(sites, dtype=float).reshape(-1, 2) * _MM
    segments = [
        (np.asarray(w.start, dtype=float) * _MM, np.asarray(w.end, dtype=float) * _MM)
        for w in walls
    ]
    lo, hi = _extent(xy, np.asarray(radius, dtype=float) * _MM, segments, list(strikers))
    width, height = hi - lo
    aspect = float(height / width) if width > 0 else 1.0
    cols = max(1, min(ncols, n_panels))
    rows = math.ceil(n_panels / cols)
    drawing = PANEL_WIDTH - 0.55  # the panel less its y tick labels
    if scale == "panel":
        w = cols * (PANEL_WIDTH + PANEL_COLORBAR_WIDTH) + 0.1
    else:
        w = cols * PANEL_WIDTH + COLORBAR_WIDTH
    h = rows * (drawing * aspect + 0.7) + 0.1 + (0.35 if title else 0.0)
    return round(w * dpi) / dpi, round(h * dpi) / dpi


PANEL_COLORBAR_WIDTH = 0.85
"""Room for each panel's own colour bar with ``scale="panel"``, inches."""

SCALES = ("shared", "panel")
"""The colour scales of :func:`snapshot_panels`: one for all panels, or one per panel."""


def snapshot_panels(
    sites: np.ndarray,
    radius: float | np.ndarray,
    times: Sequence[float],
    speeds: np.ndarray,
    path: PathLike,
    *,
    walls: Iterable[Any] = (),
    strikers: Iterable[Any] = (),
    ncols: int = 3,
    title: str | None = None,
    dpi: float = DPI,
    letters: bool = False,
    scale: str = "shared",
    outlines: Sequence[Any] = (),
    outline_label: str | None = None,
    label: str = "|v| (m/s)",
) -> Path:
    """The paper's snapshot figure: one panel per time, the beads coloured by |v|.

    ``sites`` (N, 2) are the bead centres in m, ``radius`` the bead radius in m (one, or each
    bead's, (N,)), ``times`` the
    panel times in s and ``speeds`` (len(times), N) the bead speeds |v| in m/s at those times.
    Panels are laid out ``ncols`` to a row and titled "t = 0.275 ms" ("(a) t = 0.275 ms" with
    ``letters``). ``scale="shared"``: one colour scale from 0 to the largest speed of all
    panels, shown by one colour bar labelled "|v| (m/s)"; ``scale="panel"``: each panel from 0
    to its own largest speed, with its own colour bar (late, slower panels are no longer
    dark). ``walls`` and ``strikers`` are drawn in every panel (see :func:`draw_crystal`);
    ``outlines``, segments ((2, 2) end points in m, e.g. from
    :func:`~granplug.app.pictures.material_outlines`), as black lines over the beads, named
    ``outline_label`` in a legend under the panels if given. ``label`` names what the
    colours are (the speeds may be another per-bead quantity in m/s, such as the spin |ω|R).
    Writes ``path`` in the format its suffix names (PNG, PDF or SVG) at ``dpi`` dots per inch
    and returns it.
    """
    style.picture_format(path)  # an unknown suffix fails before anything is drawn
    if scale not in SCALES:
        raise ValueError(f"scale must be one of {', '.join(SCALES)}, not {scale!r}")
    walls, strikers = list(walls), list(strikers)
    times = [float(t) for t in times]
    if not times:
        raise ValueError("snapshot_panels needs at least one time")
    speeds = np.asarray(speeds, dtype=float).reshape(len(times), -1)

    def top(values: np.ndarray) -> float:
        vmax = float(np.max(values)) if values.size else 0.0
        return vmax if vmax > 0 else 1.0  # a crystal at rest: every disc at the bottom

    vmax = top(speeds)
    cols = max(1, min(ncols, len(times)))
    rows = math.ceil(len(times) / cols)
    size = snapshot_figsize(
        sites,
        radius,
        len(times),
        cols,
        walls=walls,
        strikers=strikers,
        title=title is not None,
        scale=scale,
        dpi=dpi,
    )
    if outline_label and len(outlines):
        size = (size[0], size[1] + 0.3)
    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    used = []
    discs = None
    for k, ax in enumerate(axes.flat):
        if k >= len(times):
            ax.set_axis_off()
            continue
        high = top(speeds[k]) if scale == "panel" else vmax
        discs = draw_crystal(
            ax, sites, radius, speeds[k], walls=walls, strikers=strikers, vmin=0.0, vmax=high
        )
        if len(outlines):
            draw_outlines(ax, outlines)
        when = time_label(times[k])
        ax.set_title(f"{style.panel_letter(k)} {when}" if letters else when)
        # Only the outer panels carry axis labels: the crystal is the same in all of them.
        if k % cols:
            ax.set_ylabel("")
        if k + cols < len(times):
            ax.set_xlabel("")
        if scale == "panel":
            cbar = fig.colorbar(discs, ax=ax, shrink=0.9, aspect=20, pad=0.02)
            cbar.set_label(label)
        used.append(ax)
    if scale == "shared":
        cbar = fig.colorbar(discs, ax=used, shrink=0.85 if rows > 1 else 0.95, aspect=25, pad=0.02)
        cbar.set_label(label)
    if outline_label and len(outlines):
        from matplotlib.lines import Line2D

        fig.legend(
            handles=[Line2D([], [], color=OUTLINE_COLOR, lw=OUTLINE_WIDTH, label=outline_label)],
            loc="outside lower center",
            frameon=False,
            fontsize="small",
        )
    if title is not None:
        fig.suptitle(title)
    return style.save(fig, path, dpi=dpi)


# --- summary figures: energies, fits, front speeds, traces, animations ----------------------
ANIMATION_MAX_FRAMES = 200
"""Most frames :func:`animate` writes; longer runs are subsampled evenly."""


def animate(
    system: Any,
    t: np.ndarray,
    speeds: np.ndarray,
    path: PathLike,
    *,
    fps: int = 20,
    max_frames: int = ANIMATION_MAX_FRAMES,
    vmax: float | None = None,
    dpi: int = 100,
    title: str | None = None,
) -> Path:
    """An animated GIF of a run from its saved samples: the beads of ``system`` (a built
    :class:`granplug.physics.system.System`, or anything with ``geometry`` and ``strikers``) as
    discs
    at their sites, coloured by |v| (``speeds`` (T, N) in m/s at the times ``t`` (T,) in s) on
    one fixed colour scale from 0 to ``vmax`` (default: the largest speed of all samples), with
    a colour bar and the time in ms as the title. At most ``max_frames`` frames: longer runs are
    subsampled evenly, keeping the first and last sample. ``fps`` frames per second; ``dpi``
    sets the pixel size. Written with matplotlib's PillowWriter; returns ``path``."""
    from matplotlib.animation import PillowWriter

    g = system.geometry
    t = np.asarray(t, dtype=float).reshape(-1)
    speeds = np.asarray(speeds, dtype=float).reshape(len(t), -1)
    if not len(t):
        raise ValueError("animate needs at least one sample")
    frames = np.unique(np.rint(np.linspace(0, len(t) - 1, min(len(t), max_frames))).astype(int))
    top = float(np.max(speeds)) if vmax is None else float(vmax)
    if not top > 0:
        top = 1.0
    walls, strikers = list(g.walls), list(system.strikers)
    radii = getattr(g, "bead_radii", g.radius)
    size = snapshot_figsize(g.sites, radii, 1, 1, walls=walls, strikers=strikers)
    fig = Figure(figsize=size, layout="constrained")
    ax = fig.subplots()
    discs = draw_crystal(
        ax, g.sites, radii, speeds[frames[0]], walls=walls, strikers=strikers, vmin=0.0, vmax=top
    )
    cbar = fig.colorbar(discs, ax=ax, shrink=0.95, aspect=25, pad=0.02)
    cbar.set_label("|v| (m/s)")
    if title is not None:
        fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Lay the figure out once, for the longest title, then freeze it: re-running the
    # constrained layout for every frame would double the time per frame.
    ax.set_title(time_label(float(t[frames[-1]])))
    fig.draw_without_rendering()
    fig.set_layout_engine("none")
    writer = PillowWriter(fps=fps)
    with atomic_path(path) as tmp, writer.saving(fig, tmp, dpi):
        for k in frames:
            discs.set_array(speeds[k])
            ax.set_title(time_label(t[k]))
            writer.grab_frame()
    return path
