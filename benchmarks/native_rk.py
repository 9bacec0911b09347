"""The native RK and symplectic solvers (tsit5, bs3, vern6, verlet, symplectic4) against
the default cvode-adams on the paper's hexagon (331 beads, 2 ms, strike 0.4 m/s), built and
scored as benchmarks/work_precision.py does: each run's velocity error against DOP853 at rtol
1e-12, its RHS evaluations, its wall time (median of ``--repeats``) and CPU time (the least of
them), and its floor: RHS evaluations × the kernel's CPU time per call (the least of five
loops), measured beside each run so that both see the same load on a shared machine.

    python benchmarks/native_rk.py [--repeats 5]
    python benchmarks/native_rk.py --interleaved 15   # settings near 1e-3 / 1e-4, in turn
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy.integrate import solve_ivp
from work_precision import _rhs_loop, compiled_fun, make_case, time_at_error, velocity_error

import granplug

TOLS = [1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9]
RUNS = [
    ("cvode-adams", {}, TOLS),
    ("tsit5", {}, TOLS),
    ("vern6", {}, TOLS),
    ("bs3", {}, [1e-5, 3e-6, 1e-6, 3e-7, 1e-7]),
    ("verlet", {"dt": [3.2e-7, 1.6e-7, 8e-8, 4e-8]}, [None]),
    ("symplectic4", {"dt": [1.6e-6, 1.2e-6, 8e-7, 4e-7, 2e-7]}, [None]),
]


# settings near 1e-3 and 1e-4 of error (from the sweep), run in turn by --interleaved
NEAR = {
    "1e-3": [
        ("cvode-adams", 3e-8, None),
        ("tsit5", 3e-8, None),
        ("vern6", 3e-7, None),
        ("symplectic4", None, 1.2e-6),
    ],
    "1e-4": [
        ("cvode-adams", 3e-9, None),
        ("tsit5", 1e-9, None),
        ("vern6", 1e-8, None),
        ("symplectic4", None, 4e-7),
    ],
}


def interleaved(case, rounds: int) -> None:
    """Each setting of NEAR once per round, ``rounds`` times: the least CPU time of each, so
    that a change of the machine's load during the run reaches every method alike."""
    s = case.system
    for target, settings in NEAR.items():
        probs = [s.ode_problem((0.0, case.t_end), rtol=r or 1e-6) for _, r, _ in settings]
        best = [np.inf] * len(settings)
        info = [None] * len(settings)
        for _ in range(rounds):
            for j, ((name, _, dt), prob) in enumerate(zip(settings, probs, strict=True)):
                kw = {} if dt is None else {"dt": dt}
                c0 = time.process_time()
                sol = granplug.solve(prob, name, saveat=case.times, progress=False, **kw)
                best[j] = min(best[j], time.process_time() - c0)
                info[j] = (velocity_error(case, sol.u), int(sol.p.calls[0]))
        for (name, r, dt), t, (err, nfev) in zip(settings, best, info, strict=True):
            label = f"rtol {r:g}" if dt is None else f"dt {dt:g}"
            print(f"| {target} | {name} | {label} | {err:.2e} | {nfev} | {t * 1e3:.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--interleaved", type=int, default=0, metavar="ROUNDS")
    args = ap.parse_args()
    with open("/proc/loadavg") as fh:
        print("load average:", " ".join(fh.read().split()[:3]))
    case = make_case("hexagon")
    s = case.system
    res = solve_ivp(
        compiled_fun(s), (0, case.t_end), s.u0, method="DOP853", rtol=1e-12,
        atol=s.default_atol(1e-12), t_eval=case.times,
    )  # fmt: skip
    case.ref = res.y.T
    if args.interleaved:
        print("| near | solver | setting | error | RHS evals | CPU (ms) |")
        print("|---|---|---|---|---|---|")
        interleaved(case, args.interleaved)
        return
    half = granplug.solve(s.ode_problem((0, 1e-3)), saveat=[1e-3], progress=False)
    y = np.array(half.u[-1])  # the kernel timed at the run's middle, as work_precision.py does

    def per_call(n: int = 3000) -> float:
        """The kernel's CPU time per call: the least of five loops of ``n`` calls."""
        dy = np.zeros_like(y)
        _rhs_loop(s.kernels.rhs, y, dy, s.data, 10)
        best = np.inf
        for _ in range(5):
            c0 = time.process_time()
            _rhs_loop(s.kernels.rhs, y, dy, s.data, n)
            best = min(best, (time.process_time() - c0) / n)
        return best

    print(f"kernel: {per_call() * 1e6:.2f} µs per RHS call (CPU)")
    print(
        "| solver | rtol / dt | error | wall (ms) | CPU (ms) | RHS evals | floor (ms) "
        "| wall / floor | CPU / floor |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    rows: dict[str, list] = {}
    for name, opts, rtols in RUNS:
        dts = opts.get("dt", [None])
        for rtol in rtols:
            for dt in dts:
                kw = {} if dt is None else {"dt": dt}
                prob = s.ode_problem((0.0, case.t_end), rtol=rtol or 1e-6)
                granplug.solve(prob, name, saveat=case.times, progress=False, **kw)  # compile
                times, cpu, sol = [], [], None
                for _ in range(args.repeats):
                    c0 = time.process_time()
                    sol = granplug.solve(prob, name, saveat=case.times, progress=False, **kw)
                    cpu.append(time.process_time() - c0)
                    times.append(sol.stats["wall_time"])
                if sol.retcode != "Success":
                    print(f"| {name} | {rtol or dt:g} | failed: {sol.message} |", flush=True)
                    continue
                wall = statistics.median(times)
                cpu_time = min(cpu)
                nfev = int(sol.p.calls[0])
                floor = nfev * per_call()  # measured beside the run, under the same load
                err = velocity_error(case, sol.u)
                label = f"dt {dt:g}" if dt is not None else f"rtol {rtol:g}"
                rows.setdefault(name, []).append({"error": err, "time": cpu_time, "floor": floor})
                print(
                    f"| {name} | {label} | {err:.2e} | {wall * 1e3:.1f} | {cpu_time * 1e3:.1f} "
                    f"| {nfev} | {floor * 1e3:.1f} | {wall / floor:.2f} | {cpu_time / floor:.2f} |",
                    flush=True,
                )
    # CPU time and floor at the target errors, from the same fit as work_precision.py's
    print(
        "\n| solver | CPU at 1e-3 (ms) | floor at 1e-3 | ratio | CPU at 1e-4 (ms) | floor | ratio |"
    )
    print("|---|---|---|---|---|---|---|")
    for name, rs in rows.items():
        cells = []
        for target in (1e-3, 1e-4):
            t = time_at_error(rs, target)
            f = time_at_error([{**r, "time": r["floor"]} for r in rs], target)
            cells += [f"{t * 1e3:.0f}", f"{f * 1e3:.0f}", f"{t / f:.2f}"]
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
