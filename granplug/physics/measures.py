"""What is measured (docs/model.md): energies and the wave-front speed."""

from __future__ import annotations

import functools
import math

import numpy as np

FRONT_FIRST_ROW = 1
FRONT_LAST_ROW = 10
ENERGY_FLOOR = 1e-20
"""J: a run whose total energy never exceeds this has no energy to speak of (a crystal at
rest holds rounding noise of ~1e-38 J; the paper's lightest strike, 0.1 m/s on a polycarbonate
bead, carries ~1e-5 J), so no energy drift is measured for it."""


def first_peak_time(t: np.ndarray, m: np.ndarray) -> float:
    """Time of the first local maximum of ``m(t)`` reaching at least half of max(m).

    The peak is refined by a parabola through the sample and its two neighbours, so the time is
    accurate to much better than the sample spacing. NaN when ``m`` never rises.
    """
    m = np.asarray(m, dtype=float)
    t = np.asarray(t, dtype=float)
    if len(m) < 3 or not np.max(m) > 0:
        return float("nan")
    half = 0.5 * np.max(m)
    rising = np.r_[True, m[1:] > m[:-1]]
    # the last sample is no peak: the run may end while m is still rising
    falling = np.r_[m[:-1] >= m[1:], False]
    idx = np.nonzero(rising & falling & (m >= half))[0]
    if not len(idx):
        return float("nan")
    k = int(idx[0])
    if 0 < k < len(m) - 1:
        y0, y1, y2 = m[k - 1], m[k], m[k + 1]
        denom = y0 - 2 * y1 + y2
        h0, h1 = t[k] - t[k - 1], t[k + 1] - t[k]
        if denom < 0 and abs(h0 - h1) <= 1e-9 * h0:
            return float(t[k] + 0.5 * h0 * (y0 - y2) / denom)
    return float(t[k])


def front_speed(t: np.ndarray, row_max: np.ndarray, radius: float) -> float:
    """9h / (t_10 − t_1) from the row-maximum speeds ``row_max`` (T, ≥10), column k−1 being
    row k counted from the struck row; h = √3R, R the basin's nominal (lattice) ``radius``:
    beads of their own sizes stay on their lattice sites, so the rows stay √3R apart whatever
    the beads' radii. NaN when the front has not reached row 10."""
    if row_max.shape[1] < FRONT_LAST_ROW:
        return float("nan")
    h = np.sqrt(3.0) * radius
    t1 = first_peak_time(t, row_max[:, FRONT_FIRST_ROW - 1])
    t10 = first_peak_time(t, row_max[:, FRONT_LAST_ROW - 1])
    if not (np.isfinite(t1) and np.isfinite(t10)) or t10 <= t1:
        return float("nan")
    return float((FRONT_LAST_ROW - FRONT_FIRST_ROW) * h / (t10 - t1))


def row_maxima(speed: np.ndarray, rows: np.ndarray, n_rows: int = FRONT_LAST_ROW) -> np.ndarray:
    """Per sample, the largest |v| in rows 1..n_rows.

    ``speed`` is (..., N) in m/s, ``rows`` (N,) row numbers; the result is (..., n_rows)."""
    out = np.zeros((*speed.shape[:-1], n_rows))
    for k in range(1, n_rows + 1):
        members = rows == k
        if members.any():
            out[..., k - 1] = speed[..., members].max(axis=-1)
    return out


def row_members(rows: np.ndarray, n_rows: int = FRONT_LAST_ROW) -> tuple[np.ndarray, np.ndarray]:
    """The beads of rows 1..n_rows grouped by row, for :func:`batch_row_maxima`: bead indices
    (sorted by row, then index) and where each row's start (n_rows + 1,)."""
    rows = np.asarray(rows)
    beads = np.concatenate([np.flatnonzero(rows == k) for k in range(1, n_rows + 1)])
    counts = [int(np.count_nonzero(rows == k)) for k in range(1, n_rows + 1)]
    return beads.astype(np.intp), np.concatenate([[0], np.cumsum(counts)]).astype(np.intp)


def batch_row_maxima(us: np.ndarray, offset: int, members: tuple[np.ndarray, np.ndarray]):
    """:func:`row_maxima` of a batch of states straight from ``us`` (T, n), whose bead i has
    velocity ``us[:, offset + 2i : offset + 2i + 2]``: one compiled pass over only the beads
    of the rows (``members`` from :func:`row_members`), with the same |v| (``hypot``) and
    the same maxima, NaN included, as ``row_maxima(system.speed(us), rows)``."""
    beads, starts = members
    out = np.zeros((us.shape[0], len(starts) - 1))
    _row_maxima_kernel()(us, offset, beads, starts, out)
    return out


@functools.cache
def _row_maxima_kernel():
    """:func:`_row_maxima` compiled (or loaded from numba's disk cache) on first use: this
    module is imported without numba, as by the painter process (its picture of the front
    calls :func:`first_peak_time`)."""
    import numba as nb

    return nb.njit(cache=True, nogil=True)(_row_maxima)


def _row_maxima(us, offset, beads, starts, out):  # pragma: no cover - compiled
    for s in range(us.shape[0]):
        for k in range(starts.shape[0] - 1):
            lo, hi = starts[k], starts[k + 1]
            if lo == hi:
                continue  # an empty row stays 0, as in row_maxima
            # The largest |v|² first (no hypot), then hypot only of the beads whose |v|² is
            # within rounding of it: hypot and the rounded square differ by a few ulp, so the
            # fastest bead by hypot is among them. Squares that overflow, underflow or are
            # NaN take hypot of every bead instead.
            big = 0.0
            for c in range(lo, hi):
                j = offset + 2 * beads[c]
                x, y = us[s, j], us[s, j + 1]
                q = x * x + y * y
                if not q <= big:  # larger, or NaN
                    big = q
                    if q != q:
                        break
            cut = big * (1.0 - 1e-12) if 1e-280 < big < 1e280 else -1.0
            best = -math.inf
            for c in range(lo, hi):
                j = offset + 2 * beads[c]
                x, y = us[s, j], us[s, j + 1]
                if x * x + y * y < cut:
                    continue
                v = math.hypot(x, y)
                if v != v:  # NaN wins, as in numpy's max
                    best = v
                    break
                if v > best:
                    best = v
            out[s, k] = best


def energy_drift(
    total_energy: np.ndarray, t: np.ndarray | None = None, event_times: list[float] = ()
) -> float:
    """max |E(t) − E(t_s)| / max |E|, where t_s starts each stretch between events that change
    the energy on purpose (a strike starting, a wall freezing); with no events, t_s = 0 and the
    reference is E(0) for a strike. NaN for a run with no energy to speak of (max |E| at most
    :data:`ENERGY_FLOOR`) or with a non-finite energy."""
    e = np.asarray(total_energy, dtype=float)
    if not len(e) or not np.max(np.abs(e)) > ENERGY_FLOOR:
        return float("nan")
    if t is None or not len(event_times):
        starts = [0]
    else:
        t = np.asarray(t, dtype=float)
        starts = sorted({0, *(int(np.searchsorted(t, te, side="right")) for te in event_times)})
    worst = 0.0
    for a, b in zip(starts, [*starts[1:], len(e)], strict=True):
        if a < b:
            worst = max(worst, float(np.max(np.abs(e[a:b] - e[a]))))
    return worst / float(np.max(np.abs(e)))
