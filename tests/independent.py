"""The paper's equations (1)–(5) written again with plain numpy, independently of granplug, for
cross-checks on small crystals with scipy's DOP853. Small N only: neighbour search is dense."""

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
    h = (n - 1) * math.sqrt(3) * R  # bead-centre apothem
    lines = []
    for k in range(6):
        ang = math.pi / 2 + k * math.pi / 3
        out = np.array([math.cos(ang), math.sin(ang)])
        lines.append((-out, h * out))
    top = int(np.argmax(x[:, 1] - 1e-6 * np.abs(x[:, 0])))
    return x, touching_walls(x, lines), top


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
