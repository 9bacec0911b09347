"""The native CVODE against the scikit-sundae path and scipy on the paper's strikes, and the
demo's 10 ms run with and without its observers.

Work–precision on the hexagon (331 beads, 2 ms) and the circle (1615 beads, 1 ms) of
``benchmarks/work_precision.py`` (same problems, error measure and reference): each entry's
wall time is the median of ``--repeats`` solves (one solve where one takes over a second); the
table gives the time fitted at each target error and its ratio to the native default. The
Python share of the default is granplug's driver time outside CVODE's calls (there is no
Python inside them: ``python_callbacks`` is 0) over the wall time.

    python benchmarks/native_cvode.py [--repeats 5] [--cases hexagon circle] [--demo]
    python benchmarks/native_cvode.py --cases --demo --repeats 5   # the demo only
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp
from work_precision import (
    GranplugEntry,
    ScipyEntry,
    compiled_fun,
    make_case,
    time_at_error,
    velocity_error,
)

from granplug.app import runner
from granplug.app.scenario import load_scenario

TARGETS = (1e-2, 1e-3, 1e-4)
DEFAULT = "native cvode-adams (default: fixed point, conv. coef. 1)"
RK45 = "scipy RK45, compiled RHS"
NEWTON = {"nonlinear_solver": "newton", "jacobian": "none", "nonlinear_conv_coef": 0.1}
ENTRIES = [
    GranplugEntry(DEFAULT),
    GranplugEntry(
        "native cvode-adams, fixed point, conv. coef. 0.1", options={"nonlinear_conv_coef": 0.1}
    ),
    GranplugEntry("native cvode-adams, Newton J·v = 0 (former default)", options=NEWTON),
    GranplugEntry("native cvode-bdf (Newton, SPGMR, analytic J·v)", solver="cvode-bdf"),
    GranplugEntry("sksundae-adams (the default before the native CVODE)", solver="sksundae-adams"),
    GranplugEntry("sksundae-bdf", solver="sksundae-bdf"),
    GranplugEntry("granplug scipy-rk45 (compiled RHS)", solver="scipy-rk45"),
    ScipyEntry(RK45, "RK45", False),
    ScipyEntry("scipy DOP853, compiled RHS", "DOP853", False),
    ScipyEntry("scipy RK45, numpy RHS", "RK45", True, min_rtol=1e-7),
]
RTOLS = [1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8]


def reference(case, rtol: float = 1e-12) -> np.ndarray:
    s = case.system
    res = solve_ivp(
        compiled_fun(s),
        (0.0, case.t_end),
        s.u0,
        method="DOP853",
        rtol=rtol,
        atol=s.default_atol(rtol),
        t_eval=case.times,
    )
    assert res.success
    return res.y.T


def measure(case, repeats: int) -> dict:
    table = {}
    for entry in ENTRIES:
        rows = []
        for rtol in [r for r in RTOLS if r >= entry.min_rtol]:
            first = entry.run(case, rtol)
            more = repeats - 1 if first["time"] < 1.0 else 0
            runs = [first] + [entry.run(case, rtol) for _ in range(more)]
            row = {
                "rtol": rtol,
                "error": velocity_error(case, first["u"]),
                "time": statistics.median(r["time"] for r in runs),
                "nfev": first["nfev"],
            }
            if "driver" in first:
                row["driver"] = statistics.median(r["driver"] for r in runs)
            rows.append(row)
        table[entry.label] = rows
        print(f"  {case.name}: {entry.label} done", flush=True)
    return table


def report(case, table: dict) -> list[str]:
    out = [
        f"### {case.name}: {case.system.n_beads} beads, {case.t_end * 1e3:g} ms",
        "",
        "| method | rtol | error | wall time (s) | RHS evals | driver Python |",
        "|---|---|---|---|---|---|",
    ]
    for name, rows in table.items():
        for r in rows:
            py = f"{100 * r['driver'] / r['time']:.1f}%" if "driver" in r else "–"
            out.append(
                f"| {name} | {r['rtol']:.0e} | {r['error']:.2e} | {r['time']:.4f} | "
                f"{r['nfev']} | {py} |"
            )
    t_at = {name: [time_at_error(rows, e) for e in TARGETS] for name, rows in table.items()}
    ours = t_at[DEFAULT]
    head = " | ".join(f"error {e:g}" for e in TARGETS)
    out += [
        "",
        "Wall time (s, fitted) at each error; in brackets its ratio to the native default "
        "(above 1: the default is faster):",
        "",
        f"| method | {head} |",
        "|---|" + "---|" * len(TARGETS),
    ]
    for name, ts in t_at.items():
        cells = " | ".join(
            "–" if np.isnan(t) else f"{t:.4f} ({t / o:.2f})" for t, o in zip(ts, ours, strict=True)
        )
        out.append(f"| {name} | {cells} |")
    if RK45 in t_at:
        gain = ", ".join(
            f"{r / o:.2f}x at {e:g}"
            for r, o, e in zip(t_at[RK45], ours, TARGETS, strict=True)
            if not (np.isnan(r) or np.isnan(o))
        )
        out += [
            "",
            f"The default against scipy RK45 on the compiled RHS: {gain} (above 1: faster).",
        ]
    return out + [""]


DEMO_OBSERVERS = ("snapshots", "energy", "front", "rerun")
IN_TURN = "all four, in turn (observer_thread=False)"


class _Clock:
    """Time spent in each observer's ``on_samples`` and ``on_finish`` and in the runner's
    ``write_outputs`` (s), by wrapping them while the demo runs; also the main thread's CPU
    time in them (``<name>.cpu``), which other processes on a shared machine do not inflate."""

    def __init__(self):
        import granplug.app.runner as runner
        from granplug.app.plugins import get_plugins

        self.spent: dict[str, float] = {}
        self.undo = []
        for kind in DEMO_OBSERVERS:
            cls = get_plugins().get("observer", kind)
            for method in ("on_samples", "on_finish"):
                self._wrap(cls, method, f"{kind}.{method}")
        self._wrap(runner, "write_outputs", "write_outputs")

    def _wrap(self, owner, name, key):
        f = getattr(owner, name)

        def timed(*args, **kwargs):
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                return f(*args, **kwargs)
            finally:
                self.spent[key] = self.spent.get(key, 0.0) + time.perf_counter() - t0
                cpu = f"{key}.cpu"
                self.spent[cpu] = self.spent.get(cpu, 0.0) + time.thread_time() - c0

        setattr(owner, name, timed)
        self.undo.append((owner, name, f))

    def restore(self):
        for owner, name, f in reversed(self.undo):
            setattr(owner, name, f)


def demo(repeats: int) -> list[str]:
    """The demo scenario's 10 ms, 10,001-sample run: with no observer, with each of its four
    alone and with all four, each into a fresh output folder (``solution.npz`` and
    ``metrics.json`` are written in every case), the variants taking turns ``repeats`` times
    after one warm-up round (compilation, imports). Medians; the ratios are to the run with
    no observer, measured in the same rounds."""
    import dataclasses

    path = Path(__file__).resolve().parents[1] / "examples" / "hexagon_edge_strike.toml"
    sc = load_scenario(path)
    every = {o["kind"]: o for o in sc.data["observers"]}
    variants = {"none": [], **{k: [k] for k in DEMO_OBSERVERS}, "all four": list(DEMO_OBSERVERS)}
    # the same four with the observers called in the driver's thread, in turn with CVODE
    variants[IN_TURN] = list(DEMO_OBSERVERS)
    clock = _Clock()
    threaded_solve = runner.solve

    def in_turn(*args, **kwargs):
        return threaded_solve(*args, observer_thread=False, **kwargs)

    def run(kinds, name=""):
        data = {**sc.data, "observers": [every[k] for k in kinds]}
        variant = dataclasses.replace(sc, data=data)
        clock.spent.clear()
        runner.solve = in_turn if name == IN_TURN else threaded_solve
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            try:
                res = variant.run(tmp, progress=False)
            finally:
                runner.solve = threaded_solve
            total = time.perf_counter() - t0
        assert res.solution.retcode == "Success"
        return {
            "solve": res.solution.stats["wall_time"],
            "total": total,
            "samples": len(res.solution.t),
            **clock.spent,
        }

    try:
        for name, kinds in variants.items():  # warm-up: compilation, Rerun's, matplotlib's import
            run(kinds, name)
        runs = {name: [] for name in variants}
        for _ in range(repeats):
            for name, kinds in variants.items():
                runs[name].append(run(kinds, name))
    finally:
        clock.restore()

    def med(name, key):
        return statistics.median(r.get(key, 0.0) for r in runs[name])

    bare = med("none", "solve")
    samples = runs["none"][0]["samples"]
    lines = [
        "### demo: examples/hexagon_edge_strike.toml (10 ms, 10,001 samples)",
        "",
        f"Medians of {repeats} rounds. Solve: the integration with the observers' per-sample "
        "work (the solution's `wall_time`); its ratio to the run with no observer; the "
        "observers' own time in `on_samples` (µs per sample, wall and main-thread CPU; "
        "Rerun's writer thread works beside it); after the solve: writing "
        "`solution.npz` and `metrics.json` (`write_outputs`) and the observers' `on_finish` "
        "(their files and pictures); whole run: `Scenario.run` from start to end.",
        "",
        "| observers | solve (s) | ratio | on_samples (µs/sample) | on_samples CPU "
        "| write_outputs (s) | on_finish (s) | whole run (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, kinds in variants.items():
        on_samples = sum(med(name, f"{k}.on_samples") for k in kinds)
        cpu = sum(med(name, f"{k}.on_samples.cpu") for k in kinds)
        on_finish = sum(med(name, f"{k}.on_finish") for k in kinds)
        solve = med(name, "solve")
        lines.append(
            f"| {name} | {solve:.3f} | {solve / bare:.2f} | {1e6 * on_samples / samples:.1f} "
            f"| {1e6 * cpu / samples:.1f} | {med(name, 'write_outputs'):.3f} | {on_finish:.3f} "
            f"| {med(name, 'total'):.3f} |"
        )
    return [*lines, ""]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--cases", nargs="*", default=["hexagon", "circle"], help="none for the demo only"
    )
    ap.add_argument("--demo", action="store_true", help="also time the demo's 10 ms run")
    ap.add_argument("--markdown", help="also write the tables to this Markdown file")
    args = ap.parse_args(argv)
    with open("/proc/loadavg") as fh:
        lines = [f"Load average at the start: {' '.join(fh.read().split()[:3])}.", ""]
    for name in args.cases:
        case = make_case(name)
        print(f"{name}: reference ...", flush=True)
        case.ref = reference(case)
        lines += report(case, measure(case, args.repeats))
    if args.demo:
        lines += demo(args.repeats)
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
