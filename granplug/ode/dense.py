"""Dense output: the integrator's own interpolant over every step of a solve, kept when
:func:`~granplug.ode.solve` is called with ``dense=True``.

A :class:`DenseOutput` is made of segments, one per stretch between restarts (events and
preset times change the state, and the integrator restarts there). Segment k covers
(t_k, t_{k+1}]; the first also covers t0. At an event's time ``sol(t)`` is therefore the
state before the affect, as a sample saved there would be.

- :class:`NordsieckHistory` (the native CVODE): per step to ``tn`` of size ``h`` and order
  ``q``, the q + 1 coefficients ``c_j = h^j/j! · y^(j)(tn)`` of the polynomial CVODE itself
  interpolates with (CVodeGetDky), so ``y(t) = Σ c_j s^j`` with ``s = (t − tn)/h`` in [−1, 0].
  Memory: (q + 1) state-sized rows per step, q the step's order (at most 12 for Adams, 5 for
  BDF; 2–6 on granplug's crystals).
- :class:`StepHistory` (scipy's steppers): each step's own ``DenseOutput`` object (RK45:
  its 4 stage combinations and the step's start, 5 rows per step; DOP853: 8; LSODA: the
  order + 1 rows of its Nordsieck array).
"""

from __future__ import annotations

import numba as nb
import numpy as np


class DenseOutput:
    """The state at any time of a solve from the integrator's own interpolant; called as
    ``dense(ts)`` with times ``ts`` (m,) in [t0, t_end] it returns (m, n)."""

    def __init__(self, n: int):
        self.n = n
        self.starts: list[float] = []  # each segment's start time
        self.t_end = float("nan")  # set by the driver at the end: the time reached

    @property
    def t0(self) -> float:
        return self.starts[0]

    def new_segment(self, t: float) -> None:
        """A restart at ``t``: later steps belong to a new segment."""
        self.starts.append(float(t))
        self._begin_segment()

    def __call__(self, ts: np.ndarray) -> np.ndarray:
        ts = np.asarray(ts, dtype=float)
        out = np.empty((len(ts), self.n))
        seg = np.clip(np.searchsorted(self.starts, ts, side="left") - 1, 0, len(self.starts) - 1)
        for k in np.unique(seg):
            at = np.flatnonzero(seg == k)
            out[at] = self._evaluate(int(k), ts[at])
        return out

    @property
    def nbytes(self) -> int:
        """Memory held, bytes."""
        raise NotImplementedError

    def _begin_segment(self) -> None:
        raise NotImplementedError

    def _evaluate(self, segment: int, ts: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class NordsieckHistory(DenseOutput):
    """CVODE's interpolating polynomial of every step (see the module's notes), in arrays that
    grow by doubling: ``t_end``, ``h``, ``q``, ``offset`` per step and the coefficient rows
    ``z``; the compiled sample loop (:func:`granplug.ode.native.dense_batch`) fills them."""

    def __init__(self, n: int, steps: int = 256):
        super().__init__(n)
        self.t_end_step = np.empty(steps)
        self.h = np.empty(steps)
        self.q = np.empty(steps, dtype=np.int32)
        self.offset = np.empty(steps, dtype=np.int64)
        self.z = np.empty((4 * steps, n))
        self.counts = np.zeros(2, dtype=np.int64)  # steps kept, rows used
        self.first: list[int] = []  # each segment's first step

    def arrays(self) -> tuple:
        """What :func:`~granplug.ode.native.dense_batch` writes into."""
        return (self.t_end_step, self.h, self.q, self.offset, self.z, self.counts)

    def grow(self) -> None:
        """Room for more steps: double whichever of the step arrays and rows is short (in
        place where the allocator can, ``ndarray.resize``: nothing else views them)."""
        s, r = (int(c) for c in self.counts)
        if s >= len(self.t_end_step):
            for a in (self.t_end_step, self.h, self.q, self.offset):
                a.resize(2 * len(a), refcheck=False)
        if r + 13 > len(self.z):
            self.z.resize((2 * len(self.z) + 13, self.n), refcheck=False)

    def trim(self) -> None:
        """Give back the unused room (at the end of a solve)."""
        s, r = (int(c) for c in self.counts)
        for a in (self.t_end_step, self.h, self.q, self.offset):
            a.resize(s, refcheck=False)
        self.z.resize((r, self.n), refcheck=False)

    @property
    def steps(self) -> int:
        return int(self.counts[0])

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.t_end_step, self.h, self.q, self.offset, self.z))

    def _begin_segment(self) -> None:
        self.first.append(int(self.counts[0]))

    def _evaluate(self, segment: int, ts: np.ndarray) -> np.ndarray:
        lo = self.first[segment]
        hi = self.first[segment + 1] if segment + 1 < len(self.first) else self.steps
        if hi <= lo:
            raise ValueError("no integrator step was taken in this stretch of the solve")
        out = np.empty((len(ts), self.n))
        _horner(self.t_end_step, self.h, self.q, self.offset, self.z, lo, hi, ts, out)
        return out


@nb.njit(cache=True)
def _horner(t_end, h, q, offset, z, lo, hi, ts, out):
    ends = t_end[lo:hi]
    for m in range(ts.shape[0]):
        s = lo + min(
            np.searchsorted(ends, ts[m]), hi - lo - 1
        )  # the first step ending at or after t
        x = (ts[m] - t_end[s]) / h[s]
        r = offset[s]
        out[m, :] = z[r + q[s]]
        for j in range(q[s] - 1, -1, -1):
            for a in range(out.shape[1]):
                out[m, a] = out[m, a] * x + z[r + j, a]


class StepHistory(DenseOutput):
    """scipy's per-step dense outputs (``OdeSolver.dense_output()``), kept in a list per
    segment with the time each step ends at."""

    def __init__(self, n: int):
        super().__init__(n)
        self.segments: list[tuple[list[float], list]] = []

    def add(self, t_end: float, interpolant) -> None:
        ends, pieces = self.segments[-1]
        ends.append(float(t_end))
        pieces.append(interpolant)

    @property
    def steps(self) -> int:
        return sum(len(ends) for ends, _ in self.segments)

    @property
    def nbytes(self) -> int:
        total = 0
        for _, pieces in self.segments:
            for p in pieces:
                total += sum(v.nbytes for v in vars(p).values() if isinstance(v, np.ndarray))
        return total

    def _begin_segment(self) -> None:
        self.segments.append(([], []))

    def _evaluate(self, segment: int, ts: np.ndarray) -> np.ndarray:
        ends, pieces = self.segments[segment]
        if not ends:
            raise ValueError("no integrator step was taken in this stretch of the solve")
        out = np.empty((len(ts), self.n))
        step = np.minimum(np.searchsorted(ends, ts, side="left"), len(ends) - 1)
        for k in np.unique(step):
            at = np.flatnonzero(step == k)
            out[at] = np.asarray(pieces[k](ts[at])).T
        return out
