"""The ``granplug`` command: ``run`` a scenario, ``sweep`` one over parameter ranges, ``show``
its set-up, ``view`` a run's recording, ``export`` its samples, list ``plugins``."""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import warnings
from pathlib import Path

from .._version import __version__
from ..errors import (
    GranplugError,
    Interrupted,
    ObserverError,
    OutputError,
    PluginError,
    ScenarioError,
    SolverError,
)
from ..ode.ensemble import EnsembleDask, EnsembleSerial
from ..ode.progress import log_to_stderr
from .observers import picture_format
from .output_folder import output_folder, recorded_outputs
from .plugins import get_plugins
from .scenario import load_scenario, parse_value, read_toml
from .sweep import load_sweep, run_sweep


def _overrides(args: argparse.Namespace) -> dict:
    out: dict = {}
    if args.t_end is not None:
        out["run.t_end"] = args.t_end
    if args.save_every is not None:
        out["run.save_every"] = args.save_every
    if args.saveat is not None:
        try:
            out["run.saveat"] = [float(x) for x in args.saveat.split(",") if x.strip()]
        except ValueError:
            raise ScenarioError(
                f"--saveat wants numbers separated by commas, got {args.saveat!r}", key="run.saveat"
            ) from None
    if args.rtol is not None:
        out["run.rtol"] = args.rtol
    if getattr(args, "allow_large_overlap", False):
        out["run.allow_large_overlap"] = True
    for item in args.set or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ScenarioError(f"--set wants key.path=value, got {item!r}")
        out[key.strip()] = parse_value(value.strip())
    return out


def cmd_run(args: argparse.Namespace) -> int:
    overrides = _overrides(args)
    if args.v0 is not None:
        strikers = read_toml(args.file).get("strikers", [])  # reports the file's problem
        n = len(strikers) if isinstance(strikers, list) else 0
        if n == 0:
            raise ScenarioError(
                "--v0 given but the scenario has no [[strikers]]", key="strikers", path=args.file
            )
        overrides.update({f"strikers.{k}.v0": args.v0 for k in range(n)})
    scenario = load_scenario(args.file, overrides=overrides)
    progress = False if args.no_progress else ("auto" if not args.progress else True)
    # From the moment the output folder is taken to the end of the writing, the run turns the
    # first SIGINT/SIGTERM into a clean stop at the next sample (or lets the writing finish);
    # before it (set-up) a signal ends the process at once: there is nothing to save yet.
    previous = {s: signal.signal(s, _abort) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        result = scenario.run(args.out, progress=progress, overwrite=args.overwrite, painter="auto")
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    m = result.metrics
    fs = m["front_speed"]
    front = f"{fs:.4g} m/s" if fs is not None else "undefined for this run"
    print(
        f"{scenario.title or args.file}: {m['n_beads']} beads, "
        f"t = {m['t_reached'] * 1e3:.4g} ms, {m['solver']['nfev']} RHS evaluations, "
        f"{m['solver']['wall_time']:.2f} s"
    )
    print(f"  front speed {front}")
    ke, drift = m["max_kinetic_energy"], m["energy_drift"]
    print(
        "  max kinetic energy "
        + (f"{ke:.4g} J" if ke is not None else "not measured")
        + ", energy drift "
        + (f"{drift:.2e}" if drift is not None else "not measured")
    )
    print(f"  outputs in {args.out}/")
    return 0


def _abort(signum, frame) -> None:
    print(f"granplug: aborted by {signal.Signals(signum).name}", file=sys.stderr, flush=True)
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run a sweep file's combinations (see :mod:`granplug.app.sweep`) into ``args.out``."""
    sweep = load_sweep(args.file)
    output_folder(args.out)
    if args.scheduler is not None and args.workers is not None:
        raise ScenarioError(
            "--scheduler and --workers exclude each other: an existing cluster has its own workers"
        )
    if args.workers is not None and args.workers < 0:
        raise ScenarioError(f"--workers wants a number ≥ 0, got {args.workers}")
    if args.workers == 0:
        alg = EnsembleSerial()
    else:
        alg = EnsembleDask(address=args.scheduler, n_workers=args.workers)
    stopped: list[int] = []

    def on_signal(signum, frame):  # SIGTERM ends a sweep as Ctrl-C does
        stopped.append(signum)
        # raised to end a wait at once; a KeyboardInterrupt raised where Python ignores
        # exceptions (a finalizer) is lost, and the sweep then stops at its next row
        raise KeyboardInterrupt

    # both taken over, as `granplug run` does: a process started in the background of a
    # script inherits SIGINT ignored, and Python then leaves it so
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with alg:
            result = run_sweep(
                sweep,
                args.out,
                ensemble_alg=alg,
                resume=args.resume,
                progress=not args.no_progress,
                stop=lambda: stopped[0] if stopped else None,
            )
    except KeyboardInterrupt as exc:
        # Interrupted: a run in this process stopped, or the sweep between runs
        signum = getattr(exc, "signal", stopped[0] if stopped else signal.SIGINT)
        print(
            f"granplug: sweep interrupted by {signal.Signals(signum).name}; the finished "
            f"runs are in {args.out}/results.csv (run again with --resume for the others)",
            file=sys.stderr,
        )
        return 128 + signum
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    n_ok = len(result.rows) - len(result.failed)
    print(
        f"{sweep.base.get('title') or args.file}: {len(result.rows)} runs, {n_ok} ok, "
        f"{len(result.failed)} failed ({result.ran} run now, {result.skipped} already done)"
    )
    if result.stale:
        print(
            f"  re-ran {result.stale} runs whose rows were computed from an earlier version of "
            "the scenario (the base file or granplug's model changed)"
        )
    if result.edited:
        print(
            f"  re-ran {result.edited} runs whose rows' swept values were not those of their "
            "run id (edited by hand)"
        )
    for row in result.failed:
        values = ", ".join(f"{k} = {row[k]!r}" for k in sweep.keys)
        print(f"  failed: {values}: {row['error']}")
    print(f"  table {result.path}")
    for pic in result.pictures:
        print(f"  picture {pic}")
    return 1 if result.failed else 0


def cmd_show(args: argparse.Namespace) -> int:
    """Build the scenario's system (no integration), draw it to ``args.output`` and print a
    one-line summary."""
    from .pictures import draw_setup  # deferred for start-up time: matplotlib takes ~1 s

    scenario = load_scenario(args.file, overrides=_overrides(args))
    _picture_file(args.output)
    system = scenario.build_system()
    title = args.title if args.title is not None else (scenario.title or Path(args.file).name)
    draw_setup(system, args.output, title=title)
    path = args.output
    n = len(system.strikers)
    parts = [
        f"{system.n_beads} beads",
        f"{system.n_contacts} contacts",
        f"{system.n_wall_contacts} wall contacts",
        f"{n} striker{'' if n == 1 else 's'}",
    ]
    n_moving = len(getattr(system, "moving_walls", ()))
    if n_moving:
        parts.append(f"{n_moving} moving walls")
    if system.geometry.radii is not None:
        radii = system.geometry.bead_radii
        parts.insert(1, f"radii {radii.min():.6g} to {radii.max():.6g} m")
    print(f"{scenario.title or args.file}: {', '.join(parts)} -> {path}")
    return 0


def _picture_file(name: str) -> None:
    """``show -o``'s file: a picture suffix, a folder that exists and can be written, not a
    folder itself (a ScenarioError, as ``run`` refuses a folder it cannot write into)."""
    path = Path(name)
    if path.is_dir():
        raise ScenarioError(f"-o {name}: that is a folder; give a picture file (e.g. setup.png)")
    try:
        picture_format(path)
    except ValueError as err:
        raise ScenarioError(f"-o {name}: {err}") from None
    folder = path.parent
    if not folder.is_dir():
        raise ScenarioError(f"-o {name}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ScenarioError(f"-o {name}: the folder {folder} cannot be written")


def cmd_view(args: argparse.Namespace) -> int:
    """Open a recording: the native viewer with a display, else the web viewer on 127.0.0.1."""
    from .viewer import view

    return view(args.path, web=args.web, web_port=args.web_port, grpc_port=args.port)


def cmd_export(args: argparse.Namespace) -> int:
    """Write a run folder's samples as extended XYZ or netCDF (granplug.app.export)."""
    from .export import ExportError, export_run

    try:
        path = export_run(
            args.run_dir, args.format, args.output, every=args.every, overwrite=args.overwrite
        )
    except ExportError as err:
        print(f"granplug: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("granplug: export interrupted; nothing written", file=sys.stderr)
        return 130
    size = path.stat().st_size
    print(f"{args.run_dir}: {args.format} -> {path} ({size / 1e6:.3g} MB)")
    return 0


def cmd_plugins(args: argparse.Namespace) -> int:
    rows = get_plugins().describe()
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    widths = {k: max(len(k), *(len(str(r[k])) for r in rows)) for k in rows[0]}
    header = "  ".join(k.ljust(widths[k]) for k in widths)
    print(header)
    print("  ".join("-" * widths[k] for k in widths))
    for r in rows:
        print("  ".join(str(r[k]).ljust(widths[k]) for k in widths))
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="granplug",
        description="Waves in two-dimensional granular crystals (see docs/).",
    )
    p.add_argument("--version", action="version", version=f"granplug {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser(
        "run",
        help="run a scenario file",
        description=(
            "Run a scenario and write solution.npz, metrics.json and the observers' files "
            "into --out. Nothing is written if the scenario is invalid."
        ),
    )
    r.add_argument("file", help="scenario TOML file")
    r.add_argument("--out", "-o", default="out", help="output folder (default: out)")
    r.add_argument(
        "--allow-large-overlap",
        action="store_true",
        help="run even when the overlaps leave the Hertz model's range, δ/R ≤ 1e-2",
    )
    r.add_argument(
        "--overwrite",
        action="store_true",
        help="remove the earlier run's outputs granplug recorded in the output folder first "
        "(refused without it; other files are never removed or replaced)",
    )
    r.add_argument("--t-end", type=float, help="override run.t_end (s)")
    r.add_argument("--saveat", help="override the sample times: T1,T2,... (s)")
    r.add_argument("--save-every", type=float, help="override run.save_every (s)")
    r.add_argument("--v0", type=float, help="override every striker's v0 (m/s)")
    r.add_argument("--rtol", type=float, help="override run.rtol")
    r.add_argument(
        "--set",
        action="append",
        metavar="KEY.PATH=VALUE",
        help="override any key, e.g. --set strikers.0.edge='\"bottom\"' "
        "(values read as TOML; repeatable)",
    )
    g = r.add_mutually_exclusive_group()
    g.add_argument("--progress", action="store_true", help="always show the progress bar")
    g.add_argument("--no-progress", action="store_true", help="never show the progress bar")
    r.set_defaults(func=cmd_run)

    sw = sub.add_parser(
        "sweep",
        help="run a scenario over ranges of parameters",
        description=(
            "Run every combination of a sweep file's [sweep] ranges on a Dask cluster (a local "
            "one by default) and write one row per run to --out/results.csv as each finishes, "
            "then the front-speed and kinetic-energy curves as PNG. The whole sweep is checked "
            "before anything runs; a failing run is recorded with its error."
        ),
    )
    sw.add_argument("file", help="sweep TOML file (a scenario plus a [sweep] table)")
    sw.add_argument(
        "--out", "-o", required=True, help="output folder for results.csv and the pictures"
    )
    sw.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="use the existing Dask scheduler "
        "at ADDRESS (e.g. tcp://10.0.0.5:8786) instead of a local cluster",
    )
    sw.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="worker processes of the local "
        "cluster (default: the number of cores; 0 runs serially in this process)",
    )
    sw.add_argument(
        "--resume",
        action="store_true",
        help="keep the runs already in results.csv that succeeded and run only the others",
    )
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    sw.set_defaults(func=cmd_sweep)

    sh = sub.add_parser(
        "show",
        help="draw a scenario's set-up (no integration)",
        description=(
            "Build the scenario's crystal without integrating it and draw the beads coloured by "
            "material, the walls and the strikers to a PNG."
        ),
    )
    sh.add_argument("file", help="scenario TOML file")
    sh.add_argument("--output", "-o", default="setup.png", help="PNG to write (default: setup.png)")
    sh.add_argument("--title", help="figure title (default: the scenario's title)")
    sh.add_argument(
        "--set",
        action="append",
        metavar="KEY.PATH=VALUE",
        help="override any key, as for run (repeatable)",
    )
    sh.set_defaults(func=cmd_show, t_end=None, save_every=None, saveat=None, rtol=None)

    v = sub.add_parser(
        "view",
        help="open a run's recording in Rerun's viewer",
        description=(
            "Open the .rrd recording of a run (the file, or the run folder holding one) in "
            "Rerun's native viewer when there is a display (DISPLAY or WAYLAND_DISPLAY), "
            "otherwise serve Rerun's web viewer on 127.0.0.1 and print its address."
        ),
    )
    v.add_argument("path", metavar="RUN_DIR_OR_RRD", help="a run's output folder or its .rrd file")
    v.add_argument(
        "--web", action="store_true", help="serve the web viewer even when there is a display"
    )
    v.add_argument(
        "--web-port",
        type=int,
        help="port of the web viewer's page (default: 9090, or a free one if taken)",
    )
    v.add_argument(
        "--port",
        type=int,
        help="port the page reads the recording from (default: 9876, or a free one if taken)",
    )
    v.set_defaults(func=cmd_view)

    ex = sub.add_parser(
        "export",
        help="write a run's samples for OVITO, ASE (extended XYZ) or xarray (netCDF)",
        description=(
            "Read RUN_DIR/solution.npz and write its samples as extended XYZ (one frame per "
            "sample; OVITO, ASE) or netCDF-3 with CF-1.10 names and units (xarray). "
            "Nothing is written if the export fails."
        ),
    )
    ex.add_argument("run_dir", metavar="RUN_DIR", help="a run's output folder")
    ex.add_argument("--format", "-f", required=True, metavar="FORMAT", help="extxyz or netcdf")
    ex.add_argument(
        "--output",
        "-o",
        metavar="FILE",
        help="file to write (default: RUN_DIR/solution.xyz or RUN_DIR/solution.nc)",
    )
    ex.add_argument(
        "--every",
        type=int,
        default=1,
        metavar="N",
        help="write every N-th sample, from the first (default: 1, every sample)",
    )
    ex.add_argument("--overwrite", action="store_true", help="replace FILE if it exists")
    ex.set_defaults(func=cmd_export)

    pl = sub.add_parser("plugins", help="list loaded plugins and where they come from")
    pl.add_argument("--json", action="store_true", help="print JSON")
    pl.set_defaults(func=cmd_plugins)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    shown = warnings.showwarning
    try:
        # the library's messages (phase lines, a second signal's abort) through logging, shown
        # as "granplug: <message>" on stderr while the command runs
        with log_to_stderr() as lines:

            def show(message, category, filename, lineno, file=None, line=None) -> None:
                if category.__module__.startswith("granplug"):  # ours: one line, no source
                    # through the same handler: on a terminal it ends an open phase line first
                    lines.handle(logging.makeLogRecord({"msg": f"warning: {message}"}))
                else:
                    shown(message, category, filename, lineno, file, line)

            warnings.showwarning = show
            return _main(args)
    finally:
        warnings.showwarning = shown


def _main(args: argparse.Namespace) -> int:
    try:
        return args.func(args)
    except ScenarioError as err:
        print(f"granplug: error: {err}", file=sys.stderr)
        return 2
    except PluginError as err:
        print(f"granplug: plugin error: {err}", file=sys.stderr)
        return 2
    except (SolverError, ObserverError) as err:
        print(f"granplug: run failed: {err}", file=sys.stderr)
        if getattr(args, "out", None):
            print(f"granplug: the samples saved so far are in {args.out}/", file=sys.stderr)
        return 1
    except OutputError as err:
        print(f"granplug: run stopped: {err}", file=sys.stderr)
        kept = _whole_outputs(getattr(args, "out", None))
        if kept:
            print(f"granplug: kept in {args.out}/: {', '.join(kept)}", file=sys.stderr)
        return 1
    except GranplugError as err:
        print(f"granplug: error: {err}", file=sys.stderr)
        return 1
    except OSError as err:  # a file granplug reads or writes outside a run's outputs
        where = f"{err.filename}: " if err.filename else ""
        print(f"granplug: error: {where}{err.strerror or err}", file=sys.stderr)
        return 1
    except Interrupted as err:
        print(f"granplug: {_interrupted(err, args)}", file=sys.stderr)
        return 128 + err.signal


def _whole_outputs(out: str | None) -> list[str]:
    """The run's files under their final names in ``out`` (each whole: see granplug.atomic),
    as the folder's record lists them (the user's files beside them are not the run's)."""
    if not out or not Path(out).is_dir():
        return []
    return sorted({name.split("/")[0] for name in recorded_outputs(Path(out))})


def _interrupted(err: Interrupted, args: argparse.Namespace) -> str:
    """One line: how far the run got and where its outputs are."""
    sol = err.solution
    if sol is None:
        return f"interrupted by {err.signal_name}"
    t_end = sol.prob.tspan[1]
    where = (
        f"; outputs for {len(sol.t):,} samples in {args.out}/" if getattr(args, "out", None) else ""
    )
    if err.writing:
        return (
            f"interrupted by {err.signal_name} while the outputs were written, after the "
            f"integration had reached {sol.t_reached * 1e3:.4g} ms of {t_end * 1e3:.4g} ms: "
            f"each output was finished{where}"
        )
    return (
        f"interrupted by {err.signal_name} at {sol.t_reached * 1e3:.4g} ms of "
        f"{t_end * 1e3:.4g} ms{where}"
    )


if __name__ == "__main__":
    sys.exit(main())
