"""Ensemble benchmark: 16 runs of the paper's hexagon (11 beads per edge, struck at 0.4..1.6 m/s
on its top edge, 1 ms, samples every 0.25 us) on a 2-worker Dask LocalCluster against the same
16 runs one after the other in this process, and against the same 16 runs on a plain
``ProcessPoolExecutor`` of as many processes (no scheduler: what the machine itself gives two
processes doing this work).

    python benchmarks/ensemble.py [--runs 16] [--workers 2] [--repeats 2]

Both paths are timed warm (numba's kernels already compiled in every process: the cluster's
workers are warmed up once, as is this process) and the median of ``--repeats`` is reported,
with the cold cost (starting the cluster and compiling on the workers) printed apart. The
per-run overhead of the distributed path is (distributed wall time × workers − the runs' own
time on the workers) / runs: the time a worker spends per run on anything but the run itself
(scheduling, moving the problem and the metrics, idle at the end of the batch).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from granplug.app.scenario_problem import ScenarioProblem
from granplug.ode.ensemble import (
    EnsembleDask,
    EnsembleProblem,
    EnsembleSerial,
    solve_ensemble,
)

PAPER = {
    "basin": {"shape": "hexagon", "size": 11},
    "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
    "run": {"t_end": 1.0e-3, "save_every": 2.5e-7},
}


class V0s:
    """Trajectory i strikes at 0.4 + 0.08·i m/s (so 16 runs go from 0.4 to 1.6 m/s)."""

    def __call__(self, prob: ScenarioProblem, i: int, repeat: int) -> ScenarioProblem:
        return prob.remake({"strikers.0.v0": round(0.4 + 0.08 * i, 6)})


def timed(ens: EnsembleProblem, alg, runs: int) -> tuple[float, list[dict], float]:
    """Wall time of the ensemble (s), its results, and the summed time of the runs themselves
    where they ran (s)."""
    t0 = time.perf_counter()
    sol = solve_ensemble(ens, ensemble_alg=alg, trajectories=runs)
    return time.perf_counter() - t0, sol.u, sol.stats["run_time"]


def _pool_init() -> None:
    EnsembleSerial().warm_up(ScenarioProblem(PAPER))


def _pool_run(i: int) -> float:
    """Trajectory ``i`` in a worker of the process pool; its maximum kinetic energy (J)."""
    sol = V0s()(ScenarioProblem(PAPER), i, 1).run()
    return float(sol.metrics["max_kinetic_energy"])


def timed_pool(pool, runs: int) -> float:
    """Wall time (s) of the runs spread over an already warm ``ProcessPoolExecutor``: the
    same work with no scheduler at all, i.e. what this machine gives two processes."""
    t0 = time.perf_counter()
    list(pool.map(_pool_run, range(runs)))
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    prob = ScenarioProblem(PAPER)
    ens = EnsembleProblem(prob, prob_func=V0s())

    serial_alg = EnsembleSerial()
    t0 = time.perf_counter()
    serial_alg.warm_up(prob)
    compile_here = time.perf_counter() - t0
    serial = [timed(ens, serial_alg, args.runs) for _ in range(args.repeats)]

    t0 = time.perf_counter()
    with EnsembleDask(n_workers=args.workers) as dask_alg:
        start = time.perf_counter() - t0
        t1 = time.perf_counter()
        dask_alg.warm_up(prob)
        warm = time.perf_counter() - t1
        dist = [timed(ens, dask_alg, args.runs) for _ in range(args.repeats)]

    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.workers, mp_context=ctx, initializer=_pool_init) as pool:
        list(pool.map(_pool_run, range(args.workers)))  # every worker started and warm
        pooled = [timed_pool(pool, args.runs) for _ in range(args.repeats)]

    same = all(
        a["max_kinetic_energy"] == b["max_kinetic_energy"]
        and a["solver"]["nfev"] == b["solver"]["nfev"]
        for a, b in zip(serial[0][1], dist[0][1], strict=True)
    )
    ts = statistics.median(t for t, _, _ in serial)
    td = statistics.median(t for t, _, _ in dist)
    # per run: worker time not spent in the run itself (scheduling, transfers, idle at the end)
    overhead = statistics.median((t * args.workers - run) / args.runs for t, _, run in dist)
    in_worker = statistics.median(run / args.runs for _, _, run in dist)
    print(
        f"{args.runs} runs of the paper's hexagon (1 ms each), {os.cpu_count()} cores, "
        f"median of {args.repeats}"
    )
    print(
        f"  serial, one process:         {ts:7.2f} s  ({ts / args.runs * 1e3:.0f} ms/run; "
        f"all: {', '.join(f'{t:.2f}' for t, _, _ in serial)} s)"
    )
    print(
        f"  Dask LocalCluster, {args.workers} workers: {td:7.2f} s  "
        f"({in_worker * 1e3:.0f} ms/run on a worker; all: "
        f"{', '.join(f'{t:.2f}' for t, _, _ in dist)} s)"
    )
    tp = statistics.median(pooled)
    print(
        f"  plain ProcessPoolExecutor, {args.workers} processes (no Dask): {tp:7.2f} s  "
        f"(all: {', '.join(f'{t:.2f}' for t in pooled)} s)"
    )
    print(
        f"  speed-up {ts / td:.2f}x on Dask, {ts / tp:.2f}x on the plain process pool (the "
        f"machine's own ceiling for this work); distributed overhead "
        f"{overhead * 1e3:.0f} ms per run (worker time outside the runs)"
    )
    print(
        f"  cold costs, not in the above: compile here {compile_here:.1f} s; cluster start "
        f"{start:.1f} s, warm-up (compile on every worker) {warm:.1f} s"
    )
    print(f"  serial and distributed metrics identical: {same}")


if __name__ == "__main__":
    main()
