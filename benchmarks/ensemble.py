"""Ensemble benchmark: 16 runs of the paper's hexagon (11 beads per edge, struck at 0.4..1.6 m/s
on its top edge, 1 ms, samples every 0.25 us) on a 2-worker Dask LocalCluster against the same
16 runs one after the other in this process, and against the same 16 runs on a plain
``ProcessPoolExecutor`` of as many processes (no scheduler: what the machine itself gives two
processes doing this work).

    python benchmarks/ensemble.py [--runs 16] [--workers 2] [--repeats 2] [--ode]

With ``--ode`` the ensemble is of the crystal's ``ODEProblem`` instead (the user's way:
``system.with_strikers(v0).ode_problem(tspan)`` in ``prob_func``, the native ``cvode-adams``
saving every 0.25 us, each trajectory keeping its final state and its RHS count): the problem,
whose pickled form names the compiled kernels rather than holding them, goes to each worker
once per solve, and each worker loads the kernels once.

Both paths are timed warm (numba's kernels already compiled in every process: the cluster's
workers are warmed up once, as is this process) and the median of ``--repeats`` is reported,
with the cold cost (starting the cluster and compiling on the workers) printed apart. The
per-run overhead of the distributed path is (distributed wall time × workers − the runs' own
time on the workers) / runs: the time a worker spends per run on anything but the run itself
(scheduling, moving the problem and the metrics, idle at the end of the batch).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import time

import granplug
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


class SystemV0s:
    """Trajectory i: the crystal struck at 0.4 + 0.08·i m/s, its ODEProblem made where the
    trajectory runs (``prob_func`` runs on the worker, against the problem sent once)."""

    def __init__(self, system):
        self.system = system

    def __call__(self, prob, i: int, repeat: int):
        return self.system.with_strikers(round(0.4 + 0.08 * i, 6)).ode_problem(prob.tspan)


def final_state(sol, i: int):
    """What an ODE trajectory keeps: its final state (a copy, not a view keeping all the
    samples alive) and the RHS evaluations it took."""
    return (sol.u[-1].copy(), int(sol.stats["nfev"])), False


ODE_SOLVE = {"saveat": PAPER["run"]["save_every"]}
ODE_ALG = "cvode-adams"


def ode_ensemble() -> EnsembleProblem:
    """The ODEProblem ensemble of ``--ode``, built as a user builds it."""
    from granplug import scenario_from_dict

    system = scenario_from_dict(PAPER).build_system()
    prob = system.ode_problem((0.0, PAPER["run"]["t_end"]))
    return EnsembleProblem(prob, prob_func=SystemV0s(system), output_func=final_state)


def timed(ens: EnsembleProblem, alg, runs: int) -> tuple[float, list[dict], float]:
    """Wall time of the ensemble (s), its results, and the summed time of the runs themselves
    where they ran (s)."""
    t0 = time.perf_counter()
    sol = solve_ensemble(ens, ensemble_alg=alg, trajectories=runs)
    return time.perf_counter() - t0, sol.u, sol.stats["run_time"]


_POOL: dict = {}


def _pool_init(ode: bool = False) -> None:
    if ode:  # the pool's process builds the ensemble itself: nothing travels but i
        _POOL["ens"] = ens = ode_ensemble()
        EnsembleSerial().warm_up(ens.prob, ODE_ALG)
        return
    EnsembleSerial().warm_up(ScenarioProblem(PAPER))


def _pool_run(i: int) -> float:
    """Trajectory ``i`` in a worker of the process pool; its maximum kinetic energy (J)."""
    sol = V0s()(ScenarioProblem(PAPER), i, 1).run()
    return float(sol.metrics["max_kinetic_energy"])


def _pool_run_ode(i: int):
    """Trajectory ``i`` of the ODE ensemble in a worker of the process pool."""
    ens = _POOL["ens"]
    sol = granplug.solve(ens.prob_func(ens.prob, i, 1), ODE_ALG, progress=False, **ODE_SOLVE)
    return ens.output_func(sol, i)[0]


def timed_pool(pool, runs: int, fn=_pool_run) -> tuple[float, list]:
    """Wall time (s) of the runs spread over an already warm ``ProcessPoolExecutor``, and
    their results: the same work with no scheduler at all, i.e. what this machine gives two
    processes."""
    t0 = time.perf_counter()
    out = list(pool.map(fn, range(runs)))
    return time.perf_counter() - t0, out


def timed_ode(ens: EnsembleProblem, alg, runs: int) -> tuple[float, list, float]:
    t0 = time.perf_counter()
    sol = solve_ensemble(ens, ODE_ALG, ensemble_alg=alg, trajectories=runs, **ODE_SOLVE)
    return time.perf_counter() - t0, sol.u, sol.stats["run_time"]


def main_ode(args) -> None:
    """``--ode``: the ensemble of ODEProblems, serial, on Dask and on a plain process pool."""
    import pickle
    from concurrent.futures import ProcessPoolExecutor
    from functools import partial

    import numpy as np

    from granplug.physics.kernels import kernel_stats

    ens = ode_ensemble()
    size = len(pickle.dumps(ens.prob))
    serial_alg = EnsembleSerial()
    t0 = time.perf_counter()
    serial_alg.warm_up(ens.prob, ODE_ALG)
    compile_here = time.perf_counter() - t0

    # the three take turns within each repeat, so that each repeat's ratios compare runs
    # made under the same load (this machine is shared)
    serial, dist, pooled = [], [], []
    ctx = multiprocessing.get_context("spawn")
    init = partial(_pool_init, True)
    t0 = time.perf_counter()
    with (
        EnsembleDask(n_workers=args.workers) as dask_alg,
        ProcessPoolExecutor(args.workers, mp_context=ctx, initializer=init) as pool,
    ):
        start = time.perf_counter() - t0
        t1 = time.perf_counter()
        dask_alg.warm_up(ens.prob, ODE_ALG)
        warm = time.perf_counter() - t1
        list(pool.map(_pool_run_ode, range(args.workers)))  # every worker started and warm
        for _ in range(args.repeats):
            serial.append(timed_ode(ens, serial_alg, args.runs))
            dist.append(timed_ode(ens, dask_alg, args.runs))
            pooled.append(timed_pool(pool, args.runs, _pool_run_ode))
        stats = dask_alg.client.run(kernel_stats)

    def same(us) -> bool:
        return all(
            np.array_equal(a[0], b[0]) and a[1] == b[1]
            for a, b in zip(serial[0][1], us, strict=True)
        )

    ts = statistics.median(t for t, _, _ in serial)
    td = statistics.median(t for t, _, _ in dist)
    tp = statistics.median(t for t, _ in pooled)
    overhead = statistics.median((t * args.workers - run) / args.runs for t, _, run in dist)
    print(
        f"{args.runs} ODEProblem trajectories of the paper's hexagon (1 ms each, {ODE_ALG}), "
        f"{os.cpu_count()} cores, median of {args.repeats}; the problem pickles to "
        f"{size / 1e3:.0f} kB"
    )
    rows = [
        ("serial, one process", ts, [t for t, _, _ in serial]),
        (f"Dask LocalCluster, {args.workers} workers", td, [t for t, _, _ in dist]),
        (f"ProcessPoolExecutor, {args.workers} processes", tp, [t for t, _ in pooled]),
    ]
    print(f"  {'':34s} {'median':>8s} {'/pool':>6s} {'/serial':>8s}  all")
    for name, t, ts_all in rows:
        print(
            f"  {name:34s} {t:7.2f}s {t / tp:6.2f} {t / ts:8.2f}  "
            f"{', '.join(f'{x:.2f}' for x in ts_all)} s"
        )
    ratios = [d[0] / p[0] for d, p in zip(dist, pooled, strict=True)]
    print(
        f"  Dask / pool = {td / tp:.2f} (medians); per repeat {statistics.median(ratios):.2f} "
        f"median ({', '.join(f'{r:.2f}' for r in ratios)}); distributed overhead "
        f"{overhead * 1e3:.0f} ms per run (worker time outside the runs)"
    )
    print(
        f"  cold costs, not in the above: compile or load here {compile_here:.1f} s; cluster "
        f"and pool start {start:.1f} s, warm-up on every Dask worker {warm:.1f} s"
    )
    print(
        "  kernel sets built per worker process: "
        f"{sorted(s['built'] for s in stats.values())}, problems unpickled: "
        f"{sorted(s['unpickled'] for s in stats.values())}"
    )
    print(
        f"  serial and Dask results identical: {same(dist[0][1])}; serial and pool: "
        f"{same(pooled[0][1])}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ode", action="store_true", help="an ensemble of ODEProblems")
    args = ap.parse_args()
    if args.ode:
        main_ode(args)
        return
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

    from concurrent.futures import ProcessPoolExecutor

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(args.workers, mp_context=ctx, initializer=_pool_init) as pool:
        list(pool.map(_pool_run, range(args.workers)))  # every worker started and warm
        pooled = [timed_pool(pool, args.runs)[0] for _ in range(args.repeats)]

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
