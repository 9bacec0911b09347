"""The paper's pictures: crystals coloured by |v|, snapshot panels, energies and wave fronts.

Inputs are in SI units (positions in m, times in s, speeds in m/s, energies in J); the pictures
show positions in mm and times in ms. Figures are built on :class:`matplotlib.figure.Figure`
directly, without pyplot, so nothing here needs or changes a display backend.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ...atomic import atomic_path
from ...physics.measures import first_peak_time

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


def draw_crystal(
    ax: Axes,
    sites: np.ndarray,
    radius: float,
    values: np.ndarray | None = None,
    *,
    walls: Iterable[Any] = (),
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    strikers: Iterable[Any] = (),
) -> EllipseCollection:
    """Draw the beads of a crystal on ``ax`` as discs of their true size, in mm.

    ``sites`` (N, 2) are the bead centres in m and ``radius`` the bead radius in m. ``values``
    (N,), typically |v| in m/s, colours the discs through ``cmap`` between ``vmin`` and
    ``vmax`` (default: the values' range); without values the discs are light grey. ``walls``
    (objects with ``.start`` and ``.end`` in m, e.g. :class:`granplug.Wall`) are drawn as thick
    grey segments; ``strikers`` (objects with ``.target``, a bead index, and ``.direction``, a
    unit vector into the basin) as arrows that end at their target bead.

    All discs form a single :class:`~matplotlib.collections.EllipseCollection`, so a crystal of
    100 000 beads draws as fast as one of 100. The axes get an equal aspect, mm on both axes and
    limits that show the whole crystal. Returns the collection (pass it to ``colorbar``).
    """
    xy = np.asarray(sites, dtype=float).reshape(-1, 2) * _MM
    r = float(radius) * _MM
    strikers = list(strikers)
    n = len(xy)
    diam = np.full(n, 2.0 * r)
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
    for s in strikers:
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
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    return discs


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


def draw_setup(system: Any, path: PathLike, *, title: str | None = None) -> Path:
    """The set-up of a built system before it moves, as a PNG at ``path`` (returned).

    Beads are discs of their true size (mm) coloured by material, with a legend naming each
    material; walls are thick grey segments; each striker is a pale red disc at its starting
    position with an arrow along its direction into the basin, and the legend gives each kind's
    speed (m/s). Sites of removed beads, if the system has a ``removed_sites`` attribute
    ((K, 2) centres in m), are hollow dashed circles; moving walls, if it has ``moving_walls``
    (each with ``bead``, ``normal``, ``v0`` and ``kind``), are red segments where they touch
    their beads, with small arrows along their normals. ``system`` is a
    :class:`granplug.physics.system.System` or anything with ``geometry`` (``sites``, ``radius``,
    ``walls``), ``bead_materials`` (one object with a ``name`` per bead) and ``strikers``
    (``target``, ``direction``, ``kind``, and optionally ``v0`` and ``radius``).
    """
    from matplotlib.patches import Circle, Patch

    g = system.geometry
    sites = np.asarray(g.sites, dtype=float).reshape(-1, 2)
    radius = float(g.radius)
    r = radius * _MM
    walls = list(g.walls)
    strikers = list(system.strikers)
    removed = getattr(system, "removed_sites", None)
    removed = (
        np.zeros((0, 2)) if removed is None else np.asarray(removed, dtype=float).reshape(-1, 2)
    )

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
    lo, hi = _extent(np.vstack([xy, removed * _MM]) if len(removed) else xy, r, segments, strikers)
    width, height = hi - lo
    aspect = float(height / width) if width > 0 else 1.0
    # A fixed layout in inches: the equal-aspect drawing fills its axes exactly, with room for
    # the tick labels on the left, the x label below, the title above and the legend beside.
    left, bottom, gap = 0.8, 0.6, 0.2
    top = 0.45 if title else 0.15
    w = SETUP_WIDTH - left - gap
    h = w * aspect
    if h > SETUP_MAX_HEIGHT:
        h = SETUP_MAX_HEIGHT
        w = h / aspect
    fig_w, fig_h = left + w + gap + SETUP_LEGEND_WIDTH, bottom + h + top
    fig = Figure(figsize=(fig_w, fig_h))
    ax = fig.add_axes((left / fig_w, bottom / fig_h, w / fig_w, h / fig_h))
    discs = draw_crystal(ax, sites, radius, walls=walls, strikers=strikers)
    discs.set_facecolor([palette[n] for n in names])
    discs.set_edgecolor("0.35")
    discs.set_linewidth(0.4 if len(sites) <= 5000 else 0.0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])

    for s in strikers:
        rs = float(getattr(s, "radius", radius)) * _MM
        centre = xy[int(s.target)] - (rs + r) * np.asarray(s.direction, dtype=float)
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
    for c in removed * _MM:
        ax.add_patch(
            Circle(
                tuple(c), r, fill=False, edgecolor="black", linestyle="--", linewidth=1.0, zorder=3
            )
        )
    moving = list(getattr(system, "moving_walls", ()))
    if moving:
        ax.add_collection(
            LineCollection(
                _moving_wall_segments(xy, r, moving),
                colors=STRIKER_COLOR,
                linewidths=1.8,
                zorder=3.5,
            ),
            autolim=False,
        )
        for wall in moving:
            nrm = np.asarray(wall.normal, dtype=float)
            foot = xy[int(wall.bead)] - 2.0 * r * nrm  # the removed site's centre
            ax.annotate(
                "",
                xy=tuple(foot + 0.8 * r * nrm),
                xytext=tuple(foot + 0.15 * r * nrm),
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
        label = f"{count}{kind} striker" + (f", v0 = {speed} m/s" if speed else "")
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
                label=f"{kind} striker: {len(group)} moving walls, v0 = {speed} m/s",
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
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png", bbox_inches="tight", pad_inches=0.1)
    return path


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
    radius: float,
    n_panels: int,
    ncols: int = 3,
    *,
    walls: Iterable[Any] = (),
    strikers: Iterable[Any] = (),
    title: bool = False,
) -> tuple[float, float]:
    """Size (width, height) in inches of :func:`snapshot_panels`' figure, in whole pixels at
    ``DPI``: ``ncols`` panels of ``PANEL_WIDTH`` to a row, each as tall as the crystal drawn
    with its ``walls`` and ``strikers`` (``sites`` and ``radius`` in m) asks for, plus room for
    the panel titles, tick labels, the colour bar and the figure ``title`` if there is one."""
    xy = np.asarray(sites, dtype=float).reshape(-1, 2) * _MM
    segments = [
        (np.asarray(w.start, dtype=float) * _MM, np.asarray(w.end, dtype=float) * _MM)
        for w in walls
    ]
    lo, hi = _extent(xy, float(radius) * _MM, segments, list(strikers))
    width, height = hi - lo
    aspect = float(height / width) if width > 0 else 1.0
    cols = max(1, min(ncols, n_panels))
    rows = math.ceil(n_panels / cols)
    drawing = PANEL_WIDTH - 0.55  # the panel less its y tick labels
    w = cols * PANEL_WIDTH + COLORBAR_WIDTH
    h = rows * (drawing * aspect + 0.7) + 0.1 + (0.35 if title else 0.0)
    return round(w * DPI) / DPI, round(h * DPI) / DPI


def snapshot_panels(
    sites: np.ndarray,
    radius: float,
    times: Sequence[float],
    speeds: np.ndarray,
    path: PathLike,
    *,
    walls: Iterable[Any] = (),
    strikers: Iterable[Any] = (),
    ncols: int = 3,
    title: str | None = None,
) -> Path:
    """The paper's snapshot figure: one panel per time, the beads coloured by |v|.

    ``sites`` (N, 2) are the bead centres in m, ``radius`` the bead radius in m, ``times`` the
    panel times in s and ``speeds`` (len(times), N) the bead speeds |v| in m/s at those times.
    Panels are laid out ``ncols`` to a row, titled "t = 0.275 ms", and share one colour scale
    from 0 to the largest speed of all panels, shown by one colour bar labelled "|v| (m/s)".
    ``walls`` and ``strikers`` are drawn in every panel (see :func:`draw_crystal`). Writes a PNG
    at ``DPI`` dots per inch to ``path`` and returns it.
    """
    walls, strikers = list(walls), list(strikers)
    times = [float(t) for t in times]
    if not times:
        raise ValueError("snapshot_panels needs at least one time")
    speeds = np.asarray(speeds, dtype=float).reshape(len(times), -1)
    vmax = float(np.max(speeds)) if speeds.size else 0.0
    if not vmax > 0:
        vmax = 1.0  # a crystal at rest: any non-empty scale, every disc at its bottom
    cols = max(1, min(ncols, len(times)))
    rows = math.ceil(len(times) / cols)
    fig = Figure(
        figsize=snapshot_figsize(
            sites, radius, len(times), cols, walls=walls, strikers=strikers, title=title is not None
        ),
        layout="constrained",
    )
    axes = fig.subplots(rows, cols, squeeze=False)
    used = []
    discs = None
    for k, ax in enumerate(axes.flat):
        if k >= len(times):
            ax.set_axis_off()
            continue
        discs = draw_crystal(
            ax, sites, radius, speeds[k], walls=walls, strikers=strikers, vmin=0.0, vmax=vmax
        )
        ax.set_title(time_label(times[k]))
        # Only the outer panels carry axis labels: the crystal is the same in all of them.
        if k % cols:
            ax.set_ylabel("")
        if k + cols < len(times):
            ax.set_xlabel("")
        used.append(ax)
    cbar = fig.colorbar(discs, ax=used, shrink=0.85 if rows > 1 else 0.95, aspect=25, pad=0.02)
    cbar.set_label("|v| (m/s)")
    if title is not None:
        fig.suptitle(title)
    return _save(fig, path)


def energy_plot(
    t: np.ndarray,
    series: Mapping[str, np.ndarray],
    path: PathLike,
    *,
    title: str | None = None,
) -> Path:
    """Energies against time: one line per entry of ``series`` (name -> energies in J, one per
    time of ``t`` in s), time axis in ms, with a legend. Writes a PNG to ``path``; returns it."""
    fig = Figure(figsize=LINE_FIGSIZE, layout="constrained")
    ax = fig.subplots()
    t_ms = np.asarray(t, dtype=float) * _MS
    lowest = 0.0
    for name, e in series.items():
        e = np.asarray(e, dtype=float)
        ax.plot(t_ms, e, label=name, lw=1.5)
        if e.size:
            lowest = min(lowest, float(np.nanmin(e)))
    if lowest >= 0:
        ax.set_ylim(bottom=0.0)
    if t_ms.size:
        ax.set_xlim(t_ms[0], t_ms[-1])
    # Energies of a few mJ: a ×10⁻³ above the axis reads better than tick labels like 0.00175.
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3), useMathText=True)
    ax.set_xlabel("t (ms)")
    ax.set_ylabel("energy (J)")
    if len(series):
        ax.legend(frameon=False)
    _clean(ax)
    if title is not None:
        ax.set_title(title)
    return _save(fig, path)


def front_plot(
    t: np.ndarray,
    row_max: np.ndarray,
    path: PathLike,
    *,
    peak_times: Sequence[float | None] | None = None,
    title: str | None = None,
) -> Path:
    """The wave front: m_k(t), the largest |v| (m/s) in row k, against t (``t`` in s, drawn in
    ms), one line per column of ``row_max`` (T, K) for rows k = 1..K counted from the struck
    row. Each row's first peak (docs/model.md; ``peak_times`` in s, None or NaN for a row the front
    never reached; computed with :func:`granplug.physics.measures.first_peak_time` when not
    given) is marked with a dot. Writes a PNG to ``path`` and returns it."""
    t = np.asarray(t, dtype=float)
    m = np.asarray(row_max, dtype=float).reshape(len(t), -1)
    n_rows = m.shape[1]
    if peak_times is None:
        peak_times = [first_peak_time(t, m[:, k]) for k in range(n_rows)]
    fig = Figure(figsize=LINE_FIGSIZE, layout="constrained")
    ax = fig.subplots()
    cmap = _colormap("viridis")
    colors = cmap(np.linspace(0.0, 0.9, max(n_rows, 1)))
    for k in range(n_rows):
        ax.plot(t * _MS, m[:, k], color=colors[k], lw=1.2, label=f"row {k + 1}")
        tk = peak_times[k] if k < len(peak_times) else None
        if tk is not None and np.isfinite(tk) and len(t):
            ax.plot(
                tk * _MS,
                np.interp(tk, t, m[:, k]),
                "o",
                ms=5,
                color=colors[k],
                markeredgecolor="black",
                markeredgewidth=0.6,
                zorder=3,
            )
    ax.set_xlabel("t (ms)")
    ax.set_ylabel("max |v| in row (m/s)")
    ax.set_ylim(bottom=0.0)
    if len(t):
        ax.set_xlim(t[0] * _MS, t[-1] * _MS)
    handles, labels = ax.get_legend_handles_labels()
    handles.append(
        Line2D(
            [],
            [],
            ls="",
            marker="o",
            ms=5,
            color="0.6",
            markeredgecolor="black",
            markeredgewidth=0.6,
        )
    )
    labels.append("first peak")
    ax.legend(handles, labels, frameon=False, ncols=2 if n_rows > 5 else 1, fontsize="small")
    _clean(ax)
    if title is not None:
        ax.set_title(title)
    return _save(fig, path)


def _arrow(xy: np.ndarray, r: float, striker: Any) -> tuple[np.ndarray, np.ndarray]:
    """Head and tail (mm) of a striker's arrow: outside its target, pointing along the strike,
    its head just short of the target's surface."""
    eta = np.asarray(striker.direction, dtype=float)
    centre = xy[int(striker.target)]
    return centre - 1.3 * r * eta, centre - 5.0 * r * eta


def _moving_wall_segments(xy: np.ndarray, r: float, walls: list) -> list[np.ndarray]:
    """End points (mm) of moving walls at their start: each touches its bead one radius from
    the bead's centre, perpendicular to its normal, as long as a side of the hexagon whose
    inscribed circle is the removed bead (2r/√3), so six of them close around the site."""
    half = r / math.sqrt(3.0)
    out = []
    for wall in walls:
        nrm = np.asarray(wall.normal, dtype=float)
        mid = xy[int(wall.bead)] - r * nrm
        along = np.array([-nrm[1], nrm[0]])
        out.append(np.array([mid - half * along, mid + half * along]))
    return out


def _extent(
    xy: np.ndarray, r: float, segments: list, strikers: list
) -> tuple[np.ndarray, np.ndarray]:
    """Lower-left and upper-right corners (mm) of a drawn crystal: the discs, the wall
    segments and the arrow tails, with a margin of about half a radius."""
    pts = [xy - r, xy + r]
    pts += [np.asarray(seg, dtype=float).reshape(-1, 2) for seg in segments]
    pts += [_arrow(xy, r, s)[1][None, :] for s in strikers]
    allp = np.vstack(pts)
    if not len(allp):
        return np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    pad = 0.6 * r
    return allp.min(axis=0) - pad, allp.max(axis=0) + pad


def _colormap(name: str):
    from matplotlib import colormaps

    return colormaps[name]


def _clean(ax: Axes) -> None:
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)


def _save(fig: Figure, path: PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")
    return path


# --- summary figures: energies, fits, front speeds, traces, animations ----------------------
ANIMATION_MAX_FRAMES = 200
"""Most frames :func:`animate` writes; longer runs are subsampled evenly."""


def probe_panels(
    t: np.ndarray,
    speed: Mapping[str, np.ndarray],
    accel: Mapping[str, np.ndarray],
    path: PathLike,
    *,
    title: str | None = None,
) -> Path:
    """The probes observer's picture: |v| (m/s, top panel) and the acceleration along the
    strike direction ü·η (m/s², bottom panel) of each probed bead against ``t`` (s, drawn in
    ms), one line per entry of ``speed`` and ``accel`` (label -> one value per time). Writes a
    PNG to ``path`` and returns it."""
    fig = Figure(figsize=(LINE_FIGSIZE[0], 1.6 * LINE_FIGSIZE[1]), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    t_ms = np.asarray(t, dtype=float) * _MS
    colors = _line_colors(max(len(speed), len(accel)))
    for ax, series, ylabel in ((top, speed, "|v| (m/s)"), (bottom, accel, "ü·η (m/s²)")):
        for (name, y), color in zip(series.items(), colors, strict=False):
            ax.plot(t_ms, np.asarray(y, dtype=float), lw=1.0, color=color, label=name)
        ax.set_ylabel(ylabel)
        _clean(ax)
    if t_ms.size:
        bottom.set_xlim(t_ms[0], t_ms[-1])
    top.set_ylim(bottom=0.0)
    bottom.axhline(0.0, color="0.7", lw=0.6, zorder=0)
    bottom.set_xlabel("t (ms)")
    if len(speed):
        top.legend(frameon=False, fontsize="small", ncols=2 if len(speed) > 6 else 1)
    if title is not None:
        top.set_title(title)
    return _save(fig, path)


def traces(
    t: np.ndarray,
    series: Mapping[str, np.ndarray],
    path: PathLike,
    *,
    ylabel: str,
    title: str | None = None,
) -> Path:
    """Per-bead time series (the paper's Figs. velocity and accel): one line per entry of
    ``series`` (label -> values, one per time of ``t`` in s) against t in ms, the y axis
    labelled ``ylabel`` (with its unit, e.g. "|v| (m/s)"). Writes a PNG to ``path``; returns
    it."""
    fig = Figure(figsize=LINE_FIGSIZE, layout="constrained")
    ax = fig.subplots()
    t_ms = np.asarray(t, dtype=float) * _MS
    lo = 0.0
    for (name, y), color in zip(series.items(), _line_colors(len(series)), strict=True):
        y = np.asarray(y, dtype=float)
        ax.plot(t_ms, y, lw=1.0, color=color, label=name)
        if y.size:
            lo = min(lo, float(np.nanmin(y)))
    if lo < 0:
        ax.axhline(0.0, color="0.7", lw=0.6, zorder=0)
    else:
        ax.set_ylim(bottom=0.0)
    if t_ms.size:
        ax.set_xlim(t_ms[0], t_ms[-1])
    ax.set_xlabel("t (ms)")
    ax.set_ylabel(ylabel)
    if len(series):
        ax.legend(frameon=False, fontsize="small", ncols=2 if len(series) > 6 else 1)
    _clean(ax)
    if title is not None:
        ax.set_title(title)
    return _save(fig, path)


def v0_label(v0: float) -> str:
    """A striker speed (m/s) as a legend entry: "v0 = 0.4 m/s"."""
    return f"v0 = {v0:g} m/s"


def energy_curves(
    curves: Mapping[float, tuple[np.ndarray, np.ndarray]],
    path: PathLike,
    *,
    title: str | None = None,
) -> Path:
    """Kinetic energy over time for several striker speeds (the paper's Fig. energy (a)):
    ``curves`` maps v0 (m/s) to ``(t, ke)``, times in s (drawn in ms) and kinetic energies in
    J; one line per v0, in increasing v0, labelled "v0 = 0.4 m/s". Writes a PNG to ``path``
    and returns it."""
    fig = Figure(figsize=LINE_FIGSIZE, layout="constrained")
    ax = fig.subplots()
    speeds = sorted(curves)
    t_end = 0.0
    for v0, color in zip(speeds, _line_colors(len(speeds)), strict=True):
        t, ke = curves[v0]
        t_ms = np.asarray(t, dtype=float) * _MS
        ax.plot(t_ms, np.asarray(ke, dtype=float), lw=1.3, color=color, label=v0_label(v0))
        if t_ms.size:
            t_end = max(t_end, float(t_ms[-1]))
    ax.set_ylim(bottom=0.0)
    if t_end > 0:
        ax.set_xlim(0.0, t_end)
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3), useMathText=True)
    ax.set_xlabel("t (ms)")
    ax.set_ylabel("kinetic energy (J)")
    if speeds:
        ax.legend(frameon=False)
    _clean(ax)
    if title is not None:
        ax.set_title(title)
    return _save(fig, path)


def power_law_fit(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """Least-squares fit of y = c·x^p on log–log axes (a straight line through (ln x, ln y)):
    returns (c, p). Points with x ≤ 0, y ≤ 0 or a NaN are left out; fewer than two points left
    give (NaN, NaN)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if np.count_nonzero(ok) < 2 or np.ptp(x[ok]) == 0:
        return float("nan"), float("nan")
    p, ln_c = np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)
    return float(np.exp(ln_c)), float(p)


def max_energy_vs_v0(
    v0s: Sequence[float],
    emax: Sequence[float],
    path: PathLike,
    *,
    title: str | None = None,
) -> Path:
    """The largest kinetic energy of a run (J) against its striker speed v0 (m/s) on log–log
    axes (the paper's Fig. energy (b)), with the least-squares power law c·v0^p through the
    points drawn as a line; the legend gives the fitted exponent p to two decimals
    ("fit: E_max ∝ v0^2.00"). Writes a PNG to ``path`` and returns it."""
    fig = Figure(figsize=LINE_FIGSIZE, layout="constrained")
    ax = fig.subplots()
    x = np.asarray(v0s, dtype=float)
    y = np.asarray(emax, dtype=float)
    ax.loglog(x, y, "o", color="tab:blue", ms=6, label="runs")
    c, p = power_law_fit(x, y)
    if np.isfinite(p):
        xs = np.geomspace(x[x > 0].min(), x[x > 0].max(), 100)
        ax.loglog(xs, c * xs**p, "-", color="tab:red", lw=1.2, label=f"fit: E_max ∝ v0^{p:.2f}")
    ax.set_xlabel("v0 (m/s)")
    ax.set_ylabel("max kinetic energy (J)")
    ax.legend(frameon=False)
    _clean(ax)
    if title is not None:
        ax.set_title(title)
    return _save(fig, path)


NESTERENKO_EXPONENT = 0.2
"""The front speed grows like v0^(1/5) (docs/model.md)."""


def front_speed_vs(
    x: Sequence[float],
    speeds: Sequence[float | None],
    path: PathLike,
    *,
    xlabel: str,
    fit: bool | None = None,
    title: str | None = None,
) -> Path:
    """Wave-front speed (m/s) against ``x``: the striker speed v0 (m/s, the paper's Fig.
    wavespeed) or the strike angle (degrees, Fig. VaryingAngle); ``xlabel`` names the axis
    with its unit. Speeds that are None or NaN (the front never reached row 10) are left out.
    With ``fit`` (default: when ``xlabel`` starts with "v0"), the Nesterenko law c·v0^(1/5) is
    fitted by least squares for c and drawn, and the freely fitted exponent is given in the
    legend too. Writes a PNG to ``path`` and returns it."""
    x = np.asarray(x, dtype=float)
    y = np.asarray([np.nan if s is None else s for s in speeds], dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if fit is None:
        fit = xlabel.strip().lower().startswith("v0")
    fig = Figure(figsize=LINE_FIGSIZE, layout="constrained")
    ax = fig.subplots()
    ax.plot(x[ok], y[ok], "o-", color="tab:blue", ms=5, lw=1.0, label="runs")
    if fit and np.count_nonzero(ok & (x > 0)) >= 2:
        xs, ys = x[ok & (x > 0)], y[ok & (x > 0)]
        q = NESTERENKO_EXPONENT
        c = float(np.sum(ys * xs**q) / np.sum(xs ** (2 * q)))
        grid = np.linspace(xs.min(), xs.max(), 100)
        _, p = power_law_fit(xs, ys)
        ax.plot(
            grid,
            c * grid**q,
            "-",
            color="tab:red",
            lw=1.2,
            label=f"{c:.4g}·v0^(1/5) (free fit: v0^{p:.3f})",
        )
    ax.set_xlabel(xlabel)
    ax.set_ylabel("front speed (m/s)")
    ax.legend(frameon=False)
    _clean(ax)
    if title is not None:
        ax.set_title(title)
    return _save(fig, path)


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
    size = snapshot_figsize(g.sites, g.radius, 1, 1, walls=walls, strikers=strikers)
    fig = Figure(figsize=size, layout="constrained")
    ax = fig.subplots()
    discs = draw_crystal(
        ax, g.sites, g.radius, speeds[frames[0]], walls=walls, strikers=strikers, vmin=0.0, vmax=top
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


def _line_colors(n: int) -> np.ndarray:
    """``n`` distinguishable line colours, dark to light along viridis."""
    return _colormap("viridis")(np.linspace(0.0, 0.85, max(n, 1)))
