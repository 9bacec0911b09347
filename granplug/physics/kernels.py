"""The compiled right-hand side, its Jacobian–vector product and the potential energy.

One pass over flat arrays (structure of arrays, :class:`KernelArrays`): bead–bead contacts
(strikers are spheres too), bead–fixed-wall contacts, and bead–moving-wall contacts. The
kernels are specialised at compile time on the contact laws' numba functions; the core never
looks at a law's name. Nothing is allocated per call, and memory is linear in the bead count.

State layout, with ``nq`` generalised coordinates: ``y = [q, dq/dt]``, then the work components
(:attr:`Kernels.n_work`). Sphere ``s`` (a bead or an exterior striker) owns ``q[2s], q[2s+1]``,
its displacement in m; a moving wall owns one coordinate, its displacement along its normal;
with friction, sphere ``s`` also owns its angle ``q[rot_dof[s]]``.

The kernels' source is ``granplug/physics/_kernel_source.py``; :func:`compile_kernels` compiles
it for a set of contact laws, cached on disk between processes where it can be
(:func:`cache_dir`).
"""

from __future__ import annotations

import glob
import hashlib
import importlib.util
import inspect
import os
import sys
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import numba as nb
import numpy as np
from numba import types
from numba.experimental import structref

from ..errors import CacheWarning
from ..ode.native import Callbacks


class KernelArrays(NamedTuple):
    """Everything the kernels read, as flat arrays. Units: m, kg, N (law coefficients as the
    law defines them)."""

    inv_mass: np.ndarray  # (nq,) 1/mass per coordinate; 0 for a frozen wall
    pair_i: np.ndarray  # (P,) int64 sphere index
    pair_j: np.ndarray  # (P,) int64 sphere index
    pair_rest: np.ndarray  # (P, 2) (R_i + R_j − δ0)·e_ij: centre i → centre j at u = 0
    pair_reach: np.ndarray  # (P,) R_i + R_j
    pair_k: np.ndarray  # (P,) pair-law coefficient; 0 switches the contact off
    pair_c: np.ndarray  # (P,) pair-law dissipative coefficient; (0,) for a conservative law
    wall_bead: np.ndarray  # (W,) int64 sphere index
    wall_normal: np.ndarray  # (W, 2) unit normal from the wall into the basin
    wall_gap: np.ndarray  # (W,) centre-to-wall distance at u = 0
    wall_radius: np.ndarray  # (W,) bead radius
    wall_k: np.ndarray  # (W,) wall-law coefficient
    wall_c: np.ndarray  # (W,) wall-law dissipative coefficient; (0,) for a conservative law
    mwall_dof: np.ndarray  # (M,) int64 index into q of the moving wall's coordinate
    mwall_bead: np.ndarray  # (M,) int64 sphere index of the bead it pushes
    mwall_normal: np.ndarray  # (M, 2) the wall's direction of motion, towards the bead
    mwall_gap: np.ndarray  # (M,) centre-to-wall distance at zero displacements
    mwall_radius: np.ndarray  # (M,) bead radius
    mwall_k: np.ndarray  # (M,) wall-law coefficient
    mwall_c: np.ndarray  # (M,) wall-law dissipative coefficient; (0,) for a conservative law
    pair_t: np.ndarray  # (P, 2) tangential-law coefficients; (0, 2) without friction
    wall_t: np.ndarray  # (W, 2) wall tangential-law coefficients; (0, 2) without friction
    mwall_t: np.ndarray  # (M, 2) the same for the moving walls; (0, 2) without friction
    sphere_radius: np.ndarray  # (S,) radius of each sphere (bead or striker); (0,) without
    rot_dof: np.ndarray  # (S,) int64 index into q of each sphere's angle; (0,) without friction
    calls: np.ndarray  # (2,) int64 counters: rhs calls, jvp calls
    pair_chunks: np.ndarray  # (K+1,) int64 offsets of contact chunks (pair_chunks()); K < 2: serial


_F1, _F2, _I1 = types.float64[::1], types.float64[:, ::1], types.int64[::1]
_FIELD_TYPES = {
    "inv_mass": _F1,
    "pair_i": _I1,
    "pair_j": _I1,
    "pair_rest": _F2,
    "pair_reach": _F1,
    "pair_k": _F1,
    "pair_c": _F1,
    "wall_bead": _I1,
    "wall_normal": _F2,
    "wall_gap": _F1,
    "wall_radius": _F1,
    "wall_k": _F1,
    "wall_c": _F1,
    "mwall_dof": _I1,
    "mwall_bead": _I1,
    "mwall_normal": _F2,
    "mwall_gap": _F1,
    "mwall_radius": _F1,
    "mwall_k": _F1,
    "mwall_c": _F1,
    "pair_t": _F2,
    "wall_t": _F2,
    "mwall_t": _F2,
    "sphere_radius": _F1,
    "rot_dof": _I1,
    "calls": _I1,
    "pair_chunks": _I1,
}
assert tuple(_FIELD_TYPES) == KernelArrays._fields


@structref.register
class KernelDataType(types.StructRef):
    """numba's type of :class:`KernelData`. A StructRef type is named by its fields alone, so
    functions taking it can be cached on disk (a jitclass type carries its class's address,
    which differs in every process)."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(t)) for name, t in fields)


class KernelData(structref.StructRefProxy):
    """The kernel arrays as one compiled object: handing it to a kernel unboxes one pointer
    instead of twenty-seven arrays (about 0.7 µs per call instead of 2–5 µs). It shares memory
    with the :class:`KernelArrays` it was made from; make one with :func:`pack`. In Python its
    fields read as that tuple's (``d.calls``)."""

    def __getattr__(self, name: str) -> Any:
        arrays = self.__dict__.get("_arrays")
        if arrays is None or name not in KernelArrays._fields:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return getattr(arrays, name)


structref.define_proxy(KernelData, KernelDataType, list(_FIELD_TYPES))
_DATA_TYPE = KernelDataType(list(_FIELD_TYPES.items()))
DATA_TYPE = _DATA_TYPE  # numba's type of every KernelData (what CVODE's callbacks read)


@nb.njit(cache=True, nogil=True)
def freeze_conditions(t, u, out, p):
    """The moving walls' freeze conditions (``granplug.physics.system._freeze_walls``, the
    kernels' ``cvode_freeze``) as a numba function of the kernel data ``p``: each wall's
    displacement, or 1 once it is frozen (zero inverse mass)."""
    for k in range(p.mwall_dof.shape[0]):
        dof = p.mwall_dof[k]
        out[k] = u[dof] if p.inv_mass[dof] > 0.0 else 1.0


@nb.njit(cache=True)
def _new_data(
    inv_mass,
    pair_i,
    pair_j,
    pair_rest,
    pair_reach,
    pair_k,
    pair_c,
    wall_bead,
    wall_normal,
    wall_gap,
    wall_radius,
    wall_k,
    wall_c,
    mwall_dof,
    mwall_bead,
    mwall_normal,
    mwall_gap,
    mwall_radius,
    mwall_k,
    mwall_c,
    pair_t,
    wall_t,
    mwall_t,
    sphere_radius,
    rot_dof,
    calls,
    pair_chunks,
):
    d = structref.new(_DATA_TYPE)
    d.inv_mass = inv_mass
    d.pair_i = pair_i
    d.pair_j = pair_j
    d.pair_rest = pair_rest
    d.pair_reach = pair_reach
    d.pair_k = pair_k
    d.pair_c = pair_c
    d.wall_bead = wall_bead
    d.wall_normal = wall_normal
    d.wall_gap = wall_gap
    d.wall_radius = wall_radius
    d.wall_k = wall_k
    d.wall_c = wall_c
    d.mwall_dof = mwall_dof
    d.mwall_bead = mwall_bead
    d.mwall_normal = mwall_normal
    d.mwall_gap = mwall_gap
    d.mwall_radius = mwall_radius
    d.mwall_k = mwall_k
    d.mwall_c = mwall_c
    d.pair_t = pair_t
    d.wall_t = wall_t
    d.mwall_t = mwall_t
    d.sphere_radius = sphere_radius
    d.rot_dof = rot_dof
    d.calls = calls
    d.pair_chunks = pair_chunks
    return d


def pack(arrays: KernelArrays) -> KernelData:
    """The :class:`KernelData` the kernels take, viewing the same memory as ``arrays`` (so a
    callback that changes ``arrays`` in place changes what the kernels see)."""
    for name, value in zip(KernelArrays._fields, arrays, strict=True):
        want = np.int64 if _FIELD_TYPES[name] is _I1 else np.float64
        if value.dtype != want or not value.flags.c_contiguous:
            raise TypeError(f"kernel array {name} must be C-contiguous {want.__name__}")
    data = _new_data(*arrays)
    data._arrays = arrays
    return data


def pair_chunks(pair_i: np.ndarray, pair_j: np.ndarray, n_threads: int) -> np.ndarray:
    """Offsets ``o`` (K+1,) splitting the first ``o[-1]`` contacts into K chunks that the
    parallel force kernel runs in two waves (even chunks, then odd), or ``[0]`` (serial) when
    no such split exists.

    A chunk touches the beads from its contacts' smallest to largest index; chunks k and k+2
    must touch disjoint beads, which holds when contacts are listed by their lower bead and
    join beads a few rows apart (every built-in basin). The prefix ends where the lower bead
    index first decreases (the strikers' contacts, appended last). K is 4 per thread, halved
    until the chunks are disjoint; below 4 there is nothing to gain and the answer is serial.
    """
    if n_threads < 2 or len(pair_i) == 0:
        return np.zeros(1, dtype=np.int64)
    lo = np.minimum(pair_i, pair_j)
    hi = np.maximum(pair_i, pair_j)
    down = np.flatnonzero(np.diff(lo) < 0)
    n = int(down[0]) + 1 if len(down) else len(lo)
    k = 4 * n_threads
    while k >= 4 and n >= 16 * k:
        o = (np.arange(k + 1) * n) // k
        first = lo[o[:-1]]  # lo is sorted in the prefix: a chunk's smallest bead is its first
        last = np.maximum.reduceat(hi[:n], o[:-1])
        if np.all(last[:-2] < first[2:]):
            return o.astype(np.int64)
        k //= 2
    return np.zeros(1, dtype=np.int64)


@nb.njit(cache=True, inline="always")
def no_damping(delta, rate, k, c):  # pragma: no cover - compiled
    """The dissipative force of a conservative law: none (what the kernels' source holds for
    a law without a dissipative part; never called)."""
    return 0.0


@nb.njit(cache=True, inline="always")
def no_damping_gradient(delta, rate, k, c):  # pragma: no cover - compiled
    return 0.0, 0.0


@nb.njit(cache=True, inline="always")
def no_friction(slip, normal, a, b):  # pragma: no cover - compiled
    """The tangential force of a frictionless contact: none (never called)."""
    return 0.0


@nb.njit(cache=True, inline="always")
def no_friction_gradient(slip, normal, a, b):  # pragma: no cover - compiled
    return 0.0, 0.0


class Kernels(NamedTuple):
    """Compiled functions for one set of contact laws, taking a :class:`KernelData` ``d``:
    ``rhs(t, y, dy, d)`` and ``jvp(t, y, dy, v, jv, d)`` fill their output in place;
    ``potential(q, d)`` returns J; ``potentials(states, nq, out, d)`` fills the energy of each
    row of a (T, n) stack; ``forces(y, out, d)`` fills the generalised forces (N) at state
    ``y`` (the kernels of conservative laws read only its coordinates, so ``y`` may be just
    ``q``).

    With a dissipative law (:attr:`dissipative`), the state is ``[q, dq/dt, W]``: W (J) is the
    work the dissipative forces have taken out of the motion, and ``rhs`` sets its rate. With a
    tangential law (:attr:`tangential`) every sphere has an angle among the coordinates q, and
    the state ends with the work of the friction forces too: ``[q, dq/dt, W, W_friction]``
    (or ``[q, dq/dt, W_friction]`` with elastic normal laws).

    ``rhs_parallel`` and ``forces_parallel`` are the same on every numba thread, over the
    chunks in ``d.pair_chunks`` (serially if it has none); they are compiled in memory on
    first use, never cached on disk. :meth:`parallel` is this set with them as ``rhs`` and
    ``forces``.

    ``cvode`` holds ``rhs`` and ``jvp`` as CVODE callbacks and the moving walls' freeze
    conditions as a CVODE root function (:class:`granplug.ode.native.Callbacks`), cached on
    disk with the kernels; None in the parallel set (the native CVODE then compiles its
    callbacks over ``rhs_parallel`` in memory).

    ``laws`` holds the fourteen law functions the set was compiled for (:data:`LAW_FUNCTIONS`:
    the pair law's elastic three and dissipative two, then the wall law's, then the pair and
    wall tangential laws' two each; None for a part the crystal does not have). A set with
    them pickles as those functions' import names (or the functions themselves, for laws that
    are closures) and whether it is the parallel set, a few hundred bytes: unpickled in
    another process (a Dask worker) it is :func:`compile_kernels` there, which loads the
    machine code from the disk cache once per process and hands the same set to every later
    unpickling (:func:`kernel_stats`)."""

    rhs: Any
    jvp: Any
    potential: Any
    potentials: Any
    forces: Any
    rhs_parallel: Any
    forces_parallel: Any
    cvode: Any = None
    laws: tuple = ()

    @property
    def dissipative(self) -> bool:
        """Whether a normal law of the set has a dissipative part (the state then holds W)."""
        return any(fn is not None for fn in self.laws[3:5] + self.laws[8:10])

    @property
    def tangential(self) -> bool:
        """Whether the set has a tangential law (the spheres then turn, and the state holds
        the friction's work)."""
        return any(fn is not None for fn in self.laws[10:14])

    @property
    def n_work(self) -> int:
        """Work components at the end of the state: one for the normal laws' dissipation, one
        for the friction's, each only if there is any."""
        return int(self.dissipative) + int(self.tangential)

    def parallel(self) -> Kernels:
        """These kernels with ``rhs`` and ``forces`` running in parallel."""
        return self._replace(rhs=self.rhs_parallel, forces=self.forces_parallel, cvode=None)

    def __reduce__(self):
        if len(self.laws) != len(LAW_FUNCTIONS):  # made by hand: pickled as it is
            return Kernels, tuple(self)
        refs = tuple(None if fn is None else _import_path(fn) or fn for fn in self.laws)
        return _kernels_from, (refs, self.rhs is self.rhs_parallel)


def _kernels_from(refs: tuple, parallel: bool) -> Kernels:
    """The kernels of the law functions ``refs`` (each ``(module, name)`` to import, the
    function itself, or None) in this process: what a pickled :class:`Kernels` turns back
    into."""
    _STATS["unpickled"] += 1
    fns = tuple(
        getattr(importlib.import_module(r[0]), r[1]) if isinstance(r, tuple) else r for r in refs
    )
    kernels = compile_kernels(*_parts(fns))
    return kernels.parallel() if parallel else kernels


_STATS = {"built": 0, "unpickled": 0}


def kernel_stats() -> dict[str, int]:
    """This process's counts: ``built``, kernel sets compiled or loaded from the disk cache
    (once per law pair per process), and ``unpickled``, pickled sets turned back into kernels
    here (each reusing the set already built)."""
    return dict(_STATS)


_CACHE: dict[tuple, Kernels] = {}
_MODULES: dict[Path, Any] = {}  # generated kernel modules, by file
_SOURCE = Path(__file__).with_name("_kernel_source.py")
_MARKER = "# --- kernels ---\n"
LAW_FUNCTIONS = (
    "pair_force",
    "pair_potential",
    "pair_stiffness",
    "pair_damping",
    "pair_damping_gradient",
    "wall_force",
    "wall_potential",
    "wall_stiffness",
    "wall_damping",
    "wall_damping_gradient",
    "pair_friction",
    "pair_friction_gradient",
    "wall_friction",
    "wall_friction_gradient",
)
"""The names the kernels' source gives the laws' functions, in the order of ``Kernels.laws``."""
_STUBS = {
    3: no_damping,
    4: no_damping_gradient,
    8: no_damping,
    9: no_damping_gradient,
    10: no_friction,
    11: no_friction_gradient,
    12: no_friction,
    13: no_friction_gradient,
}
_OFF = ("", "0", "off", "none")


def cache_dir() -> Path | None:
    """Where compiled kernels are kept between processes: ``$GRANPLUG_CACHE_DIR`` if set
    (``off``, ``0`` or empty: nowhere), else ``$XDG_CACHE_HOME/granplug`` or
    ``~/.cache/granplug``; ``None`` if that folder cannot be created or written."""
    env = os.environ.get("GRANPLUG_CACHE_DIR")
    if env is not None:
        if env.strip().lower() in _OFF:
            return None
        root = Path(env)
    else:
        root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "granplug"
    folder = root / "kernels"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return folder if os.access(folder, os.W_OK) else None


def compile_kernels(
    pair_fns: tuple,
    wall_fns: tuple,
    pair_damping: tuple | None = None,
    wall_damping: tuple | None = None,
    pair_friction: tuple | None = None,
    wall_friction: tuple | None = None,
) -> Kernels:
    """Kernels specialised on ``pair_fns`` and ``wall_fns`` (each the elastic ``(force,
    potential, stiffness)`` numba functions of ``(delta, k)``), for dissipative laws on
    ``pair_damping`` and ``wall_damping`` (each ``(damping, damping_gradient)``, numba
    functions of ``(delta, rate, k, c)``; None for a conservative law, whose kernels then
    compute nothing of the overlap rates), and for friction on ``pair_friction`` and
    ``wall_friction`` (each a tangential law's ``(force, force_gradient)`` of ``(slip, normal,
    a, b)``; None for frictionless contacts, whose kernels compute no slip and no torque),
    built once per process per set of functions.

    When all the functions are module-level ``@njit`` functions (importable by name), the
    kernels are compiled as a generated module in :func:`cache_dir` and numba caches them on
    disk: a later process (a new ``granplug run``, a Dask worker) loads them in well under a
    second instead of compiling for about 5 s. A change to a law's module, to the kernels'
    source (or this module) or to numba's version makes a new module. Laws whose functions
    are closures (built per instance from options) are compiled in memory, once per
    process."""
    none = (None, None)
    key = (
        *pair_fns,
        *(pair_damping or none),
        *wall_fns,
        *(wall_damping or none),
        *(pair_friction or none),
        *(wall_friction or none),
    )
    if key not in _CACHE:
        _CACHE[key] = _build(key, cache_dir())
    return _CACHE[key]


def _parts(fns: tuple) -> tuple:
    """``compile_kernels``'s arguments from the law functions ``fns`` (LAW_FUNCTIONS order)."""

    def part(a: int, b: int):
        return None if fns[a] is None else tuple(fns[a:b])

    return (tuple(fns[0:3]), tuple(fns[5:8]), part(3, 5), part(8, 10), part(10, 12), part(12, 14))


def _flags(fns: tuple) -> dict[str, bool]:
    """The kernels' source's switches for the law functions ``fns`` (in LAW_FUNCTIONS order):
    which contacts have a dissipative part, which have friction."""
    pair, wall = fns[3] is not None, fns[8] is not None
    pair_t, wall_t = fns[10] is not None, fns[12] is not None
    return {
        "PAIR_RATES": pair,
        "WALL_RATES": wall,
        "RATES": pair or wall,
        "PAIR_TANGENTIAL": pair_t,
        "WALL_TANGENTIAL": wall_t,
        "TANGENTIAL": pair_t or wall_t,
    }


def _build(fns: tuple, folder: Path | None) -> Kernels:
    _STATS["built"] += 1
    head, body = _SOURCE.read_text(encoding="utf-8").split(_MARKER, 1)
    # a part a law does not have is the stub, whose kernels' branches are never taken
    full = tuple(_STUBS[n] if fn is None else fn for n, fn in enumerate(fns))
    refs = [_import_path(fn) for fn in full]
    if folder is not None and all(refs):
        ns = vars(_generated_module(refs, _flags(fns), head, body, folder))
    else:
        # the template's own imports and placeholders, the laws' functions over the latter
        ns: dict[str, Any] = {}
        exec(compile(head, str(_SOURCE), "exec"), ns)  # noqa: S102
        ns.update(zip(LAW_FUNCTIONS, full, strict=True))
        ns.update(_flags(fns))
        exec(compile("\n" * (head.count("\n") + 1) + body, str(_SOURCE), "exec"), ns)  # noqa: S102

    cvode = Callbacks(ns["cvode_rhs"], ns["cvode_jtimes"], ns["cvode_freeze"], _DATA_TYPE)
    return Kernels(*(ns[name] for name in Kernels._fields[:-2]), cvode, tuple(fns))


def _import_path(fn: Any) -> tuple[str, str] | None:
    """``(module, qualified name)`` under which ``fn`` can be imported, or None."""
    py = getattr(fn, "py_func", None)
    module, qualname = getattr(py, "__module__", None), getattr(py, "__qualname__", "")
    if module is None or "<locals>" in qualname or "." in qualname:
        return None
    mod = sys.modules.get(module)
    return (module, qualname) if getattr(mod, qualname, None) is fn else None


def _generated_module(
    refs: list[tuple[str, str]], flags: dict[str, bool], head: str, body: str, folder: Path
):
    """The kernels' source as a module in ``folder`` that imports the laws' functions by
    name: numba can cache what it compiles from a real file. The file's name is a digest of
    everything the compiled code depends on, and an existing file is never rewritten (numba
    keys its cache on the file's modification time)."""
    # the template as it is, with the laws' functions imported over its placeholders
    laws = [f"from {m} import {q} as {n}" for (m, q), n in zip(refs, LAW_FUNCTIONS, strict=True)]
    switches = [f"{name} = {value}" for name, value in flags.items()]
    text = (
        "# generated by granplug.physics.kernels from granplug/physics/_kernel_source.py; "
        "do not edit\n"
        + head
        + "\n".join([*laws, *switches, "CACHE = True", "", ""])
        + _MARKER
        + body
    )
    digest = hashlib.sha256(text.encode())
    digest.update(nb.__version__.encode())
    digest.update(Path(__file__).read_bytes())  # KernelData's layout
    digest.update(Path(__file__).with_name("overlaps.py").read_bytes())  # inlined geometry
    # CVODE's callbacks: the N_Vector offsets and user-data conventions they inline
    for part in ("native.py", "sundials.py"):
        digest.update((Path(__file__).parents[1] / "ode" / part).read_bytes())
    for module in sorted({m for m, _ in refs}):
        digest.update(_module_source(module).encode())
    name = f"granplug_kernels_{digest.hexdigest()[:20]}"
    path = folder / f"{name}.py"
    if not path.exists():
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".{name}.{os.getpid()}.tmp"
        tmp.write_text(text, encoding="utf-8")
        try:
            os.link(tmp, path)  # atomic, and never replaces a file another process wrote
        except FileExistsError:
            pass
        finally:
            tmp.unlink(missing_ok=True)
    elif path not in _MODULES and path.read_bytes() != text.encode():
        # cut short or garbled: written again as it was generated (numba's cache, keyed on
        # the source, or on its time and size in older numba, is valid or missed then)
        _damaged(name, f"{path} is not the source it was generated as: written again")
        tmp = folder / f".{name}.{os.getpid()}.tmp"
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    _heal_numba_cache()
    if path not in _MODULES:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules.setdefault(name, module)
        spec.loader.exec_module(module)
        _MODULES[path] = module
    return _MODULES[path]


_DAMAGED: set[str] = set()  # generated modules whose damaged cache this process warned about


def _damaged(name: str, what: str) -> None:
    if name not in _DAMAGED:
        _DAMAGED.add(name)
        warnings.warn(
            f"the compiled kernels' cache was damaged: {what}",
            CacheWarning,
            stacklevel=4,
        )


def _heal_numba_cache() -> None:
    """Make numba take a damaged cache file of a generated kernel module (an index or data
    file cut short or garbled) for a miss: warned once, the function's cache files removed,
    the function compiled again and cached anew. Without this every later process fails
    loading it (UnpicklingError). Other functions' caches are left to numba."""
    from numba.core import caching

    load = caching.Cache.load_overload
    if getattr(load, "heals_granplug_kernels", False):
        return

    def load_overload(self, sig, target_context):
        try:
            return load(self, sig, target_context)
        except Exception as err:
            index = Path(getattr(getattr(self, "_cache_file", None), "_index_path", "") or "")
            if not index.name.startswith("granplug_kernels_"):
                raise
            base = index.name.removesuffix(".nbi")
            for f in index.parent.glob(f"{glob.escape(base)}.*"):  # its index and data
                f.unlink(missing_ok=True)
            why = f"{type(err).__name__}: {err}"
            _damaged(base.split(".")[0], f"{index} ({why}): removed, compiled again")
            return None

    load_overload.heals_granplug_kernels = True
    caching.Cache.load_overload = load_overload


def _module_source(module: str) -> str:
    try:
        return inspect.getsource(sys.modules[module])
    except (OSError, TypeError, KeyError):
        return module
