"""Scenario files (``docs/scenarios.md`` is the contract): reading, checking, overriding, building.

Every key is checked when the scenario is loaded, against the core's tables below and the
options each named plugin declares, so a bad file fails before anything is computed, with the
file, the key path and what was expected in the message.
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ScenarioError
from ..ode import ODEProblem
from ..options import REQUIRED, Option, non_negative, positive, resolve_options
from ..physics.geometry import Geometry
from ..physics.jacobian import with_sparse_jacobian
from ..physics.laws import PairLaw, PairTangentialLaw, WallLaw, WallTangentialLaw
from ..physics.materials import Material
from ..physics.regions import Region, assign_materials
from ..physics.system import DEFAULT_ATOL_SCALE, DEFAULT_RTOL, SystemBuilder
from .plugins import Plugins, get_plugins
from .runner import run_scenario
from .validate import check_geometry, check_law, check_tangential_law

TOP = {
    "title": Option(str, "", "a one-line description"),
    "basin": Option(dict, None, "the basin table"),
    "materials": Option(dict, {}, "the materials table"),
    "contact": Option(dict, {}, "the contact table"),
    "strikers": Option(list, [], "the [[strikers]] tables"),
    "run": Option(dict, {}, "the run table"),
    "observers": Option(list, [], "the [[observers]] tables"),
}
MATERIALS = {
    "beads": Option(str, "steel", "material of the beads (a registered material)"),
    "walls": Option(str, "steel", "material of the walls"),
    "regions": Option(
        list, [], "[[materials.regions]]: shapes of another bead material, the later winning"
    ),
}
REGION = {
    "material": Option(str, REQUIRED, "the region's bead material (a registered material)"),
}
"""The keys of every ``[[materials.regions]]`` table besides ``shape`` (default "half-plane")
and the shape's own options."""
CONTACT = {
    "law": Option(str, "hertz", "bead-bead contact law (a registered law)"),
    "wall_law": Option(str, "wall-hertz", "bead-wall contact law"),
    "precompression": Option(
        float, 0.0, "δ0/R for touching bead pairs", check=non_negative, expect="a number ≥ 0"
    ),
    "tangential": Option(
        str, "", "bead-bead friction law (a registered tangential law; '' for none)"
    ),
    "wall_tangential": Option(
        str, "", "bead-wall friction law (a registered tangential law; '' for none)"
    ),
}
RUN = {
    "t_end": Option(
        float, 2.0e-3, "end of the simulated time, s", check=positive, expect="a time > 0 (s)"
    ),
    "save_every": Option(
        float, 2.5e-7, "spacing of saved samples, s", check=positive, expect="a spacing > 0 (s)"
    ),
    "saveat": Option(
        list,
        None,
        "explicit sample times, s (instead of save_every)",
        check=lambda v: len(v) > 0 and all(isinstance(x, int | float) and x >= 0 for x in v),
        expect="a list of at least one time ≥ 0 (s)",
    ),
    "rtol": Option(
        float,
        DEFAULT_RTOL,
        "relative tolerance (the default keeps every paper scenario within 1e-2 of a tight run: "
        "docs/performance.md)",
        check=lambda x: 0 < x < 1,
        expect="a number in (0, 1)",
    ),
    "atol_scale": Option(
        float,
        DEFAULT_ATOL_SCALE,
        "absolute tolerances as a multiple of rtol × the characteristic displacement and velocity",
        check=positive,
        expect="a number > 0",
    ),
    "solver": Option(str, "cvode-adams", "integration algorithm (a registered solver)"),
    "solver_options": Option(dict, {}, "options of the solver (see its docs)"),
    "keep_samples": Option(bool, True, "keep every sample in memory and in solution.npz"),
    "sample_dtype": Option(
        str,
        "float32",
        "precision of solution.npz's displacement and velocity: 'float32' (half the bytes; "
        "rounded as sample_precision says) or 'float64' (every bit the solver computed)",
        check=lambda s: s in ("float32", "float64"),
        expect="'float32' or 'float64'",
    ),
    "sample_precision": Option(
        float,
        1e-5,
        "with sample_dtype = 'float32': each of solution.npz's displacement and velocity "
        "rounded to within this fraction of its largest magnitude (so that it compresses); "
        "0 keeps float32's every bit",
        check=lambda x: 0 <= x <= 1e-3,
        expect="a number from 0 to 1e-3",
    ),
    "compress": Option(bool, True, "write solution.npz compressed (zip deflate)"),
    "allow_large_overlap": Option(
        bool,
        False,
        "run even when the estimated overlaps leave the Hertz model's range, δ/R ≤ 1e-2 "
        "(refused otherwise)",
    ),
    "parallel": Option(
        bool,
        False,
        "run the force kernel on every numba thread (pays only "
        "for very large crystals on an otherwise idle machine)",
    ),
}


@dataclass
class Scenario:
    """A checked scenario: ``data`` holds every key with defaults filled in."""

    data: dict
    path: str | None = None
    plugins: Plugins | None = None
    bead_materials: tuple[Material, ...] | None = None
    """One material per site of the basin instead of ``materials.beads`` and
    ``materials.regions`` (:meth:`with_bead_materials`); None: from those keys."""

    @property
    def title(self) -> str:
        return self.data["title"]

    def __repr__(self) -> str:
        """One line: title, basin, materials, strikers, laws, span and solver, and the file
        it came from (``Scenario('...', hexagon(size=11, ...), ...)``), not the whole tree."""
        d = self.data
        basin = dict(d["basin"])
        shape = basin.pop("shape")
        options = ", ".join(
            f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v!r}"
            for k, v in basin.items()
            if not isinstance(v, dict | list)
        )
        parts = [repr(d["title"]), f"{shape}({options})"]
        m = d["materials"]
        beads = m["beads"] if isinstance(m["beads"], str) else "..."
        regions = len(m["regions"])
        parts.append(
            f"beads {beads}" + (f" + {regions} region{'s' * (regions > 1)}" if regions else "")
        )
        strikers = d["strikers"]
        if strikers:
            kinds = "/".join(dict.fromkeys(str(s.get("kind")) for s in strikers))
            speeds = ", ".join(
                dict.fromkeys(
                    f"{s.get('v0'):.6g}" for s in strikers if isinstance(s.get("v0"), int | float)
                )
            )
            n = len(strikers)
            parts.append(
                f"{n} {kinds} striker{'s' if n > 1 else ''}"
                + (f" at {speeds} m/s" if speeds else "")
            )
        c = d["contact"]
        laws = [c["law"], c["wall_law"], c["tangential"], c["wall_tangential"]]
        parts.append("laws " + " + ".join(str(x) for x in laws if x))
        run = d["run"]
        parts.append(f"t_end = {run['t_end'] * 1e3:.6g} ms, {run['solver']}")
        if d["observers"]:
            n = len(d["observers"])
            parts.append(f"{n} observer{'s' if n > 1 else ''}")
        if self.bead_materials is not None:
            parts.append(f"{len(self.bead_materials)} bead materials set")
        if self.path:
            parts.append(f"from {self.path!r}")
        return f"Scenario({', '.join(parts)})"

    def _plugins(self) -> Plugins:
        return self.plugins or get_plugins()

    # --- building ------------------------------------------------------------------------
    def geometry(self) -> Geometry:
        """The basin's geometry (bead sites, walls, edges, corners), checked; a basin too
        large for the memory available is refused before it is made."""
        pl = self._plugins()
        b = self.data["basin"]
        basin_cls = pl.get("basin", b["shape"])
        opts = {k: v for k, v in b.items() if k != "shape"}
        basin = _at("basin", self.path, lambda: basin_cls(**opts))
        count = basin.bead_count()
        if count is not None:
            check_memory(count, self.data["run"], self.path)
        geometry = _at("basin", self.path, basin.geometry)
        if count is None:
            check_memory(geometry.n_beads, self.data["run"], self.path)
        check_geometry(geometry, _who(pl, "basin", b["shape"]))
        return geometry

    def regions(self) -> list[Region]:
        """One :class:`~granplug.Region` per ``[[materials.regions]]`` table, in order."""
        pl = self._plugins()
        return [
            _region(pl, table, n, self.path)
            for n, table in enumerate(self.data["materials"]["regions"])
        ]

    def with_bead_materials(self, materials: Sequence[Material | str]) -> Scenario:
        """This scenario with one material per site of its basin, in the order of
        ``geometry().sites`` (before an interior striker removes its bead), instead of
        ``materials.beads`` and ``materials.regions``: each a :class:`~granplug.Material` or
        a registered material's name. :meth:`build_system` and :meth:`run` use them; a
        scenario with regions refuses them (ValueError), and so does :meth:`build_system`
        if their number is not the basin's."""
        regions = self.data["materials"]["regions"]
        if regions:
            raise ValueError(
                "with_bead_materials replaces materials.beads and materials.regions; this "
                f"scenario has {len(regions)} region(s): leave them out, or the materials"
            )
        pl = self._plugins()
        beads = tuple(m if isinstance(m, Material) else pl.get("material", m) for m in materials)
        return replace(self, bead_materials=beads)

    def build_system(self):
        """Assemble the crystal: basin, materials, laws and strikers (no integration yet)."""
        pl = self._plugins()
        d = self.data
        geometry = self.geometry()
        mats = d["materials"]
        regions = self.regions()
        if self.bead_materials is None:
            region_materials = [pl.get("material", t["material"]) for t in mats["regions"]]
            beads = _at(
                "materials",
                self.path,
                lambda: assign_materials(
                    geometry.sites, pl.get("material", mats["beads"]), regions, region_materials
                ),
            )
        elif len(self.bead_materials) == geometry.n_beads:
            beads = list(self.bead_materials)
        else:
            raise ValueError(
                f"with_bead_materials: {len(self.bead_materials)} materials for the "
                f"{geometry.n_beads} sites of this {geometry.basin} basin"
            )
        c = d["contact"]
        pair_law = pl.get("contact law", c["law"])(**c["law_options"])
        wall_law = pl.get("contact law", c["wall_law"])(**c["wall_law_options"])
        r = geometry.radius
        walls = pl.get("material", mats["walls"])
        check_law(
            pair_law,
            pair_law.coefficient(beads[0], r, beads[0], r),
            r,
            _who(pl, "contact law", c["law"]),
            pair_law.damping_coefficient(beads[0], r, beads[0], r),
        )
        check_law(
            wall_law,
            wall_law.coefficient(beads[0], r, walls),
            r,
            _who(pl, "contact law", c["wall_law"]),
            wall_law.damping_coefficient(beads[0], r, walls),
        )
        friction = {
            key: pl.get("tangential law", c[key])(**c[f"{key}_options"]) if c[key] else None
            for key in ("tangential", "wall_tangential")
        }
        for key, law in friction.items():
            if law is not None:
                check_tangential_law(
                    law,
                    law.coefficients(beads[0], r, beads[0], r)
                    if key == "tangential"
                    else law.coefficients(beads[0], r, walls),
                    _who(pl, "tangential law", c[key]),
                )
        builder = SystemBuilder(
            geometry,
            beads,
            walls,
            pair_law,
            wall_law,
            precompression=c["precompression"],
            parallel=d["run"]["parallel"],
            pair_tangential=friction["tangential"],
            wall_tangential=friction["wall_tangential"],
        )
        for n, s in enumerate(d["strikers"]):
            cls = pl.get("striker", s["kind"])
            kwargs = {k: v for k, v in s.items() if k != "kind"}
            striker = cls(**kwargs)
            _at(f"strikers.{n}", self.path, lambda striker=striker: striker.apply(builder))
        # the laws' functions are checked (and the kernels compiled) here
        system = _at("contact", self.path, builder.build)
        system.regions = tuple(regions)
        return system

    def sample_times(self) -> np.ndarray | float:
        r = self.data["run"]
        return np.asarray(r["saveat"], dtype=float) if r["saveat"] is not None else r["save_every"]

    def problem(self, system=None) -> ODEProblem:
        """The ODE problem of this scenario (builds the system if not given)."""
        system = system or self.build_system()
        r = self.data["run"]
        prob = system.ode_problem((0.0, r["t_end"]), rtol=r["rtol"], atol_scale=r["atol_scale"])
        if r["solver_options"].get("linear_solver") == "sparse":
            prob = with_sparse_jacobian(prob, system)  # CVODE's sparse direct solver needs it
        return prob

    def algorithm(self):
        r = self.data["run"]
        cls = self._plugins().get("solver", r["solver"])
        return _at("run.solver_options", self.path, lambda: cls(**r["solver_options"]))

    def observers(self, out: str | Path = ".") -> list:
        pl = self._plugins()
        result = []
        for o in self.data["observers"]:
            cls = pl.get("observer", o["kind"])
            observer = cls(out=out, **{k: v for k, v in o.items() if k != "kind"})
            observer.scenario = self.data  # what the run resolved, e.g. for a recording's notes
            result.append(observer)
        return result

    def check_observer(self, n: int, observer, system) -> None:
        """``observer.validate(system)``, its errors keyed ``observers.<n>.<option>``."""
        _at(f"observers.{n}", self.path, lambda: observer.validate(system))

    def run(
        self,
        out: str | Path | None = None,
        *,
        progress: bool | str = "auto",
        overwrite: bool = False,
        painter: bool | str = False,
    ):
        """Build, integrate and (if ``out`` is given) write ``solution.npz``, ``metrics.json``
        and the observers' files into ``out``. Observers write files, so without ``out`` none
        is attached and nothing is written. Returns a :class:`~granplug.app.runner.RunResult`.

        An output folder holds one run: a folder with an earlier run's outputs is refused
        (:class:`~granplug.errors.ScenarioError`) unless ``overwrite``, which removes them
        first; two outputs on one path are refused. Both before anything is computed.

        ``painter``: True draws the observers' pictures in a second process
        (:mod:`granplug.app.painter`), started before the system is built, so that importing
        matplotlib and drawing run on another core while this one integrates and writes (the
        same files either way); ``"auto"`` (what ``granplug run`` asks for) does so only if
        this process has not imported matplotlib yet: a script running many runs in one
        process draws their pictures sooner itself once matplotlib is loaded."""
        return run_scenario(self, out, progress=progress, overwrite=overwrite, painter=painter)


BYTES_PER_BEAD = 1500
"""Memory a bead costs besides its samples, bytes: the crystal's arrays (~300) and CVODE's
vectors (up to 23 state-sized vectors of 4 numbers a bead for Adams at order 12)."""

BYTES_PER_SAMPLE = 320
"""Memory a sample costs whatever the crystal's size and ``keep_samples``, bytes: its time in
the run's grid and the copies made while the observers' times are merged in (~40), the
solution's list of times (~32), and the observers' series kept to the end (the energy
observer's three numbers and the front observer's row maxima, ~220)."""


def check_memory(n_beads: int, run: dict, path: str | None = None) -> None:
    """Refuse a run whose arrays would not fit in the memory available now, with the estimate:
    :data:`BYTES_PER_BEAD` per bead, :data:`BYTES_PER_SAMPLE` per sample, and with
    ``keep_samples`` twice 4 × 8 bytes per bead and sample (the samples, and their copy while
    solution.npz is written)."""
    available = _available_memory()
    if available is None:
        return
    explicit = run.get("saveat") is not None
    if explicit:
        samples = len(run["saveat"])
    else:
        samples = int(min(run["t_end"] / run["save_every"], 1e18)) + 1
    base = n_beads * BYTES_PER_BEAD
    per_sample = samples * BYTES_PER_SAMPLE
    kept = 2 * 32 * n_beads * samples if run.get("keep_samples", True) else 0
    if base + per_sample + kept <= available:
        return
    key = "run.saveat" if explicit else "run.save_every"
    fewer = f"save fewer samples ({key})"
    if kept:
        fewer += " or set run.keep_samples = false"
    raise ScenarioError(
        f"a run of {n_beads:,} beads and {samples:,} samples needs about "
        f"{(base + per_sample + kept) / 1e9:.3g} GB of memory ({(per_sample + kept) / 1e9:.3g} "
        f"GB of it for the samples), more than the {available / 1e9:.3g} GB available: "
        + ("lower basin.size" if base > available else fewer),
        key="basin.size" if base > available else key,
        path=path,
    )


def _available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux's MemAvailable), or None."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _region(pl: Plugins, table: dict, n: int, path: str | None) -> Region:
    """The region of the checked ``[[materials.regions]]`` table number ``n``."""
    cls = pl.get("region", table["shape"])
    opts = {k: v for k, v in table.items() if k not in ("shape", *REGION)}
    return _at(f"materials.regions.{n}", path, lambda: cls(**opts))


def _who(pl: Plugins, kind: str, name: str) -> str:
    entry = pl.registries[kind].entry(name)
    return f"plugin {entry.plugin!r} (distribution {entry.distribution!r})"


def _at(key: str, path: str | None, fn):
    """Run ``fn``; a ValueError from a plugin becomes a ScenarioError at ``key``."""
    try:
        return fn()
    except ScenarioError as err:
        if err.key is None or not err.key.startswith(key):
            full = key if err.key is None else f"{key}.{err.key}"
            raise ScenarioError(err.message, key=full, path=err.path or path) from None
        raise
    except (ValueError, NotImplementedError) as err:
        raise ScenarioError(str(err), key=key, path=path) from err


def load_scenario(
    path: str | Path, *, overrides: dict | None = None, plugins: Plugins | None = None
) -> Scenario:
    """Read and check the scenario TOML file at ``path`` (see ``docs/scenarios.md``).
    ``overrides`` maps dotted key paths (``"strikers.0.v0"``) to values applied before
    checking."""
    path = str(path)
    raw = read_toml(path)
    return scenario_from_dict(raw, path=path, overrides=overrides, plugins=plugins)


MAX_NESTING = 16
"""How deep a scenario's tables and arrays may nest (every real one nests 4 at most)."""


def read_toml(path: str | Path, what: str = "scenario") -> dict:
    """The TOML file at ``path`` as nested dicts; a file that cannot be read, is not UTF-8
    text, is not TOML or nests deeper than :data:`MAX_NESTING` is a one-line ScenarioError
    (``what`` names the file's kind in it)."""
    path = str(path)
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except OSError as err:
        raise ScenarioError(f"cannot read the {what}: {err.strerror}", path=path) from None
    except UnicodeDecodeError as err:
        raise ScenarioError(
            f"not valid TOML: the file is not UTF-8 text (byte {err.start} is "
            f"0x{err.object[err.start]:02x}); TOML files are UTF-8",
            path=path,
        ) from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"not valid TOML: {err}", path=path) from None
    except RecursionError:
        raise ScenarioError(
            f"not valid TOML here: arrays or tables nested too deeply to read (a scenario "
            f"nests at most {MAX_NESTING} deep)",
            path=path,
        ) from None
    _check_nesting(raw, path)
    return raw


def _check_nesting(raw: Any, path: str | None) -> None:
    """Refuse tables and arrays nested deeper than :data:`MAX_NESTING` (walked without
    recursion: the checks and copies after this one recurse)."""
    stack = [(raw, 1)]
    while stack:
        value, depth = stack.pop()
        children = value.values() if isinstance(value, dict) else value
        if depth > MAX_NESTING:
            raise ScenarioError(
                f"tables or arrays nest deeper than {MAX_NESTING} levels: no scenario key "
                "takes such a value",
                path=path,
            )
        stack.extend((v, depth + 1) for v in children if isinstance(v, dict | list))


TITLE_KEPT_FOR = ("title", "run", "observers")
"""Overrides of these tables leave a scenario's title as it is: they change how a run is made
or recorded, not the crystal or the strike the title describes."""


def _retitled(raw: dict, overrides: dict) -> dict:
    """``raw`` with its title followed by the overrides that change what it describes
    (``--set strikers.0.edge='"bottom"'`` on "…strike on the top edge" gives "…strike on the
    top edge (with strikers.0.edge = "bottom")"), so that pictures and metrics.json never
    carry a title the run no longer matches. No title, or an override of ``title`` itself,
    leaves it alone."""
    title = raw.get("title")
    if not isinstance(title, str) or not title or "title" in overrides:
        return raw
    changed = []
    for key, value in overrides.items():
        if str(key).split(".", 1)[0] in TITLE_KEPT_FOR:
            continue
        shown = (
            f'"{value}"'
            if isinstance(value, str)
            else str(value).lower()
            if isinstance(value, bool)
            else f"{value}"
        )
        changed.append(f"{key} = {shown}")
    if changed:
        raw["title"] = f"{title} (with {', '.join(changed)})"
    return raw


def scenario_from_dict(
    raw: dict,
    *,
    path: str | None = None,
    overrides: dict | None = None,
    plugins: Plugins | None = None,
) -> Scenario:
    """Check a scenario given as nested dicts (the TOML file's structure)."""
    _check_nesting(raw, path)
    for value in (overrides or {}).values():
        if isinstance(value, dict | list):
            _check_nesting(value, path)
    raw = copy.deepcopy(raw)
    for key, value in (overrides or {}).items():
        set_key(raw, key, value, path=path)
    raw = _retitled(raw, overrides or {})
    _refuse_non_finite(raw, "", path)
    pl = plugins or get_plugins()
    d = resolve_options(TOP, raw, prefix="", path=path)
    if d["basin"] is None:
        raise ScenarioError("a [basin] table with `shape` is required", key="basin", path=path)
    d["basin"] = _plugin_table(pl, "basin", "shape", d["basin"], "basin", path, required=True)
    m = resolve_options(MATERIALS, d["materials"], prefix="materials", path=path)
    for name_key in ("beads", "walls"):
        _known(pl, "material", m[name_key], f"materials.{name_key}", path)
    regions = []
    for n, table in enumerate(_tables(m["regions"], "materials.regions", path)):
        key = f"materials.regions.{n}"
        reg = _plugin_table(
            pl, "region", "shape", table, key, path, default="half-plane", common=REGION
        )
        _known(pl, "material", reg["material"], f"{key}.material", path)
        _region(pl, reg, n, path)  # the shape's own checks, now
        regions.append(reg)
    m["regions"] = regions
    d["materials"] = m
    d["contact"] = _contact(pl, d["contact"], path)
    d["strikers"] = [
        _plugin_table(pl, "striker", "kind", s, f"strikers.{n}", path, default="single")
        for n, s in enumerate(_tables(d["strikers"], "strikers", path))
    ]
    run = resolve_options(RUN, d["run"], prefix="run", path=path)
    solver_cls = _known(pl, "solver", run["solver"], "run.solver", path)
    resolve_options(
        solver_cls.options, run["solver_options"], prefix="run.solver_options", path=path
    )
    if run["saveat"] is not None:
        if any(t > run["t_end"] for t in run["saveat"]):
            raise ScenarioError(
                f"sample times must not pass t_end = {run['t_end']} s", key="run.saveat", path=path
            )
    d["run"] = run
    for n, striker in enumerate(d["strikers"]):
        if striker.get("at", 0.0) >= run["t_end"]:
            raise ScenarioError(
                f"the strike would start at {striker['at']} s, not before "
                f"run.t_end = {run['t_end']} s",
                key=f"strikers.{n}.at",
                path=path,
            )
    d["observers"] = [
        _plugin_table(pl, "observer", "kind", o, f"observers.{n}", path, required=True)
        for n, o in enumerate(_tables(d["observers"], "observers", path))
    ]
    for n, o in enumerate(d["observers"]):
        cls = pl.get("observer", o["kind"])
        _at(f"observers.{n}", path, lambda cls=cls, o=o: cls.check_file_names(o))
    return Scenario(d, path=path, plugins=plugins)


def _tables(value: list, key: str, path: str | None) -> list[dict]:
    for n, item in enumerate(value):
        if not isinstance(item, dict):
            raise ScenarioError(f"expected a table, got {item!r}", key=f"{key}.{n}", path=path)
    return value


def _known(pl: Plugins, kind: str, name: str, key: str, path: str | None):
    try:
        return pl.get(kind, name)
    except KeyError as err:
        raise ScenarioError(str(err), key=key, path=path) from None


def _plugin_table(
    pl, kind, name_key, table, prefix, path, *, required=False, default=None, common=None
):
    if name_key not in table:
        if required or default is None:
            raise ScenarioError(f"`{name_key}` is required", key=f"{prefix}.{name_key}", path=path)
        table = {**table, name_key: default}
    name = table[name_key]
    if not isinstance(name, str):
        raise ScenarioError(
            f"expected a string, got {name!r}", key=f"{prefix}.{name_key}", path=path
        )
    cls = _known(pl, kind, name, f"{prefix}.{name_key}", path)
    if common is None:
        common = getattr(cls, "common_options", {})
    declared = {**common, **cls.options}
    out = resolve_options(declared, table, prefix=prefix, path=path, ignore=(name_key,))
    out[name_key] = name
    return out


def _contact(pl, table, path):
    base = resolve_options(
        CONTACT, {k: v for k, v in table.items() if k in CONTACT}, prefix="contact", path=path
    )
    law_cls = _known(pl, "contact law", base["law"], "contact.law", path)
    wall_cls = _known(pl, "contact law", base["wall_law"], "contact.wall_law", path)
    if not issubclass(law_cls, PairLaw):
        raise ScenarioError(f"{base['law']!r} is not a bead-bead law", key="contact.law", path=path)
    if not issubclass(wall_cls, WallLaw):
        raise ScenarioError(
            f"{base['wall_law']!r} is not a bead-wall law", key="contact.wall_law", path=path
        )
    tangential = []
    for key, base_cls, what in (
        ("tangential", PairTangentialLaw, "bead-bead"),
        ("wall_tangential", WallTangentialLaw, "bead-wall"),
    ):
        if not base[key]:
            tangential.append(None)
            continue
        cls = _known(pl, "tangential law", base[key], f"contact.{key}", path)
        if not issubclass(cls, base_cls):
            raise ScenarioError(
                f"{base[key]!r} is not a {what} tangential law", key=f"contact.{key}", path=path
            )
        tangential.append(cls)
    laws = [law_cls, wall_cls, *(cls for cls in tangential if cls is not None)]
    declared = {**CONTACT, **{k: o for cls in laws for k, o in cls.options.items()}}
    out = resolve_options(declared, table, prefix="contact", path=path)
    out["law_options"] = {k: out[k] for k in law_cls.options}
    out["wall_law_options"] = {k: out[k] for k in wall_cls.options}
    for key, cls in zip(("tangential", "wall_tangential"), tangential, strict=True):
        out[f"{key}_options"] = {k: out[k] for k in cls.options} if cls is not None else {}
    return out


def parse_value(text: str) -> Any:
    """A command-line value read as TOML (numbers, booleans, lists, quoted strings), else
    the text itself."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        return text


def _refuse_non_finite(value: Any, key: str, path: str | None) -> None:
    """NaN and ±inf (TOML's ``nan``, ``inf``) are no value any key accepts: refuse them first,
    naming the key, before a check compares them (a NaN passes every ``x > 0``)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError(f"{value} is not a finite number", key=key or None, path=path)
    if isinstance(value, dict):
        for k, v in value.items():
            _refuse_non_finite(v, f"{key}.{k}" if key else str(k), path)
    elif isinstance(value, list):
        for k, v in enumerate(value):
            _refuse_non_finite(v, f"{key}.{k}", path)


def set_key(raw: dict, dotted: str, value: Any, *, path: str | None = None) -> None:
    """Set ``raw[a][b]...`` for the dotted key path ``a.b...``; list items by index."""
    parts = dotted.split(".")
    node: Any = raw
    for n, part in enumerate(parts[:-1]):
        nxt = parts[n + 1]
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(f"no item {part!r} to override", key=dotted, path=path)
            node = node[int(part)]
        else:
            if part not in node:
                node[part] = [] if nxt.isdigit() else {}
            node = node[part]
    last = parts[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise ScenarioError(f"no item {last!r} to override", key=dotted, path=path)
        node[int(last)] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise ScenarioError("cannot override inside a value", key=dotted, path=path)
