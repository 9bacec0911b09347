"""Work–precision of the paper's hexagon strike (331 beads, 2 ms): granplug's CVODE default
against scipy's solve_ivp (RK45, DOP853) on a vectorised numpy RHS and on granplug's own
compiled RHS, all in one run.

Error: the worst relative L2 error of the velocity field at 0.275, 0.525, 1.0 and 2.0 ms against
a reference run (DOP853, rtol 1e-12). Wall times are medians of ``--repeats`` runs.

    python benchmarks/work_precision.py [--repeats 3] [--quick] [--markdown docs/performance.md]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numba as nb
import numpy as np
from scipy.integrate import solve_ivp
from sksundae.cvode import CVODE, CVODEJacTimes

import granplug
from granplug.scenario import scenario_from_dict

TIMES = np.array([0.0, 0.275e-3, 0.525e-3, 1.0e-3, 2.0e-3])


def paper_system():
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 11},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 2e-3},
        }
    )
    return sc.build_system()


def numpy_rhs(system):
    """The equations as a user would vectorise them with numpy (same arrays, no numba)."""
    a = system.arrays
    nq = system.nq
    pi, pj, rest, reach, kp = a.pair_i, a.pair_j, a.pair_rest, a.pair_reach, a.pair_k
    wb, wn, wg, wr, kw = a.wall_bead, a.wall_normal, a.wall_gap, a.wall_radius, a.wall_k
    inv_m = a.inv_mass
    n_sph = nq // 2

    def f(t, y):
        q = y[:nq].reshape(-1, 2)
        lvec = rest + q[pj] - q[pi]
        r = np.sqrt(np.einsum("ij,ij->i", lvec, lvec))
        over = np.maximum(reach - r, 0.0)
        fij = (kp * over * np.sqrt(over) / r)[:, None] * lvec  # force on j
        fx = np.bincount(pj, fij[:, 0], n_sph) - np.bincount(pi, fij[:, 0], n_sph)
        fy = np.bincount(pj, fij[:, 1], n_sph) - np.bincount(pi, fij[:, 1], n_sph)
        wover = np.maximum(wr - (wg + np.einsum("ij,ij->i", wn, q[wb])), 0.0)
        fw = (kw * wover * np.sqrt(wover))[:, None] * wn
        fx += np.bincount(wb, fw[:, 0], n_sph)
        fy += np.bincount(wb, fw[:, 1], n_sph)
        acc = np.column_stack([fx, fy]).ravel() * inv_m
        return np.concatenate([y[nq:], acc])

    return f


def compiled_fun(system):
    rhs, p = system.kernels.rhs, system.data

    def f(t, y):
        dy = np.empty_like(y)
        rhs(t, y, dy, p)
        return dy

    return f


def velocity_error(system, u, ref):
    worst = 0.0
    for k in range(1, len(TIMES)):
        v, vr = system.velocity(u[k]), system.velocity(ref[k])
        worst = max(worst, np.linalg.norm(v - vr) / np.linalg.norm(vr))
    return worst


def run_granplug(system, rtol, **alg):
    prob = system.ode_problem((0.0, TIMES[-1]), rtol=rtol)
    sol = granplug.solve(
        prob, granplug.plugins.get_solver("cvode-adams")(**alg), saveat=TIMES, progress=False
    )
    return sol.u, sol.stats["wall_time"], int(sol.p.calls[0]), int(sol.p.calls[1])


def run_scipy(system, fun, method, rtol):
    atol = system.default_atol(rtol)
    t0 = time.perf_counter()
    res = solve_ivp(
        fun, (0.0, TIMES[-1]), system.u0, method=method, rtol=rtol, atol=atol, t_eval=TIMES
    )
    wall = time.perf_counter() - t0
    return res.y.T, wall, res.nfev, 0


def timed(fn, repeats):
    runs = [fn() for _ in range(repeats)]
    u, _, nf, nj = runs[0]
    return u, statistics.median(r[1] for r in runs), nf, nj


@nb.njit
def _kernel_loop(rhs, y, dy, p, n):
    for _ in range(n):
        rhs(0.0, y, dy, p)


@nb.njit
def _jvp_loop(jvp, y, dy, v, jv, p, n):
    for _ in range(n):
        jvp(0.0, y, dy, v, jv, p)


@nb.njit
def _zero_jv(t, y, dy, v, jv, p):
    jv[:] = 0.0


@nb.njit
def _noop(t, y, dy, p):
    dy[:] = 0.0


def breakdown(system, reps=20000):
    """Per-call costs in µs: the kernel alone, the jvp alone, the Python→numba call, and a
    CVODE step with a no-op RHS of the same size (CVODE's vector work plus the wrapper)."""
    sol = granplug.solve(system.ode_problem((0, 0.5e-3)), saveat=[0, 0.5e-3], progress=False)
    y = np.array(sol.u[-1])
    dy, v, jv = np.zeros_like(y), np.random.default_rng(0).normal(size=y.size), np.zeros_like(y)
    p, k = system.data, system.kernels
    _kernel_loop(k.rhs, y, dy, p, 10)
    _jvp_loop(k.jvp, y, dy, v, jv, p, 10)
    t0 = time.perf_counter()
    _kernel_loop(k.rhs, y, dy, p, reps)
    t_kernel = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    _jvp_loop(k.jvp, y, dy, v, jv, p, reps)
    t_jvp = (time.perf_counter() - t0) / reps
    _noop(0.0, y, dy, p)
    t0 = time.perf_counter()
    for _ in range(reps):
        _noop(0.0, y, dy, p)
    t_dispatch = (time.perf_counter() - t0) / reps
    # CVODE with a no-op RHS, forced to take small steps: its own per-call work + the wrapper
    # (three output times: with two, scikit-sundae keeps every step by concatenation)
    solver = CVODE(
        _noop,
        method="Adams",
        userdata=p,
        linsolver="gmres",
        rtol=1e-6,
        atol=1e-12,
        max_step=1e-9,
        max_num_steps=10**7,
        max_order=5,
        jactimes=CVODEJacTimes(None, _zero_jv),
    )
    t0 = time.perf_counter()
    res = solver.solve(np.array([0.0, 1e-5, 2e-5]), np.zeros(y.size))
    t_cvode_call = (time.perf_counter() - t0) / res.nfev
    return {
        "kernel_us": t_kernel * 1e6,
        "jvp_us": t_jvp * 1e6,
        "dispatch_us": t_dispatch * 1e6,
        "cvode_noop_per_call_us": t_cvode_call * 1e6,
        "contacts": system.n_contacts,
        "contacts_per_s": system.n_contacts / t_kernel,
    }


def time_at_error(rows, target):
    """Wall time at ``target`` error from a least-squares line through log(time) against
    log(error). The error of this chaotic system scatters by a factor of about 2 around its
    trend from one tolerance to the next, so a fit over the whole table is a steadier
    comparison than interpolating between two neighbouring rows."""
    pts = np.array([(r["error"], r["time"]) for r in rows if 1e-5 <= r["error"] <= 1e-1])
    if len(pts) < 2:
        return float("nan")
    slope, intercept = np.polyfit(np.log(pts[:, 0]), np.log(pts[:, 1]), 1)
    return float(np.exp(intercept + slope * np.log(target)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="fewer tolerances")
    ap.add_argument("--markdown", help="also write the tables to this Markdown file")
    args = ap.parse_args(argv)

    system = paper_system()
    compiled = compiled_fun(system)
    numpy_f = numpy_rhs(system)
    y_test = system.u0 + 1e-7 * np.random.default_rng(1).normal(size=system.u0.size)
    assert np.allclose(compiled(0, y_test), numpy_f(0, y_test), rtol=1e-9, atol=1e-9)
    run_granplug(system, 1e-4)  # compile

    print("reference: DOP853, rtol 1e-12 ...", flush=True)
    t0 = time.perf_counter()
    ref = solve_ivp(
        compiled,
        (0, TIMES[-1]),
        system.u0,
        method="DOP853",
        rtol=1e-12,
        atol=system.default_atol(1e-12),
        t_eval=TIMES,
    ).y.T
    print(f"  {time.perf_counter() - t0:.1f} s")

    rtols = (
        [1e-4, 1e-5, 1e-6, 1e-7]
        if args.quick
        else [1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8]
    )
    entries = {
        "granplug cvode-adams (default)": lambda r: run_granplug(system, r),
        "granplug cvode-adams, analytic Jv": lambda r: run_granplug(system, r, jacobian="analytic"),
        "granplug cvode-adams, difference Jv": lambda r: run_granplug(
            system, r, jacobian="difference"
        ),
        "scipy RK45, numpy RHS": lambda r: run_scipy(system, numpy_f, "RK45", r),
        "scipy DOP853, numpy RHS": lambda r: run_scipy(system, numpy_f, "DOP853", r),
        "scipy RK45, compiled RHS": lambda r: run_scipy(system, compiled, "RK45", r),
        "scipy DOP853, compiled RHS": lambda r: run_scipy(system, compiled, "DOP853", r),
    }
    table = {}
    for name, fn in entries.items():
        rows = []
        for rtol in rtols:
            u, wall, nf, nj = timed(lambda fn=fn, rtol=rtol: fn(rtol), args.repeats)
            rows.append(
                {
                    "rtol": rtol,
                    "error": velocity_error(system, u, ref),
                    "time": wall,
                    "nfev": nf,
                    "njv": nj,
                }
            )
        table[name] = rows

    lines = [
        "| method | rtol | error | wall time (s) | RHS evals | Jv evals |",
        "|---|---|---|---|---|---|",
    ]
    for name, rows in table.items():
        for r in rows:
            lines.append(
                f"| {name} | {r['rtol']:.0e} | {r['error']:.2e} | {r['time']:.4f} | "
                f"{r['nfev']} | {r['njv']} |"
            )
    target = 2e-3
    t_at = {name: time_at_error(rows, target) for name, rows in table.items()}
    ours = t_at["granplug cvode-adams (default)"]
    lines2 = [
        f"| method | wall time at error {target:g} (s, fitted) | ratio to granplug default |",
        "|---|---|---|",
    ]
    for name, t in t_at.items():
        lines2.append(f"| {name} | {t:.4f} | {t / ours:.2f} |")
    b = breakdown(system)
    default_rows = table["granplug cvode-adams (default)"]
    mid = min(default_rows, key=lambda r: abs(np.log(r["error"] / target)))
    kernel_s = (mid["nfev"] * b["kernel_us"] + mid["njv"] * b["jvp_us"]) * 1e-6
    cvode_s = mid["nfev"] * b["cvode_noop_per_call_us"] * 1e-6
    lines3 = [
        "| per call | µs |",
        "|---|---|",
        f"| RHS kernel ({b['contacts']} contacts; {b['contacts_per_s'] / 1e6:.0f} M contacts/s) "
        f"| {b['kernel_us']:.2f} |",
        f"| Jacobian–vector product kernel | {b['jvp_us']:.2f} |",
        f"| Python → numba call (dispatch, unboxing 4 arguments) | {b['dispatch_us']:.2f} |",
        f"| CVODE Adams with a no-op RHS of the same size, per RHS call (its vector work, "
        f"scikit-sundae's wrappers, dispatch) | {b['cvode_noop_per_call_us']:.2f} |",
        "",
        f"At rtol {mid['rtol']:.0e} (error {mid['error']:.1e}) the default run takes "
        f"{mid['time'] * 1e3:.1f} ms for {mid['nfev']} RHS and {mid['njv']} analytic Jv calls: "
        f"kernels {kernel_s * 1e3:.1f} ms ({100 * kernel_s / mid['time']:.0f}%), CVODE's own "
        f"work and the wrappers around each call about {cvode_s * 1e3:.1f} ms "
        f"({100 * cvode_s / mid['time']:.0f}%), the rest "
        f"({(mid['time'] - kernel_s - cvode_s) * 1e3:.1f} ms) the driver's Python.",
    ]
    out = "\n".join(
        [
            "## Work–precision: paper hexagon, 2 ms",
            "",
            *lines,
            "",
            f"## Time to reach an error of {target:g}",
            "",
            *lines2,
            "",
            "## Where the time goes",
            "",
            *lines3,
        ]
    )
    print(out)
    if args.markdown:
        with open(args.markdown, "w") as fh:
            fh.write(out + "\n")


if __name__ == "__main__":
    main()
