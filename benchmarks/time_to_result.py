"""Time to result: the demo's whole ``granplug run`` as a user starts it, and ``import
granplug``, for one or more checkouts of granplug (each with the ``.venv`` its ``make install``
made), with Python allowed to write bytecode and with ``PYTHONDONTWRITEBYTECODE=1`` (as in
containers and CI, where only the bytecode the install compiled is there).

    python benchmarks/time_to_result.py --tree main=/work/wt-main --tree branch=. --runs 5

Every configuration is first run once (the kernels compiled into the tree's numba cache, and
bytecode written where Python may), then the runs go round-robin over the configurations, so
that a shared machine's load falls on all of them alike. The table gives, per configuration,
the median and best wall time of a whole process, the median CPU time (user + system, of the
process and its threads), and the median's ratio to the first tree's. The runs with
``PYTHONDONTWRITEBYTECODE=1`` come first: afterwards Python has written bytecode into the trees.
``--reset-bytecode NAME`` first deletes the ``__pycache__`` folders of tree NAME's sources and
installed packages (what an install without ``--compile-bytecode`` leaves), so that its
no-bytecode runs see the install as it was made.

``--npz RUN_DIR/solution.npz`` instead times writing that file's arrays again: granplug's
``save_npz`` against the writer it replaced (zipfile deflating each member at level 1 on one
thread), alternately, with the sizes.

``--without KIND`` adds rows for the last tree (the one under test) that run a copy of the
scenario without its observers of that kind (e.g. ``snapshots``: what is left of the time once
the snapshots cost nothing).

``--phases`` instead says where the time of one run goes: the demo's ``granplug run`` inside
a Python of each tree (bytecode written, round-robin, ``--runs`` times after one warm-up),
with the observers' hooks, the build, the wait for the painter and the writing of
``metrics.json`` timed as they are called; the table gives each phase's median wall time, in
the order they happen, and the process's CPU time split into its own and its children's (the
painter's).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

SCENARIO = "examples/hexagon_edge_strike.toml"


@dataclass
class Config:
    tree: str
    root: Path
    no_bytecode: bool
    what: str  # "run" or "import"
    without: tuple[str, ...] = ()
    wall: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)

    @property
    def label(self) -> str:
        mode = "PYTHONDONTWRITEBYTECODE=1" if self.no_bytecode else "bytecode written"
        less = f" -{'-'.join(self.without)}" if self.without else ""
        return f"{self.what:6s} {self.tree + less:18s} {mode}"


def env_for(root: Path, no_bytecode: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    if no_bytecode:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    # the caches the tree's Makefile uses
    env["NUMBA_CACHE_DIR"] = str(root / ".venv" / "numba-cache")
    env["GRANPLUG_CACHE_DIR"] = str(root / ".venv" / "granplug-cache")
    env["MPLBACKEND"] = "Agg"
    env["CI"] = "1"  # rerun's analytics off
    return env


def command(cfg: Config, scenario: Path, out: Path) -> list[str]:
    python = cfg.root / ".venv" / "bin" / "python"
    if cfg.what == "import":
        return [str(python), "-c", "import granplug"]
    granplug = cfg.root / ".venv" / "bin" / "granplug"
    return [str(granplug), "run", str(scenario), "--out", str(out), "--overwrite"]


def timed(cmd: list[str], env: dict, cwd: Path) -> tuple[float, float]:
    """Wall and CPU seconds (user + system of the child and its threads) of one process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{done.stdout}\n{done.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def scenario_without(path: Path, kinds: list[str], folder: Path) -> Path:
    """A copy of the scenario file at ``path`` without its ``[[observers]]`` tables of
    ``kinds`` (a table runs from its header to the next header)."""
    if not kinds:
        return path
    parts = re.split(r"(?m)^(?=\[)", path.read_text())
    pattern = re.compile(r'(?m)^kind\s*=\s*"([^"]+)"')
    kept = [
        p
        for p in parts
        if not (
            p.startswith("[[observers]]")
            and (m := pattern.search(p)) is not None
            and m.group(1) in kinds
        )
    ]
    copy = folder / path.name
    copy.write_text("".join(kept))
    return copy


def pyc_count(root: Path) -> int:
    return sum(1 for _ in (root / ".venv" / "lib").rglob("*.pyc"))


def reset_bytecode(root: Path) -> None:
    for top in (root / ".venv" / "lib", root / "granplug", root / "plugins", root / "examples"):
        for cache in list(top.rglob("__pycache__")):
            shutil.rmtree(cache, ignore_errors=True)


# Run inside each tree's Python by --phases: the CLI's own main, with the hooks wrapped.
PHASE_PROBE = r"""
import functools, importlib, json, resource, sys, time
T0 = time.perf_counter()
spans = []
import granplug.app.cli as cli
spans.append(("importing the CLI", 0.0, time.perf_counter() - T0))

def wrap(owner, attr, label):
    fn = getattr(owner, attr, None)
    if fn is None:
        return
    @functools.wraps(fn)
    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            spans.append((label, t - T0, time.perf_counter() - T0))
    setattr(owner, attr, timed)

import granplug.app.runner as runner, granplug.app.scenario as scenario
wrap(scenario.Scenario, "build_system", "building the crystal")
wrap(runner, "write_outputs", "metrics.json and the record of outputs")
try:
    import granplug.app.painter as painter
    wrap(painter.Painter, "wait", "waiting for the painter (pictures; solution.npz meanwhile)")
except ImportError:
    pass
for kind in ("rerun", "snapshots", "energy", "front"):
    module = importlib.import_module("granplug_plugins.observers." + kind)
    for value in list(vars(module).values()):
        if isinstance(value, type) and value.__module__ == module.__name__:
            wrap(value, "on_start", f"on_start: {kind}")
            wrap(value, "on_finish", f"on_finish: {kind}")
try:
    cli.main(sys.argv[1:])
except SystemExit:
    pass
end = time.perf_counter() - T0
phases = {}
order = []
for label, a, b in spans:
    if label not in phases:
        order.append(label)
        phases[label] = 0.0
    phases[label] += b - a
starts = [b for label, a, b in spans if label.startswith("on_start")]
finishes = [a for label, a, b in spans if label.startswith("on_finish")]
if starts and finishes:  # from the last observer started to the first finished
    order.insert(order.index(next(l for l in order if l.startswith("on_finish"))),
                 "integration, with the observers' samples")
    phases["integration, with the observers' samples"] = min(finishes) - max(starts)
rest = "the rest: the scenario, plugins, problem, kernels loaded from the cache, painter start"
phases[rest] = end - sum(phases.values())
phases["whole run (in-process)"] = end
order += [rest, "whole run (in-process)"]
me = resource.getrusage(resource.RUSAGE_SELF)
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
phases["CPU of the run's process"] = me.ru_utime + me.ru_stime
phases["CPU of its children (the painter)"] = kids.ru_utime + kids.ru_stime
order += ["CPU of the run's process", "CPU of its children (the painter)"]
print("PHASES " + json.dumps([[label, phases[label]] for label in order]))
"""


def phases_table(trees: list[list[str]], scenario: str, runs: int, tmp: Path) -> str:
    """The median of each phase of ``runs`` in-process runs per tree (after one warm-up)."""
    probe = tmp / "phases_probe.py"
    probe.write_text(PHASE_PROBE)
    found: dict[str, dict[str, list[float]]] = {name: {} for name, _ in trees}
    order: list[str] = []
    for rnd in range(runs + 1):
        for name, root in trees:
            root = Path(root).resolve()
            out = tmp / f"{name}-phases"
            python = str(root / ".venv" / "bin" / "python")
            cmd = [python, str(probe), "run", str(root / scenario), "--out", str(out)]
            cmd += ["--overwrite", "--no-progress"]
            done = subprocess.run(
                cmd, env=env_for(root, False), cwd=root, capture_output=True, text=True
            )
            lines = [x for x in done.stdout.splitlines() if x.startswith("PHASES ")]
            if done.returncode != 0 or not lines:
                raise SystemExit(f"{' '.join(cmd)} failed:\n{done.stdout}\n{done.stderr}")
            if rnd:
                for label, value in json.loads(lines[-1][len("PHASES ") :]):
                    found[name].setdefault(label, []).append(value)
                    if label not in order:
                        order.append(label)
        print(f"  round {rnd}/{runs} done", file=sys.stderr, flush=True)
    names = [name for name, _ in trees]
    lines = [f"{'phase (median s)':86s}" + "".join(f" {n:>10s}" for n in names)]
    for label in order:
        cells = [
            f" {statistics.median(found[n][label]):10.2f}"
            if found[n].get(label)
            else f" {'-':>10s}"
            for n in names
        ]
        lines.append(f"{label:86s}" + "".join(cells))
    return "\n".join(lines)


def table(configs: list[Config]) -> str:
    first: dict[tuple, float] = {}
    for c in configs:
        first.setdefault((c.what, c.no_bytecode), statistics.median(c.wall))
    lines = [
        f"{'':60s} {'median s':>9s} {'best s':>7s} {'CPU s':>7s} {'ratio':>6s}",
    ]
    for c in configs:
        med = statistics.median(c.wall)
        ratio = med / first[(c.what, c.no_bytecode)]
        lines.append(
            f"{c.label:60s} {med:9.2f} {min(c.wall):7.2f} "
            f"{statistics.median(c.cpu):7.2f} {ratio:6.2f}"
        )
    return "\n".join(lines)


def _zipfile_npz(path: Path, arrays: dict) -> None:
    """solution.npz as written before: zipfile deflating each member at level 1, one thread."""
    import zipfile

    import numpy as np

    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for name, value in arrays.items():
            with z.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)


def npz_table(source: Path, runs: int) -> str:
    import numpy as np

    from granplug.app.store import save_npz

    with np.load(source) as z:
        arrays = {k: z[k] for k in z.files}
    for k in ("displacement", "velocity"):  # stored time-major, as the run writes them
        if arrays[k].ndim > 1:
            arrays[k] = np.asfortranarray(arrays[k])
    writers = {"zipfile, 1 thread": _zipfile_npz, "save_npz": save_npz}
    times: dict[str, list[tuple[float, float]]] = {k: [] for k in writers}
    sizes = {}
    with tempfile.TemporaryDirectory(prefix="granplug-npz-") as tmp:
        for _ in range(runs):
            for name, write in writers.items():
                path = Path(tmp) / "s.npz"
                c, t = time.process_time(), time.perf_counter()
                write(path, arrays)
                times[name].append((time.perf_counter() - t, time.process_time() - c))
                sizes[name] = path.stat().st_size
    raw = sum(np.asanyarray(v).nbytes for v in arrays.values())
    lines = [
        f"{raw / 1e6:.1f} MB of arrays, {runs} runs each",
        f"{'':20s} {'median s':>9s} {'best s':>7s} {'CPU s':>7s} {'MB':>6s}",
    ]
    for name, ts in times.items():
        walls, cpus = [a for a, _ in ts], [b for _, b in ts]
        lines.append(
            f"{name:20s} {statistics.median(walls):9.2f} {min(walls):7.2f} "
            f"{statistics.median(cpus):7.2f} {sizes[name] / 1e6:6.1f}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    here = Path(__file__).resolve().parents[1]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--tree",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="a checkout with its .venv (repeat; the first is the reference; default: this one)",
    )
    ap.add_argument("--runs", type=int, default=5, help="timed runs per configuration")
    ap.add_argument("--scenario", default=SCENARIO, help="relative to each tree")
    ap.add_argument("--without", action="append", default=[], metavar="KIND")
    ap.add_argument("--reset-bytecode", action="append", default=[], metavar="NAME")
    ap.add_argument("--no-import", action="store_true", help="skip the import granplug rows")
    ap.add_argument("--npz", type=Path, help="time writing this solution.npz's arrays instead")
    ap.add_argument("--phases", action="store_true", help="where one run's time goes instead")
    args = ap.parse_args(argv)
    if args.npz:
        print(npz_table(args.npz, args.runs), flush=True)
        return 0
    trees = [t.split("=", 1) for t in args.tree] or [["this", str(here)]]
    if args.phases:
        with tempfile.TemporaryDirectory(prefix="granplug-ttr-") as tmp:
            print(phases_table(trees, args.scenario, args.runs, Path(tmp)), flush=True)
        return 0

    with tempfile.TemporaryDirectory(prefix="granplug-ttr-") as tmp:
        tmp = Path(tmp)
        for name, root in trees:
            if name in args.reset_bytecode:
                reset_bytecode(Path(root))
            print(f"{name}: {root}, {pyc_count(Path(root))} .pyc files installed", flush=True)
        whats = ["run"] + ([] if args.no_import else ["import"])
        for no_bytecode in (True, False):  # no bytecode written first: see the docstring
            configs = [
                Config(name, Path(root).resolve(), no_bytecode, what)
                for what in whats
                for name, root in trees
            ]
            if args.without:
                name, root = trees[-1]
                less = tuple(args.without)
                configs.insert(
                    len(trees), Config(name, Path(root).resolve(), no_bytecode, "run", less)
                )
            scenarios = {}
            for c in configs:
                folder = tmp / (c.tree + "".join(f"-{k}" for k in c.without))
                folder.mkdir(exist_ok=True)
                scenario = scenario_without(c.root / args.scenario, list(c.without), folder)
                scenarios[id(c)] = scenario, folder / "out"
            for rnd in range(args.runs + 1):  # round 0 warms up: kernels, bytecode
                for c in configs:
                    scenario, out = scenarios[id(c)]
                    cmd = command(c, scenario, out)
                    wall, cpu = timed(cmd, env_for(c.root, c.no_bytecode), c.root)
                    if rnd:
                        c.wall.append(wall)
                        c.cpu.append(cpu)
                print(f"  round {rnd}/{args.runs} done", file=sys.stderr, flush=True)
            print(table(configs), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
