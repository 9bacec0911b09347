"""Which default solver setting and tolerance keep every paper scenario accurate.

For each scenario in ``examples/paper/`` the run is cut at its last snapshot time up to 3 ms
(a scenario with no snapshot that early is measured at 3 ms), and every candidate setting is
solved at the snapshot times. Its error at a snapshot is the relative L2 error of the bead
velocity field, ||v - v_ref|| / ||v_ref||, against a tight run: scipy DOP853 at rtol 1e-10
through granplug's driver (events located on its dense output). A second tight run, the native
CVODE Adams (Newton, J·v = 0) at rtol 1e-10, says how far the reference itself can be trusted
(column "tight runs differ"). Wall times are single solves after a warm-up (compilation
excluded).

    python benchmarks/defaults.py [--json defaults.json] [--markdown defaults.md]
        [--only WaveTriCorner ...] [--candidates LABEL ...] [--grid]

``--grid`` saves every candidate (and the tight runs) on the scenario's own sample grid, as
``granplug run`` does: the first output time sets CVODE's first step, so the errors move a
little (by up to about 2x) with the grid.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from granplug import solve
from granplug.app.scenario import load_scenario
from granplug.physics.system import DEFAULT_RTOL

PAPER = Path(__file__).resolve().parent.parent / "examples" / "paper"
LIMIT = 3.0e-3
TIGHT = 1e-10
# the former default's numerics, stated in full (the default is now the fixed point)
NEWTON = {"nonlinear_solver": "newton", "jacobian": "none", "nonlinear_conv_coef": 0.1}
CANDIDATES = {
    "newton, rtol 1e-6 (former default)": ("cvode-adams", 1e-6, NEWTON),
    "fixed point, coef 1, rtol 3e-7": (
        "cvode-adams",
        3e-7,
        {"nonlinear_solver": "fixedpoint", "nonlinear_conv_coef": 1.0},
    ),
    # the defaults themselves: no options, the default rtol
    "default: fixed point, coef 1, rtol 1e-7": ("cvode-adams", DEFAULT_RTOL, {}),
    "newton, rtol 3e-7": ("cvode-adams", 3e-7, NEWTON),
    "fixed point, coef 1, rtol 5e-8": (
        "cvode-adams",
        5e-8,
        {"nonlinear_solver": "fixedpoint", "nonlinear_conv_coef": 1.0},
    ),
    "fixed point, coef 0.1, rtol 1e-7": (
        "cvode-adams",
        1e-7,
        {"nonlinear_solver": "fixedpoint", "nonlinear_conv_coef": 0.1},
    ),
    "fixed point, coef 0.1, rtol 3e-7": (
        "cvode-adams",
        3e-7,
        {"nonlinear_solver": "fixedpoint", "nonlinear_conv_coef": 0.1},
    ),
    "scipy-rk45, rtol 1e-6": ("scipy-rk45", 1e-6, {}),
}


def snapshot_times(scenario) -> list[float]:
    times = sorted(
        {
            float(t)
            for o in scenario.data["observers"]
            if o["kind"] == "snapshots"
            for t in o["times"]
            if t <= LIMIT * (1 + 1e-12)
        }
    )
    return times or [LIMIT]


def problem(scenario, system, t_end: float, rtol: float):
    scenario.data["run"]["t_end"] = t_end
    scenario.data["run"]["rtol"] = rtol
    return scenario.problem(system)


def field_errors(system, u, ref) -> list[float]:
    out = []
    for k in range(len(ref)):
        v, vr = system.velocity(u[k]), system.velocity(ref[k])
        out.append(float(np.linalg.norm(v - vr) / np.linalg.norm(vr)))
    return out


GRID = False  # --grid: save on the scenario's own sample grid, as `granplug run` does


def run(solver, rtol, options, scenario, system, times):
    prob = problem(scenario, system, times[-1], rtol)
    saveat = np.asarray(times)
    if GRID:
        every = scenario.data["run"]["save_every"]
        saveat = np.union1d(np.arange(0.0, times[-1], every), times)
    t0 = time.perf_counter()
    sol = solve(prob, solver, saveat=saveat, progress=False, **options)
    wall = time.perf_counter() - t0
    if not sol.success or len(sol.t) != len(saveat):
        raise RuntimeError(f"{solver} rtol {rtol}: {sol.retcode} {sol.message}")
    return sol.u[np.searchsorted(saveat, times)], wall, sol.stats.get("nfev", 0)


def measure(path: Path) -> dict:
    scenario = load_scenario(path)
    system = scenario.build_system()
    times = snapshot_times(scenario)
    # warm-up: compile everything the candidates use on a short run
    short = [min(times[0], 2e-5)]
    for solver, _, options in {(s, 0, tuple(o.items())) for s, _, o in CANDIDATES.values()}:
        solve(
            problem(scenario, system, short[0], 1e-6),
            solver,
            saveat=short,
            progress=False,
            **dict(options),
        )
    ref, ref_wall, _ = run("scipy-dop853", TIGHT, {}, scenario, system, times)
    check, _, _ = run("cvode-adams", TIGHT, NEWTON, scenario, system, times)
    row = {
        "scenario": path.stem,
        "beads": int(system.n_beads),
        "times": times,
        "reference_wall": ref_wall,
        "tight_spread": field_errors(system, check, ref),
        "candidates": {},
    }
    for label, (solver, rtol, options) in CANDIDATES.items():
        u, wall, nfev = run(solver, rtol, options, scenario, system, times)
        row["candidates"][label] = {
            "errors": field_errors(system, u, ref),
            "wall": wall,
            "nfev": nfev,
        }
    return row


def markdown(rows: list[dict]) -> str:
    labels = list(CANDIDATES)
    head = " | ".join(labels)
    out = [
        f"| scenario | beads | snapshot (ms) | tight runs differ | {head} |",
        "|---|---|---|---|" + "---|" * len(labels),
    ]
    for row in rows:
        for k, t in enumerate(row["times"]):
            cells = " | ".join(f"{row['candidates'][c]['errors'][k]:.1e}" for c in labels)
            out.append(
                f"| {row['scenario']} | {row['beads']} | {t * 1e3:.3g} | "
                f"{row['tight_spread'][k]:.0e} | {cells} |"
            )
    worst = " | ".join(
        f"**{max(max(r['candidates'][c]['errors']) for r in rows):.1e}**" for c in labels
    )
    out.append(f"| worst | | | {max(max(r['tight_spread']) for r in rows):.0e} | {worst} |")
    wall = " | ".join(f"{sum(r['candidates'][c]['wall'] for r in rows):.2f}" for c in labels)
    out.append(f"| total solve time (s) | | | | {wall} |")
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--markdown", type=Path, default=None)
    ap.add_argument("--only", nargs="*", default=None, help="scenario file stems")
    ap.add_argument("--candidates", nargs="*", default=None, help="candidate labels (default: all)")
    ap.add_argument(
        "--grid",
        action="store_true",
        help="save on each scenario's sample grid (run.save_every), not only at its snapshots",
    )
    args = ap.parse_args()
    global GRID
    GRID = args.grid
    if args.candidates:
        for label in list(CANDIDATES):
            if label not in args.candidates:
                del CANDIDATES[label]
    paths = sorted(PAPER.glob("*.toml"))
    if args.only:
        paths = [p for p in paths if p.stem in args.only]
    rows = []
    for path in paths:
        t0 = time.perf_counter()
        rows.append(measure(path))
        worst = {c: max(v["errors"]) for c, v in rows[-1]["candidates"].items()}
        print(
            f"{path.stem}: {time.perf_counter() - t0:.0f} s, spread "
            f"{max(rows[-1]['tight_spread']):.1e}, "
            + ", ".join(f"{c}: {e:.1e}" for c, e in worst.items()),
            flush=True,
        )
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1))
    text = markdown(rows)
    print(text)
    if args.markdown:
        args.markdown.write_text(text)


if __name__ == "__main__":
    main()
