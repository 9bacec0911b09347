"""Bit-for-bit check of the conservative model across a change to the core: every paper scenario
(and a few solver paths) solved over a short span, saved, then compared exactly.

    python benchmarks/bitwise.py --save DIR      # on the tree before the change
    python benchmarks/bitwise.py --compare DIR   # on the tree after it

It prints one row per case: identical, or the largest difference of the states. It is not a
test (a test never compares the code with its own earlier output); it is how a change that must
leave results as they are (new physics switched off) shows that it does.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import granplug
from granplug.physics.jacobian import with_sparse_jacobian

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "examples" / "paper").glob("*.toml")) + [
    ROOT / "examples" / "hexagon_edge_strike.toml"
]
# (label, solver, options, span): the default and the paths that use the Jacobian
SOLVERS = (
    ("adams", "cvode-adams", {}, 1.0e-3),
    ("bdf-jvp", "cvode-bdf", {}, 0.3e-3),
    ("rk45", "scipy-rk45", {}, 0.2e-3),
)


def cases():
    for path in SCENARIOS:
        for label, solver, opts, span in SOLVERS:
            if label != "adams" and path.stem not in ("hexagon_edge_strike", "WaveHexInter1"):
                continue
            yield f"{path.stem}:{label}", path, solver, opts, span
    yield "hexagon_edge_strike:sparse", SCENARIOS[-1], "sksundae-bdf", "sparse", 0.2e-3


def solve(path: Path, solver: str, opts, span: float):
    sc = granplug.load_scenario(path)
    t_end = min(span, sc.data["run"]["t_end"])
    system = sc.build_system()
    prob = system.ode_problem((0.0, t_end), rtol=sc.data["run"]["rtol"])
    if opts == "sparse":
        prob = with_sparse_jacobian(prob, system)
        alg = granplug.app.plugins.get_plugins().get("solver", solver)(linear_solver="sparse")
    else:
        alg = granplug.app.plugins.get_plugins().get("solver", solver)(**opts)
    sol = granplug.solve(prob, alg, saveat=np.linspace(0.0, t_end, 41), progress=False)
    energy = np.atleast_1d(system.total_energy(sol.u))
    events = np.array([e.t for e in sol.events])
    return {"t": sol.t, "u": sol.u, "energy": energy, "events": events}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", type=Path, help="folder to save the solutions into")
    group.add_argument("--compare", type=Path, help="folder of saved solutions to compare with")
    ap.add_argument("-k", default="", help="only the cases whose name contains this")
    args = ap.parse_args(argv)
    folder = args.save or args.compare
    folder.mkdir(parents=True, exist_ok=True)
    differ = 0
    print("| case | samples | result |")
    print("|---|---|---|")
    for name, path, solver, opts, span in cases():
        if args.k not in name:
            continue
        got = solve(path, solver, opts, span)
        file = folder / f"{name.replace(':', '__')}.npz"
        if args.save:
            np.savez(file, **got)
            print(f"| {name} | {len(got['t'])} | saved |", flush=True)
            continue
        ref = np.load(file)
        same = all(
            ref[k].shape == got[k].shape and np.array_equal(ref[k], got[k], equal_nan=True)
            for k in got
        )
        if same:
            result = "identical"
        else:
            differ += 1
            if ref["u"].shape == got["u"].shape:
                scale = np.max(np.abs(ref["u"]), axis=0)
                rel = np.max(np.abs(ref["u"] - got["u"]) / np.where(scale > 0, scale, 1.0))
                result = f"DIFFERS (largest difference {rel:.3g} of a component's range)"
            else:
                result = f"DIFFERS (shape {got['u'].shape} against {ref['u'].shape})"
        print(f"| {name} | {len(got['t'])} | {result} |", flush=True)
    if args.compare:
        print(f"\n{differ} case(s) differ" if differ else "\nevery case identical")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
