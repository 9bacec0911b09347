"""Solve time of every ``examples/paper`` scenario with its own solver settings (the default
engine unless the scenario names another), for two or more checkouts of granplug, in one run:
whether a change to the ODE layer or the kernels leaves the default engine as fast as it was.

    python benchmarks/paper_times.py --tree base=/work/wt-base --tree new=. [--rounds 5]
        [--span 3e-3] [-k Hex]

Each tree runs in its own process with its own ``.venv`` (so each imports its own granplug).
A round runs every tree once, in turn, so that a shared machine's load falls on all of them
alike; within a round a tree's process solves each scenario ``--inner`` times after a warm-up
solve (compilation and first-call costs excluded) and keeps the best, over ``--span`` (or the
scenario's ``t_end`` if shorter) at its own sample times, with no observers. The table gives
each scenario's median over the rounds (of those bests) per tree, and the ratio of each tree's
median to the first tree's; the last row is the geometric mean of the ratios. Results are not
compared here: ``benchmarks/bitwise.py`` says whether they are the same.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child(span: float, pattern: str, inner: int) -> None:
    """In a tree's own process: the best of ``inner`` timed solves of each scenario after a
    warm-up, as JSON."""
    import numpy as np

    import granplug

    out = {}
    for path in sorted((Path.cwd() / "examples" / "paper").glob("*.toml")):
        if pattern not in path.stem:
            continue
        sc = granplug.load_scenario(path)
        t_end = min(span, sc.data["run"]["t_end"])
        system = sc.build_system()
        prob = system.ode_problem((0.0, t_end), rtol=sc.data["run"]["rtol"])
        alg = sc.algorithm()
        base = sc.sample_times()
        times = (
            np.arange(0.0, t_end * (1 + 1e-12), base)
            if np.ndim(base) == 0
            else np.asarray([t for t in base if t <= t_end])
        )
        times = np.unique(np.append(times[times < t_end], t_end))

        def once(prob=prob, alg=alg, times=times):
            return granplug.solve(prob, alg, saveat=times, progress=False)

        once()  # compiled, caches warm
        best = math.inf
        for _ in range(inner):
            t0 = time.perf_counter()
            sol = once()
            best = min(best, time.perf_counter() - t0)
        out[path.stem] = {"s": best, "retcode": str(sol.retcode)}
    print(json.dumps(out))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", default=[], metavar="NAME=PATH", required=True)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--span", type=float, default=3e-3, help="longest span solved (s)")
    ap.add_argument("-k", default="", help="only the scenarios whose name contains this")
    ap.add_argument("--inner", type=int, default=3, help="solves per round (the best counts)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args.span, args.k, args.inner)
        return 0
    trees = [(n, Path(p).resolve()) for n, p in (t.split("=", 1) for t in args.tree)]
    times: dict[str, dict[str, list[float]]] = {n: {} for n, _ in trees}
    for r in range(args.rounds):
        for name, root in trees:
            done = subprocess.run(
                [str(root / ".venv" / "bin" / "python"), str(Path(__file__).resolve())]
                + ["--child", "--tree", "x=.", "--span", str(args.span), "-k", args.k]
                + ["--inner", str(args.inner)],
                cwd=root,
                capture_output=True,
                text=True,
                check=False,
            )
            if done.returncode:
                sys.exit(f"{name}: {done.stderr.strip().splitlines()[-1:]}")
            for scenario, row in json.loads(done.stdout.splitlines()[-1]).items():
                times[name].setdefault(scenario, []).append(row["s"])
                if row["retcode"] != "Success":
                    print(f"  {name} {scenario}: {row['retcode']}", file=sys.stderr)
        print(f"  round {r + 1}/{args.rounds} done", file=sys.stderr, flush=True)
    first = trees[0][0]
    names = [n for n, _ in trees]
    print(
        "| scenario | "
        + " | ".join(f"{n} median (s)" for n in names)
        + " | "
        + " | ".join(f"{n}/{first}" for n in names[1:])
        + " |"
    )
    print("|---" * (2 * len(names)) + "|")
    logs = {n: [] for n in names[1:]}
    for scenario in times[first]:
        med = {n: statistics.median(times[n][scenario]) for n in names}
        ratios = []
        for n in names[1:]:
            ratio = med[n] / med[first]
            logs[n].append(math.log(ratio))
            ratios.append(f"{ratio:.3f}")
        cells = " | ".join(f"{med[n]:.4f}" for n in names)
        print(f"| {scenario} | {cells} | {' | '.join(ratios)} |")
    geo = " | ".join(f"{math.exp(statistics.fmean(logs[n])):.3f}" for n in names[1:])
    print(f"| geometric mean of the ratios |{' |' * len(names)} {geo} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
