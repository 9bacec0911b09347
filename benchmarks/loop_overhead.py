"""What each compiled integrator costs around its right-hand side: the solvers on a trivial
compiled RHS (u'' = -u, one pass over the state), so that nearly all of the time is the
method's own work per step (stage combinations, error norm, interpolation, saving) and not the
kernel's.

    python benchmarks/loop_overhead.py [--n 1328] [--repeats 5]

The state is as long as the paper's hexagon's (1,328 unknowns) unless ``--n`` says otherwise.
Each row is the median of ``--repeats`` solves after a warm-up: wall time, RHS evaluations,
steps, and the time per evaluation and per step. On the crystal, a method's time over its floor
(``benchmarks/work_precision.py``) is this per-evaluation overhead plus whatever the kernel
loses inside a solver against the warm loop the floor is timed in.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numba as nb
import numpy as np

import granplug
from granplug.ode import ODEFunction, ODEProblem


@nb.njit
def oscillators(t, u, du, p):
    n = u.shape[0] // 2
    for i in range(n):
        du[i] = u[n + i]
        du[n + i] = -p[0] * u[i]


SOLVERS = (
    ("cvode-adams", {"rtol": 1e-8, "atol": 1e-10}),
    ("tsit5", {"rtol": 1e-8, "atol": 1e-10}),
    ("vern6", {"rtol": 1e-8, "atol": 1e-10}),
    ("bs3", {"rtol": 1e-8, "atol": 1e-10}),
    ("symplectic4", {"dt": 0.02}),
    ("verlet", {"dt": 0.02}),
)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1328, help="state length (even)")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    n = args.n - args.n % 2
    u0 = np.zeros(n)
    u0[: n // 2] = np.linspace(0.0, 1.0, n // 2)
    prob = ODEProblem(ODEFunction(oscillators), u0, (0.0, 20.0), np.array([1.0]))
    print(f"u'' = -u, {n} unknowns, t = 0 to 20 (about 3 periods)\n")
    print("| solver | setting | wall (ms) | RHS evals | steps | µs per eval | µs per step |")
    print("|---|---|---|---|---|---|---|")
    for name, opts in SOLVERS:
        if name in ("symplectic4", "verlet"):
            opts = {**opts, "nq": n // 2}
        granplug.solve(prob, name, progress=False, **opts)  # compiled, caches warm
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            sol = granplug.solve(prob, name, progress=False, **opts)
            times.append(time.perf_counter() - t0)
        wall = statistics.median(times)
        nfev, steps = sol.stats["nfev"], sol.stats["steps"]
        setting = ", ".join(f"{k} {v:g}" for k, v in opts.items() if k != "nq")
        print(
            f"| {name} | {setting} | {wall * 1e3:.2f} | {nfev} | {steps} | "
            f"{wall / nfev * 1e6:.2f} | {wall / steps * 1e6:.1f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
