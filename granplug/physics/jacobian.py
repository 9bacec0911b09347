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

With a dissipative law the force depends on the velocities too, J = [[0, I, 0], [M⁻¹ ∂F/∂q,
M⁻¹ ∂F/∂v, 0], [∂P/∂q, ∂P/∂v, 0]] over the state [q, v, W] (P the dissipated power), and the
pattern holds every contact's velocity blocks and its entries in the last row as well. For a
pair, with F = (f + d(δ, δ̇))₊, δ̇ = −n·Δv and Δv⊥ = Δv − n(n·Δv): ∂(F n)/∂l = −(f′ + ∂d/∂δ)
n nᵀ − (∂d/∂δ̇/r) n Δv⊥ᵀ + (F/r)(I − n nᵀ) and ∂(F n)/∂Δv = −∂d/∂δ̇ n nᵀ.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any, NamedTuple

import numba as nb
import numpy as np

from ..ode import remake
from .kernels import KernelArrays
from .overlaps import moving_wall_overlap, pair_overlap, wall_overlap

if TYPE_CHECKING:  # scipy.sparse is imported where a sparse Jacobian is made, not by a run
    import scipy.sparse as sp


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
        import scipy.sparse as sp

        return sp.csc_matrix(
            (values, self.pattern.indices, self.pattern.indptr), shape=self.pattern.shape
        )


def sparse_jacobian(
    arrays: KernelArrays,
    pair_fns: tuple,
    wall_fns: tuple,
    pair_damping: tuple | None = None,
    wall_damping: tuple | None = None,
) -> SparseJacobian:
    """The sparse Jacobian of the system with kernel ``arrays`` and contact laws' numba
    ``(force, potential, stiffness)`` functions ``pair_fns`` and ``wall_fns``
    (``law.functions()``) and, for dissipative laws, ``(damping, damping_gradient)``
    functions ``pair_damping`` and ``wall_damping`` (as the system's kernels were compiled
    with: ``Kernels.laws``)."""
    rates = pair_damping is not None or wall_damping is not None
    nq = len(arrays.inv_mass)
    n = 2 * nq + (1 if rates else 0)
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

    def velocity_entries(dofs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rows, cols = block_entries(dofs)
        return rows, cols + nq  # the same block in the velocity columns

    def work_entries(dofs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cols = np.concatenate([dofs, nq + dofs], axis=1).reshape(-1)  # ∂P/∂q, then ∂P/∂v
        return np.full(len(cols), 2 * nq), cols

    ar = np.arange(nq)
    parts = [
        (ar, nq + ar),  # dq/dt = v
        (np.arange(n), np.arange(n)),  # the diagonal, structurally
        block_entries(pair_dofs),
        block_entries(wall_dofs),
        block_entries(mwall_dofs),
    ]
    if rates:
        for dofs in (pair_dofs, wall_dofs, mwall_dofs):
            parts += [velocity_entries(dofs), work_entries(dofs)]
    rows = np.concatenate([p[0] for p in parts]).astype(np.int64)
    cols = np.concatenate([p[1] for p in parts]).astype(np.int64)
    import scipy.sparse as sp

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

    def more(dofs: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
        """Where a contact's velocity block and its entries in the power's row sit; none
        (empty) without a dissipative law, whose fill never looks."""
        if not rates:
            return np.zeros((0, m * m), dtype=np.int64), np.zeros((0, 2 * m), dtype=np.int64)
        v = positions(*velocity_entries(dofs), (len(dofs), m * m))
        w = positions(*work_entries(dofs), (len(dofs), 2 * m))
        return v, w

    extra = (*more(pair_dofs, 4), *more(wall_dofs, 2), *more(mwall_dofs, 3))
    values_fn = _compile_fill(tuple(pair_fns), tuple(wall_fns), pair_damping, wall_damping)

    def fill(t, y, dy, values, d):
        values_fn(y, values, d, ident_pos, pair_pos, wall_pos, mwall_pos, *extra)

    return SparseJacobian(pattern, fill)


_CACHE: dict[tuple, Any] = {}


def _compile_fill(pair_fns: tuple, wall_fns: tuple, pair_damping=None, wall_damping=None):
    key = (*pair_fns, *wall_fns, pair_damping, wall_damping)
    if key not in _CACHE:
        _CACHE[key] = _build_fill(pair_fns, wall_fns, pair_damping, wall_damping)
    return _CACHE[key]


@nb.njit(inline="always")
def _scatter_block(values, pos, signs, bxx, bxy, byx, byy, inv_m, rows):
    """A pair's 2×2 block B = ∂(force on j)/∂l (or /∂Δv) into its 4×4 block over
    [x_i, y_i, x_j, y_j]: entry (a, b) is signs[a]·signs[b]·B[a % 2, b % 2] / m_a."""
    for a in range(4):
        ra = a % 2
        m = inv_m[rows[a]]
        for b in range(4):
            rb = b % 2
            if ra == 0:
                val = bxx if rb == 0 else bxy
            else:
                val = byx if rb == 0 else byy
            values[pos[4 * a + b]] += signs[a] * signs[b] * val * m


def _build_fill(pair_fns, wall_fns, pair_damping, wall_damping):
    """The compiled fill for these laws; the switches ``pair_rates`` and ``wall_rates`` are
    compile-time constants, so that without a dissipative law the fill is the elastic
    Jacobian's, operation for operation."""
    pf, _, pk = pair_fns
    wf, _, wk = wall_fns
    pair_rates, wall_rates = pair_damping is not None, wall_damping is not None
    pd, pg = pair_damping if pair_rates else (None, None)
    wd, wg = wall_damping if wall_rates else (None, None)
    signs = np.array([-1.0, -1.0, 1.0, 1.0])

    @nb.njit(inline="always")
    def damped_wall(delta, k, kd, rate):
        """A wall contact with a dissipative law: (sq, sv, pq, pv), its force's derivatives
        along its normal in q and v and its power's (all but sq zero where it is clipped)."""
        f = wf(delta, k)
        kk = wk(delta, k)
        fd = wd(delta, rate, k, kd)
        if f + fd > 0.0:
            gd, gr = wg(delta, rate, k, kd)
            return -(kk + gd), -gr, -gd * rate, -(gr * rate + fd)
        return 0.0, 0.0, kk * rate, f

    @nb.njit(cache=False, nogil=True)
    def fill(
        y, values, p, ident_pos, pair_pos, wall_pos, mwall_pos,
        pair_vpos, pair_wpos, wall_vpos, wall_wpos, mwall_vpos, mwall_wpos,
    ):  # fmt: skip
        values[:] = 0.0
        inv_m = p.inv_mass
        nq = inv_m.shape[0]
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
            f = pf(delta, k)
            kk = pk(delta, k)
            rows = (2 * i, 2 * i + 1, 2 * j, 2 * j + 1)
            if pair_rates:
                # ∂P/∂l (px, py) and ∂P/∂Δv (ux, uy); P's entries over [q_i, q_j, v_i, v_j]
                dvx = y[nq + 2 * j] - y[nq + 2 * i]
                dvy = y[nq + 2 * j + 1] - y[nq + 2 * i + 1]
                rate = -(nx * dvx + ny * dvy)
                # Δv⊥ = Δv − n (n·Δv) = Δv + n δ̇
                wx = dvx + nx * rate
                wy = dvy + ny * rate
                kd = p.pair_c[c]
                fd = pd(delta, rate, k, kd)
                total = f + fd
                if total > 0.0:
                    gd, gr = pg(delta, rate, k, kd)
                    g = total / r
                    s = kk + gd
                    h = gr / r
                    bxx = -s * nx * nx - h * nx * wx + g * (1.0 - nx * nx)
                    bxy = -s * nx * ny - h * nx * wy - g * nx * ny
                    byx = -s * ny * nx - h * ny * wx - g * ny * nx
                    byy = -s * ny * ny - h * ny * wy + g * (1.0 - ny * ny)
                    _scatter_block(values, pair_pos[c], signs, bxx, bxy, byx, byy, inv_m, rows)
                    _scatter_block(
                        values, pair_vpos[c], signs, -gr * nx * nx, -gr * nx * ny,
                        -gr * ny * nx, -gr * ny * ny, inv_m, rows,
                    )  # fmt: skip
                    e = gr * rate + fd
                    px = -gd * rate * nx - e * wx / r
                    py = -gd * rate * ny - e * wy / r
                    ux = -e * nx
                    uy = -e * ny
                else:  # clipped: no force; P = −f δ̇
                    px = kk * rate * nx + f * wx / r
                    py = kk * rate * ny + f * wy / r
                    ux = f * nx
                    uy = f * ny
                w = pair_wpos[c]
                grad = (-px, -py, px, py, -ux, -uy, ux, uy)
                for a in range(8):
                    values[w[a]] += grad[a]
            else:
                # B = ∂(force on j)/∂l = −f′ n nᵀ + (f/r)(I − n nᵀ); ∂F_j/∂q_j = B, ∂F_j/∂q_i = −B
                g = f / r
                bxx = -kk * nx * nx + g * (1.0 - nx * nx)
                bxy = -kk * nx * ny - g * nx * ny
                byy = -kk * ny * ny + g * (1.0 - ny * ny)
                _scatter_block(values, pair_pos[c], signs, bxx, bxy, bxy, byy, inv_m, rows)
        for c in range(p.wall_bead.shape[0]):
            i, nx, ny, delta = wall_overlap(y, p, c)
            if delta <= 0.0:
                continue
            k = p.wall_k[c]
            # ∂F/∂q_i = sq n nᵀ, ∂F/∂v_i = sv n nᵀ, ∂P/∂q_i = pq nᵀ, ∂P/∂v_i = pv nᵀ
            sq, sv, pq, pv = -wk(delta, k), 0.0, 0.0, 0.0
            if wall_rates:
                rate = -(nx * y[nq + 2 * i] + ny * y[nq + 2 * i + 1])
                sq, sv, pq, pv = damped_wall(delta, k, p.wall_c[c], rate)
            mx = inv_m[2 * i]
            my = inv_m[2 * i + 1]
            pos = wall_pos[c]
            values[pos[0]] += sq * nx * nx * mx
            values[pos[1]] += sq * nx * ny * mx
            values[pos[2]] += sq * ny * nx * my
            values[pos[3]] += sq * ny * ny * my
            if wall_rates:
                vpos = wall_vpos[c]
                values[vpos[0]] += sv * nx * nx * mx
                values[vpos[1]] += sv * nx * ny * mx
                values[vpos[2]] += sv * ny * nx * my
                values[vpos[3]] += sv * ny * ny * my
                w = wall_wpos[c]
                for a, val in enumerate((pq * nx, pq * ny, pv * nx, pv * ny)):
                    values[w[a]] += val
        for c in range(p.mwall_bead.shape[0]):
            i, w, nx, ny, delta = moving_wall_overlap(y, p, c)
            if delta <= 0.0:
                continue
            k = p.mwall_k[c]
            sq, sv, pq, pv = -wk(delta, k), 0.0, 0.0, 0.0
            if wall_rates:
                rate = y[nq + w] - (nx * y[nq + 2 * i] + ny * y[nq + 2 * i + 1])
                sq, sv, pq, pv = damped_wall(delta, k, p.mwall_c[c], rate)
            # F_i = f n, F_w = −f, ∂δ/∂q_i = −n, ∂δ/∂q_w = 1: the gradient of (F_i, F_w)
            # is −f′ u uᵀ with u = (n, −1)
            u0 = (nx, ny, -1.0)
            rows = (2 * i, 2 * i + 1, w)
            pos = mwall_pos[c]
            for a in range(3):
                m = inv_m[rows[a]]
                for b in range(3):
                    values[pos[3 * a + b]] += sq * u0[a] * u0[b] * m
            if wall_rates:
                vpos = mwall_vpos[c]
                for a in range(3):
                    m = inv_m[rows[a]]
                    for b in range(3):
                        values[vpos[3 * a + b]] += sv * u0[a] * u0[b] * m
                wp = mwall_wpos[c]
                for a in range(3):
                    values[wp[a]] += pq * u0[a]
                    values[wp[3 + a]] += pv * u0[a]

    return fill


def system_jacobian(system) -> SparseJacobian:
    """The :class:`SparseJacobian` of a built :class:`~granplug.physics.system.System`."""
    laws = system.kernels.laws
    if system.kernels.tangential:
        raise ValueError(
            "the sparse Jacobian holds no friction terms: with a tangential law use "
            "cvode-bdf (Newton on the analytic J·v, which has them) or cvode-adams"
        )
    if len(laws) == 14:
        return sparse_jacobian(system.arrays, laws[0:3], laws[5:8], *_damping_of(laws))
    return sparse_jacobian(system.arrays, system.pair_law.functions(), system.wall_law.functions())


def _damping_of(laws: tuple) -> tuple:
    """The pair and wall ``(damping, damping_gradient)`` of ``Kernels.laws``, None for none."""
    return (
        None if laws[3] is None else laws[3:5],
        None if laws[8] is None else laws[8:10],
    )


def with_sparse_jacobian(prob, system):
    """``prob`` (from ``system.ode_problem``) with the system's sparse Jacobian attached as
    ``prob.f.jac`` and ``prob.f.jac_prototype``, for ``cvode-*(linear_solver="sparse")``."""
    jac = system_jacobian(system)
    return remake(prob, f=replace(prob.f, jac=jac.fill, jac_prototype=jac.pattern))
