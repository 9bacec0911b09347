"""What a contact law costs: the paper's hexagon strike (331 beads, 2 ms) with the elastic laws on
this tree and on an earlier commit (the cost of making laws open), with the dissipative laws,
and with friction (every bead turning).

    python benchmarks/laws.py [--base REV] [--repeats 5]

Each row runs in a fresh process, after one warm-up solve (compilation excluded): the RHS
kernel's time per call (the best of five compiled loops of calls on a state mid-wave, no Python
between calls) and the default solver's wall time over 2 ms (the best of three); the table
gives the median over ``--repeats`` processes and, in brackets, the best. (On the 2-core
development machine a whole process sometimes runs 1.5x slower than the next, idle or not:
the best process is the steadier figure.) ``--base`` (default: the
commit before the laws of overlap rate) is checked out into a temporary git worktree and run the
same way; its rows are the reference of the ratios. The rows take turns within each repeat, so
a shared machine's load falls on all of them alike.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASE = "03a8cbb"  # main before the laws of overlap rate (issue 22)

CASES = {
    "hertz": {"law": "hertz", "wall_law": "wall-hertz"},
    "hertz-viscoelastic (η = 3e5)": {
        "law": "hertz-viscoelastic",
        "wall_law": "wall-hertz-viscoelastic",
        "damping": 3e5,
    },
    "hertz-restitution (e = 0.9)": {
        "law": "hertz-restitution",
        "wall_law": "wall-hertz-restitution",
        "restitution": 0.9,
    },
    "hertz + coulomb (μ = 0.3: rotation)": {
        "law": "hertz",
        "wall_law": "wall-hertz",
        "tangential": "coulomb",
        "wall_tangential": "wall-coulomb",
        "friction": 0.3,
    },
}

CHILD = r"""
import json, sys, time
import numba as nb
import numpy as np
import granplug
from granplug.app.plugins import Plugins
from granplug.app.scenario import scenario_from_dict

contact, calls = json.loads(sys.argv[1]), int(sys.argv[2])
pl = Plugins(entry_points=False)
sc = scenario_from_dict({"basin": {"shape": "hexagon", "size": 11}, "contact": contact,
    "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}], "run": {"t_end": 2e-3}},
    plugins=pl)
system = sc.build_system()
prob = sc.problem(system)
alg = sc.algorithm()
granplug.solve(prob, alg, saveat=[0.0, 2e-4], progress=False)  # compile, warm up
solves = []
for _ in range(3):  # the best of three
    t0 = time.perf_counter()
    sol = granplug.solve(prob, alg, saveat=[0.0, 1e-3, 2e-3], progress=False)
    solves.append(time.perf_counter() - t0)
solve = min(solves)
y = np.ascontiguousarray(sol.u[1])
dy = np.zeros_like(y)

@nb.njit
def many(rhs, y, dy, d, n):
    for _ in range(n):
        rhs(0.0, y, dy, d)

rhs, data = system.kernels.rhs, system.data
many(rhs, y, dy, data, 1)
loops = []
for _ in range(5):  # the best of five loops: a shared machine only ever slows one down
    t0 = time.perf_counter()
    many(rhs, y, dy, data, calls)
    loops.append((time.perf_counter() - t0) / calls)
print(json.dumps({"solve": solve, "rhs": min(loops), "nfev": int(sol.stats["nfev"])}))
"""


def run(tree: Path, contact: dict, calls: int) -> dict:
    """One measurement in a fresh process importing granplug from ``tree``."""
    with tempfile.TemporaryDirectory() as tmp:
        # granplug and its built-in plugins (import name granplug_plugins) from that tree
        (Path(tmp) / "granplug").symlink_to(tree / "granplug")
        (Path(tmp) / "granplug_plugins").symlink_to(tree / "plugins")
        code = f"import sys; sys.path.insert(0, {tmp!r})\n" + CHILD
        out = subprocess.run(
            [sys.executable, "-c", code, json.dumps(contact), str(calls)],
            capture_output=True,
            text=True,
            check=True,
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default=BASE, help="the commit to compare with")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--calls", type=int, default=20000, help="RHS calls per kernel timing")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as wt:
        base = Path(wt) / "base"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), args.base],
            check=True,
            capture_output=True,
        )
        try:
            rows = {f"hertz at {args.base} (before)": (base, CASES["hertz"])}
            rows.update({name: (ROOT, contact) for name, contact in CASES.items()})
            got: dict[str, list[dict]] = {name: [] for name in rows}
            for _ in range(args.repeats):
                for name, (tree, contact) in rows.items():
                    got[name].append(run(tree, contact, args.calls))
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                check=False,
                capture_output=True,
            )

    def figures(runs: list[dict], key: str) -> tuple[float, float]:
        values = [r[key] for r in runs]
        return statistics.median(values), min(values)

    ref = next(iter(got.values()))
    ref_rhs, best_rhs = figures(ref, "rhs")
    ref_solve, best_solve = figures(ref, "solve")
    print(
        f"paper hexagon (331 beads, 2 ms, cvode-adams); medians of {args.repeats} processes "
        "(the best in brackets)\n"
    )
    print("| laws | RHS per call (µs) | ratio | solve (s) | ratio | RHS calls |")
    print("|---|---|---|---|---|---|")
    for name, runs in got.items():
        rhs, rhs_best = figures(runs, "rhs")
        solve, solve_best = figures(runs, "solve")
        print(
            f"| {name} | {rhs * 1e6:.2f} ({rhs_best * 1e6:.2f}) | {rhs / ref_rhs:.3f} "
            f"({rhs_best / best_rhs:.3f}) | {solve:.3f} ({solve_best:.3f}) | "
            f"{solve / ref_solve:.3f} ({solve_best / best_solve:.3f}) | {runs[0]['nfev']} |"
        )


if __name__ == "__main__":
    main()
