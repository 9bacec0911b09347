"""The kernels' source, compiled once per set of contact laws (see
:mod:`granplug.physics.kernels`).

This file is a template, not a module to import: :func:`granplug.physics.kernels.compile_kernels`
takes the text below the ``# --- kernels ---`` line and compiles it either as a generated
module (whose header imports the laws' functions under the fourteen names used here and sets
the switches below, so that numba caches the kernels on disk) or in a namespace holding the
laws' functions (laws whose functions are closures). The placeholders above the line only keep
linters and readers oriented; the contact geometry comes from :mod:`granplug.physics.overlaps`
in both cases. The last three functions are CVODE's callbacks over these kernels
(:mod:`granplug.ode.native`), reading the kernel data from CVODE's user data.

The switches are compile-time constants: without a dissipative law the branches of the
overlap rates are pruned, without a tangential law those of slip and spin, and the kernels are,
operation for operation, those of the elastic, frictionless model. With a dissipative law the
state holds W, the work its dissipative forces have done (J, at ``2 nq``); with a tangential
law every sphere s has an angle ``q[rot_dof[s]]`` and the state holds the friction's work
(after W, if any); ``rhs`` sets their rates.

Friction acts at the contact point, the middle of the overlap: d_i = R_i − δ/2 along n from
centre i (n from i to j) and d_j = R_j − δ/2 back from centre j, so that d_i + d_j is the
centres' distance and the contact's forces and torques leave the angular momentum as it is.
With t = (−n_y, n_x) the slip of i's surface against j's is (v_i − v_j)·t + d_i ω_i + d_j ω_j,
and the tangential law's force f pushes i by −f t and j by +f t, turning each by −d f. At a
wall (n into the basin) the bead's slip is v_i·t − d ω_i with d = R_i − δ/2, the force −f t
and the torque +d f. The power they take out is f · slip.
"""

import numba as nb

from granplug.ode.native import (
    JTIMES_SIG,
    RHS_SIG,
    ROOT_SIG,
    LazyCfunc,
    nvector_array,
    params_at,
)
from granplug.physics.kernels import DATA_TYPE
from granplug.physics.overlaps import moving_wall_overlap, pair_overlap, wall_overlap

CACHE = False  # the generated header sets True
pair_force = pair_potential = pair_stiffness = None  # the pair law's (delta, k) functions
pair_damping = pair_damping_gradient = None  # its (delta, rate, k, c) functions, or stubs
wall_force = wall_potential = wall_stiffness = None  # the wall law's
wall_damping = wall_damping_gradient = None
pair_friction = pair_friction_gradient = None  # tangential laws' (slip, normal, a, b), or stubs
wall_friction = wall_friction_gradient = None
PAIR_RATES = WALL_RATES = RATES = False  # which contacts have a dissipative part
PAIR_TANGENTIAL = WALL_TANGENTIAL = TANGENTIAL = False  # which have friction


# --- kernels ---
FRICTION_WORK = 1 if RATES else 0  # the friction's work at 2 nq + FRICTION_WORK


@nb.njit(inline="always")
def clipped(total):
    """A contact's normal force never pulls (LAMMPS's limit_damping)."""
    return total if total > 0.0 else 0.0


@nb.njit(inline="always")
def pair_forces(y, out, p, lo, hi):
    """Bead-bead contacts lo..hi of state ``y`` into ``out``; returns the power their
    dissipative normal forces and their friction take out."""
    nq = p.inv_mass.shape[0]
    power = 0.0
    fpower = 0.0
    for c in range(lo, hi):
        k = p.pair_k[c]
        if k == 0.0:
            continue
        i, j, lx, ly, r, delta = pair_overlap(y, p, c)
        if delta > 0.0:
            f = pair_force(delta, k)
            if PAIR_RATES:
                # δ̇ = −n·(v_j − v_i)
                dvx = y[nq + 2 * j] - y[nq + 2 * i]
                dvy = y[nq + 2 * j + 1] - y[nq + 2 * i + 1]
                rate = -(lx * dvx + ly * dvy) / r
                total = clipped(f + pair_damping(delta, rate, k, p.pair_c[c]))
                power += (total - f) * rate
                f = total
            s = f / r
            fx = s * lx
            fy = s * ly
            if PAIR_TANGENTIAL:
                tx = -ly / r
                ty = lx / r
                ri = p.sphere_radius[i] - 0.5 * delta
                rj = p.sphere_radius[j] - 0.5 * delta
                ai = p.rot_dof[i]
                aj = p.rot_dof[j]
                slip = (
                    (y[nq + 2 * i] - y[nq + 2 * j]) * tx
                    + (y[nq + 2 * i + 1] - y[nq + 2 * j + 1]) * ty
                    + ri * y[nq + ai]
                    + rj * y[nq + aj]
                )
                ft = pair_friction(slip, f, p.pair_t[c, 0], p.pair_t[c, 1])
                fpower += ft * slip
                fx += ft * tx
                fy += ft * ty
                out[ai] -= ri * ft
                out[aj] -= rj * ft
            out[2 * i] -= fx
            out[2 * i + 1] -= fy
            out[2 * j] += fx
            out[2 * j + 1] += fy
    return power, fpower


@nb.njit(inline="always")
def wall_friction_on(y, out, p, i, nx, ny, arm, normal, a, b):
    """The friction of a wall (normal n into the basin) on bead i pressed on it by
    ``normal`` N, acting ``arm`` m from its centre: force and torque into ``out``; returns
    the power it takes out."""
    nq = p.inv_mass.shape[0]
    tx = -ny
    ty = nx
    rot = p.rot_dof[i]
    slip = y[nq + 2 * i] * tx + y[nq + 2 * i + 1] * ty - arm * y[nq + rot]
    ft = wall_friction(slip, normal, a, b)
    out[2 * i] -= ft * tx
    out[2 * i + 1] -= ft * ty
    out[rot] += arm * ft
    return ft * slip


@nb.njit(inline="always")
def wall_forces(y, out, p, lo, hi):
    nq = p.inv_mass.shape[0]
    power = 0.0
    fpower = 0.0
    for c in range(lo, hi):
        i, nx, ny, delta = wall_overlap(y, p, c)
        if delta > 0.0:
            f = wall_force(delta, p.wall_k[c])
            if WALL_RATES:
                rate = -(nx * y[nq + 2 * i] + ny * y[nq + 2 * i + 1])
                total = clipped(f + wall_damping(delta, rate, p.wall_k[c], p.wall_c[c]))
                power += (total - f) * rate
                f = total
            out[2 * i] += f * nx
            out[2 * i + 1] += f * ny
            if WALL_TANGENTIAL:
                arm = p.wall_radius[c] - 0.5 * delta
                fpower += wall_friction_on(
                    y, out, p, i, nx, ny, arm, f, p.wall_t[c, 0], p.wall_t[c, 1]
                )
    return power, fpower


@nb.njit(inline="always")
def moving_wall_forces(y, out, p):
    nq = p.inv_mass.shape[0]
    power = 0.0
    fpower = 0.0
    for c in range(p.mwall_bead.shape[0]):
        i, w, nx, ny, delta = moving_wall_overlap(y, p, c)
        if delta > 0.0:
            f = wall_force(delta, p.mwall_k[c])
            if WALL_RATES:
                rate = y[nq + w] - (nx * y[nq + 2 * i] + ny * y[nq + 2 * i + 1])
                total = clipped(f + wall_damping(delta, rate, p.mwall_k[c], p.mwall_c[c]))
                power += (total - f) * rate
                f = total
            out[2 * i] += f * nx
            out[2 * i + 1] += f * ny
            out[w] -= f
            if WALL_TANGENTIAL:  # the wall moves along n only: the slip is the bead's
                arm = p.mwall_radius[c] - 0.5 * delta
                fpower += wall_friction_on(
                    y, out, p, i, nx, ny, arm, f, p.mwall_t[c, 0], p.mwall_t[c, 1]
                )
    return power, fpower


@nb.njit(cache=CACHE, nogil=True)
def forces_serial(y, out, p):
    out[:] = 0.0
    power, fpower = pair_forces(y, out, p, 0, p.pair_i.shape[0])
    pw, fw = wall_forces(y, out, p, 0, p.wall_bead.shape[0])
    power += pw
    fpower += fw
    pw, fw = moving_wall_forces(y, out, p)
    return power + pw, fpower + fw


# Never cached: numba's disk cache mishandles parallel functions called from cached ones (a
# process that loads a second overload, say rhs with an int t, crashed). The parallel
# variants compile in memory, only for systems that ask for them.
@nb.njit(cache=False, nogil=True, parallel=True)
def forces_parallel(y, out, p):
    # The first pair_chunks[-1] contacts come in chunks whose beads do not overlap those of
    # the chunk after next (see granplug.physics.kernels.pair_chunks): the even chunks run at once,
    # then the odd ones, each writing straight into ``out``. No two threads write the same
    # memory, and the sums do not depend on how the chunks are scheduled. The rest (the
    # strikers' contacts) and the walls follow on one thread.
    for a in nb.prange(out.shape[0]):
        out[a] = 0.0
    ch = p.pair_chunks
    half = (ch.shape[0] - 1) // 2
    power = 0.0
    fpower = 0.0
    if RATES or TANGENTIAL:
        for c in nb.prange(half):
            pw, fw = pair_forces(y, out, p, ch[2 * c], ch[2 * c + 1])
            power += pw
            fpower += fw
        for c in nb.prange(half):
            pw, fw = pair_forces(y, out, p, ch[2 * c + 1], ch[2 * c + 2])
            power += pw
            fpower += fw
    else:
        for c in nb.prange(half):
            pair_forces(y, out, p, ch[2 * c], ch[2 * c + 1])
        for c in nb.prange(half):
            pair_forces(y, out, p, ch[2 * c + 1], ch[2 * c + 2])
    for pw, fw in (
        pair_forces(y, out, p, ch[2 * half], p.pair_i.shape[0]),
        wall_forces(y, out, p, 0, p.wall_bead.shape[0]),
        moving_wall_forces(y, out, p),
    ):
        power += pw
        fpower += fw
    return power, fpower


@nb.njit(cache=CACHE, nogil=True)
def forces(y, out, p):
    """Generalised forces (N; N·m on the angles) at state ``y`` into ``out``, overwritten (the
    kernels of elastic, frictionless laws read only the coordinates, so ``y`` may be just
    them)."""
    forces_serial(y, out, p)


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
    """Forces in ``acc`` divided by the masses (moments of inertia for angles), in place."""
    for a in range(acc.shape[0]):
        acc[a] *= p.inv_mass[a]


@nb.njit(inline="always")
def works(dy, nq, power, fpower):
    """The rates of the work components at the end of ``dy``."""
    if RATES:
        dy[2 * nq] = power
    if TANGENTIAL:
        dy[2 * nq + FRICTION_WORK] = fpower


@nb.njit(cache=CACHE, nogil=True)
def rhs(t, y, dy, p):
    nq = velocities(y, dy, p)
    power, fpower = forces_serial(y, dy[nq : 2 * nq], p)
    accelerations(dy[nq : 2 * nq], p)
    works(dy, nq, power, fpower)


@nb.njit(cache=False, nogil=True)
def rhs_parallel(t, y, dy, p):
    """:func:`rhs` with the forces from :func:`forces_parallel`."""
    nq = velocities(y, dy, p)
    power, fpower = forces_parallel(y, dy[nq : 2 * nq], p)
    accelerations(dy[nq : 2 * nq], p)
    works(dy, nq, power, fpower)


@nb.njit(inline="always")
def wall_friction_jvp(y, v, out, p, i, nx, ny, arm, ddelta, normal, dnormal, a, b):
    """The differential of a wall's friction on bead i (:func:`wall_friction_on`, at ``arm``
    = R − δ/2) along ``v``, ``ddelta`` and ``dnormal`` the overlap's and the normal force's,
    into ``out``; returns the differential of its power."""
    nq = p.inv_mass.shape[0]
    tx = -ny
    ty = nx
    rot = p.rot_dof[i]
    omega = y[nq + rot]
    slip = y[nq + 2 * i] * tx + y[nq + 2 * i + 1] * ty - arm * omega
    dslip = v[nq + 2 * i] * tx + v[nq + 2 * i + 1] * ty - arm * v[nq + rot] + 0.5 * omega * ddelta
    ft = wall_friction(slip, normal, a, b)
    gs, gn = wall_friction_gradient(slip, normal, a, b)
    dft = gs * dslip + gn * dnormal
    out[2 * i] -= dft * tx
    out[2 * i + 1] -= dft * ty
    out[rot] += arm * dft - 0.5 * ft * ddelta
    return dft * slip + ft * dslip


@nb.njit(inline="always")
def damped_wall_jvp(delta, k, kd, rate, ddelta, drate):
    """A wall contact with a dissipative law, of overlap ``delta``, coefficients ``k`` and
    ``kd`` and overlap rate ``rate``, differentiated along an overlap change ``ddelta`` and a
    rate change ``drate``: the normal force's differential, the dissipated power's, and the
    normal force itself (0 where the force is clipped: no force, and the power −f δ̇)."""
    f = wall_force(delta, k)
    kk = wall_stiffness(delta, k)
    fd = wall_damping(delta, rate, k, kd)
    if f + fd > 0.0:
        gd, gr = wall_damping_gradient(delta, rate, k, kd)
        return (
            (kk + gd) * ddelta + gr * drate,
            (gd * ddelta + gr * drate) * rate + fd * drate,
            f + fd,
        )
    return 0.0, -(kk * ddelta * rate + f * drate), 0.0


@nb.njit(cache=CACHE, nogil=True)
def jvp(t, y, dy, v, jv, p):
    """J·v for J = ∂(rhs)/∂y: [v_dot; M⁻¹ ((∂F/∂q) v_q + (∂F/∂v) v_v); (∂P/∂y) v], P the
    powers taken out (those rows only with a dissipative or tangential law)."""
    nq = p.inv_mass.shape[0]
    p.calls[1] += 1
    for a in range(nq):
        jv[a] = v[nq + a]
        jv[nq + a] = 0.0
    out = jv[nq : 2 * nq]
    dpower = 0.0
    dfpower = 0.0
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
            if PAIR_RATES:
                # F = (f + d(δ, δ̇))₊ with δ̇ = −n·Δv: dδ = −n·dl and
                # dδ̇ = −(Δv·dl − (n·Δv)(n·dl))/r − n·dΔv
                dvx = y[nq + 2 * j] - y[nq + 2 * i]
                dvy = y[nq + 2 * j + 1] - y[nq + 2 * i + 1]
                rate = -(nx * dvx + ny * dvy)
                dux = v[nq + 2 * j] - v[nq + 2 * i]
                duy = v[nq + 2 * j + 1] - v[nq + 2 * i + 1]
                drate = -(dvx * dlx + dvy * dly + rate * ndl) / r - (nx * dux + ny * duy)
                kd = p.pair_c[c]
                fd = pair_damping(delta, rate, k, kd)
                total = f + fd
                if total > 0.0:
                    gd, gr = pair_damping_gradient(delta, rate, k, kd)
                    dtotal = -(kk + gd) * ndl + gr * drate
                    g = total / r
                    fx = dtotal * nx + g * (dlx - ndl * nx)
                    fy = dtotal * ny + g * (dly - ndl * ny)
                    dpower += (-gd * ndl + gr * drate) * rate + fd * drate
                    normal = total
                    dnormal = dtotal
                else:  # clipped: no force, and the power is −f δ̇
                    fx = 0.0
                    fy = 0.0
                    dpower += kk * ndl * rate - f * drate
                    normal = 0.0
                    dnormal = 0.0
            else:
                g = f / r
                fx = -kk * ndl * nx + g * (dlx - ndl * nx)
                fy = -kk * ndl * ny + g * (dly - ndl * ny)
                normal = f
                dnormal = -kk * ndl
            if PAIR_TANGENTIAL:
                # slip = (v_i − v_j)·t + R_i ω_i + R_j ω_j, t = (−n_y, n_x); the force on j is
                # f_t t, so d(f_t t) = df_t t + f_t dt with dt the turn of dn = (I − n nᵀ) dl/r
                # the arms d = R − δ/2 shorten as the overlap grows: dd = n·dl/2
                tx = -ny
                ty = nx
                ri = p.sphere_radius[i] - 0.5 * delta
                rj = p.sphere_radius[j] - 0.5 * delta
                ai = p.rot_dof[i]
                aj = p.rot_dof[j]
                spin = y[nq + ai] + y[nq + aj]
                wx = y[nq + 2 * i] - y[nq + 2 * j]
                wy = y[nq + 2 * i + 1] - y[nq + 2 * j + 1]
                dtx = -(dly - ny * ndl) / r
                dty = (dlx - nx * ndl) / r
                slip = wx * tx + wy * ty + ri * y[nq + ai] + rj * y[nq + aj]
                dslip = (
                    (v[nq + 2 * i] - v[nq + 2 * j]) * tx
                    + (v[nq + 2 * i + 1] - v[nq + 2 * j + 1]) * ty
                    + wx * dtx
                    + wy * dty
                    + ri * v[nq + ai]
                    + rj * v[nq + aj]
                    + 0.5 * ndl * spin
                )
                ta = p.pair_t[c, 0]
                tb = p.pair_t[c, 1]
                ft = pair_friction(slip, normal, ta, tb)
                gs, gn = pair_friction_gradient(slip, normal, ta, tb)
                dft = gs * dslip + gn * dnormal
                fx += dft * tx + ft * dtx
                fy += dft * ty + ft * dty
                out[ai] -= ri * dft + 0.5 * ft * ndl
                out[aj] -= rj * dft + 0.5 * ft * ndl
                dfpower += dft * slip + ft * dslip
            out[2 * j] += fx
            out[2 * j + 1] += fy
            out[2 * i] -= fx
            out[2 * i + 1] -= fy
    for c in range(p.wall_bead.shape[0]):
        i, nx, ny, delta = wall_overlap(y, p, c)
        if delta > 0.0:
            if WALL_RATES:
                s, dp, normal = damped_wall_jvp(
                    delta,
                    p.wall_k[c],
                    p.wall_c[c],
                    -(nx * y[nq + 2 * i] + ny * y[nq + 2 * i + 1]),
                    -(nx * v[2 * i] + ny * v[2 * i + 1]),
                    -(nx * v[nq + 2 * i] + ny * v[nq + 2 * i + 1]),
                )
                dpower += dp
            else:
                s = -wall_stiffness(delta, p.wall_k[c]) * (nx * v[2 * i] + ny * v[2 * i + 1])
                if WALL_TANGENTIAL:
                    normal = wall_force(delta, p.wall_k[c])
            out[2 * i] += s * nx
            out[2 * i + 1] += s * ny
            if WALL_TANGENTIAL:
                dfpower += wall_friction_jvp(
                    y, v, out, p, i, nx, ny, p.wall_radius[c] - 0.5 * delta,
                    -(nx * v[2 * i] + ny * v[2 * i + 1]), normal, s,
                    p.wall_t[c, 0], p.wall_t[c, 1],
                )  # fmt: skip
    for c in range(p.mwall_bead.shape[0]):
        i, w, nx, ny, delta = moving_wall_overlap(y, p, c)
        if delta > 0.0:
            if WALL_RATES:
                s, dp, normal = damped_wall_jvp(
                    delta,
                    p.mwall_k[c],
                    p.mwall_c[c],
                    y[nq + w] - (nx * y[nq + 2 * i] + ny * y[nq + 2 * i + 1]),
                    v[w] - (nx * v[2 * i] + ny * v[2 * i + 1]),
                    v[nq + w] - (nx * v[nq + 2 * i] + ny * v[nq + 2 * i + 1]),
                )
                dpower += dp
            else:
                s = -wall_stiffness(delta, p.mwall_k[c]) * (
                    nx * v[2 * i] + ny * v[2 * i + 1] - v[w]
                )
                if WALL_TANGENTIAL:
                    normal = wall_force(delta, p.mwall_k[c])
            out[2 * i] += s * nx
            out[2 * i + 1] += s * ny
            out[w] -= s
            if WALL_TANGENTIAL:
                dfpower += wall_friction_jvp(
                    y, v, out, p, i, nx, ny, p.mwall_radius[c] - 0.5 * delta,
                    v[w] - (nx * v[2 * i] + ny * v[2 * i + 1]), normal, s,
                    p.mwall_t[c, 0], p.mwall_t[c, 1],
                )  # fmt: skip
    for a in range(nq):
        out[a] *= p.inv_mass[a]
    works(jv, nq, dpower, dfpower)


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
# these serve every system of these laws. Compiled (or loaded from the disk cache) when
# this module is imported, but for J·v: when it is first used.
@nb.cfunc(RHS_SIG, cache=CACHE)
def cvode_rhs(t, y, ydot, ud):
    rhs(t, nvector_array(y), nvector_array(ydot), params_at(ud, DATA_TYPE))
    return 0


def _cvode_jtimes(v, jv, t, y, fy, ud, tmp):
    p = params_at(ud, DATA_TYPE)
    jvp(t, nvector_array(y), nvector_array(fy), nvector_array(v), nvector_array(jv), p)
    return 0


# compiled on first use: only CVODE's Newton iteration with the analytic J·v calls it
cvode_jtimes = LazyCfunc(JTIMES_SIG, _cvode_jtimes, CACHE)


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
