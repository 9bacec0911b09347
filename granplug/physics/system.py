"""Assembly: from a basin's geometry, materials, laws and strikers to flat kernel arrays.

:class:`SystemBuilder` is what striker plugins talk to; :class:`System` is the assembled crystal
with its compiled kernels, initial state and the helpers that read a state vector.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from functools import cached_property, partial

import numba as nb
import numpy as np

from ..ode import ODEFunction, ODEProblem, PresetTimeCallback, VectorContinuousCallback
from ..ode.callbacks import CallbackSet
from .geometry import CONTACT_SKIN, TOUCH, Corner, Edge, Geometry, bead_pairs, contact_reach
from .kernels import (
    KernelArrays,
    KernelData,
    Kernels,
    compile_kernels,
    freeze_conditions,
    pack,
    pair_chunks,
)
from .laws import PairLaw, PairTangentialLaw, WallLaw, WallTangentialLaw
from .materials import Material
from .neighbours import NeighbourGrid
from .roots import brentq

_INT = np.int64
DEFAULT_ATOL_SCALE = 0.1
# the default relative tolerance, chosen with the default solver (cvode-adams, fixed point,
# convergence coefficient 1) by benchmarks/defaults.py: every paper scenario within 1e-2 of
# a tight run at its snapshots up to 3 ms (docs/performance.md)
DEFAULT_RTOL = 1e-7


@nb.njit(cache=True, nogil=True)
def _kinetic_rows(us, start, masses, out):  # pragma: no cover - compiled
    """½ Σ_a masses[a] us[r, start + a]² of each row r of ``us`` into ``out``: no temporary
    the size of ``us`` (a whole run's samples can be hundreds of MB)."""
    for r in range(us.shape[0]):
        e = 0.0
        for a in range(masses.shape[0]):
            v = us[r, start + a]
            e += masses[a] * v * v
        out[r] = 0.5 * e


def _kinetic(u: np.ndarray, start: int, masses: np.ndarray) -> np.ndarray | float:
    """½ Σ M v² of ``u`` (n,) or (..., n) over the components ``start:start + len(masses)``."""
    if u.ndim == 1:
        v = u[start : start + len(masses)]
        return 0.5 * float(np.dot(v * v, masses))
    stack = u.reshape(-1, u.shape[-1])
    out = np.empty(len(stack))
    _kinetic_rows(stack, start, masses, out)
    return out.reshape(u.shape[:-1])


def _threads(parallel: bool) -> int:
    """Threads the force kernel may use: numba's when parallel, else 1."""
    return nb.get_num_threads() if parallel else 1


@dataclass(frozen=True)
class StrikerBody:
    """An exterior striker as built: sphere index, target bead, unit direction, speed (m/s),
    start time (s), radius (m), material, the kind that made it, and the index of its contact
    in the pair arrays."""

    sphere: int
    target: int
    direction: tuple[float, float]
    v0: float
    at: float
    radius: float
    material: Material
    kind: str
    contact: int = -1


@dataclass(frozen=True)
class MovingWall:
    """A flat wall that moves along its unit ``normal`` (towards the bead it pushes): its
    coordinate ``dof`` in q, the ``bead`` it pushes, initial speed ``v0`` (m/s, along the
    normal), ``mass`` (kg), ``material``, and the kind that made it."""

    dof: int
    bead: int
    normal: tuple[float, float]
    v0: float
    mass: float
    material: Material
    kind: str


@dataclass
class _PendingWall:
    bead: int
    normal: tuple[float, float]
    v0: float
    mass: float
    material: Material
    gap: float
    kind: str


class SystemBuilder:
    """Collects the bodies and contacts of one crystal.

    ``bead_materials`` holds one :class:`Material` per site of ``geometry``; ``precompression``
    is δ0/R for touching bead pairs. ``parallel`` runs the force kernel on every numba thread
    (off by default: the kernel is memory-bound, and on a 2-core machine the second thread
    gained at most 10%, see docs/performance.md). Striker plugins call :meth:`add_striker`,
    :meth:`remove_bead` and :meth:`add_moving_wall`; bead indices are those of ``geometry``.
    """

    def __init__(
        self,
        geometry: Geometry,
        bead_materials: list[Material],
        wall_material: Material,
        pair_law: PairLaw,
        wall_law: WallLaw,
        precompression: float = 0.0,
        parallel: bool = False,
        pair_tangential: PairTangentialLaw | None = None,
        wall_tangential: WallTangentialLaw | None = None,
    ):
        if len(bead_materials) != geometry.n_beads:
            raise ValueError("need one material per bead site")
        self.geometry = geometry
        self.bead_materials = list(bead_materials)
        self.wall_material = wall_material
        self.pair_law = pair_law
        self.wall_law = wall_law
        self.precompression = precompression
        self.parallel = parallel
        self.pair_tangential = pair_tangential
        self.wall_tangential = wall_tangential
        self._strikers: list[StrikerBody] = []
        self._walls: list[_PendingWall] = []
        self._removed: set[int] = set()

    def _check_bead(self, index: int, what: str) -> int:
        if not 0 <= index < self.geometry.n_beads:
            raise ValueError(f"{what} {index} is not a bead of this basin")
        if index in self._removed:
            raise ValueError(f"{what} {index} was removed by another striker")
        return int(index)

    def add_striker(
        self,
        target: int,
        direction: tuple[float, float],
        v0: float,
        *,
        at: float = 0.0,
        radius: float | None = None,
        material: Material | None = None,
        kind: str = "single",
    ) -> StrikerBody:
        """Add a free sphere that hits bead ``target`` moving at ``v0`` (m/s) along the unit
        ``direction`` (into the basin), touching it with zero overlap when it starts at ``at``
        (s; later than 0, it is placed against the target's position at that instant). Radius
        and material default to the target's."""
        self._check_bead(target, "striker target")
        d = _unit_vector(direction, "striker direction")
        r_t = float(self.geometry.bead_radii[target])
        size = float(radius) if radius is not None else r_t
        for other in self._strikers:
            if other.target != target or other.at != at:
                continue
            # both start touching the target: their centres sit (R_s + R_t) behind it
            gap = np.hypot(
                *((size + r_t) * np.asarray(d) - (other.radius + r_t) * np.asarray(other.direction))
            )
            if gap < (size + other.radius) * (1.0 - 1e-9):
                angle = math.degrees(
                    math.acos(max(-1.0, min(1.0, float(np.dot(d, other.direction)))))
                )
                raise ValueError(
                    f"another striker already strikes bead {target} at t = {at:g} s from a "
                    f"direction {angle:.3g}° away: the two spheres would start inside each other"
                )
        body = StrikerBody(
            sphere=-1,
            target=int(target),
            direction=d,
            v0=float(v0),
            at=float(at),
            radius=size,
            material=material or self.bead_materials[target],
            kind=kind,
        )
        self._strikers.append(body)
        return body

    def remove_bead(self, index: int) -> None:
        """Take bead ``index`` out of the crystal (an interior striker replaces it)."""
        self._check_bead(index, "bead")
        self._removed.add(int(index))

    def add_moving_wall(
        self,
        bead: int,
        normal: tuple[float, float],
        v0: float,
        *,
        mass: float,
        material: Material,
        gap: float | None = None,
        kind: str = "interior",
    ) -> None:
        """Add a flat wall facing bead ``bead`` that moves along the unit ``normal`` (pointing
        at the bead), starting at ``v0`` (m/s) along it. ``gap`` is the distance from the
        bead's centre to the wall at t = 0 (default: the bead's radius, touching); ``mass`` in kg;
        ``material`` is the wall's, for the wall law's coefficient."""
        self._check_bead(bead, "moving wall's bead")
        self._walls.append(
            _PendingWall(
                int(bead),
                _unit_vector(normal, "moving wall normal"),
                float(v0),
                float(mass),
                material,
                float(gap if gap is not None else self.geometry.bead_radii[bead]),
                kind,
            )
        )

    def build(self, kernels: Kernels | None = None) -> System:
        """Find the contacts, compute every coefficient and pack the kernel arrays."""
        g0 = self.geometry
        keep = np.ones(g0.n_beads, dtype=bool)
        keep[list(self._removed)] = False
        new_index = np.cumsum(keep) - 1
        g = _without(g0, keep, new_index)
        n = g.n_beads
        mats = [m for m, k in zip(self.bead_materials, keep, strict=True) if k]
        radius = g.bead_radii
        delta0 = self.precompression * g.radius

        # Bead-bead contacts: every pair whose surface gap is within the skin at t = 0 (grid
        # search, no N×N). A touching pair rests at R_i + R_j, a gapped one at its distance;
        # precompression shortens each by δ0 (docs/model.md).
        grid = NeighbourGrid(g.sites, contact_reach(radius))
        pairs, gap = bead_pairs(g.sites, radius, grid)
        e = g.sites[pairs[:, 1]] - g.sites[pairs[:, 0]]
        dist = np.linalg.norm(e, axis=1)
        e /= dist[:, None]
        reach = radius[pairs[:, 0]] + radius[pairs[:, 1]]
        rest = (np.where(gap > TOUCH * reach, dist, reach) - delta0)[:, None] * e
        k_pair = _pair_values(self.pair_law.coefficient, pairs, radius, mats)

        # Bead-wall contacts: beads within the skin of a wall's line, over its segment.
        wall_bead, wall_normal, wall_index, wall_dist = _wall_contacts(g, grid)
        wall_radius = radius[wall_bead]
        k_wall = _wall_values(
            self.wall_law.coefficient, wall_bead, radius, mats, [self.wall_material]
        )
        wall_overlap = (
            self._balancing_wall_overlap(k_pair, k_wall) if delta0 > 0 and len(k_wall) else 0.0
        )
        wall_gap = np.where(wall_dist > wall_radius * (1 + TOUCH), wall_dist, wall_radius)
        wall_gap = wall_gap - wall_overlap

        # Strikers: extra spheres in contact with their target only.
        strikers = []
        for s in self._strikers:
            target = int(new_index[s.target])
            strikers.append(
                replace(
                    s, sphere=n + len(strikers), target=target, contact=len(pairs) + len(strikers)
                )
            )
        # A striker that starts later waits one radius further back (out of contact whatever
        # the crystal does meanwhile); at its start it is moved against its target.
        park = [g.radius if s.at > 0 else 0.0 for s in strikers]
        s_sites = [
            g.sites[s.target] - (s.radius + radius[s.target] + d) * np.asarray(s.direction)
            for s, d in zip(strikers, park, strict=True)
        ]
        sphere_sites = np.vstack([g.sites, *s_sites]) if s_sites else g.sites.copy()
        sphere_radius = np.concatenate([radius, [s.radius for s in strikers]])
        sphere_mats = mats + [s.material for s in strikers]
        s_pairs = np.array([[s.sphere, s.target] for s in strikers], dtype=_INT).reshape(-1, 2)
        s_k = _pair_values(self.pair_law.coefficient, s_pairs, sphere_radius, sphere_mats)
        if strikers:
            pairs = np.vstack([pairs, s_pairs]).astype(_INT)
            s_reach = np.array([s.radius + radius[s.target] for s in strikers])
            s_rest = (s_reach + park)[:, None] * np.array([s.direction for s in strikers])
            rest = np.vstack([rest, s_rest])
            reach = np.concatenate([reach, s_reach])
            k_pair = np.concatenate([k_pair, s_k])

        n_spheres = len(sphere_sites)
        masses = _sphere_masses(sphere_radius, sphere_mats)
        walls = [
            MovingWall(
                2 * n_spheres + k,
                int(new_index[w.bead]),
                w.normal,
                w.v0,
                w.mass,
                w.material,
                w.kind,
            )
            for k, w in enumerate(self._walls)
        ]
        dof_mass = np.concatenate([np.repeat(masses, 2), [w.mass for w in walls]])
        nq = len(dof_mass)
        # The laws' dissipative and friction coefficients, per group of contacts. A law whose
        # coefficients are all 0 adds nothing: the crystal is built with the elastic,
        # frictionless kernels and state (bit for bit the model without it).
        mwall_bead = np.array([w.bead for w in walls], dtype=_INT)
        mwall_mats = [w.material for w in walls]
        on_pairs = [lambda fn: _pair_values(fn, pairs, sphere_radius, sphere_mats)]
        on_walls = [
            lambda fn: _wall_values(fn, wall_bead, radius, mats, [self.wall_material]),
            lambda fn: _wall_values(fn, mwall_bead, radius, mats, mwall_mats),
        ]
        (c_pair,), pair_damping = _dissipation(self.pair_law, on_pairs)
        (c_wall, c_mwall), wall_damping = _dissipation(self.wall_law, on_walls)
        (t_pair,), pair_friction = _friction(self.pair_tangential, on_pairs)
        (t_wall, t_mwall), wall_friction = _friction(self.wall_tangential, on_walls)
        rot_dof = np.zeros(0, dtype=_INT)
        if pair_friction is not None or wall_friction is not None:
            # every sphere turns: its angle after the walls' coordinates, I = 2/5 m R²
            rot_dof = np.arange(nq, nq + n_spheres, dtype=_INT)
            dof_mass = np.concatenate([dof_mass, 0.4 * masses * sphere_radius**2])
            nq = len(dof_mass)
        arrays = KernelArrays(
            inv_mass=1.0 / dof_mass,
            pair_i=np.ascontiguousarray(pairs[:, 0]),
            pair_j=np.ascontiguousarray(pairs[:, 1]),
            pair_rest=np.ascontiguousarray(rest),
            pair_reach=reach,
            pair_k=k_pair,
            pair_c=c_pair,
            wall_bead=wall_bead,
            wall_normal=wall_normal,
            wall_gap=wall_gap,
            wall_radius=wall_radius,
            wall_k=k_wall,
            wall_c=c_wall,
            mwall_dof=np.array([w.dof for w in walls], dtype=_INT),
            mwall_bead=mwall_bead,
            mwall_normal=np.array([w.normal for w in walls], dtype=float).reshape(-1, 2),
            mwall_gap=np.array([w.gap for w in self._walls], dtype=float),
            mwall_radius=radius[[w.bead for w in walls]],
            mwall_k=_wall_values(self.wall_law.coefficient, mwall_bead, radius, mats, mwall_mats),
            mwall_c=c_mwall,
            pair_t=np.ascontiguousarray(t_pair, dtype=float),
            wall_t=np.ascontiguousarray(t_wall, dtype=float),
            mwall_t=np.ascontiguousarray(t_mwall, dtype=float),
            sphere_radius=sphere_radius.astype(float) if len(rot_dof) else np.zeros(0),
            rot_dof=rot_dof,
            calls=np.zeros(2, dtype=_INT),
            pair_chunks=pair_chunks(pairs[:, 0], pairs[:, 1], _threads(self.parallel)),
        )
        if kernels is None:
            kernels = compile_kernels(
                self.pair_law.functions(),
                self.wall_law.functions(),
                pair_damping,
                wall_damping,
                pair_friction,
                wall_friction,
            )
        if len(arrays.pair_chunks) > 2:
            kernels = kernels.parallel()
        u0, callbacks = _motion(strikers, walls, nq, g.radius, kernels)
        return System(
            geometry=g,
            bead_materials=mats,
            wall_material=self.wall_material,
            pair_law=self.pair_law,
            wall_law=self.wall_law,
            precompression=self.precompression,
            pair_tangential=self.pair_tangential if pair_friction is not None else None,
            wall_tangential=self.wall_tangential if wall_friction is not None else None,
            strikers=tuple(strikers),
            moving_walls=tuple(walls),
            removed_sites=g0.sites[~keep].copy(),
            removed_radii=g0.bead_radii[~keep],
            sphere_sites=sphere_sites,
            sphere_radius=sphere_radius,
            masses=dof_mass,
            wall_index=wall_index,
            arrays=arrays,
            kernels=kernels,
            u0=u0,
            callbacks=tuple(callbacks),
        )

    def _balancing_wall_overlap(self, k_pair: np.ndarray, k_wall: np.ndarray) -> float:
        """Wall overlap that balances an edge bead pressed by two neighbours at 60° (docs/model.md).

        Solves F_wall(δ_w) = √3·F_pair(δ0) with the laws' own force functions; for Hertz this is
        δ_w = (√3·A/B)^(2/3)·δ0.
        """
        delta0 = self.precompression * self.geometry.radius
        a = float(np.median(k_pair))
        b = float(np.median(k_wall))
        target = np.sqrt(3.0) * self.pair_law.force(delta0, a)

        def gap(dw: float) -> float:
            return self.wall_law.force(dw, b) - target

        hi = delta0
        while gap(hi) < 0:
            hi *= 2.0
        return brentq(gap, 0.0 + 1e-300, hi, xtol=1e-18, rtol=1e-14)


def _classes(radii: np.ndarray, mats: Sequence[Material]) -> tuple[np.ndarray, list, list]:
    """Each sphere's class (an index, (n,)), and per class its material and radius (m):
    spheres of equal materials and equal radii share a class. Materials are told apart by
    object first (a crystal holds a few material objects, each many times), then by
    equality."""
    ids = np.fromiter(map(id, mats), dtype=np.int64, count=len(mats))
    _, first, by_object = np.unique(ids, return_index=True, return_inverse=True)
    code: dict[Material, int] = {}
    codes = np.array([code.setdefault(mats[f], len(code)) for f in first.tolist()], dtype=_INT)
    sizes, by_size = np.unique(radii, return_inverse=True)
    key = codes[by_object.reshape(-1)] * len(sizes) + by_size.reshape(-1)
    kinds, cls = np.unique(key, return_inverse=True)
    table = list(code)
    materials = [table[k] for k in (kinds // len(sizes)).tolist()]
    return cls.reshape(-1), materials, sizes[kinds % len(sizes)].tolist()


def _classes_of(
    index: np.ndarray, radii: np.ndarray, mats: Sequence[Material]
) -> tuple[np.ndarray, list, list]:
    """As :func:`_classes`, the classes of the spheres ``index`` (an int array of any shape):
    with fewer indices than spheres (the strikers' contacts, the walls' beads), only those
    spheres are looked at."""
    if index.size >= len(radii):
        cls, mat, r = _classes(radii, mats)
        return cls[index], mat, r
    used, local = np.unique(index, return_inverse=True)
    cls, mat, r = _classes(radii[used], [mats[i] for i in used.tolist()])
    return cls[local.reshape(index.shape)], mat, r


def _pair_values(fn, pairs: np.ndarray, radii: np.ndarray, mats: Sequence[Material]) -> np.ndarray:
    """``fn(mat_i, r_i, mat_j, r_j)`` for every pair (i, j) of ``pairs`` (P, 2) of spheres of
    radii ``radii`` (m) and materials ``mats``, as a float array (P,): a pair law's
    coefficient, or any function of the same signature. ``fn`` is called once per distinct
    (material, radius, material, radius), so a crystal of one radius calls it once per couple
    of materials (a radius spread: about once per contact)."""
    if not len(pairs):
        return np.zeros(0)
    cls, mat, r = _classes_of(pairs, radii, mats)
    n = len(mat)
    distinct, index = np.unique(cls[:, 0] * n + cls[:, 1], return_inverse=True)
    ci, cj = (distinct // n).tolist(), (distinct % n).tolist()
    values = [fn(mat[i], r[i], mat[j], r[j]) for i, j in zip(ci, cj, strict=True)]
    return np.array(values, dtype=float)[index.reshape(-1)]


def _wall_values(
    fn, beads: np.ndarray, radii: np.ndarray, mats: Sequence[Material], walls: Sequence[Material]
) -> np.ndarray:
    """``fn(mat_bead, r_bead, mat_wall)`` for every bead–wall contact of ``beads`` (W,), the
    bead of radius ``radii[b]`` (m) and material ``mats[b]``, the wall of material ``walls[k]``
    (one per contact, or one for all), as a float array (W,): a wall law's coefficient, or any
    function of the same signature, called once per distinct (material, radius, material)."""
    if not len(beads):
        return np.zeros(0)
    cls, mat, r = _classes_of(beads, radii, mats)
    wall_code: dict[Material, int] = {}
    walls = list(walls) * (len(beads) if len(walls) == 1 else 1)
    wcls = np.array([wall_code.setdefault(w, len(wall_code)) for w in walls], dtype=_INT)
    table, n = list(wall_code), len(wall_code)
    distinct, index = np.unique(cls * n + wcls, return_inverse=True)
    ci, cw = (distinct // n).tolist(), (distinct % n).tolist()
    values = [fn(mat[i], r[i], table[w]) for i, w in zip(ci, cw, strict=True)]
    return np.array(values, dtype=float)[index.reshape(-1)]


def _dissipation(law, groups: list) -> tuple[list[np.ndarray], tuple | None]:
    """A normal law's dissipative coefficients over each group of contacts (``groups``: one
    function per group, giving a coefficient function's values over its contacts) and its
    compiled damping functions; empty arrays and None for a conservative law, or one whose
    coefficients are all 0."""
    none = [np.zeros(0) for _ in groups]
    if not law.dissipative:
        return none, None
    c = [values(law.damping_coefficient) for values in groups]
    if not any(np.any(x != 0.0) for x in c):
        return none, None
    return c, law.damping_functions()


def _friction(law, groups: list) -> tuple[list[np.ndarray], tuple | None]:
    """A tangential law's (C, 2) coefficients over each group of contacts (as for
    :func:`_dissipation`) and its compiled functions; empty arrays and None without a law, or
    with one its coefficients make frictionless."""
    none = [np.zeros((0, 2)) for _ in groups]
    if law is None:
        return none, None
    t = [values(law.coefficients).reshape(-1, 2) for values in groups]
    if law.frictionless(np.vstack(t)):
        return none, None
    return t, law.functions()


def _sphere_masses(radii: np.ndarray, mats: Sequence[Material]) -> np.ndarray:
    """Each sphere's mass (kg), ``mats[i].sphere_mass(radii[i])``, computed once per distinct
    (material, radius)."""
    if not len(radii):
        return np.zeros(0)
    cls, mat, r = _classes(radii, mats)
    return np.array([m.sphere_mass(x) for m, x in zip(mat, r, strict=True)], dtype=float)[cls]


def _unit_vector(v, what: str) -> tuple[float, float]:
    d = np.asarray(v, dtype=float)
    if d.shape != (2,) or abs(np.hypot(*d) - 1.0) > 1e-9:
        raise ValueError(f"{what} {v} is not a unit vector")
    return (float(d[0]), float(d[1]))


def _without(g: Geometry, keep: np.ndarray, new_index: np.ndarray) -> Geometry:
    """``g`` with the beads not in ``keep`` taken out and every index renumbered."""
    if keep.all():
        return g
    edges = {
        name: Edge(tuple(int(new_index[b]) for b in e.beads if keep[b]), e.normal)
        for name, e in g.edges.items()
    }
    corners = {
        name: Corner(int(new_index[c.bead]), c.direction)
        for name, c in g.corners.items()
        if keep[c.bead]
    }
    radii = None if g.radii is None else g.bead_radii[keep]
    return Geometry(g.basin, g.sites[keep], g.radius, list(g.walls), edges, corners, radii)


def _motion(strikers, walls, nq: int, radius: float, kernels: Kernels) -> tuple[np.ndarray, tuple]:
    """The initial state (the strikers that start at t = 0 and the moving walls at their v0,
    everything else at rest, no work dissipated) and the callbacks that start the later
    strikers (waiting one bead ``radius`` further back) and freeze the moving walls."""
    u0 = np.zeros(2 * nq + kernels.n_work)  # [q, dq/dt, work components]
    for s in strikers:
        if s.at == 0:
            u0[nq + 2 * s.sphere : nq + 2 * s.sphere + 2] = s.v0 * np.asarray(s.direction)
    for w in walls:
        u0[nq + w.dof] = w.v0
    callbacks = [_start_striker(s, nq, radius) for s in strikers if s.at > 0]
    if walls:
        callbacks.append(_freeze_walls(walls, nq, kernels))
    return u0, tuple(callbacks)


def _start_striker(s: StrikerBody, nq: int, park: float) -> PresetTimeCallback:
    """At ``s.at``: move the waiting striker (``park`` m behind its touching position) against
    its target's current position, moving at v0."""
    a, b = 2 * s.sphere, 2 * s.target
    eta = np.asarray(s.direction)

    def start(integ) -> None:
        integ.u[a : a + 2] = integ.u[b : b + 2] + park * eta  # touching, zero overlap
        integ.u[nq + a : nq + a + 2] = s.v0 * eta
        integ.info["striker"] = s.sphere

    return PresetTimeCallback((s.at,), start, name="strike")


@dataclass(frozen=True)
class KernelFunction(ODEFunction):
    """The :class:`~granplug.ode.ODEFunction` of a crystal: ``f``, ``jvp`` and ``native`` are
    those of ``kernels``. It pickles as ``kernels`` (their law functions' names, see
    :class:`~granplug.physics.kernels.Kernels`) plus ``jac`` and ``jac_prototype``: another
    process (a Dask worker) loads the compiled kernels and their CVODE callbacks from the disk
    cache, once, instead of receiving numba's functions and compiling them again in memory."""

    kernels: Kernels | None = field(default=None, repr=False, compare=False)

    def second_order(self, p) -> tuple[int, bool]:
        """``(nq, velocity_dependent)`` for the solvers of second-order problems
        (``verlet``, ``symplectic4``): the state is ``[q, dq/dt, works...]`` with ``nq``
        coordinates (``p``'s inverse masses), and the accelerations depend on the velocities
        when a law is dissipative or tangential (the state then also holds their work)."""
        k = self.kernels
        dependent = k is None or k.n_work > 0
        return int(np.asarray(p.inv_mass).shape[0]), bool(dependent)

    def __reduce__(self):
        k = self.kernels
        mine = (self.f, self.jvp, self.pack, self.native)
        own = k is not None and all(
            a is b for a, b in zip(mine, (k.rhs, k.jvp, pack, k.cvode), strict=True)
        )
        if not own:  # its functions replaced (dataclasses.replace): pickled field by field
            return _function_of_fields, ({x.name: getattr(self, x.name) for x in fields(self)},)
        return _kernel_function, (k, self.jac, self.jac_prototype)


def _kernel_function(kernels: Kernels, jac=None, jac_prototype=None) -> KernelFunction:
    return KernelFunction(
        kernels.rhs,
        kernels.jvp,
        pack=pack,
        jac=jac,
        jac_prototype=jac_prototype,
        native=kernels.cvode,
        kernels=kernels,
    )


def _function_of_fields(values: dict) -> KernelFunction:
    return KernelFunction(**values)


@dataclass(frozen=True)
class _FreezeCondition:
    """The moving walls' freeze conditions compiled with ``kernels`` (a
    :class:`granplug.ode.native.Condition` by its fields ``cfunc`` and ``params_type``), which
    pickles as those kernels, so another process gets the compiled conditions too."""

    kernels: Kernels

    @property
    def cfunc(self):
        return self.kernels.cvode.roots

    @property
    def params_type(self):
        return self.kernels.cvode.params_type

    @property
    def g(self):
        """The same conditions as a numba function ``g(t, u, out, p)`` (p the packed kernel
        data), for the integrators that locate events on their own interpolant
        (:mod:`granplug.ode.rk`)."""
        return freeze_conditions


def _freeze_walls(walls: tuple | list, nq: int, kernels: Kernels) -> VectorContinuousCallback:
    """Each moving wall freezes where its displacement comes back to 0 moving inwards. The
    conditions are also compiled (``kernels.cvode.roots``, over the kernel data's moving-wall
    coordinates, which are these walls' in this order), for CVODE's root finding."""
    dofs = np.array([w.dof for w in walls], dtype=_INT)

    def condition(out, t, u, p) -> None:
        # a frozen wall (infinite mass) reports a constant, so it never fires again
        out[:] = np.where(p.inv_mass[dofs] > 0.0, u[dofs], 1.0)

    def freeze(integ, k: int) -> None:
        w = walls[k]
        v = float(integ.u[nq + w.dof])
        integ.info.update(wall=k, velocity=v, kinetic_energy=0.5 * w.mass * v * v)
        integ.u[w.dof] = 0.0
        integ.u[nq + w.dof] = 0.0
        integ.p.inv_mass[w.dof] = 0.0

    compiled = _FreezeCondition(kernels) if kernels.cvode is not None else None
    return VectorContinuousCallback(
        condition, freeze, len(walls), direction=-1, name="freeze", native=compiled
    )


def _wall_contacts(g: Geometry, grid: NeighbourGrid | None = None) -> tuple[np.ndarray, ...]:
    """(bead, unit normal, wall index, centre-to-line distance in m) of every bead–wall
    potential contact at t = 0: a bead whose centre lies on the side the normal points to, one
    radius from the wall's line or up to the skin (:data:`CONTACT_SKIN` × its radius) further,
    and projects onto the segment. Each wall only looks at the beads near its segment (a grid
    query of ``grid``), so the cost is linear in the beads."""
    radii = g.bead_radii
    big = float(radii.max()) if len(radii) else g.radius
    if grid is None:
        grid = NeighbourGrid(g.sites, contact_reach(radii) if len(radii) else g.radius)
    beads, normals, index, dists = [], [], [], []
    for w, wall in enumerate(g.walls):
        p0 = np.asarray(wall.start, dtype=float)
        p1 = np.asarray(wall.end, dtype=float)
        nrm = np.asarray(wall.normal, dtype=float)
        t_axis = p1 - p0
        length = float(np.hypot(*t_axis))
        t_axis = t_axis / length
        near = grid.ball(0.5 * (p0 + p1), 0.5 * length + 2 * big).astype(_INT, copy=False)
        r = radii[near]
        tol = TOUCH * r
        rel = g.sites[near] - p0
        dist = rel @ nrm
        along = rel @ t_axis
        on = (dist - r > -tol) & (dist - r < CONTACT_SKIN * r + tol)
        on &= (along > -tol) & (along < length + tol)
        beads.extend(near[on].tolist())
        dists.extend(dist[on].tolist())
        normals.extend([nrm] * int(on.sum()))
        index.extend([w] * int(on.sum()))
    return (
        np.asarray(beads, dtype=_INT),
        np.asarray(normals, dtype=float).reshape(-1, 2),
        np.asarray(index, dtype=_INT),
        np.asarray(dists, dtype=float),
    )


@dataclass(frozen=True, eq=False)
class CrystalScales:
    """What a crystal's wave scales and default tolerances depend on (:meth:`System.scales`,
    :meth:`System.default_atol`, :meth:`System.wave_fraction`), and nothing else: the
    strikers' and moving walls' speeds (m/s), a bead's mass (kg), the median pair-law
    coefficient, the precompression overlap and bead radius (m), the pair law, the bead sites
    and the struck beads, the coordinate count ``nq`` and the sphere coordinates ``spheres``.
    An ODE problem's ``tolerances`` holds this (a few kB pickled), not the whole System."""

    speeds: tuple
    mass: float
    k: float
    delta0: float
    radius: float
    pair_law: PairLaw
    sites: np.ndarray
    sources: tuple
    nq: int
    spheres: int
    n_work: int = 0
    n_rot: int = 0

    def energy(self, v0: float | None = None) -> float:
        """The energy scale, J: ½ μ v² of two colliding beads (μ = M/2, v from :meth:`scales`),
        what the dissipated work's absolute tolerance is a fraction of."""
        v = self.scales(v0)[1]
        return 0.25 * self.mass * v * v

    def scales(self, v0: float | None = None) -> tuple[float, float]:
        """As :meth:`System.scales`."""
        v = max(self.speeds, default=0.0)
        if v0 is not None:
            v = float(v0)
        mass, k, delta0 = self.mass, self.k, self.delta0
        if v == 0.0:
            # a precompressed crystal at rest: velocity of the energy stored in one contact
            e = float(self.pair_law.potential(delta0, k)) if delta0 > 0 else 0.0
            v = np.sqrt(2.0 * e / mass) if e > 0 else 1e-3
        energy = 0.25 * mass * v * v  # ½ μ v², μ = M/2
        hi = self.radius
        if not self.pair_law.potential(hi, k) >= energy:  # NaN k: no contact at all
            # a law too soft to stop the strike within a radius: the radius is the scale
            return max(hi, delta0), float(v)
        delta = brentq(
            lambda d: self.pair_law.potential(d, k) - energy, 0.0, hi, xtol=1e-20, rtol=1e-12
        )  # granplug's own: scipy's steps, without importing scipy
        return max(delta, delta0), float(v)

    def default_atol(
        self, rtol: float, scale: float = DEFAULT_ATOL_SCALE, v0: float | None = None
    ) -> np.ndarray:
        """As :meth:`System.default_atol`."""
        dq, dv = self.scales(v0)
        nq = self.nq
        atol = np.empty(2 * nq + self.n_work)
        atol[:nq] = rtol * dq * scale
        atol[nq : 2 * nq] = rtol * dv * scale
        if self.n_rot:  # the angles and spins: the displacement and velocity over a radius
            atol[nq - self.n_rot : nq] = rtol * dq / self.radius * scale
            atol[2 * nq - self.n_rot : 2 * nq] = rtol * dv / self.radius * scale
        atol[2 * nq :] = rtol * self.energy(v0) * scale
        return atol

    def wave_fraction(self, duration: float, v0: float | None = None) -> float:
        """As :meth:`System.wave_fraction`."""
        sources = list(self.sources)
        dq, v = self.scales(v0)
        if not sources or not dq > 0:  # no source, or a strike too weak to have a scale
            return 1.0
        reach = 2.0 * self.radius * v / dq * duration
        grid = NeighbourGrid(self.sites, 2.0 * self.radius)
        reached = np.zeros(len(self.sites), dtype=bool)
        for s in sources:
            reached[grid.ball(self.sites[s], reach)] = True
        count = int(reached.sum())
        return min(1.0, max(count, 1) / len(self.sites))

    def tolerances(
        self, rtol: float, atol_scale: float, local_error: bool, prob: ODEProblem
    ) -> dict:
        """The default tolerances of ``prob`` (see :meth:`System.ode_problem`), for its span
        and its strike speed: the fastest initial speed of ``prob.u0``, when it differs from the
        system's own (a v0 changed in ``u0``; a delayed strike, at rest in ``u0``, keeps the
        system's v0)."""
        t0, t1 = prob.tspan
        rates = prob.u0[self.nq : 2 * self.nq - self.n_rot]  # no spins: they are no speeds
        spheres = self.spheres  # (x, y) of beads and strikers, then wall dofs
        speeds = np.concatenate(
            [np.hypot(*rates[:spheres].reshape(-1, 2).T), np.abs(rates[spheres:])]
        )
        v = float(np.max(speeds, initial=0.0))
        own = self.scales()[1]
        v0 = v if v > 0 and not np.isclose(v, own, rtol=1e-12, atol=0.0) else None
        factor = np.sqrt(self.wave_fraction(t1 - t0, v0)) if local_error else 1.0
        return {"rtol": rtol * factor, "atol": self.default_atol(rtol, atol_scale, v0) * factor}


@dataclass
class System:
    """An assembled crystal: its bodies, the packed kernel arrays, compiled kernels and the
    initial state ``u0`` (displacements then velocities, all zero but the strikers')."""

    geometry: Geometry
    bead_materials: list[Material]
    wall_material: Material
    pair_law: PairLaw
    wall_law: WallLaw
    precompression: float
    strikers: tuple[StrikerBody, ...]
    sphere_sites: np.ndarray
    sphere_radius: np.ndarray
    masses: np.ndarray
    wall_index: np.ndarray
    arrays: KernelArrays
    kernels: Kernels
    u0: np.ndarray
    moving_walls: tuple[MovingWall, ...] = ()
    removed_sites: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    callbacks: tuple = ()
    pair_tangential: PairTangentialLaw | None = None
    wall_tangential: WallTangentialLaw | None = None
    regions: tuple = ()  # the Regions the bead materials came from, in order (for pictures)
    removed_radii: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def n_beads(self) -> int:
        return self.geometry.n_beads

    def __repr__(self) -> str:
        """One line: the basin, its beads and their materials, the contacts, strikers and
        laws, never the arrays (``System(hexagon, 331 beads of steel, R = 0.009025 m, ...)``)."""
        g = self.geometry
        materials = "/".join(dict.fromkeys(m.name for m in self.bead_materials))
        size = f"R = {g.radius:.6g} m"
        if g.radii is not None:
            radii = g.bead_radii
            size = f"R = {radii.min():.6g} to {radii.max():.6g} m"
        parts = [g.basin, f"{self.n_beads} beads of {materials}", size]
        parts.append(f"{self.n_contacts} contacts, {self.n_wall_contacts} wall contacts")
        n = len(self.strikers)
        if n:
            speeds = sorted({float(s.v0) for s in self.strikers})
            v0 = " m/s, ".join(f"{v:.6g}" for v in speeds)
            parts.append(f"{n} striker{'s' if n > 1 else ''} at {v0} m/s")
        if self.moving_walls:
            parts.append(f"{len(self.moving_walls)} moving walls")
        laws = [self.pair_law, self.wall_law, self.pair_tangential, self.wall_tangential]
        names = [getattr(law, "name", type(law).__name__) for law in laws if law is not None]
        parts.append(f"laws {' + '.join(names)}")
        if self.precompression:
            parts.append(f"precompression {self.precompression:.6g} N")
        parts.append(f"state of {self.u0.size}")
        return f"System({', '.join(parts)})"

    def with_strikers(self, v0: float | Sequence[float]) -> System:
        """This crystal struck at other speeds, without building or compiling it again:
        ``v0`` (m/s, ≥ 0) one number for every exterior striker and every moving wall (an
        interior striker's six walls), or one number per exterior striker, in the order of
        :attr:`strikers` (the moving walls keep theirs). The initial state, the delayed
        strikes and the default tolerances of :meth:`ode_problem` follow the new speeds."""
        n = len(self.strikers)
        if np.ndim(v0) == 0:
            speeds, wall_v0 = [float(v0)] * n, float(v0)
        else:
            speeds, wall_v0 = [float(x) for x in v0], None
            if len(speeds) != n:
                raise ValueError(
                    f"with_strikers: {len(speeds)} speeds for the {n} strikers of this system"
                )
        for x in [*speeds, *([wall_v0] if wall_v0 is not None else [])]:
            if not (math.isfinite(x) and x >= 0):
                raise ValueError(f"with_strikers: v0 must be a finite speed ≥ 0 (m/s), not {x}")
        if not n and not (self.moving_walls and wall_v0 is not None):
            raise ValueError("with_strikers: this system has no striker to launch")
        strikers = tuple(replace(s, v0=x) for s, x in zip(self.strikers, speeds, strict=True))
        walls = tuple(
            replace(w, v0=wall_v0) if wall_v0 is not None else w for w in self.moving_walls
        )
        u0, callbacks = _motion(strikers, walls, self.nq, self.geometry.radius, self.kernels)
        return replace(self, strikers=strikers, moving_walls=walls, u0=u0, callbacks=callbacks)

    @cached_property
    def data(self) -> KernelData:
        """:attr:`arrays` packed for the kernels (``self.kernels.rhs(t, y, dy, self.data)``)."""
        return pack(self.arrays)

    @property
    def nq(self) -> int:
        """Number of generalised coordinates (the state has twice as many, plus
        :attr:`n_work`)."""
        return len(self.arrays.inv_mass)

    @property
    def n_work(self) -> int:
        """Components at the end of the state after the velocities: the work done by the
        normal laws' dissipative forces (J) when one is dissipative, then the work of the
        friction forces (J) when the crystal has friction; 0 to 2."""
        return self.kernels.n_work

    @property
    def dissipative(self) -> bool:
        """Whether a contact law of this crystal (normal or tangential) takes energy out of
        the motion."""
        return self.kernels.n_work > 0

    @property
    def n_rot(self) -> int:
        """Angles among the coordinates: one per sphere (beads, then exterior strikers) when
        the crystal has friction, else 0. Sphere s's angle is ``q[arrays.rot_dof[s]]``."""
        return len(self.arrays.rot_dof)

    def angle(self, u: np.ndarray) -> np.ndarray:
        """Bead angles (…, N) in rad (counter-clockwise), a view into ``u``; zeros (a new
        array) for a frictionless crystal, whose beads do not turn."""
        if not self.n_rot:
            return np.zeros((*u.shape[:-1], self.n_beads))
        start = int(self.arrays.rot_dof[0])
        return u[..., start : start + self.n_beads]

    def angular_velocity(self, u: np.ndarray) -> np.ndarray:
        """Bead angular velocities (…, N) in rad/s (counter-clockwise), a view into ``u``;
        zeros for a frictionless crystal."""
        if not self.n_rot:
            return np.zeros((*u.shape[:-1], self.n_beads))
        start = self.nq + int(self.arrays.rot_dof[0])
        return u[..., start : start + self.n_beads]

    def rotational_energy(self, u: np.ndarray) -> np.ndarray | float:
        """½ Σ I ω² over every sphere (beads and exterior strikers), J; 0 without friction."""
        if not self.n_rot:
            return np.zeros(u.shape[:-1]) if u.ndim > 1 else 0.0
        start = int(self.arrays.rot_dof[0])
        inertia = np.ascontiguousarray(self.masses[start : start + self.n_rot])
        return _kinetic(u, self.nq + start, inertia)

    def friction_work(self, u: np.ndarray) -> np.ndarray | float:
        """Work the friction forces have taken out of the motion since t = 0 (J; ≥ 0), part of
        :meth:`dissipated_energy`; 0 without friction."""
        if not self.kernels.tangential:
            return np.zeros(u.shape[:-1]) if u.ndim > 1 else 0.0
        w = u[..., 2 * self.nq + self.n_work - 1]
        return float(w) if u.ndim == 1 else w

    @property
    def n_contacts(self) -> int:
        """Bead–bead contacts, striker contacts included."""
        return len(self.arrays.pair_i)

    @property
    def n_wall_contacts(self) -> int:
        return len(self.arrays.wall_bead)

    # --- reading a state vector ------------------------------------------------------------
    def displacement(self, u: np.ndarray) -> np.ndarray:
        """Bead displacements (..., N, 2) in m, a view into ``u`` (one state or a (T, n) stack)."""
        return u[..., : 2 * self.n_beads].reshape(*u.shape[:-1], self.n_beads, 2)

    def velocity(self, u: np.ndarray) -> np.ndarray:
        """Bead velocities (..., N, 2) in m/s, a view into ``u``."""
        nq = self.nq
        return u[..., nq : nq + 2 * self.n_beads].reshape(*u.shape[:-1], self.n_beads, 2)

    def speed(self, u: np.ndarray) -> np.ndarray:
        """|v| per bead (..., N), m/s."""
        v = self.velocity(u)
        return np.hypot(v[..., 0], v[..., 1])

    def kinetic_energy(self, u: np.ndarray) -> np.ndarray | float:
        """½ Σ M|v|² over the beads of the basin (strikers excluded, as in the paper), J."""
        return _kinetic(u, self.nq, self._bead_masses)

    @cached_property
    def _bead_masses(self) -> np.ndarray:
        return np.ascontiguousarray(self.masses[: 2 * self.n_beads])

    def dissipated_energy(self, u: np.ndarray) -> np.ndarray | float:
        """Work the dissipative forces (normal and friction) have taken out of the motion since
        t = 0 (J; ≥ 0), of ``u`` (n,) or (..., n): the state's work components, 0 without.
        The energy ledger is ``total_energy(u) + dissipated_energy(u)`` = the initial
        energy."""
        if not self.n_work:
            return np.zeros(u.shape[:-1]) if u.ndim > 1 else 0.0
        start = 2 * self.nq
        if self.n_work == 1:
            w = u[..., start]
        else:
            w = u[..., start] + u[..., start + 1]
        return float(w) if u.ndim == 1 else w

    def total_energy(self, u: np.ndarray) -> np.ndarray | float:
        """Kinetic energy of every body plus the elastic energy of every contact, J (the
        mechanical energy; a dissipative law's work is :meth:`dissipated_energy`)."""
        nq = self.nq
        ke = _kinetic(u, nq, np.ascontiguousarray(self.masses))
        if u.ndim == 1:
            return ke + self.kernels.potential(u[:nq], self.data)
        stack = np.ascontiguousarray(u.reshape(-1, u.shape[-1]))
        pe = np.empty(len(stack))
        self.kernels.potentials(stack, nq, pe, self.data)  # one compiled loop over the rows
        return ke + pe.reshape(u.shape[:-1])

    # --- the ODE problem ------------------------------------------------------------------
    def _scales(self) -> CrystalScales:
        """What this crystal's scales and tolerances depend on (made each time: a System's
        fields may be changed in place)."""
        sources = [s.target for s in self.strikers] + [w.bead for w in self.moving_walls]
        # the pair law sets the scales; a crystal with no bead pair (one bead on a wall)
        # takes its wall law's
        law, ks = self.pair_law, self.arrays.pair_k[self.arrays.pair_k > 0]
        if not len(ks):
            law, ks = self.wall_law, self.arrays.wall_k[self.arrays.wall_k > 0]
        return CrystalScales(
            speeds=tuple([s.v0 for s in self.strikers] + [w.v0 for w in self.moving_walls]),
            mass=self.masses[0],
            k=float(np.median(ks)) if len(ks) else float("nan"),
            delta0=self.precompression * self.geometry.radius,
            radius=self.geometry.radius,
            pair_law=law,
            sites=self.geometry.sites,
            sources=tuple(sources),
            nq=self.nq,
            spheres=2 * len(self.sphere_sites),
            n_work=self.n_work,
            n_rot=self.n_rot,
        )

    def scales(self, v0: float | None = None) -> tuple[float, float]:
        """Characteristic displacement (m) and velocity (m/s) of this crystal's waves.

        The velocity is the fastest striker's v0 (or ``v0``, m/s, if given); the displacement
        is the overlap at which the pair law stores the kinetic energy ½μv² of two colliding
        beads (for Hertz, (5μv²/4A)^{2/5}), or the precompression overlap if larger.
        """
        return self._scales().scales(v0)

    def default_atol(
        self, rtol: float, scale: float = DEFAULT_ATOL_SCALE, v0: float | None = None
    ) -> np.ndarray:
        """Absolute tolerance per component: ``scale`` × rtol × the characteristic displacement
        for the coordinates, ``scale`` × rtol × the characteristic velocity for their rates
        (see :meth:`scales`) and, with a dissipative law, ``scale`` × rtol × the energy ½μv²
        of two colliding beads for the dissipated work. The default scale 0.1 keeps the
        energy drift of the paper's strike under 1e-4 over 2 ms at rtol 1e-6 (about 4e-5; at
        scale 1 it is several times 1e-4, depending on the sample times). ``v0``: as for
        :meth:`scales`."""
        return self._scales().default_atol(rtol, scale, v0)

    def wave_fraction(self, duration: float, v0: float | None = None) -> float:
        """Fraction of the beads a wave can reach within ``duration`` (s) of its sources.

        A solitary wave runs at about half of 2R·v/δ (v, δ from :meth:`scales`; 2R·v/δ follows
        the v0^(1/5) law and is 783 m/s for the paper's strike, whose front runs at 425 m/s);
        this takes the full 2R·v/δ as a safe bound and counts the beads within that distance
        of the struck beads. Without a localised source (a precompressed crystal at rest) it
        is 1.
        """
        return self._scales().wave_fraction(duration, v0)

    def ode_problem(
        self,
        tspan: tuple[float, float],
        *,
        rtol: float = DEFAULT_RTOL,
        atol_scale: float = DEFAULT_ATOL_SCALE,
        callback=None,
        local_error: bool = True,
    ) -> ODEProblem:
        """The equations of motion as an :class:`~granplug.ode.ODEProblem` with the compiled
        RHS and Jacobian–vector product, a private copy of the kernel arrays as ``p``, the
        system's own callbacks (delayed strikes, freezing walls) plus ``callback``, and
        default tolerances (``rtol`` and :meth:`default_atol`).

        CVODE tests the error in a root-mean-square norm over every component. When the wave
        can only reach a fraction f of a large crystal in ``tspan`` (:meth:`wave_fraction`),
        the errors of the moving beads are diluted by √f in that mean, so with
        ``local_error`` (default) both tolerances are multiplied by √f: the error then stays
        at ``rtol`` per moving bead. For the paper's crystals f = 1 and nothing changes.
        """
        p = KernelArrays(*(np.array(a) for a in self.arrays))
        p.calls[:] = 0
        callbacks = [*self.callbacks, *([callback] if callback is not None else [])]
        # a small object, not this system: the problem pickles without the crystal's arrays
        tolerances = partial(self._scales().tolerances, rtol, atol_scale, local_error)
        prob = ODEProblem(
            _kernel_function(self.kernels),
            self.u0.copy(),
            tspan,
            p,
            callback=CallbackSet(*callbacks) if callbacks else None,
            tolerances=tolerances,
            time_unit=("ms", 1e3),  # its time is in seconds; a progress bar shows ms
        )
        return replace(prob, kwargs=tolerances(prob))

    def rows_from(self, target: int, direction: tuple[float, float]) -> np.ndarray:
        """Row number of every bead counted along ``direction`` from bead ``target``'s row
        (row 1), with row spacing √3R, R the basin's nominal radius (docs/model.md's
        front-speed rows: the lattice's, whatever the beads' own radii)."""
        h = np.sqrt(3.0) * self.geometry.radius
        rel = (self.geometry.sites - self.geometry.sites[target]) @ np.asarray(direction)
        return np.rint(rel / h).astype(_INT) + 1
