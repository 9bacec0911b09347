"""The crystal drawn as discs (:func:`draw_crystal`) and the set-up picture of a built system
(:func:`draw_setup`: basin, materials, walls and strikers before the run)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..outlines import material_outlines as material_outlines
from ..outlines import region_outlines as region_outlines
from . import style as _st
from .style import _MM, DPI, STRIKER_COLOR, WALL_COLOR, PathLike, _clean

OUTLINE_COLOR = "black"
"""Colour of the lines between beads of different materials."""

OUTLINE_WIDTH = 1.3
"""Width of those lines, points."""


def draw_crystal(
    ax: Axes,
    sites: np.ndarray,
    radius: float | np.ndarray,
    values: np.ndarray | None = None,
    *,
    walls: Iterable[Any] = (),
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    strikers: Iterable[Any] = (),
    arrows: bool = True,
) -> EllipseCollection:
    """Draw the beads of a crystal on ``ax`` as discs of their true size, in mm.

    ``sites`` (N, 2) are the bead centres in m and ``radius`` the beads' radius in m: one
    for all, or each bead's own ((N,), e.g. :attr:`granplug.Geometry.bead_radii`). ``values``
    (N,), typically |v| in m/s, colours the discs through ``cmap`` between ``vmin`` and
    ``vmax`` (default: the values' range); without values the discs are light grey. ``walls``
    (objects with ``.start`` and ``.end`` in m, e.g. :class:`granplug.Wall`) are drawn as thick
    grey segments; ``strikers`` (objects with ``.target``, a bead index, and ``.direction``, a
    unit vector into the basin) as arrows that end at their target bead; with
    ``arrows=False`` they are not drawn but the axes' limits still leave room for them (so
    that panels with and without arrows show the crystal at one size).

    All discs form a single :class:`~matplotlib.collections.EllipseCollection`, so a crystal of
    100 000 beads draws as fast as one of 100. The axes get an equal aspect, mm on both axes and
    limits that show the whole crystal. Returns the collection (pass it to ``colorbar``).
    """
    xy = np.asarray(sites, dtype=float).reshape(-1, 2) * _MM
    n = len(xy)
    r = _radii(radius, n) * _MM
    strikers = list(strikers)
    diam = 2.0 * r
    # Thin light outlines keep touching discs of one colour apart; on very large crystals the
    # discs are too small for outlines to be anything but noise.
    edge_width = 0.3 if n <= 5000 else 0.0
    discs = EllipseCollection(
        diam,
        diam,
        np.zeros(n),
        units="xy",
        offsets=xy,
        offset_transform=ax.transData,
        cmap=cmap,
        edgecolors="white",
        linewidths=edge_width,
        zorder=2,
    )
    if values is not None:
        vals = np.asarray(values, dtype=float).reshape(-1)
        if len(vals) != n:
            raise ValueError(f"got {len(vals)} values for {n} beads")
        discs.set_array(vals)
        discs.set_clim(vmin, vmax)
    else:
        discs.set_facecolor("0.8")
        discs.set_edgecolor("0.55")
    ax.add_collection(discs, autolim=False)

    segments = [
        (np.asarray(w.start, dtype=float) * _MM, np.asarray(w.end, dtype=float) * _MM)
        for w in walls
    ]
    if segments:
        # Beneath the discs: the line is centred on the wall, so the discs hide its inner half.
        ax.add_collection(
            LineCollection(segments, colors=WALL_COLOR, linewidths=3.0, capstyle="round", zorder=1),
            autolim=False,
        )
    for s in strikers if arrows else ():
        head, tail = _arrow(xy, r, s)
        ax.annotate(
            "",
            xy=tuple(head),
            xytext=tuple(tail),
            xycoords="data",
            textcoords="data",
            arrowprops={
                "arrowstyle": "-|>",
                "color": STRIKER_COLOR,
                "lw": 1.8,
                "mutation_scale": 12,
                "shrinkA": 0,
                "shrinkB": 0,
            },
            zorder=3,
        )
    lo, hi = _extent(xy, r, segments, strikers)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("$x$ (mm)")
    ax.set_ylabel("$y$ (mm)")
    return discs


def _radii(radius: float | np.ndarray, n: int) -> np.ndarray:
    """(n,) radii from one radius or n of them (any units)."""
    r = np.asarray(radius, dtype=float)
    if r.ndim and r.shape != (n,):
        raise ValueError(f"got {r.size} radii for {n} beads")
    return np.broadcast_to(r, (n,)).copy()


def draw_outlines(ax: Axes, lines: Sequence[Any]) -> LineCollection:
    """Draw ``lines`` on ``ax`` in mm, over the beads, as :data:`OUTLINE_COLOR` lines;
    returns the collection. Each line is a polyline of points in m, (K, 2): a
    :func:`material_outlines` segment (K = 2) or a :func:`region_outlines` polyline."""
    polylines = [np.asarray(line, dtype=float).reshape(-1, 2) * _MM for line in lines]
    collection = LineCollection(
        polylines, colors=OUTLINE_COLOR, linewidths=OUTLINE_WIDTH, capstyle="round", zorder=2.6
    )
    ax.add_collection(collection, autolim=False)
    return collection


MATERIAL_COLORS = {"steel": "#9fb3c8", "polycarbonate": "#f2b447"}
"""Face colours of the set-up figure's beads by material name; other materials take colours
from :data:`OTHER_MATERIAL_COLORS` in order of appearance."""

OTHER_MATERIAL_COLORS = ("#8cc084", "#c79bd6", "#e58f8f", "#7fc8c8", "#d0b48c")

SETUP_WIDTH = 6.4
"""Width of the set-up figure's drawing (with its tick labels), inches."""

SETUP_LEGEND_WIDTH = 2.4
"""Width of the set-up figure's legend column, inches."""

SETUP_MAX_HEIGHT = 8.0
"""Largest height of the set-up figure's drawing, inches (a tall basin gets narrower)."""


def draw_setup(
    system: Any,
    path: PathLike | None = None,
    *,
    title: str | None = None,
    dpi: float = DPI,
    width: _st.Width | None = None,
    font_size: float | None = None,
    style: _st.Style = None,
) -> Figure:
    """The set-up of a built system before it moves, written to ``path`` (if given) in the
    format its suffix names (PNG, PDF or SVG) at ``dpi`` dots per inch; returns the Figure.
    ``width`` (inches, a length such as ``"8.6cm"`` or a preset such as ``"single"``; see
    :func:`granplug.app.pictures.inches`) is the width of the drawing and its legend column
    together (default :data:`SETUP_WIDTH` + :data:`SETUP_LEGEND_WIDTH`); ``font_size``
    (points) and ``style`` (a matplotlib style) as for every picture. The file is cropped to
    what is drawn (a long legend widens it).

    Beads are discs of their true size (mm) coloured by material, with a legend naming each
    material; walls are thick grey segments; each striker is a pale red disc at its starting
    position with an arrow along its direction into the basin, and the legend gives each kind's
    speed (m/s). Sites of removed beads, if the system has a ``removed_sites`` attribute
    ((K, 2) centres in m), are hollow dashed circles; moving walls, if it has ``moving_walls``
    (each with ``bead``, ``normal``, ``v0`` and ``kind``), are red segments where they touch
    their beads, with small arrows along their normals. The outlines of the material regions
    the system's ``regions`` attribute holds, if any, are black lines clipped to the crystal
    (:func:`region_outlines`). ``system`` is a
    :class:`granplug.physics.system.System` or anything with ``geometry`` (``sites``, ``radius``,
    ``walls``), ``bead_materials`` (one object with a ``name`` per bead) and ``strikers``
    (``target``, ``direction``, ``kind``, and optionally ``v0`` and ``radius``). Each bead is
    drawn at its own radius (``geometry.bead_radii`` if it has them), a striker at its
    ``radius`` (default its target's), a removed site at ``removed_radii`` if the system has
    them, and a moving wall where it starts (``arrays.mwall_gap`` from its bead, if the system
    has them, else touching the bead).
    """
    _st.check_path(path)  # an unknown suffix fails before anything is drawn
    with _st.styled(style, font_size):
        return _draw_setup(system, path, title=title, dpi=dpi, fig_width=width)


def _draw_setup(system: Any, path, *, title, dpi, fig_width) -> Figure:
    from matplotlib.patches import Circle, Patch

    g = system.geometry
    sites = np.asarray(g.sites, dtype=float).reshape(-1, 2)
    radius = _radii(getattr(g, "bead_radii", g.radius), len(sites))
    r = radius * _MM
    walls = list(g.walls)
    strikers = list(system.strikers)
    removed = getattr(system, "removed_sites", None)
    removed = (
        np.zeros((0, 2)) if removed is None else np.asarray(removed, dtype=float).reshape(-1, 2)
    )
    removed_r = np.asarray(getattr(system, "removed_radii", ()), dtype=float).reshape(-1)
    if len(removed_r) != len(removed):  # not given: the basin's nominal radius
        removed_r = np.full(len(removed), float(g.radius))
    removed_r = removed_r * _MM

    names = [m.name for m in system.bead_materials]
    palette: dict[str, str] = {}
    others = itertools.cycle(OTHER_MATERIAL_COLORS)
    for name in names:
        if name not in palette:
            palette[name] = MATERIAL_COLORS.get(name) or next(others)

    xy = sites * _MM
    segments = [
        (np.asarray(w.start, dtype=float) * _MM, np.asarray(w.end, dtype=float) * _MM)
        for w in walls
    ]
    lo, hi = _extent(
        np.vstack([xy, removed * _MM]), np.concatenate([r, removed_r]), segments, strikers
    )
    width, height = hi - lo
    aspect = float(height / width) if width > 0 else 1.0
    # A fixed layout in inches: the equal-aspect drawing fills its axes exactly, with room for
    # the tick labels on the left, the x label below, the title above and the legend beside.
    fs = _font_scale()
    left, bottom, gap = 0.8 * fs, 0.6 * fs, 0.2 * fs
    top = (0.45 if title else 0.15) * fs
    total = None if fig_width is None else _st.inches(fig_width)
    scale = 1.0 if total is None else total / (SETUP_WIDTH + SETUP_LEGEND_WIDTH)
    legend_w = SETUP_LEGEND_WIDTH * scale
    w = SETUP_WIDTH * scale - left - gap
    if w <= 0.3:
        raise ValueError(f"a width of {total:.3g} in leaves no room for the drawing")
    h = w * aspect
    if h > SETUP_MAX_HEIGHT * scale:
        h = SETUP_MAX_HEIGHT * scale
        w = h / aspect
    fig_w, fig_h = left + w + gap + legend_w, bottom + h + top
    fig = Figure(figsize=(fig_w, fig_h))
    ax = fig.add_axes((left / fig_w, bottom / fig_h, w / fig_w, h / fig_h))
    discs = draw_crystal(ax, sites, radius, walls=walls, strikers=strikers)
    discs.set_facecolor([palette[n] for n in names])
    discs.set_edgecolor("0.35")
    discs.set_linewidth(0.4 if len(sites) <= 5000 else 0.0)
    regions = list(getattr(system, "regions", ()))
    outlines = region_outlines(regions, sites, g.radius)  # the lattice's nominal radius
    if outlines:
        draw_outlines(ax, outlines)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])

    for s in strikers:
        target = int(s.target)
        rs = float(getattr(s, "radius", radius[target])) * _MM
        centre = xy[target] - (rs + r[target]) * np.asarray(s.direction, dtype=float)
        ax.add_patch(
            Circle(
                tuple(centre),
                rs,
                facecolor=STRIKER_COLOR,
                alpha=0.18,
                edgecolor=STRIKER_COLOR,
                linewidth=0.6,
                zorder=2.5,
            )
        )
    for c, rc in zip(removed * _MM, removed_r, strict=True):
        ax.add_patch(
            Circle(
                tuple(c), rc, fill=False, edgecolor="black", linestyle="--", linewidth=1.0, zorder=3
            )
        )
    moving = list(getattr(system, "moving_walls", ()))
    if moving:
        arrays = getattr(system, "arrays", None)
        gaps = (
            np.asarray(arrays.mwall_gap, dtype=float) * _MM
            if arrays is not None and len(arrays.mwall_gap) == len(moving)
            else np.array([r[int(w.bead)] for w in moving])
        )
        segments, sizes = _moving_wall_segments(xy, gaps, moving, removed * _MM)
        ax.add_collection(
            LineCollection(segments, colors=STRIKER_COLOR, linewidths=1.8, zorder=3.5),
            autolim=False,
        )
        for wall, seg, size in zip(moving, segments, sizes, strict=True):
            nrm = np.asarray(wall.normal, dtype=float)
            mid = seg.mean(axis=0)  # where the wall starts, on the removed bead's surface
            ax.annotate(
                "",
                xy=tuple(mid - 0.2 * size * nrm),
                xytext=tuple(mid - 0.85 * size * nrm),
                arrowprops={
                    "arrowstyle": "-|>",
                    "color": STRIKER_COLOR,
                    "lw": 1.0,
                    "mutation_scale": 6,
                    "shrinkA": 0,
                    "shrinkB": 0,
                },
                zorder=3.5,
            )

    handles: list = [
        Patch(facecolor=palette[n], edgecolor="0.35", label=f"{n} beads") for n in palette
    ]
    if outlines:
        shapes = ", ".join(dict.fromkeys(str(region.name) for region in regions))
        handles.append(
            Line2D(
                [], [], color=OUTLINE_COLOR, lw=OUTLINE_WIDTH, label=f"region outlines ({shapes})"
            )
        )
    if walls:
        wall_material = getattr(system, "wall_material", None)
        label = f"walls ({wall_material.name})" if wall_material is not None else "walls"
        handles.append(Line2D([], [], color=WALL_COLOR, lw=3.0, label=label))
    kinds: dict[str, list] = {}
    for s in strikers:
        kinds.setdefault(str(s.kind), []).append(s)
    for kind, group in kinds.items():
        speeds = sorted({float(s.v0) for s in group if hasattr(s, "v0")})
        speed = ", ".join(f"{v:g}" for v in speeds)
        count = f"{len(group)} × " if len(group) > 1 else ""
        label = f"{count}{kind} striker" + (f", $v_0$ = {speed} m/s" if speed else "")
        handles.append(Line2D([], [], color=STRIKER_COLOR, lw=1.8, marker=">", ms=6, label=label))
    walls_by_kind: dict[str, list] = {}
    for wall in moving:
        walls_by_kind.setdefault(str(wall.kind), []).append(wall)
    for kind, group in walls_by_kind.items():
        speed = ", ".join(f"{v:g}" for v in sorted({float(w.v0) for w in group}))
        handles.append(
            Line2D(
                [],
                [],
                color=STRIKER_COLOR,
                lw=1.8,
                label=f"{kind} striker: {len(group)} moving walls, $v_0$ = {speed} m/s",
            )
        )
    if len(removed):
        handles.append(
            Line2D(
                [],
                [],
                ls="",
                marker="o",
                ms=9,
                markerfacecolor="none",
                markeredgecolor="black",
                label="removed site",
            )
        )
    fig.legend(
        handles=handles,
        loc="upper left",
        frameon=False,
        fontsize="small",
        bbox_to_anchor=((left + w + gap) / fig_w, (bottom + h) / fig_h),
        borderaxespad=0.0,
    )
    _clean(ax)
    if title is not None:
        ax.set_title(title)
    # A legend wider than its column (a long plugin name) widens the picture instead of being
    # cut off.
    return _st.finish(fig, path, dpi=dpi, bbox_inches="tight", pad_inches=0.1)


def _font_scale() -> float:
    """Today's font size over matplotlib's default 10 pt: margins in inches grow with it."""
    import matplotlib as mpl

    return float(mpl.rcParams["font.size"]) / 10.0


def _arrow(xy: np.ndarray, r: np.ndarray, striker: Any) -> tuple[np.ndarray, np.ndarray]:
    """Head and tail (mm) of a striker's arrow: outside its target (of radius ``r[target]``,
    mm), pointing along the strike, its head just short of the target's surface."""
    eta = np.asarray(striker.direction, dtype=float)
    target = int(striker.target)
    centre = xy[target]
    return centre - 1.3 * r[target] * eta, centre - 5.0 * r[target] * eta


def _moving_wall_segments(
    xy: np.ndarray, gaps: np.ndarray, walls: list, removed: np.ndarray
) -> tuple[list[np.ndarray], list[float]]:
    """End points (mm) of moving walls at their start, and the radius (mm) of the removed bead
    each stands for: a wall lies ``gaps[k]`` from its bead's centre, on the removed bead's
    surface, perpendicular to its normal, as long as a side of the hexagon whose inscribed
    circle is the removed bead (2ρ/√3, ρ its distance from the nearest removed site, or the
    gap without one), so six of them close around the site."""
    out, sizes = [], []
    for wall, gap in zip(walls, gaps, strict=True):
        nrm = np.asarray(wall.normal, dtype=float)
        mid = xy[int(wall.bead)] - gap * nrm
        rho = float(np.min(np.hypot(*(removed - mid).T))) if len(removed) else float(gap)
        half = rho / math.sqrt(3.0)
        along = np.array([-nrm[1], nrm[0]])
        out.append(np.array([mid - half * along, mid + half * along]))
        sizes.append(rho)
    return out, sizes


def _extent(
    xy: np.ndarray, r: float | np.ndarray, segments: list, strikers: list
) -> tuple[np.ndarray, np.ndarray]:
    """Lower-left and upper-right corners (mm) of a drawn crystal: the discs (of radius ``r``,
    one or one per disc, mm), the wall segments and the arrow tails, with a margin of about
    half the largest radius."""
    r = _radii(r, len(xy))
    pts = [xy - r[:, None], xy + r[:, None]]
    pts += [np.asarray(seg, dtype=float).reshape(-1, 2) for seg in segments]
    pts += [_arrow(xy, r, s)[1][None, :] for s in strikers]
    allp = np.vstack(pts)
    if not len(allp):
        return np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    pad = 0.6 * float(r.max(initial=0.0))
    return allp.min(axis=0) - pad, allp.max(axis=0) + pad
