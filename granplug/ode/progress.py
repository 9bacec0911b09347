"""What a run prints while it goes: a progress bar over simulated time, and phase lines.

On a terminal, ``solve(..., progress=...)`` shows a tqdm bar whose ETA appears only once the
integration has made a few steps of progress past its start (the first update comes after
compiling and setting up, so a rate measured from it would read hours). When stderr is not a
terminal (a log file, a pipe, CI), no carriage returns are written: one line per tenth of the
run instead. In a Jupyter kernel, tqdm's own notebook bar is used.

:func:`phase` says what happens after the bar, while outputs are written: one line
``granplug: writing solution.npz and metrics.json ...`` and, when it is done, how long it
took.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from collections.abc import Iterator
from typing import IO

ETA_AFTER_UPDATES = 3
"""Updates past the first one (each a batch of samples) before the bar shows an ETA."""

ETA_AFTER_FRACTION = 0.02
"""Fraction of the run done past the first update before the bar shows an ETA."""

LINE_STEP = 0.1
"""Without a terminal, one progress line per this fraction of the run."""


def _stream() -> IO[str]:
    return sys.stderr


def is_terminal(stream: IO[str] | None = None) -> bool:
    """Whether ``stream`` (default: stderr) is an interactive terminal."""
    stream = stream or _stream()
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def _in_notebook() -> bool:
    return "ipykernel" in sys.modules


def _clock(seconds: float) -> str:
    seconds = max(0, round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class _Eta:
    """Remaining wall time from the rate since the first update (the start-up excluded)."""

    def __init__(self):
        self.first: tuple[float, float] | None = None  # (wall time, fraction done)
        self.updates = 0

    def update(self, fraction: float) -> None:
        if self.first is None:
            self.first = (time.perf_counter(), fraction)
        else:
            self.updates += 1

    def remaining(self, fraction: float) -> float | None:
        """Seconds left, or None while too little progress has been seen to tell."""
        if self.first is None:
            return None
        wall0, f0 = self.first
        done = fraction - f0
        if self.updates < ETA_AFTER_UPDATES or done < ETA_AFTER_FRACTION:
            return None
        return (time.perf_counter() - wall0) * (1.0 - fraction) / done


class Bar:
    """A progress bar over simulated time [t0, t1] (s), shown in ms."""

    def __init__(self, t0: float, t1: float, delay: float, stream: IO[str] | None = None):
        self.t0, self.total = t0, (t1 - t0) * 1e3
        self.done = 0.0
        self.eta = _Eta()
        self.stream = stream or _stream()
        self.start = time.perf_counter()
        self.delay = delay
        self.tqdm = None
        if is_terminal(self.stream) or _in_notebook():
            from tqdm.auto import tqdm

            self.tqdm = tqdm(
                total=self.total,
                unit="ms",
                desc="simulated",
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3f}/{total:.3f} ms "
                "[{elapsed}{postfix}]",
                delay=delay,
                leave=False,
                file=self.stream,
            )
            self.tqdm.set_postfix_str("ETA after a few steps", refresh=False)
        self.next_line = LINE_STEP
        self.printed = False

    @property
    def shown(self) -> bool:
        """Whether the bar has been (or is about to be) shown: the run outlasted the delay."""
        return time.perf_counter() - self.start >= self.delay

    def fraction(self) -> float:
        return self.done / self.total if self.total > 0 else 1.0

    def update(self, t: float) -> None:
        ms = (t - self.t0) * 1e3
        step, self.done = ms - self.done, ms
        f = self.fraction()
        self.eta.update(f)
        left = self.eta.remaining(f)
        if self.tqdm is not None:
            text = "ETA after a few steps" if left is None else f"ETA {_clock(left)}"
            self.tqdm.set_postfix_str(text, refresh=False)
            self.tqdm.update(step)
            return
        # no terminal: one line per tenth of the run, none before the delay
        if not f + 1e-12 >= self.next_line:  # (NaN too)
            return
        # the next tenth past f, computed (not stepped to: a wild f would take for ever)
        self.next_line = (math.floor(min(f, 1.0) / LINE_STEP + 1e-11) + 1) * LINE_STEP
        elapsed = time.perf_counter() - self.start
        if elapsed < self.delay:
            return
        eta = "" if left is None or f >= 1.0 else f", ETA {_clock(left)}"
        self._line(
            f"simulated: {100 * f:3.0f}% ({self.done:.3f}/{self.total:.3f} ms) "
            f"[{_clock(elapsed)}{eta}]"
        )

    def _line(self, text: str) -> None:
        print(text, file=self.stream, flush=True)
        self.printed = True

    def close(self, t: float | None = None) -> None:
        """End the bar at ``t`` (s), where the run ended, if given."""
        if t is not None and (t - self.t0) * 1e3 > self.done:
            self.update(t)
        if self.tqdm is not None:
            self.tqdm.close()
        elif self.printed and self.fraction() < 1.0 - 1e-12:
            self._line(
                f"simulated: stopped at {100 * self.fraction():.0f}% "
                f"({self.done:.3f}/{self.total:.3f} ms)"
            )


def progress_bar(progress: bool | str, t0: float, t1: float) -> Bar | None:
    """The bar of ``solve(..., progress=progress)``: None for a false ``progress``; "auto"
    shows it only once the run has lasted two seconds."""
    if not progress:
        return None
    return Bar(t0, t1, delay=2.0 if progress == "auto" else 0.0)


@contextlib.contextmanager
def phase(text: str, enabled: bool = True, stream: IO[str] | None = None) -> Iterator[None]:
    """Print ``granplug: <text> ...`` before the block and how long it took after it (on a
    terminal on the same line, else on a line of its own); nothing if not ``enabled``."""
    if not enabled:
        yield
        return
    stream = stream or _stream()
    terminal = is_terminal(stream)
    print(f"granplug: {text} ...", end="" if terminal else "\n", file=stream, flush=True)
    start = time.perf_counter()
    ok = False
    try:
        yield
        ok = True
    finally:
        took = time.perf_counter() - start
        outcome = f"done ({took:.1f} s)" if ok else f"stopped ({took:.1f} s)"
        line = f" {outcome}" if terminal else f"granplug: {text}: {outcome}"
        print(line, file=stream, flush=True)
