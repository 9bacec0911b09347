"""Where a contact stands: the overlap of each kind of contact at displacements ``q``.

One definition of the contact geometry for every compiled pass over the contacts (forces,
Jacobian–vector product, potential energy, sparse Jacobian). Each function takes the kernel data
``p`` (:class:`~granplug.physics.kernels.KernelData`) and a contact index ``c``, is inlined where it
is called, and returns the overlap ``delta`` (m, > 0 when touching) with what the caller needs to
turn a law's force into components.
"""

import math

import numba as nb


@nb.njit(inline="always")
def pair_overlap(q, p, c):
    """Bead–bead contact ``c``: ``(i, j, lx, ly, r, delta)`` with ``l`` the vector from centre
    ``i`` to centre ``j``, ``r = |l|`` and ``delta = R_i + R_j − r``."""
    i = p.pair_i[c]
    j = p.pair_j[c]
    lx = p.pair_rest[c, 0] + q[2 * j] - q[2 * i]
    ly = p.pair_rest[c, 1] + q[2 * j + 1] - q[2 * i + 1]
    r = math.sqrt(lx * lx + ly * ly)
    return i, j, lx, ly, r, p.pair_reach[c] - r


@nb.njit(inline="always")
def wall_overlap(q, p, c):
    """Bead–fixed-wall contact ``c``: ``(i, nx, ny, delta)`` with ``n`` the wall's normal into
    the basin."""
    i = p.wall_bead[c]
    nx = p.wall_normal[c, 0]
    ny = p.wall_normal[c, 1]
    return i, nx, ny, p.wall_radius[c] - (p.wall_gap[c] + nx * q[2 * i] + ny * q[2 * i + 1])


@nb.njit(inline="always")
def moving_wall_overlap(q, p, c):
    """Bead–moving-wall contact ``c``: ``(i, w, nx, ny, delta)`` with ``w`` the wall's
    coordinate in ``q`` and ``n`` its direction of motion, towards the bead."""
    i = p.mwall_bead[c]
    w = p.mwall_dof[c]
    nx = p.mwall_normal[c, 0]
    ny = p.mwall_normal[c, 1]
    gap = p.mwall_gap[c] + nx * q[2 * i] + ny * q[2 * i + 1] - q[w]
    return i, w, nx, ny, p.mwall_radius[c] - gap


@nb.njit(cache=True)
def largest_overlap(us, nq, p):
    """The largest overlap over the states ``us`` (T, n), as a fraction of the radius of the
    bead it presses (for a bead pair, of their mean radius): max δ/R over every contact that
    is switched on, 0 where nothing touches."""
    best = 0.0
    for k in range(us.shape[0]):
        q = us[k, :nq]
        for c in range(len(p.pair_i)):
            if p.pair_k[c] != 0.0:
                delta = pair_overlap(q, p, c)[5]
                best = max(best, 2.0 * delta / p.pair_reach[c])
        for c in range(len(p.wall_bead)):
            if p.wall_k[c] != 0.0:
                best = max(best, wall_overlap(q, p, c)[3] / p.wall_radius[c])
        for c in range(len(p.mwall_bead)):
            if p.mwall_k[c] != 0.0:
                best = max(best, moving_wall_overlap(q, p, c)[4] / p.mwall_radius[c])
    return best
