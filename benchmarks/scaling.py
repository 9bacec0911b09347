"""Cost against crystal size: hexagons of 331, 3k, 30k, 100k, 300k and 1M beads struck at 0.4 m/s.

For each size, in a fresh process: the time per RHS evaluation (kernel alone, serial and
parallel), the solver's wall time per simulated microsecond over the first ``--t-end`` seconds
(observers off, two samples), and the process's peak memory. Prints a table and the fitted
exponents of RHS cost against N (the goal is at most 1.1) for the serial kernel and for the
faster of the serial and parallel kernels.

    python benchmarks/scaling.py [--t-end 2e-5] [--max-size 578]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np

SIZES = [11, 32, 100, 183, 317, 578]  # beads per edge: 331, 2977, 29701, 99919, 300517, 1000519


def measure(size: int, t_end: float) -> dict:
    import resource
    import time

    import granplug
    from granplug.app.scenario import scenario_from_dict
    from granplug.physics.kernels import pack, pair_chunks

    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": size},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": t_end},
        }
    )
    t0 = time.perf_counter()
    system = sc.build_system()
    build = time.perf_counter() - t0
    prob = sc.problem(system)
    granplug.solve(prob, saveat=[0.0, t_end / 10], progress=False)  # compile, warm up
    sol = granplug.solve(prob, saveat=[0.0, t_end], save_samples=False, progress=False)
    y = np.array(sol.u[-1])  # a state with the wave under way
    dy = np.zeros_like(y)
    kernel = {}
    a = system.arrays
    for name, threads in (("serial", 1), ("parallel", 2)):
        data = pack(a._replace(pair_chunks=pair_chunks(a.pair_i, a.pair_j, threads)))
        rhs = system.kernels.rhs_parallel if threads > 1 else system.kernels.rhs
        rhs(0.0, y, dy, data)
        reps = max(3, int(2e6 / system.n_contacts))
        t0 = time.perf_counter()
        for _ in range(reps):
            rhs(0.0, y, dy, data)
        kernel[name] = (time.perf_counter() - t0) / reps
    return {
        "size": size,
        "beads": system.n_beads,
        "contacts": system.n_contacts,
        "build_s": build,
        "rhs_serial_s": kernel["serial"],
        "rhs_parallel_s": kernel["parallel"],
        "solve_s": sol.stats["wall_time"],
        "nfev": sol.stats["nfev"],
        "per_us_s": sol.stats["wall_time"] / (t_end * 1e6),
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "parallel_default": bool(len(system.arrays.pair_chunks) > 2),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=2e-5, help="simulated time per size, s")
    ap.add_argument("--max-size", type=int, default=578)
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)  # internal: measure one size
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(measure(args.one, args.t_end)))
        return
    rows = []
    print(
        "| beads | contacts | build (s) | RHS serial (ms) | RHS parallel (ms) | speed-up | "
        "M contacts/s (serial) | solver s per simulated µs | RHS calls | peak memory (MB) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for size in [s for s in SIZES if s <= args.max_size]:
        out = subprocess.run(
            [sys.executable, __file__, "--one", str(size), "--t-end", str(args.t_end)],
            capture_output=True,
            text=True,
            check=True,
        )
        r = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(r)
        print(
            f"| {r['beads']} | {r['contacts']} | {r['build_s']:.2f} | "
            f"{r['rhs_serial_s'] * 1e3:.3f} | {r['rhs_parallel_s'] * 1e3:.3f} | "
            f"{r['rhs_serial_s'] / r['rhs_parallel_s']:.2f} | "
            f"{r['contacts'] / r['rhs_serial_s'] / 1e6:.0f} | {r['per_us_s']:.3f} | "
            f"{r['nfev']} | {r['peak_mb']:.0f} |",
            flush=True,
        )
    n = np.array([r["beads"] for r in rows], dtype=float)
    serial = np.array([r["rhs_serial_s"] for r in rows])
    best = np.minimum(serial, [r["rhs_parallel_s"] for r in rows])
    big = n >= 2500  # below about 3k beads fixed costs per call dominate
    if big.sum() >= 2:
        for label, cost in (("serial kernel", serial), ("faster of serial and parallel", best)):
            slope = np.polyfit(np.log(n[big]), np.log(cost[big]), 1)[0]
            print(f"RHS cost ∝ N^{slope:.3f}, {label} (fitted over {int(big.sum())} sizes ≥ 3k)")


if __name__ == "__main__":
    main()
