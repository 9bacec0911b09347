"""Solver time of the paper's configurations at default tolerances (compilation excluded: one
warm-up run first), medians of ``--repeats`` runs.

    python benchmarks/configurations.py [--repeats 3]

The circle basin (1615 beads) struck at 0.4 m/s over the paper's 3.25 ms is the headline
figure (goal: under 5 s on a 2-core machine).
"""

from __future__ import annotations

import argparse
import statistics

import granplug
from granplug.app.scenario import scenario_from_dict

CASES = {
    "hexagon 11, single strike, 2 ms": (
        {"shape": "hexagon", "size": 11},
        [{"kind": "single", "edge": "top"}],
        2e-3,
    ),
    "triangle 21, single strike (bottom), 2.1 ms": (
        {"shape": "triangle", "size": 21},
        [{"kind": "single", "edge": "bottom"}],
        2.1e-3,
    ),
    "circle 43, single strike (top), 3.25 ms": (
        {"shape": "circle", "size": 43},
        [{"kind": "single", "edge": "top"}],
        3.25e-3,
    ),
    "hexagon 11, interior six-wall at the centre, 2 ms": (
        {"shape": "hexagon", "size": 11},
        [{"kind": "interior", "site": [0.0, 0.0]}],
        2e-3,
    ),
}


def solver_time(basin, strikers, t_end, repeats):
    sc = scenario_from_dict({"basin": basin, "strikers": strikers, "run": {"t_end": t_end}})
    system = sc.build_system()
    prob = sc.problem(system)
    times = [0.0, t_end / 2, t_end]
    granplug.solve(prob, saveat=times, progress=False)  # compile
    runs = [granplug.solve(prob, saveat=times, progress=False) for _ in range(repeats)]
    return system, runs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    print("| configuration | beads | contacts | solver time (s, median) | RHS calls | events |")
    print("|---|---|---|---|---|---|")
    for name, (basin, strikers, t_end) in CASES.items():
        system, runs = solver_time(basin, strikers, t_end, args.repeats)
        wall = statistics.median(r.stats["wall_time"] for r in runs)
        print(
            f"| {name} | {system.n_beads} | {system.n_contacts} | {wall:.2f} | "
            f"{runs[0].stats['nfev']} | {len(runs[0].events)} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
