"""The sparse analytic Jacobian J = ∂(rhs)/∂y of the equations of motion, for CVODE's sparse
direct linear solver (``solver.linear_solver = "sparse"``).

With ``y = [q, dq/dt]`` and ``nq`` coordinates, J = [[0, I], [M⁻¹ ∂F/∂q, 0]]. ∂F/∂q has a
2×2 block per bead pair for each bead–bead contact (both beads' rows and columns), one 2×2
block per bead–fixed-wall contact and a 3×3 block (two bead coordinates and the wall's) per
bead–moving-wall contact. The pattern holds every potential contact, open or closed, and the
whole diagonal (the Newton matrix I − γJ needs it), so it is fixed for the run; the values of
an open contact are zeros.

The pattern is in compressed sparse column (CSC) form, the layout SUNDIALS' sparse matrices and
scikit-sundae's ``jacfn`` use; a fill writes the values in that order, through a position map
built once from the contact arrays (where each contact's block entries sit among the values).
The block formulas are those of the kernels' Jacobian–vector product
(:mod:`granplug.physics.kernels`): the force on j of a pair is f(δ)·n, so ∂(f n)/∂l =
−f′(δ) n nᵀ + (f/r)(I − n nᵀ) with l = rest + q_j − q_i.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, NamedTuple

import numba as nb
import numpy as np
import scipy.sparse as sp

from ..ode import remake
from .kernels import KernelArrays
from .overlaps import moving_wall_overlap, pair_overlap, wall_overlap


class SparseJacobian(NamedTuple):
    """A Jacobian pattern and its fill.

    ``pattern`` is the (n, n) CSC pattern (int32 indices, as SUNDIALS takes them);
    ``fill(t, y, dy, values, d)`` writes J's nonzero values, in the pattern's CSC order, into
    ``values`` for state ``y`` and kernel data ``d`` (a
    :class:`~granplug.physics.kernels.KernelData`).
    """

    pattern: sp.csc_matrix
    fill: Any

    def matrix(self, t: float, y: np.ndarray, d: Any) -> sp.csc_matrix:
        """J at ``y`` as a scipy CSC matrix (for tests and inspection)."""
        values = np.zeros(self.pattern.nnz)
        self.fill(t, y, np.zeros_like(y), values, d)
        return sp.csc_matrix(
            (values, self.pattern.indices, self.pattern.indptr), shape=self.pattern.shape
        )


def sparse_jacobian(arrays: KernelArrays, pair_fns: tuple, wall_fns: tuple) -> SparseJacobian:
    """The sparse Jacobian of the system with kernel ``arrays`` and contact laws' numba
    ``(force, potential, stiffness)`` functions ``pair_fns`` and ``wall_fns``
    (``law.functions()``)."""
    nq = len(arrays.inv_mass)
    n = 2 * nq
    pi, pj = arrays.pair_i, arrays.pair_j
    wb = arrays.wall_bead
    mb, mw = arrays.mwall_bead, arrays.mwall_dof

    # the coordinates each contact couples, in the order the fill writes its block
    pair_dofs = np.stack([2 * pi, 2 * pi + 1, 2 * pj, 2 * pj + 1], axis=1)
    wall_dofs = np.stack([2 * wb, 2 * wb + 1], axis=1)
    mwall_dofs = np.stack([2 * mb, 2 * mb + 1, mw], axis=1)

    def block_entries(dofs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = dofs.shape[1]
        rows = nq + np.repeat(dofs, m, axis=1)  # the velocity rows of the coordinates
        cols = np.tile(dofs, (1, m))
        return rows.reshape(-1), cols.reshape(-1)

    ar = np.arange(nq)
    parts = [
        (ar, nq + ar),  # dq/dt = v
        (np.arange(n), np.arange(n)),  # the diagonal, structurally
        block_entries(pair_dofs),
        block_entries(wall_dofs),
        block_entries(mwall_dofs),
    ]
    rows = np.concatenate([p[0] for p in parts]).astype(np.int64)
    cols = np.concatenate([p[1] for p in parts]).astype(np.int64)
    pattern = sp.csc_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    pattern.sum_duplicates()
    pattern.sort_indices()
    pattern.indices = pattern.indices.astype(np.int32)
    pattern.indptr = pattern.indptr.astype(np.int32)
    pattern.data[:] = 1.0

    # position of entry (r, c) among the CSC values: columns ascend and rows ascend within
    # each column, so the keys c·n + r are sorted
    col_of = np.repeat(np.arange(n, dtype=np.int64), np.diff(pattern.indptr))
    keys = col_of * n + pattern.indices

    def positions(r: np.ndarray, c: np.ndarray, shape: tuple) -> np.ndarray:
        pos = np.searchsorted(keys, np.asarray(c, np.int64) * n + r).astype(np.int64)
        return np.ascontiguousarray(pos.reshape(shape))

    ident_pos = positions(ar, nq + ar, (nq,))
    pr, pc = block_entries(pair_dofs)
    pair_pos = positions(pr, pc, (len(pi), 16))
    wr, wc = block_entries(wall_dofs)
    wall_pos = positions(wr, wc, (len(wb), 4))
    mr, mc = block_entries(mwall_dofs)
    mwall_pos = positions(mr, mc, (len(mb), 9))

    values_fn = _compile_fill(tuple(pair_fns), tuple(wall_fns))

    def fill(t, y, dy, values, d):
        values_fn(y, values, d, ident_pos, pair_pos, wall_pos, mwall_pos)

    return SparseJacobian(pattern, fill)


_CACHE: dict[tuple, Any] = {}


def _compile_fill(pair_fns: tuple, wall_fns: tuple):
    key = (*pair_fns, *wall_fns)
    if key not in _CACHE:
        _CACHE[key] = _build_fill(pair_fns, wall_fns)
    return _CACHE[key]


def _build_fill(pair_fns: tuple, wall_fns: tuple):
    pf, _, pk = pair_fns
    _, _, wk = wall_fns

    @nb.njit(cache=False, nogil=True)
    def fill(y, values, p, ident_pos, pair_pos, wall_pos, mwall_pos):
        values[:] = 0.0
        inv_m = p.inv_mass
        for a in range(ident_pos.shape[0]):
            values[ident_pos[a]] = 1.0
        for c in range(p.pair_i.shape[0]):
            k = p.pair_k[c]
            if k == 0.0:
                continue
            i, j, lx, ly, r, delta = pair_overlap(y, p, c)
            if delta <= 0.0:
                continue
            nx = lx / r
            ny = ly / r
            g = pf(delta, k) / r
            kk = pk(delta, k)
            # B = ∂(force on j)/∂l = −f′ n nᵀ + (f/r)(I − n nᵀ); ∂F_j/∂q_j = B, ∂F_j/∂q_i = −B
            bxx = -kk * nx * nx + g * (1.0 - nx * nx)
            bxy = -kk * nx * ny - g * nx * ny
            byy = -kk * ny * ny + g * (1.0 - ny * ny)
            pos = pair_pos[c]
            # block rows and columns in the order [x_i, y_i, x_j, y_j]
            for a in range(4):
                row_sign = -1.0 if a < 2 else 1.0
                ra = a % 2
                m = inv_m[2 * (i if a < 2 else j) + ra]
                for b in range(4):
                    col_sign = -1.0 if b < 2 else 1.0
                    rb = b % 2
                    if ra == 0:
                        val = bxx if rb == 0 else bxy
                    else:
                        val = bxy if rb == 0 else byy
                    values[pos[4 * a + b]] += row_sign * col_sign * val * m
        for c in range(p.wall_bead.shape[0]):
            i, nx, ny, delta = wall_overlap(y, p, c)
            if delta <= 0.0:
                continue
            s = -wk(delta, p.wall_k[c])  # ∂F/∂q_i = −f′ n nᵀ
            pos = wall_pos[c]
            mx = inv_m[2 * i]
            my = inv_m[2 * i + 1]
            values[pos[0]] += s * nx * nx * mx
            values[pos[1]] += s * nx * ny * mx
            values[pos[2]] += s * ny * nx * my
            values[pos[3]] += s * ny * ny * my
        for c in range(p.mwall_bead.shape[0]):
            i, w, nx, ny, delta = moving_wall_overlap(y, p, c)
            if delta <= 0.0:
                continue
            s = wk(delta, p.mwall_k[c])
            # F_i = f n, F_w = −f, ∂δ/∂q_i = −n, ∂δ/∂q_w = 1: the gradient of (F_i, F_w)
            # is −f′ u uᵀ with u = (n, −1)
            ux = nx
            uy = ny
            uw = -1.0
            u0 = (ux, uy, uw)
            rows = (2 * i, 2 * i + 1, w)
            pos = mwall_pos[c]
            for a in range(3):
                m = inv_m[rows[a]]
                for b in range(3):
                    values[pos[3 * a + b]] += -s * u0[a] * u0[b] * m

    return fill


def system_jacobian(system) -> SparseJacobian:
    """The :class:`SparseJacobian` of a built :class:`~granplug.physics.system.System`."""
    return sparse_jacobian(system.arrays, system.pair_law.functions(), system.wall_law.functions())


def with_sparse_jacobian(prob, system):
    """``prob`` (from ``system.ode_problem``) with the system's sparse Jacobian attached as
    ``prob.f.jac`` and ``prob.f.jac_prototype``, for ``cvode-*(linear_solver="sparse")``."""
    jac = system_jacobian(system)
    return remake(prob, f=replace(prob.f, jac=jac.fill, jac_prototype=jac.pattern))
