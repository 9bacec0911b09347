"""The paper's equations (1)–(5) written again with plain numpy, independently of granplug, for
cross-checks on small crystals with scipy's DOP853. Small N only: neighbour search is dense.

Nothing here imports granplug: coefficients, neighbours, walls, strikers, moving walls and their
freeze events are written out again from the paper's equations."""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

R = 9.025e-3
STEEL = (8000.0, 193e9, 0.3)  # density, Young's modulus, Poisson ratio (paper's Table 1)
POLYCARBONATE = (1200.0, 2.3e9, 0.37)


def compliance(m) -> float:
    return (1 - m[2] ** 2) / m[1]


def touching_walls(x, lines):
    """(bead, inward unit normal) for each bead whose centre is R from a wall line; ``lines``
    are (inward normal, a point on the line of wall-touching bead centres)."""
    walls = []
    for n, p0 in lines:
        n = np.asarray(n, dtype=float)
        for b in np.nonzero(np.isclose((x - p0) @ n, 0.0, atol=1e-9 * R))[0]:
            walls.append((int(b), n))
    return walls


def hexagon(n: int) -> tuple[np.ndarray, list, int]:
    """Sites of a hexagon of ``n`` beads per edge (rows horizontal, centre bead at the
    origin), its wall contacts, and the middle bead of the top row."""
    x = np.array(
        [
            ((m - (2 * n - 2 - abs(k)) / 2) * 2 * R, k * math.sqrt(3) * R)
            for k in range(-(n - 1), n)
            for m in range(2 * n - 1 - abs(k))
        ]
    )
    top = int(np.argmax(x[:, 1] - 1e-6 * np.abs(x[:, 0])))
    return x, touching_walls(x, hexagon_lines(n)), top


def hexagon_lines(n: int) -> list:
    """The hexagon's six edges as (inward unit normal, a point on the line of the edge beads'
    centres, one radius R inside the wall)."""
    h = (n - 1) * math.sqrt(3) * R  # bead-centre apothem
    lines = []
    for k in range(6):
        ang = math.pi / 2 + k * math.pi / 3
        out = np.array([math.cos(ang), math.sin(ang)])
        lines.append((-out, h * out))
    return lines


def reference_velocities(x, mats, walls, target, eta, v0, times, wall_mat=STEEL):
    """Bead velocities (T, N, 2) of the crystal with sites ``x``, bead materials ``mats``,
    wall contacts ``walls``, struck at bead ``target`` along ``eta`` at ``v0`` by a sphere of
    the target's material, from DOP853 at rtol 1e-11."""
    nb = len(x)
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    i, j = np.nonzero(np.triu(np.isclose(d, 2 * R, rtol=1e-9), 1))
    a = np.array(
        [
            4 / 3 / (compliance(mats[p]) + compliance(mats[q])) * math.sqrt(R / 2)
            for p, q in zip(i, j, strict=True)
        ]
    )
    wb = np.array([w[0] for w in walls])
    wn = np.array([w[1] for w in walls])
    bw = np.array([4 / 3 / (compliance(mats[q]) + compliance(wall_mat)) * math.sqrt(R) for q in wb])
    vol = 4 / 3 * math.pi * R**3
    mass = np.array([m[0] * vol for m in mats] + [mats[target][0] * vol])
    a_s = 4 / 3 / (2 * compliance(mats[target])) * math.sqrt(R / 2)
    eta = np.asarray(eta, dtype=float)

    def rhs(t, y):
        q = y[: 2 * (nb + 1)].reshape(-1, 2)
        f = np.zeros((nb + 1, 2))
        lij = x[j] - x[i] + q[j] - q[i]
        dist = np.linalg.norm(lij, axis=1)
        fij = (a * np.clip(2 * R - dist, 0, None) ** 1.5 / dist)[:, None] * lij  # on j
        np.add.at(f, j, fij)
        np.add.at(f, i, -fij)
        over = np.clip(-np.einsum("ij,ij->i", q[wb], wn), 0, None)  # R − (R + u·n)
        np.add.at(f, wb, (bw * over**1.5)[:, None] * wn)
        ls = 2 * R * eta + q[target] - q[nb]  # the striker sits behind the target
        fs = a_s * max(2 * R - np.linalg.norm(ls), 0.0) ** 1.5 / np.linalg.norm(ls) * ls
        f[target] += fs
        f[nb] -= fs
        return np.concatenate([y[2 * (nb + 1) :], (f / mass[:, None]).ravel()])

    y0 = np.zeros(4 * (nb + 1))
    y0[-2:] = v0 * eta
    ref = solve_ivp(rhs, (0, times[-1]), y0, method="DOP853", rtol=1e-11, atol=1e-16, t_eval=times)
    assert ref.success
    return ref.y[2 * (nb + 1) : 2 * (nb + 1) + 2 * nb].T.reshape(len(times), nb, 2)


def worst_error(system, sol, x, v_ref):
    """Worst relative L2 error of granplug's velocity field against ``v_ref`` (beads matched
    by position)."""
    order = [int(np.argmin(np.sum((system.geometry.sites - p) ** 2, axis=1))) for p in x]
    np.testing.assert_allclose(system.geometry.sites[order], x, atol=1e-12)
    v = system.velocity(sol.u)[:, order]
    return max(
        np.linalg.norm(v[k] - v_ref[k]) / np.linalg.norm(v_ref[k]) for k in range(1, len(v_ref))
    )


# --- the general model: strikers (delayed, angled, arrays), precompression, moving walls -----


def pair_list(x):
    """Touching pairs (i < j) of the sites ``x`` by a dense distance search."""
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    return np.nonzero(np.triu(np.isclose(d, 2 * R, rtol=1e-9), 1))


def a_coefficient(m1, m2) -> float:
    """Hertz A of two beads of radius R (R_iR_j/(R_i+R_j) = R/2)."""
    return 4 / 3 / (compliance(m1) + compliance(m2)) * math.sqrt(R / 2)


def b_coefficient(m_bead, m_wall) -> float:
    """Hertz B of a bead of radius R on a flat wall."""
    return 4 / 3 / (compliance(m_bead) + compliance(m_wall)) * math.sqrt(R)


def sphere_mass(m) -> float:
    return m[0] * 4 / 3 * math.pi * R**3


def balancing_wall_overlap(delta0, a, b) -> float:
    """The wall overlap that holds a flat-edge bead pushed outwards by its two inner
    neighbours at ±30° from the wall normal: B δw^{3/2} = 2 cos 30° · A δ0^{3/2}."""
    return (2 * math.cos(math.pi / 6) * a / b) ** (2 / 3) * delta0


def simulate(
    x,
    mats,
    walls,
    times,
    *,
    strikers=(),
    moving=(),
    delta0=0.0,
    wall_mat=STEEL,
    rtol=1e-11,
    atol=1e-16,
):
    """The crystal of sites ``x`` (bead materials ``mats``, wall contacts ``walls`` as from
    :func:`touching_walls`) on DOP853, sampled at ``times``.

    ``strikers``: dicts with ``target``, ``eta`` (unit direction), ``v0`` and optionally ``at``
    (s): a sphere of the target's material touching the target with zero overlap at ``at``,
    moving at v0 along eta; before ``at`` it is absent. ``moving``: dicts with ``bead`` and
    ``normal`` (from the removed site towards the bead), ``v0``, ``mass`` and ``mat``: a wall
    starting at the bead's surface moving along the normal, frozen (a scipy event) where its
    displacement returns to zero moving back. ``delta0``: precompression overlap (m) of every
    touching pair; the lattice is shrunk to spacing 2R − δ0 and every wall contact starts at
    the balancing overlap. Returns (velocities (T, N, 2), displacements (T, N, 2),
    freeze events [(t, wall index, wall velocity)])."""
    x = np.asarray(x, dtype=float)
    nb, ns, nm = len(x), len(strikers), len(moving)
    i, j = pair_list(x)
    a = np.array([a_coefficient(mats[p], mats[q]) for p, q in zip(i, j, strict=True)])
    y = x * (2 * R - delta0) / (2 * R)  # shrunk lattice: neighbours at 2R − δ0
    wb = np.array([w[0] for w in walls], dtype=int)
    wn = np.array([w[1] for w in walls], dtype=float).reshape(-1, 2)
    bw = np.array([b_coefficient(mats[q], wall_mat) for q in wb])
    dw = balancing_wall_overlap(delta0, a[0], bw[0]) if delta0 > 0 and len(bw) else 0.0
    st = np.array([s["target"] for s in strikers], dtype=int)
    eta = np.array([s["eta"] for s in strikers], dtype=float).reshape(-1, 2)
    a_s = np.array([a_coefficient(mats[t], mats[t]) for t in st])
    at = np.array([s.get("at", 0.0) for s in strikers])
    m_b = np.array([sphere_mass(m) for m in mats])
    m_s = np.array([sphere_mass(mats[t]) for t in st])
    mb = np.array([w["bead"] for w in moving], dtype=int)
    mn = np.array([w["normal"] for w in moving], dtype=float).reshape(-1, 2)
    mk = np.array([b_coefficient(mats[w["bead"]], w["mat"]) for w in moving])
    mm = np.array([w["mass"] for w in moving], dtype=float)
    nq = 2 * nb + 2 * ns + nm
    inv = np.concatenate([np.repeat(1 / m_b, 2), np.repeat(1 / m_s, 2), 1 / mm])

    def rhs(t, u, active, free):
        q = u[:nq]
        qb = q[: 2 * nb].reshape(nb, 2)
        qs = q[2 * nb : 2 * nb + 2 * ns].reshape(ns, 2)
        w = q[2 * nb + 2 * ns :]
        fb = np.zeros((nb, 2))
        fs = np.zeros((ns, 2))
        fw = np.zeros(nm)
        lij = y[j] - y[i] + qb[j] - qb[i]
        r = np.linalg.norm(lij, axis=1)
        f = (a * np.clip(2 * R - r, 0, None) ** 1.5 / r)[:, None] * lij  # on j, along i -> j
        np.add.at(fb, j, f)
        np.add.at(fb, i, -f)
        if len(wb):
            over = np.clip(dw - np.einsum("ij,ij->i", qb[wb], wn), 0, None)
            np.add.at(fb, wb, (bw * over**1.5)[:, None] * wn)
        for k in np.nonzero(active)[0]:
            ls = y[st[k]] + qb[st[k]] - (y[st[k]] - 2 * R * eta[k] + qs[k])  # sphere -> target
            rs = math.hypot(*ls)
            fk = a_s[k] * max(2 * R - rs, 0.0) ** 1.5 / rs * ls
            fb[st[k]] += fk
            fs[k] -= fk
        if nm:
            over = np.clip(w - np.einsum("ij,ij->i", qb[mb], mn), 0, None)  # wall catches up
            fm = mk * over**1.5
            np.add.at(fb, mb, fm[:, None] * mn)
            fw -= fm
        acc = np.concatenate([fb.ravel(), fs.ravel(), fw]) * inv
        acc[2 * nb + 2 * ns :] *= free
        return np.concatenate([u[nq:], acc])

    u = np.zeros(2 * nq)
    active = at == 0.0
    for k in np.nonzero(active)[0]:
        u[nq + 2 * nb + 2 * k : nq + 2 * nb + 2 * k + 2] = strikers[k]["v0"] * eta[k]
    free = np.ones(nm)
    for k, w in enumerate(moving):
        u[nq + 2 * nb + 2 * ns + k] = w["v0"]
    times = np.asarray(times, dtype=float)
    out = np.full((len(times), 2 * nq), np.nan)
    if times[0] == 0.0:
        out[0] = u
    t, t_end, freezes = 0.0, times[-1], []
    starts = sorted({float(s) for s in at if s > 0})
    while t < t_end:
        t_stop = min([s for s in starts if s > t] + [t_end])
        events = []
        for k in np.nonzero(free)[0]:

            def g(t, u, *args, k=k):
                return u[2 * nb + 2 * ns + k]

            g.terminal, g.direction = True, -1
            events.append((k, g))
        sel = (times > t) & (times <= t_stop)
        sol = solve_ivp(
            rhs,
            (t, t_stop),
            u,
            method="DOP853",
            rtol=rtol,
            atol=atol,
            events=[g for _, g in events] or None,
            args=(active, free),
            dense_output=True,
        )
        assert sol.success, sol.message
        t_new = float(sol.t[-1])
        done = sel & (times <= t_new)
        if done.any():
            out[done] = sol.sol(times[done]).T
        u = sol.y[:, -1].copy()
        if sol.status == 1:  # a wall came back: freeze it
            for (k, _), te in zip(events, sol.t_events, strict=True):
                c = 2 * nb + 2 * ns + k
                # walls that meet their roots together (by symmetry) may be reported one at
                # a time: a wall back at zero to rounding (1e-12 R), moving in, freezes too
                if len(te) or (abs(u[c]) <= 1e-12 * R and u[nq + c] < 0):
                    freezes.append((t_new, k, float(u[nq + c])))
                    u[c] = u[nq + c] = 0.0
                    free[k] = 0.0
        for k in np.nonzero((at > t) & (at <= t_new))[0]:
            if at[k] == t_new:  # the strike starts: touching its target, moving at v0
                c = 2 * nb + 2 * k
                u[c : c + 2] = u[2 * st[k] : 2 * st[k] + 2]
                u[nq + c : nq + c + 2] = strikers[k]["v0"] * eta[k]
                active[k] = True
        t = t_new
    v = out[:, nq : nq + 2 * nb].reshape(len(times), nb, 2)
    q = out[:, : 2 * nb].reshape(len(times), nb, 2)
    return v, q, freezes


def field_error(system, sol, x, v_ref, skip=1) -> float:
    """Worst relative L2 error over the samples (from ``skip`` on) of granplug's bead velocities
    against ``v_ref``, beads matched by their lattice sites ``x``."""
    order = [int(np.argmin(np.sum((system.geometry.sites - p) ** 2, axis=1))) for p in x]
    np.testing.assert_allclose(system.geometry.sites[order], x, atol=1e-12)
    v = system.velocity(sol.u)[:, order]
    return max(
        np.linalg.norm(v[k] - v_ref[k]) / np.linalg.norm(v_ref[k]) for k in range(skip, len(v_ref))
    )


# --- material regions: each bead's material from shapes applied in order, the later winning --


def in_disc(x, centre, radius) -> np.ndarray:
    """Which sites of ``x`` lie strictly within ``radius`` of ``centre``."""
    return np.array([math.dist(p, centre) < radius for p in x])


def in_annulus(x, centre, inner, outer) -> np.ndarray:
    """Which sites of ``x`` lie strictly between the circles of radii ``inner`` and ``outer``
    about ``centre``."""
    return np.array([inner < math.dist(p, centre) < outer for p in x])


def region_materials(base, regions) -> list:
    """One material per site: ``base``, then each (mask, material) of ``regions`` in turn
    over the sites where its mask is true, so a later region wins where two overlap."""
    mats = [base] * len(regions[0][0])
    for mask, mat in regions:
        for i in np.flatnonzero(mask):
            mats[i] = mat
    return mats


# --- friction and rotation ----------------------------------------------------------------


def simulate_friction(x, mats, lines, times, *, target, eta, v0, mu, gamma, damping=0.0,
                      wall_mat=STEEL, rtol=1e-10):  # fmt: skip
    """A crystal of beads of radius R at the sites ``x`` (materials ``mats``), held by the wall
    lines ``lines`` (inward normal, a point on the line of wall-touching bead centres), struck
    at bead ``target`` along ``eta`` at ``v0`` by a free sphere of its material; every bead and
    the striker turn. Every two beads interact when they overlap, every bead with every wall
    line. The normal force is (A δ^{3/2} + η m_eff √(R_eff δ) δ̇)₊ (``damping`` = η,
    Kuwabara–Kono) and the friction, at the contact point R − δ/2 from each centre,
    f = sign(v_t) min(μ F_n, γ m_eff |v_t|) against the slip v_t of the two surfaces along
    t = (−n_y, n_x) (n from the first body to the second; for a wall, into the basin), which
    turns each body by the arm times f; I = 2/5 m R². The right-hand side is a plain loop
    compiled by numba (a numpy one takes a minute for 19 beads: the contacts at zero overlap
    make DOP853 take ~10⁵ evaluations). On DOP853 at ``rtol``, sampled at ``times``. Returns
    the beads' velocities (T, N, 2), angular velocities (T, N) and the work the damping and
    the friction have done (T,)."""
    import numba

    x = np.asarray(x, dtype=float)
    nb = len(x)
    ns = nb + 1  # the striker last
    mat = list(mats) + [mats[target]]
    c = np.array([compliance(m) for m in mat])
    mass = np.array([m[0] * 4 / 3 * math.pi * R**3 for m in mat])
    inertia = 0.4 * mass * R**2
    eta = np.asarray(eta, dtype=float)
    site = np.vstack([x, x[target] - 2 * R * eta])
    pi, pj = np.triu_indices(nb, 1)
    pi = np.append(pi, target).astype(np.int64)  # the striker touches its target only
    pj = np.append(pj, nb).astype(np.int64)
    a = 4 / 3 / (c[pi] + c[pj]) * math.sqrt(R / 2)
    m_ij = mass[pi] * mass[pj] / (mass[pi] + mass[pj])
    wn = np.array([n for n, _ in lines], dtype=float)
    wp = np.array([p - R * np.asarray(n) for n, p in lines], dtype=float)  # on the wall
    b = 4 / 3 / (c[:nb] + compliance(wall_mat)) * math.sqrt(R)

    @numba.njit
    def rhs(t, y):
        dy = np.zeros_like(y)
        dy[: 3 * ns] = y[3 * ns : 6 * ns]
        power = 0.0
        fx, fy, tq = np.zeros(ns), np.zeros(ns), np.zeros(ns)
        for k in range(pi.shape[0]):
            i, j = pi[k], pj[k]
            lx = site[j, 0] + y[2 * j] - site[i, 0] - y[2 * i]
            ly = site[j, 1] + y[2 * j + 1] - site[i, 1] - y[2 * i + 1]
            r = math.sqrt(lx * lx + ly * ly)
            delta = 2 * R - r
            if delta <= 0:
                continue
            nx, ny = lx / r, ly / r
            vix, viy = y[3 * ns + 2 * i], y[3 * ns + 2 * i + 1]
            vjx, vjy = y[3 * ns + 2 * j], y[3 * ns + 2 * j + 1]
            rate = -(nx * (vjx - vix) + ny * (vjy - viy))
            elastic = a[k] * delta**1.5
            fn = max(elastic + damping * m_ij[k] * math.sqrt(R / 2 * delta) * rate, 0.0)
            power += (fn - elastic) * rate
            tx, ty = -ny, nx
            arm = R - delta / 2
            slip = (vix - vjx) * tx + (viy - vjy) * ty + arm * (y[5 * ns + i] + y[5 * ns + j])
            ft = math.copysign(min(mu * fn, gamma * m_ij[k] * abs(slip)), slip)
            power += ft * slip
            fx[j] += fn * nx + ft * tx
            fy[j] += fn * ny + ft * ty
            fx[i] -= fn * nx + ft * tx
            fy[i] -= fn * ny + ft * ty
            tq[i] -= arm * ft
            tq[j] -= arm * ft
        for i in range(nb):
            for w in range(wn.shape[0]):
                d = (site[i, 0] + y[2 * i] - wp[w, 0]) * wn[w, 0] + (
                    site[i, 1] + y[2 * i + 1] - wp[w, 1]
                ) * wn[w, 1]
                delta = R - d
                if delta <= 0:
                    continue
                vx, vy = y[3 * ns + 2 * i], y[3 * ns + 2 * i + 1]
                rate = -(vx * wn[w, 0] + vy * wn[w, 1])
                elastic = b[i] * delta**1.5
                fn = max(elastic + damping * mass[i] * math.sqrt(R * delta) * rate, 0.0)
                power += (fn - elastic) * rate
                tx, ty = -wn[w, 1], wn[w, 0]
                arm = R - delta / 2
                slip = vx * tx + vy * ty - arm * y[5 * ns + i]
                ft = math.copysign(min(mu * fn, gamma * mass[i] * abs(slip)), slip)
                power += ft * slip
                fx[i] += fn * wn[w, 0] - ft * tx
                fy[i] += fn * wn[w, 1] - ft * ty
                tq[i] += arm * ft
        for s in range(ns):
            dy[3 * ns + 2 * s] = fx[s] / mass[s]
            dy[3 * ns + 2 * s + 1] = fy[s] / mass[s]
            dy[5 * ns + s] = tq[s] / inertia[s]
        dy[6 * ns] = power
        return dy

    y0 = np.zeros(6 * ns + 1)
    y0[3 * ns + 2 * nb : 3 * ns + 2 * nb + 2] = v0 * eta
    ref = solve_ivp(rhs, (0, times[-1]), y0, method="DOP853", rtol=rtol, atol=1e-16, t_eval=times)
    assert ref.success, ref.message
    v = ref.y[3 * ns : 3 * ns + 2 * nb].T.reshape(len(times), nb, 2)
    return v, ref.y[5 * ns : 5 * ns + nb].T, ref.y[-1]


# --- beads of their own sizes ----------------------------------------------------------------


def simulate_sizes(x, radii, mats, lines, times, *, target, eta, v0, wall_mat=STEEL, rtol=1e-11):
    """A crystal of beads of radii ``radii`` (N,) m at the sites ``x``, held by walls one
    nominal radius R outside the ``lines`` (as from :func:`hexagon_lines`), struck at bead
    ``target`` along ``eta`` at ``v0`` by a sphere of the target's radius and material
    touching it at t = 0; on DOP853 at ``rtol``, sampled at ``times``. No neighbour list:
    every two beads interact when they overlap and every bead with every wall line (a gap
    closes wherever it is), by the paper's Hertz laws with each bead's own radius:
    A_ij = 4/3 (c_i + c_j)^{−1} (R_i R_j/(R_i + R_j))^{1/2} on (R_i + R_j − |l_ij|)₊,
    B_i = 4/3 (c_i + c_w)^{−1} R_i^{1/2} on (R_i − d_i)₊, masses ρ_i (4/3) π R_i³. Returns
    the bead velocities (T, N, 2)."""
    x, rad = np.asarray(x, dtype=float), np.asarray(radii, dtype=float)
    nb = len(x)
    i, j = np.triu_indices(nb, 1)
    c = np.array([compliance(m) for m in mats])
    a = 4 / 3 / (c[i] + c[j]) * np.sqrt(rad[i] * rad[j] / (rad[i] + rad[j]))
    wn = np.array([n for n, _ in lines], dtype=float)
    wp = np.array([p - R * np.asarray(n) for n, p in lines], dtype=float)  # on the wall
    b = 4 / 3 / (c + compliance(wall_mat)) * np.sqrt(rad)
    r_s = rad[target]
    mass = np.array([m[0] * 4 / 3 * math.pi * r**3 for m, r in zip(mats, rad, strict=True)])
    m_s = mats[target][0] * 4 / 3 * math.pi * r_s**3
    a_s = 4 / 3 / (2 * c[target]) * math.sqrt(r_s / 2)
    eta = np.asarray(eta, dtype=float)
    s0 = x[target] - 2 * r_s * eta  # the striker's centre at t = 0

    def rhs(t, y):
        q = y[: 2 * nb + 2].reshape(-1, 2)
        pos = x + q[:nb]
        f = np.zeros((nb + 1, 2))
        lij = pos[j] - pos[i]
        dist = np.linalg.norm(lij, axis=1)
        fij = (a * np.clip(rad[i] + rad[j] - dist, 0, None) ** 1.5 / dist)[:, None] * lij
        np.add.at(f, j, fij)
        np.add.at(f, i, -fij)
        d = np.einsum("bwk,wk->bw", pos[:, None, :] - wp[None], wn)  # centre to each wall
        over = np.clip(rad[:, None] - d, 0, None)
        f[:nb] += (b[:, None] * over**1.5) @ wn
        ls = pos[target] - (s0 + q[nb])  # striker -> target
        fs = a_s * max(2 * r_s - np.linalg.norm(ls), 0.0) ** 1.5 / np.linalg.norm(ls) * ls
        f[target] += fs
        f[nb] -= fs
        acc = f / np.append(mass, m_s)[:, None]
        return np.concatenate([y[2 * nb + 2 :], acc.ravel()])

    y0 = np.zeros(4 * (nb + 1))
    y0[-2:] = v0 * eta
    ref = solve_ivp(rhs, (0, times[-1]), y0, method="DOP853", rtol=rtol, atol=1e-16, t_eval=times)
    assert ref.success, ref.message
    return ref.y[2 * (nb + 1) : 2 * (nb + 1) + 2 * nb].T.reshape(len(times), nb, 2)
