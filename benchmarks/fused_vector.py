"""The fused N_Vector (granplug.ode.nvector) against SUNDIALS' serial vector.

``sizes``: CPU time of a solve of a hexagon struck at the middle of its top edge, for each
size, with ``vector = "serial"`` and ``"fused"`` alternating (median of ``--repeats``): where
the fused vector starts to pay (the ``auto`` threshold, FUSED_MIN_LENGTH).

``step``: one order-4 step's vector operations replayed through SUNDIALS' generic N_Vector
functions (as CVODE calls them: weights, prediction, fixed-point iteration, completion) on
vectors of ``--length`` elements, ms per step for the serial vector and for the fused one at
each ``--blocks`` size; every block size's results are checked equal to the serial ones.

    python benchmarks/fused_vector.py sizes --sizes 11 20 40 60 80 --repeats 5
    python benchmarks/fused_vector.py step --length 4000000 --blocks 32 64 128 512
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import time
from ctypes import POINTER, byref, c_double, c_void_p

import numpy as np

from granplug.app.scenario import scenario_from_dict
from granplug.ode import nvector, solve, sundials


def hexagon(size: int, t_end: float):
    d = {
        "basin": {"shape": "hexagon", "size": size},
        "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
        "run": {"t_end": t_end},
    }
    return scenario_from_dict(d).build_system()


def sizes(args) -> None:
    print("| size | unknowns | RHS calls | serial CPU (s) | fused CPU (s) | fused / serial |")
    print("|---|---|---|---|---|---|")
    for size in args.sizes:
        system = hexagon(size, args.t_end)
        prob = system.ode_problem((0.0, args.t_end))
        times = np.linspace(0.0, args.t_end, 21)
        for v in ("serial", "fused"):
            solve(prob, saveat=times, progress=False, vector=v)  # compiled, warm
        cpu = {"serial": [], "fused": []}
        for _ in range(args.repeats):
            for v in cpu:
                c = time.process_time()
                sol = solve(prob, saveat=times, progress=False, vector=v)
                cpu[v].append(time.process_time() - c)
        s, f = statistics.median(cpu["serial"]), statistics.median(cpu["fused"])
        print(
            f"| {size} | {prob.u0.size:,} | {sol.stats['nfev']} | {s:.4f} | {f:.4f} | "
            f"{f / s:.2f} |",
            flush=True,
        )


_GENERIC = {
    "N_VLinearSum": (None, [c_double, c_void_p, c_double, c_void_p, c_void_p]),
    "N_VScale": (None, [c_double, c_void_p, c_void_p]),
    "N_VConst": (None, [c_double, c_void_p]),
    "N_VAbs": (None, [c_void_p, c_void_p]),
    "N_VInv": (None, [c_void_p, c_void_p]),
    "N_VWrmsNorm": (c_double, [c_void_p, c_void_p]),
    "N_VMin": (c_double, [c_void_p]),
    "N_VGetArrayPointer": (c_void_p, [c_void_p]),
    "N_VDestroy": (None, [c_void_p]),
}
NAMES = ["zn0", "zn1", "zn2", "zn3", "zn4", "acor", "y", "ftemp", "tempv", "ewt", "vabs"]
NAMES += ["yprev", "delta"]


def _step(fn, v, a) -> None:
    """One order-4 Adams step with one fixed-point iteration, as CVODE's vector calls."""
    ls, sc = fn["N_VLinearSum"], fn["N_VScale"]
    fn["N_VAbs"](v["zn0"], v["tempv"])  # cvEwtSetSV
    ls(1e-7, v["tempv"], 1.0, v["vabs"], v["tempv"])
    fn["N_VMin"](v["tempv"])
    fn["N_VInv"](v["tempv"], v["ewt"])
    fn["N_VWrmsNorm"](v["zn0"], v["ewt"])  # CVode's tolsf
    for k in range(1, 5):  # cvPredict
        for j in range(4, k - 1, -1):
            ls(1.0, v[f"zn{j - 1}"], 1.0, v[f"zn{j}"], v[f"zn{j - 1}"])
    fn["N_VConst"](0.0, v["acor"])
    sc(1.0, v["acor"], v["yprev"])
    ls(1.0, v["zn0"], 1.0, v["acor"], v["y"])
    fn["N_VGetArrayPointer"](v["y"])  # the RHS reads y ...
    np.multiply(a["y"], 0.5, out=a["ftemp"])  # ... and writes f
    ls(0.3, v["ftemp"], -1.0, v["zn1"], v["ftemp"])  # cvNlsFPFunction
    sc(0.7, v["ftemp"], v["ftemp"])
    sc(1.0, v["ftemp"], v["acor"])
    ls(1.0, v["acor"], -1.0, v["yprev"], v["delta"])
    fn["N_VWrmsNorm"](v["delta"], v["ewt"])  # the convergence test
    ls(1.0, v["zn0"], 1.0, v["acor"], v["y"])
    for j, c in enumerate([1.0, 0.61, 0.23, 0.04, 0.002]):  # cvCompleteStep
        ls(c, v["acor"], 1.0, v[f"zn{j}"], v[f"zn{j}"])
    sc(0.11, v["acor"], v["acor"])
    for j in range(1, 5):  # keeps the replay's numbers bounded (cvRescale-like)
        sc(0.5, v[f"zn{j}"], v[f"zn{j}"])


def step(args) -> None:
    lib = sundials.load()
    core = ctypes.CDLL(str(sundials._find(lib.folder, "sundials_core")))
    fn = {}
    for name, (res, argtypes) in _GENERIC.items():
        f = getattr(core, name)
        f.restype, f.argtypes = res, argtypes
        fn[name] = f
    ctx = c_void_p()
    lib.check(lib.SUNContext_Create(0, byref(ctx)), "SUNContext_Create")
    n = args.length
    rng = np.random.default_rng(0)
    base = {k: rng.uniform(0.5, 1.5, n) for k in NAMES}

    def run(block):
        a = {k: x.copy() for k, x in base.items()}
        q = nvector.Queue(lib, n, block=block) if block else None

        def make(x):
            if q is not None:
                return q.make(x, ctx)
            return lib.N_VMake_Serial(n, x.ctypes.data_as(POINTER(c_double)), ctx)

        v = {k: make(x) for k, x in a.items()}
        _step(fn, v, a)
        c = time.process_time()
        for _ in range(args.steps):
            _step(fn, v, a)
        fn["N_VGetArrayPointer"](v["zn0"])
        dt = (time.process_time() - c) / args.steps
        for x in v.values():
            fn["N_VDestroy"](x)
        return dt, a

    runs = {b: [] for b in [0, *args.blocks]}
    ref = None
    for _ in range(args.repeats):
        for b in runs:
            dt, a = run(b)
            runs[b].append(dt)
            if ref is None:
                ref = a
            for k in NAMES:
                assert np.array_equal(ref[k], a[k]), (b, k)
    for b, dts in runs.items():
        label = "serial" if b == 0 else f"fused, block {b}"
        print(f"{label}: {1e3 * statistics.median(dts):.1f} ms per step", flush=True)
    lib.SUNContext_Free(byref(ctx))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    a = sub.add_parser("sizes")
    a.add_argument("--sizes", type=int, nargs="+", default=[11, 20, 40, 60, 80])
    a.add_argument("--repeats", type=int, default=5)
    a.add_argument("--t-end", type=float, default=2e-4)
    b = sub.add_parser("step")
    b.add_argument("--length", type=int, default=4_000_000)
    b.add_argument("--blocks", type=int, nargs="+", default=[32, 64, 128, 512])
    b.add_argument("--steps", type=int, default=4)
    b.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    (sizes if args.what == "sizes" else step)(args)


if __name__ == "__main__":
    main()
