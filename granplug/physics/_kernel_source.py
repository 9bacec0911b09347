"""The kernels' source, compiled once per pair of contact laws (see
:mod:`granplug.physics.kernels`).

This file is a template, not a module to import: :func:`granplug.physics.kernels.compile_kernels`
takes the text below the ``# --- kernels ---`` line and compiles it either as a generated
module (whose header imports the laws' functions under the six names used here, so that numba
caches the kernels on disk) or in a namespace holding the laws' functions (laws whose functions
are closures). The placeholders above the line only keep linters and readers oriented; the
contact geometry comes from :mod:`granplug.physics.overlaps` in both cases. The last three functions
are CVODE's callbacks over these kernels (:mod:`granplug.ode.native`), reading the kernel data
from CVODE's user data.
"""

import numba as nb

from granplug.ode.native import JTIMES_SIG, RHS_SIG, ROOT_SIG, nvector_array, params_at
from granplug.physics.kernels import DATA_TYPE
from granplug.physics.overlaps import moving_wall_overlap, pair_overlap, wall_overlap

CACHE = False  # the generated header sets True
pair_force = pair_potential = pair_stiffness = None  # the pair law's (delta, k) functions
wall_force = wall_potential = wall_stiffness = None  # the wall law's


# --- kernels ---
@nb.njit(inline="always")
def pair_forces(q, out, p, lo, hi):
    for c in range(lo, hi):
        k = p.pair_k[c]
        if k == 0.0:
            continue
        i, j, lx, ly, r, delta = pair_overlap(q, p, c)
        if delta > 0.0:
            s = pair_force(delta, k) / r
            fx = s * lx
            fy = s * ly
            out[2 * i] -= fx
            out[2 * i + 1] -= fy
            out[2 * j] += fx
            out[2 * j + 1] += fy


@nb.njit(inline="always")
def wall_forces(q, out, p, lo, hi):
    for c in range(lo, hi):
        i, nx, ny, delta = wall_overlap(q, p, c)
        if delta > 0.0:
            f = wall_force(delta, p.wall_k[c])
            out[2 * i] += f * nx
            out[2 * i + 1] += f * ny


@nb.njit(inline="always")
def moving_wall_forces(q, out, p):
    for c in range(p.mwall_bead.shape[0]):
        i, w, nx, ny, delta = moving_wall_overlap(q, p, c)
        if delta > 0.0:
            f = wall_force(delta, p.mwall_k[c])
            out[2 * i] += f * nx
            out[2 * i + 1] += f * ny
            out[w] -= f


@nb.njit(cache=CACHE, nogil=True)
def forces_serial(q, out, p):
    out[:] = 0.0
    pair_forces(q, out, p, 0, p.pair_i.shape[0])
    wall_forces(q, out, p, 0, p.wall_bead.shape[0])
    moving_wall_forces(q, out, p)


# Never cached: numba's disk cache mishandles parallel functions called from cached ones (a
# process that loads a second overload, say rhs with an int t, crashed). The parallel
# variants compile in memory, only for systems that ask for them.
@nb.njit(cache=False, nogil=True, parallel=True)
def forces_parallel(q, out, p):
    # The first pair_chunks[-1] contacts come in chunks whose beads do not overlap those of
    # the chunk after next (see granplug.physics.kernels.pair_chunks): the even chunks run at once,
    # then the odd ones, each writing straight into ``out``. No two threads write the same
    # memory, and the sums do not depend on how the chunks are scheduled. The rest (the
    # strikers' contacts) and the walls follow on one thread.
    for a in nb.prange(out.shape[0]):
        out[a] = 0.0
    ch = p.pair_chunks
    half = (ch.shape[0] - 1) // 2
    for c in nb.prange(half):
        pair_forces(q, out, p, ch[2 * c], ch[2 * c + 1])
    for c in nb.prange(half):
        pair_forces(q, out, p, ch[2 * c + 1], ch[2 * c + 2])
    pair_forces(q, out, p, ch[2 * half], p.pair_i.shape[0])
    wall_forces(q, out, p, 0, p.wall_bead.shape[0])
    moving_wall_forces(q, out, p)


@nb.njit(cache=CACHE, nogil=True)
def forces(q, out, p):
    """Generalised forces at displacements ``q`` into ``out`` (N), overwritten."""
    forces_serial(q, out, p)


@nb.njit(inline="always")
def velocities(y, dy, p):
    """dq/dt = v into the first half of ``dy``, counting the call; returns nq."""
    nq = p.inv_mass.shape[0]
    p.calls[0] += 1
    for a in range(nq):
        dy[a] = y[nq + a]
    return nq


@nb.njit(inline="always")
def accelerations(acc, p):
    """Forces in ``acc`` divided by the masses, in place."""
    for a in range(acc.shape[0]):
        acc[a] *= p.inv_mass[a]


@nb.njit(cache=CACHE, nogil=True)
def rhs(t, y, dy, p):
    nq = velocities(y, dy, p)
    forces_serial(y[:nq], dy[nq:], p)
    accelerations(dy[nq:], p)


@nb.njit(cache=False, nogil=True)
def rhs_parallel(t, y, dy, p):
    """:func:`rhs` with the forces from :func:`forces_parallel`."""
    nq = velocities(y, dy, p)
    forces_parallel(y[:nq], dy[nq:], p)
    accelerations(dy[nq:], p)


@nb.njit(cache=CACHE, nogil=True)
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
        i, j, lx, ly, r, delta = pair_overlap(y, p, c)
        if delta > 0.0:
            nx = lx / r
            ny = ly / r
            f = pair_force(delta, k)
            kk = pair_stiffness(delta, k)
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
        i, nx, ny, delta = wall_overlap(y, p, c)
        if delta > 0.0:
            s = -wall_stiffness(delta, p.wall_k[c]) * (nx * v[2 * i] + ny * v[2 * i + 1])
            out[2 * i] += s * nx
            out[2 * i + 1] += s * ny
    for c in range(p.mwall_bead.shape[0]):
        i, w, nx, ny, delta = moving_wall_overlap(y, p, c)
        if delta > 0.0:
            s = -wall_stiffness(delta, p.mwall_k[c]) * (nx * v[2 * i] + ny * v[2 * i + 1] - v[w])
            out[2 * i] += s * nx
            out[2 * i + 1] += s * ny
            out[w] -= s
    for a in range(nq):
        out[a] *= p.inv_mass[a]


@nb.njit(cache=CACHE, nogil=True)
def potential(q, p):
    """Elastic energy stored in every contact at displacements ``q``, J."""
    e = 0.0
    for c in range(p.pair_i.shape[0]):
        k = p.pair_k[c]
        if k == 0.0:
            continue
        delta = pair_overlap(q, p, c)[5]
        if delta > 0.0:
            e += pair_potential(delta, k)
    for c in range(p.wall_bead.shape[0]):
        delta = wall_overlap(q, p, c)[3]
        if delta > 0.0:
            e += wall_potential(delta, p.wall_k[c])
    for c in range(p.mwall_bead.shape[0]):
        delta = moving_wall_overlap(q, p, c)[4]
        if delta > 0.0:
            e += wall_potential(delta, p.mwall_k[c])
    return e


@nb.njit(cache=CACHE, nogil=True)
def potentials(states, nq, out, p):
    """Elastic energy (J) of each row of ``states`` (T, ≥ nq) into ``out`` (T,)."""
    for r in range(states.shape[0]):
        out[r] = potential(states[r, :nq], p)


# CVODE's callbacks (granplug.ode.native): the kernel data come through CVODE's user data, so
# these serve every system of this pair of laws. Compiled (or loaded from the disk cache) when
# this module is imported.
@nb.cfunc(RHS_SIG, cache=CACHE)
def cvode_rhs(t, y, ydot, ud):
    rhs(t, nvector_array(y), nvector_array(ydot), params_at(ud, DATA_TYPE))
    return 0


@nb.cfunc(JTIMES_SIG, cache=CACHE)
def cvode_jtimes(v, jv, t, y, fy, ud, tmp):
    p = params_at(ud, DATA_TYPE)
    jvp(t, nvector_array(y), nvector_array(fy), nvector_array(v), nvector_array(jv), p)
    return 0


@nb.cfunc(ROOT_SIG, cache=CACHE)
def cvode_freeze(t, y, gout, ud):
    """The moving walls' freeze conditions (granplug.physics.system._freeze_walls): each wall's
    displacement, or 1 once it is frozen (zero inverse mass)."""
    p = params_at(ud, DATA_TYPE)
    u = nvector_array(y)
    m = p.mwall_dof.shape[0]
    g = nb.carray(gout, m)
    for k in range(m):
        dof = p.mwall_dof[k]
        g[k] = u[dof] if p.inv_mass[dof] > 0.0 else 1.0
    return 0
