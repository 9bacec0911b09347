"""The native RK and symplectic solvers (tsit5, bs3, verlet, symplectic4) against the default
cvode-adams on the paper's hexagon (331 beads, 2 ms, strike 0.4 m/s), as
benchmarks/work_precision.py builds and scores it: each run's wall time (median of
``--repeats``), RHS evaluations, velocity error against DOP853 at rtol 1e-12, and its floor
(RHS evaluations × the kernel's time per call).

    python benchmarks/native_rk.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np
from scipy.integrate import solve_ivp
from work_precision import compiled_fun, kernel_costs, make_case, velocity_error

import granplug

RUNS = [
    ("cvode-adams", {}, [1e-5, 1e-6, 1e-7, 1e-8]),
    ("tsit5", {}, [1e-5, 1e-6, 1e-7, 1e-8]),
    ("bs3", {}, [1e-4, 1e-5, 1e-6]),
    ("verlet", {"dt": [4e-8, 2e-8, 1e-8]}, [None]),
    ("symplectic4", {"dt": [2e-7, 1e-7, 5e-8]}, [None]),
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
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
    per_call = kernel_costs(case)["rhs"]
    print(f"kernel: {per_call * 1e6:.2f} µs per RHS call")
    print("| solver | rtol / dt | error | time (ms) | RHS evals | floor (ms) | time / floor |")
    print("|---|---|---|---|---|---|---|")
    for name, opts, rtols in RUNS:
        dts = opts.get("dt", [None])
        for rtol in rtols:
            for dt in dts:
                kw = {} if dt is None else {"dt": dt}
                prob = s.ode_problem((0.0, case.t_end), rtol=rtol or 1e-6)
                granplug.solve(prob, name, saveat=case.times, progress=False, **kw)  # compile
                times, sol = [], None
                for _ in range(args.repeats):
                    sol = granplug.solve(prob, name, saveat=case.times, progress=False, **kw)
                    times.append(sol.stats["wall_time"])
                wall = statistics.median(times)
                nfev = int(sol.p.calls[0])
                floor = nfev * per_call
                err = velocity_error(case, sol.u)
                label = f"dt {dt:g}" if dt is not None else f"rtol {rtol:g}"
                print(
                    f"| {name} | {label} | {err:.2e} | {wall * 1e3:.1f} | {nfev} | "
                    f"{floor * 1e3:.1f} | {wall / floor:.2f} |",
                    flush=True,
                )


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
