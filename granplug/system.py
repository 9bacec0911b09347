"""Assembly: from a basin's geometry, materials, laws and strikers to flat kernel arrays.

:class:`SystemBuilder` is what striker plugins talk to; :class:`System` is the assembled crystal
with its compiled kernels, initial state and the helpers that read a state vector.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.optimize import brentq
from scipy.spatial import cKDTree

from .geometry import Geometry
from .kernels import KernelArrays, KernelData, Kernels, compile_kernels, pack
from .laws import PairLaw, WallLaw
from .materials import Material
from .ode import ODEFunction, ODEProblem

_INT = np.int64
DEFAULT_ATOL_SCALE = 0.1


@dataclass(frozen=True)
class StrikerBody:
    """An exterior striker as built: sphere index, target bead, unit direction, speed (m/s),
    start time (s), radius (m), material and the kind that made it."""

    sphere: int
    target: int
    direction: tuple[float, float]
    v0: float
    at: float
    radius: float
    material: Material
    kind: str


class SystemBuilder:
    """Collects the bodies and contacts of one crystal.

    ``bead_materials`` holds one :class:`Material` per site of ``geometry``; ``precompression``
    is δ0/R for touching bead pairs.
    """

    def __init__(
        self,
        geometry: Geometry,
        bead_materials: list[Material],
        wall_material: Material,
        pair_law: PairLaw,
        wall_law: WallLaw,
        precompression: float = 0.0,
    ):
        if len(bead_materials) != geometry.n_beads:
            raise ValueError("need one material per bead site")
        self.geometry = geometry
        self.bead_materials = list(bead_materials)
        self.wall_material = wall_material
        self.pair_law = pair_law
        self.wall_law = wall_law
        self.precompression = precompression
        self._strikers: list[StrikerBody] = []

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
        (s). Radius and material default to the target's."""
        if not 0 <= target < self.geometry.n_beads:
            raise ValueError(f"striker target {target} is not a bead of this basin")
        d = np.asarray(direction, dtype=float)
        if abs(np.hypot(*d) - 1.0) > 1e-9:
            raise ValueError(f"striker direction {direction} is not a unit vector")
        if at != 0.0:
            raise NotImplementedError("strikers starting at at > 0 are not supported yet")
        body = StrikerBody(
            sphere=self.geometry.n_beads + len(self._strikers),
            target=int(target),
            direction=(float(d[0]), float(d[1])),
            v0=float(v0),
            at=float(at),
            radius=float(radius if radius is not None else self.geometry.radius),
            material=material or self.bead_materials[target],
            kind=kind,
        )
        self._strikers.append(body)
        return body

    def build(self, kernels: Kernels | None = None) -> System:
        """Find the contacts, compute every coefficient and pack the kernel arrays."""
        g = self.geometry
        n = g.n_beads
        radius = np.full(n, g.radius)
        mats = self.bead_materials
        delta0 = self.precompression * g.radius

        # Bead-bead contacts: lattice neighbours touching at t = 0 (tree search, no N×N).
        tree = cKDTree(g.sites)
        pairs = tree.query_pairs(r=2.0 * g.radius * (1.0 + 1e-6), output_type="ndarray")
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))].astype(_INT)
        e = g.sites[pairs[:, 1]] - g.sites[pairs[:, 0]]
        e /= np.linalg.norm(e, axis=1)[:, None]
        reach = radius[pairs[:, 0]] + radius[pairs[:, 1]]
        rest = (reach - delta0)[:, None] * e
        k_pair = self._pair_coefficients(pairs, radius)

        # Bead-wall contacts: beads one radius from a wall's line, over its segment.
        wall_bead, wall_normal, wall_index = _wall_contacts(g)
        k_wall = np.array(
            [self.wall_law.coefficient(mats[b], g.radius, self.wall_material) for b in wall_bead]
        )
        wall_overlap = self._balancing_wall_overlap(k_pair, k_wall) if delta0 > 0 else 0.0
        wall_gap = np.full(len(wall_bead), g.radius) - wall_overlap

        # Strikers: extra spheres in contact with their target only.
        s_sites = [
            np.asarray(g.sites[s.target]) - (s.radius + g.radius) * np.asarray(s.direction)
            for s in self._strikers
        ]
        sphere_sites = np.vstack([g.sites, *s_sites]) if s_sites else g.sites.copy()
        sphere_radius = np.concatenate([radius, [s.radius for s in self._strikers]])
        if self._strikers:
            sp = np.array([[s.sphere, s.target] for s in self._strikers], dtype=_INT)
            s_reach = np.array([s.radius + g.radius for s in self._strikers])
            s_rest = s_reach[:, None] * np.array([s.direction for s in self._strikers])
            s_k = np.array(
                [
                    self.pair_law.coefficient(s.material, s.radius, mats[s.target], g.radius)
                    for s in self._strikers
                ]
            )
            pairs = np.vstack([pairs, sp])
            rest = np.vstack([rest, s_rest])
            reach = np.concatenate([reach, s_reach])
            k_pair = np.concatenate([k_pair, s_k])

        n_spheres = len(sphere_sites)
        masses = np.array(
            [m.sphere_mass(g.radius) for m in mats]
            + [s.material.sphere_mass(s.radius) for s in self._strikers]
        )
        inv_mass = np.repeat(1.0 / masses, 2)
        nq = 2 * n_spheres
        empty_i = np.zeros(0, dtype=_INT)
        empty_f = np.zeros(0)
        arrays = KernelArrays(
            inv_mass=inv_mass,
            pair_i=np.ascontiguousarray(pairs[:, 0]),
            pair_j=np.ascontiguousarray(pairs[:, 1]),
            pair_rest=np.ascontiguousarray(rest),
            pair_reach=reach,
            pair_k=k_pair,
            wall_bead=wall_bead,
            wall_normal=wall_normal,
            wall_gap=wall_gap,
            wall_radius=np.full(len(wall_bead), g.radius),
            wall_k=k_wall,
            mwall_dof=empty_i,
            mwall_bead=empty_i,
            mwall_normal=np.zeros((0, 2)),
            mwall_gap=empty_f,
            mwall_radius=empty_f,
            mwall_k=empty_f,
            calls=np.zeros(2, dtype=_INT),
        )
        u0 = np.zeros(2 * nq)
        for s in self._strikers:
            u0[nq + 2 * s.sphere : nq + 2 * s.sphere + 2] = s.v0 * np.asarray(s.direction)
        if kernels is None:
            kernels = compile_kernels(self.pair_law.functions(), self.wall_law.functions())
        return System(
            geometry=g,
            bead_materials=mats,
            wall_material=self.wall_material,
            pair_law=self.pair_law,
            wall_law=self.wall_law,
            precompression=self.precompression,
            strikers=tuple(self._strikers),
            sphere_sites=sphere_sites,
            sphere_radius=sphere_radius,
            masses=np.repeat(masses, 2),
            wall_index=wall_index,
            arrays=arrays,
            kernels=kernels,
            u0=u0,
        )

    def _pair_coefficients(self, pairs: np.ndarray, radius: np.ndarray) -> np.ndarray:
        mats = self.bead_materials
        # One coefficient per distinct (material, material) couple: all beads share one radius.
        cache: dict[tuple[str, str], float] = {}
        out = np.empty(len(pairs))
        for c, (i, j) in enumerate(pairs):
            key = (mats[i].name, mats[j].name)
            if key not in cache:
                cache[key] = self.pair_law.coefficient(mats[i], radius[i], mats[j], radius[j])
            out[c] = cache[key]
        return out

    def _balancing_wall_overlap(self, k_pair: np.ndarray, k_wall: np.ndarray) -> float:
        """Wall overlap that balances an edge bead pressed by two neighbours at 60° (MODEL.md).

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


def _wall_contacts(g: Geometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(bead, unit normal, wall index) of every bead touching a wall at t = 0."""
    tol = 1e-6 * g.radius
    beads, normals, index = [], [], []
    for w, wall in enumerate(g.walls):
        p0 = np.asarray(wall.start, dtype=float)
        p1 = np.asarray(wall.end, dtype=float)
        nrm = np.asarray(wall.normal, dtype=float)
        t_axis = p1 - p0
        length = float(np.hypot(*t_axis))
        t_axis = t_axis / length
        rel = g.sites - p0
        dist = rel @ nrm
        along = rel @ t_axis
        hit = np.nonzero(
            (np.abs(dist - g.radius) < tol) & (along > -tol) & (along < length + tol)
        )[0]
        beads.extend(hit.tolist())
        normals.extend([nrm] * len(hit))
        index.extend([w] * len(hit))
    return (
        np.asarray(beads, dtype=_INT),
        np.asarray(normals, dtype=float).reshape(-1, 2),
        np.asarray(index, dtype=_INT),
    )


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

    @property
    def n_beads(self) -> int:
        return self.geometry.n_beads

    @cached_property
    def data(self) -> KernelData:
        """:attr:`arrays` packed for the kernels (``self.kernels.rhs(t, y, dy, self.data)``)."""
        return pack(self.arrays)

    @property
    def nq(self) -> int:
        """Number of generalised coordinates (the state has twice as many)."""
        return len(self.arrays.inv_mass)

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
        nb2 = 2 * self.n_beads
        v = u[..., self.nq : self.nq + nb2]
        return 0.5 * (v * v) @ self.masses[:nb2]

    def total_energy(self, u: np.ndarray) -> np.ndarray | float:
        """Kinetic energy of every body plus the elastic energy of every contact, J."""
        nq = self.nq
        ke = 0.5 * (u[..., nq:] ** 2) @ self.masses
        if u.ndim == 1:
            return float(ke) + self.kernels.potential(u[:nq], self.data)
        pe = np.array([self.kernels.potential(row[:nq], self.data) for row in u])
        return ke + pe

    # --- the ODE problem ------------------------------------------------------------------
    def scales(self) -> tuple[float, float]:
        """Characteristic displacement (m) and velocity (m/s) of this crystal's waves.

        The velocity is the fastest striker's v0; the displacement is the overlap at which the
        pair law stores the kinetic energy ½μv² of two colliding beads (for Hertz,
        (5μv²/4A)^{2/5}), or the precompression overlap if larger.
        """
        v = max((s.v0 for s in self.strikers), default=0.0)
        mass = self.masses[0]
        k = float(np.median(self.arrays.pair_k[self.arrays.pair_k > 0]))
        delta0 = self.precompression * self.geometry.radius
        if v == 0.0:
            # a precompressed crystal at rest: velocity of the energy stored in one contact
            e = float(self.pair_law.potential(delta0, k)) if delta0 > 0 else 0.0
            v = np.sqrt(2.0 * e / mass) if e > 0 else 1e-3
        energy = 0.25 * mass * v * v  # ½ μ v², μ = M/2
        hi = self.geometry.radius
        delta = brentq(lambda d: self.pair_law.potential(d, k) - energy, 0.0, hi,
                       xtol=1e-20, rtol=1e-12)
        return max(delta, delta0), float(v)

    def default_atol(self, rtol: float, scale: float = DEFAULT_ATOL_SCALE) -> np.ndarray:
        """Absolute tolerance per component: ``scale`` × rtol × the characteristic displacement
        for the coordinates and ``scale`` × rtol × the characteristic velocity for their rates
        (see :meth:`scales`). The default scale 0.1 keeps the energy drift of the paper's strike
        under 1e-4 over 2 ms at rtol 1e-6 (it is 1.5e-4 at scale 1, 4e-5 at 0.1)."""
        dq, dv = self.scales()
        nq = self.nq
        atol = np.empty(2 * nq)
        atol[:nq] = rtol * dq * scale
        atol[nq:] = rtol * dv * scale
        return atol

    def ode_problem(self, tspan: tuple[float, float], *, rtol: float = 1e-6,
                    atol_scale: float = DEFAULT_ATOL_SCALE, callback=None) -> ODEProblem:
        """The equations of motion as an :class:`~granplug.ode.ODEProblem` with the compiled
        RHS and Jacobian–vector product, a private copy of the kernel arrays as ``p``, and
        default tolerances (``rtol`` and :meth:`default_atol`)."""
        p = KernelArrays(*(np.array(a) for a in self.arrays))
        p.calls[:] = 0
        return ODEProblem(
            ODEFunction(self.kernels.rhs, self.kernels.jvp, pack=pack),
            self.u0.copy(),
            tspan,
            p,
            callback=callback,
            kwargs={"rtol": rtol, "atol": self.default_atol(rtol, atol_scale)},
        )

    def rows_from(self, target: int, direction: tuple[float, float]) -> np.ndarray:
        """Row number of every bead counted along ``direction`` from bead ``target``'s row
        (row 1), with row spacing √3R (MODEL.md's front-speed rows)."""
        h = np.sqrt(3.0) * self.geometry.radius
        rel = (self.geometry.sites - self.geometry.sites[target]) @ np.asarray(direction)
        return np.rint(rel / h).astype(_INT) + 1
