"""One run's quantities against time: energies, the wave front's arrival per row, probes and
traces."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ...physics.measures import first_peak_time
from . import style
from .style import _MS, LINE_FIGSIZE, PathLike, _clean, _colormap, _line_colors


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
    return style.save(fig, path)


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
    return style.save(fig, path)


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
    return style.save(fig, path)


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
    return style.save(fig, path)
