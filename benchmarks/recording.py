"""Cost of the ``rerun`` observer: the paper's hexagon run with recording on and off.

    python benchmarks/recording.py [--repeats 3]

The basin hexagon of size 11 (397 beads), struck on its top edge at 0.4 m/s, over
``t_end`` = 10 ms with a sample every 2.5 µs (4001 saved times). "off" runs without observers;
"on" adds one ``rerun`` observer (mode "save") writing its ``.rrd`` file into a temporary
folder. Each variant gets one warm-up run (compilation, Rerun's import) and then ``--repeats``
timed runs, alternating; the table shows medians of the wall time (s) around
``Scenario.run``, the overhead of recording (%, goal: at most 25 %), the process's CPU time
(s, all threads: Rerun's file writer encodes and compresses the recording beside the solver,
so on a machine with a free core the wall time grows by less than the CPU time) and the
``.rrd`` size (MB). The load average before and after is printed too: other processes busy on
every core leave that writer no core of its own. Nothing reaches the network: ``CI`` is
set, which keeps Rerun's analytics off.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from granplug.app.scenario import scenario_from_dict

T_END = 10e-3  # s
SAVE_EVERY = 2.5e-6  # s: 4000 intervals, 4001 samples
V0 = 0.4  # m/s


def scenario(recording: bool):
    """The hexagon of size 11 struck on its top edge, with or without the rerun observer."""
    observers = [{"kind": "rerun", "mode": "save", "path": "run.rrd"}] if recording else []
    return scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 11},
            "strikers": [{"kind": "single", "edge": "top", "v0": V0}],
            "run": {"t_end": T_END, "save_every": SAVE_EVERY},
            "observers": observers,
        }
    )


def timed_run(recording: bool, root: Path) -> tuple[float, float, float]:
    """Wall time (s) and CPU time (s, all threads) of one run into a fresh folder under
    ``root``, and its .rrd size (MB; 0 without recording)."""
    out = Path(tempfile.mkdtemp(dir=root))
    sc = scenario(recording)
    start, cpu = time.perf_counter(), time.process_time()
    sc.run(out=out, progress=False)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    rrd = out / "run.rrd"
    return wall, cpu, (rrd.stat().st_size / 1e6 if rrd.is_file() else 0.0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per variant")
    args = ap.parse_args(argv)
    os.environ["CI"] = "1"  # Rerun's analytics off
    os.environ.pop("FORCE_RERUN_ANALYTICS", None)
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="granplug-recording-") as tmp:
        root = Path(tmp)
        timed_run(False, root)  # warm-up: compilation
        timed_run(True, root)  # warm-up: Rerun's import and first recording
        off, on = [], []
        for _ in range(args.repeats):
            off.append(timed_run(False, root))
            on.append(timed_run(True, root))
    t_off, c_off = (statistics.median(r[i] for r in off) for i in (0, 1))
    t_on, c_on, size = (statistics.median(r[i] for r in on) for i in (0, 1, 2))
    print(
        f"hexagon 11, single strike at {V0} m/s, t_end = {T_END * 1e3:g} ms, "
        f"{round(T_END / SAVE_EVERY) + 1} samples, medians of {args.repeats} runs, "
        f"load average {load:.2f} before, {os.getloadavg()[0]:.2f} after"
    )
    print(
        "| wall time off (s) | wall time on (s) | overhead (%) "
        "| CPU time off (s) | CPU time on (s) | .rrd size (MB) |"
    )
    print("|---|---|---|---|---|---|")
    print(
        f"| {t_off:.2f} | {t_on:.2f} | {100 * (t_on / t_off - 1):.1f} "
        f"| {c_off:.2f} | {c_on:.2f} | {size:.1f} |"
    )


if __name__ == "__main__":
    main()
