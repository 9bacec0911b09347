"""The compiled right-hand side, its Jacobian–vector product and the potential energy.

One pass over flat arrays (structure of arrays, :class:`KernelArrays`): bead–bead contacts
(strikers are spheres too), bead–fixed-wall contacts, and bead–moving-wall contacts. The
kernels are specialised at compile time on the contact laws' numba functions; the core never
looks at a law's name. Nothing is allocated per call, and memory is linear in the bead count.

State layout, with ``nq`` generalised coordinates: ``y = [q, dq/dt]``. Sphere ``s`` (a bead or
an exterior striker) owns ``q[2s], q[2s+1]``, its displacement in m; a moving wall owns one
coordinate, its displacement along its normal.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba as nb
import numpy as np
from numba import types
from numba.experimental import jitclass


class KernelArrays(NamedTuple):
    """Everything the kernels read, as flat arrays. Units: m, kg, N (law coefficients as the
    law defines them)."""

    inv_mass: np.ndarray  # (nq,) 1/mass per coordinate; 0 for a frozen wall
    pair_i: np.ndarray  # (P,) int64 sphere index
    pair_j: np.ndarray  # (P,) int64 sphere index
    pair_rest: np.ndarray  # (P, 2) (R_i + R_j − δ0)·e_ij: centre i → centre j at u = 0
    pair_reach: np.ndarray  # (P,) R_i + R_j
    pair_k: np.ndarray  # (P,) pair-law coefficient; 0 switches the contact off
    wall_bead: np.ndarray  # (W,) int64 sphere index
    wall_normal: np.ndarray  # (W, 2) unit normal from the wall into the basin
    wall_gap: np.ndarray  # (W,) centre-to-wall distance at u = 0
    wall_radius: np.ndarray  # (W,) bead radius
    wall_k: np.ndarray  # (W,) wall-law coefficient
    mwall_dof: np.ndarray  # (M,) int64 index into q of the moving wall's coordinate
    mwall_bead: np.ndarray  # (M,) int64 sphere index of the bead it pushes
    mwall_normal: np.ndarray  # (M, 2) the wall's direction of motion, towards the bead
    mwall_gap: np.ndarray  # (M,) centre-to-wall distance at zero displacements
    mwall_radius: np.ndarray  # (M,) bead radius
    mwall_k: np.ndarray  # (M,) wall-law coefficient
    calls: np.ndarray  # (2,) int64 counters: rhs calls, jvp calls
    scratch: np.ndarray  # (C, nq) per-thread force buffers; C ≤ 1 means a serial kernel


_F1, _F2, _I1 = types.float64[::1], types.float64[:, ::1], types.int64[::1]
_FIELD_TYPES = {
    "inv_mass": _F1,
    "pair_i": _I1,
    "pair_j": _I1,
    "pair_rest": _F2,
    "pair_reach": _F1,
    "pair_k": _F1,
    "wall_bead": _I1,
    "wall_normal": _F2,
    "wall_gap": _F1,
    "wall_radius": _F1,
    "wall_k": _F1,
    "mwall_dof": _I1,
    "mwall_bead": _I1,
    "mwall_normal": _F2,
    "mwall_gap": _F1,
    "mwall_radius": _F1,
    "mwall_k": _F1,
    "calls": _I1,
    "scratch": _F2,
}
assert tuple(_FIELD_TYPES) == KernelArrays._fields


@jitclass(list(_FIELD_TYPES.items()))
class KernelData:
    """The kernel arrays as one compiled object: handing it to a kernel unboxes one pointer
    instead of eighteen arrays (about 0.7 µs per call instead of 2–5 µs). It shares memory
    with the :class:`KernelArrays` it was made from."""

    def __init__(
        self,
        inv_mass,
        pair_i,
        pair_j,
        pair_rest,
        pair_reach,
        pair_k,
        wall_bead,
        wall_normal,
        wall_gap,
        wall_radius,
        wall_k,
        mwall_dof,
        mwall_bead,
        mwall_normal,
        mwall_gap,
        mwall_radius,
        mwall_k,
        calls,
        scratch,
    ):
        self.inv_mass = inv_mass
        self.pair_i = pair_i
        self.pair_j = pair_j
        self.pair_rest = pair_rest
        self.pair_reach = pair_reach
        self.pair_k = pair_k
        self.wall_bead = wall_bead
        self.wall_normal = wall_normal
        self.wall_gap = wall_gap
        self.wall_radius = wall_radius
        self.wall_k = wall_k
        self.mwall_dof = mwall_dof
        self.mwall_bead = mwall_bead
        self.mwall_normal = mwall_normal
        self.mwall_gap = mwall_gap
        self.mwall_radius = mwall_radius
        self.mwall_k = mwall_k
        self.calls = calls
        self.scratch = scratch


def pack(arrays: KernelArrays) -> KernelData:
    """The :class:`KernelData` the kernels take, viewing the same memory as ``arrays`` (so a
    callback that changes ``arrays`` in place changes what the kernels see)."""
    for name, value in zip(KernelArrays._fields, arrays, strict=True):
        want = np.int64 if _FIELD_TYPES[name] is _I1 else np.float64
        if value.dtype != want or not value.flags.c_contiguous:
            raise TypeError(f"kernel array {name} must be C-contiguous {want.__name__}")
    return KernelData(*arrays)


class Kernels(NamedTuple):
    """Compiled functions for one pair of laws, taking a :class:`KernelData` ``d``:
    ``rhs(t, y, dy, d)`` and ``jvp(t, y, dy, v, jv, d)`` fill their output in place;
    ``potential(q, d)`` returns J; ``potentials(states, nq, out, d)`` fills the energy of each
    row of a (T, n) stack; ``forces(q, out, d)`` fills generalised forces (N)."""

    rhs: Any
    jvp: Any
    potential: Any
    potentials: Any
    forces: Any


_CACHE: dict[tuple, Kernels] = {}


def compile_kernels(pair_fns: tuple, wall_fns: tuple) -> Kernels:
    """Kernels specialised on ``pair_fns`` and ``wall_fns`` (each ``(force, potential,
    stiffness)`` numba functions of ``(delta, k)``), compiled once per process per law pair."""
    key = (*pair_fns, *wall_fns)
    if key not in _CACHE:
        _CACHE[key] = _build(pair_fns, wall_fns)
    return _CACHE[key]


def _build(pair_fns: tuple, wall_fns: tuple) -> Kernels:
    pf, pu, pk = pair_fns
    wf, wu, wk = wall_fns

    @nb.njit(inline="always")
    def pair_forces(q, out, p, lo, hi):
        for c in range(lo, hi):
            k = p.pair_k[c]
            if k == 0.0:
                continue
            i = p.pair_i[c]
            j = p.pair_j[c]
            lx = p.pair_rest[c, 0] + q[2 * j] - q[2 * i]
            ly = p.pair_rest[c, 1] + q[2 * j + 1] - q[2 * i + 1]
            r = math.sqrt(lx * lx + ly * ly)
            delta = p.pair_reach[c] - r
            if delta > 0.0:
                s = pf(delta, k) / r
                fx = s * lx
                fy = s * ly
                out[2 * i] -= fx
                out[2 * i + 1] -= fy
                out[2 * j] += fx
                out[2 * j + 1] += fy

    @nb.njit(inline="always")
    def wall_forces(q, out, p, lo, hi):
        for c in range(lo, hi):
            i = p.wall_bead[c]
            nx = p.wall_normal[c, 0]
            ny = p.wall_normal[c, 1]
            delta = p.wall_radius[c] - (p.wall_gap[c] + nx * q[2 * i] + ny * q[2 * i + 1])
            if delta > 0.0:
                f = wf(delta, p.wall_k[c])
                out[2 * i] += f * nx
                out[2 * i + 1] += f * ny

    @nb.njit(inline="always")
    def moving_wall_forces(q, out, p):
        for c in range(p.mwall_bead.shape[0]):
            i = p.mwall_bead[c]
            w = p.mwall_dof[c]
            nx = p.mwall_normal[c, 0]
            ny = p.mwall_normal[c, 1]
            gap = p.mwall_gap[c] + nx * q[2 * i] + ny * q[2 * i + 1] - q[w]
            delta = p.mwall_radius[c] - gap
            if delta > 0.0:
                f = wf(delta, p.mwall_k[c])
                out[2 * i] += f * nx
                out[2 * i + 1] += f * ny
                out[w] -= f

    @nb.njit(cache=False, nogil=True)
    def forces_serial(q, out, p):
        out[:] = 0.0
        pair_forces(q, out, p, 0, p.pair_i.shape[0])
        wall_forces(q, out, p, 0, p.wall_bead.shape[0])
        moving_wall_forces(q, out, p)

    @nb.njit(cache=False, nogil=True, parallel=True)
    def forces_parallel(q, out, p):
        # each chunk of contacts accumulates into its own row of scratch, then the rows are
        # summed: no two threads write the same memory, and the result does not depend on
        # how the chunks are scheduled
        n_chunks = p.scratch.shape[0]
        n_pairs = p.pair_i.shape[0]
        n_walls = p.wall_bead.shape[0]
        for c in nb.prange(n_chunks):
            buf = p.scratch[c]
            buf[:] = 0.0
            pair_forces(q, buf, p, c * n_pairs // n_chunks, (c + 1) * n_pairs // n_chunks)
            wall_forces(q, buf, p, c * n_walls // n_chunks, (c + 1) * n_walls // n_chunks)
            if c == 0:
                moving_wall_forces(q, buf, p)
        for a in nb.prange(out.shape[0]):
            total = 0.0
            for c in range(n_chunks):
                total += p.scratch[c, a]
            out[a] = total

    @nb.njit(cache=False, nogil=True)
    def forces(q, out, p):
        """Generalised forces at displacements ``q`` into ``out`` (N), overwritten; in
        parallel when the data carry more than one scratch row."""
        if p.scratch.shape[0] > 1:
            forces_parallel(q, out, p)
        else:
            forces_serial(q, out, p)

    @nb.njit(cache=False, nogil=True)
    def rhs(t, y, dy, p):
        nq = p.inv_mass.shape[0]
        p.calls[0] += 1
        for a in range(nq):
            dy[a] = y[nq + a]
        acc = dy[nq:]
        forces(y[:nq], acc, p)
        for a in range(nq):
            acc[a] *= p.inv_mass[a]

    @nb.njit(cache=False, nogil=True)
    def jvp(t, y, dy, v, jv, p):
        """J·v for J = ∂(rhs)/∂y: [v_dot; M⁻¹ (∂F/∂q) v_q]."""
        nq = p.inv_mass.shape[0]
        p.calls[1] += 1
        for a in range(nq):
            jv[a] = v[nq + a]
            jv[nq + a] = 0.0
        out = jv[nq:]
        for c in range(p.pair_i.shape[0]):
            k = p.pair_k[c]
            if k == 0.0:
                continue
            i = p.pair_i[c]
            j = p.pair_j[c]
            lx = p.pair_rest[c, 0] + y[2 * j] - y[2 * i]
            ly = p.pair_rest[c, 1] + y[2 * j + 1] - y[2 * i + 1]
            r = math.sqrt(lx * lx + ly * ly)
            delta = p.pair_reach[c] - r
            if delta > 0.0:
                nx = lx / r
                ny = ly / r
                f = pf(delta, k)
                kk = pk(delta, k)
                # force on j is f·n; d(f·n)/dl = −f'(δ) n nᵀ + (f/r)(I − n nᵀ)
                dlx = v[2 * j] - v[2 * i]
                dly = v[2 * j + 1] - v[2 * i + 1]
                ndl = nx * dlx + ny * dly
                g = f / r
                fx = -kk * ndl * nx + g * (dlx - ndl * nx)
                fy = -kk * ndl * ny + g * (dly - ndl * ny)
                out[2 * j] += fx
                out[2 * j + 1] += fy
                out[2 * i] -= fx
                out[2 * i + 1] -= fy
        for c in range(p.wall_bead.shape[0]):
            i = p.wall_bead[c]
            nx = p.wall_normal[c, 0]
            ny = p.wall_normal[c, 1]
            delta = p.wall_radius[c] - (p.wall_gap[c] + nx * y[2 * i] + ny * y[2 * i + 1])
            if delta > 0.0:
                s = -wk(delta, p.wall_k[c]) * (nx * v[2 * i] + ny * v[2 * i + 1])
                out[2 * i] += s * nx
                out[2 * i + 1] += s * ny
        for c in range(p.mwall_bead.shape[0]):
            i = p.mwall_bead[c]
            w = p.mwall_dof[c]
            nx = p.mwall_normal[c, 0]
            ny = p.mwall_normal[c, 1]
            gap = p.mwall_gap[c] + nx * y[2 * i] + ny * y[2 * i + 1] - y[w]
            delta = p.mwall_radius[c] - gap
            if delta > 0.0:
                s = -wk(delta, p.mwall_k[c]) * (nx * v[2 * i] + ny * v[2 * i + 1] - v[w])
                out[2 * i] += s * nx
                out[2 * i + 1] += s * ny
                out[w] -= s
        for a in range(nq):
            out[a] *= p.inv_mass[a]

    @nb.njit(cache=False, nogil=True)
    def potential(q, p):
        """Elastic energy stored in every contact at displacements ``q``, J."""
        e = 0.0
        for c in range(p.pair_i.shape[0]):
            k = p.pair_k[c]
            if k == 0.0:
                continue
            i = p.pair_i[c]
            j = p.pair_j[c]
            lx = p.pair_rest[c, 0] + q[2 * j] - q[2 * i]
            ly = p.pair_rest[c, 1] + q[2 * j + 1] - q[2 * i + 1]
            delta = p.pair_reach[c] - math.sqrt(lx * lx + ly * ly)
            if delta > 0.0:
                e += pu(delta, k)
        for c in range(p.wall_bead.shape[0]):
            i = p.wall_bead[c]
            delta = p.wall_radius[c] - (
                p.wall_gap[c] + p.wall_normal[c, 0] * q[2 * i] + p.wall_normal[c, 1] * q[2 * i + 1]
            )
            if delta > 0.0:
                e += wu(delta, p.wall_k[c])
        for c in range(p.mwall_bead.shape[0]):
            i = p.mwall_bead[c]
            gap = (
                p.mwall_gap[c]
                + p.mwall_normal[c, 0] * q[2 * i]
                + p.mwall_normal[c, 1] * q[2 * i + 1]
                - q[p.mwall_dof[c]]
            )
            delta = p.mwall_radius[c] - gap
            if delta > 0.0:
                e += wu(delta, p.mwall_k[c])
        return e

    @nb.njit(cache=False, nogil=True)
    def potentials(states, nq, out, p):
        """Elastic energy (J) of each row of ``states`` (T, ≥ nq) into ``out`` (T,)."""
        for r in range(states.shape[0]):
            out[r] = potential(states[r, :nq], p)

    return Kernels(rhs=rhs, jvp=jvp, potential=potential, forces=forces, potentials=potentials)
