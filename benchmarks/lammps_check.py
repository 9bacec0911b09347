"""granplug against LAMMPS GRANULAR: one small struck crystal in both, their agreement as a table.

A hexagonal patch of 61 steel beads (granplug's hexagon basin of size 5, R = 9.025 mm) is struck
on the middle bead of its top edge by a free steel sphere at 0.4 m/s, with no walls (granplug's
hexagon always has six, so the crystal is built from its sites with a Geometry of its own) and
between the hexagon's two horizontal walls (in LAMMPS ``fix wall/gran`` on two y planes, applied
to the beads only: granplug's walls do not touch the striker). Each runs with the elastic laws
(``hertz``, ``wall-hertz``) and with Kuwabara–Kono's damping (``hertz-viscoelastic``,
``wall-hertz-viscoelastic``, η = 2.25e7 1/(m·s): a head-on collision at 0.4 m/s rebounds with
e = 0.90), which LAMMPS runs as docs/model.md maps it::

    pair_style granular
    pair_coeff * * hertz/material E η ν damping viscoelastic &
        tangential linear_nohistory 0 0 limit_damping

granplug integrates with CVODE Adams at rtol 1e-13 (the reference; how far rtol 1e-12 is from it
is printed under the table); LAMMPS (``dimension 2``, ``atom_style sphere``, each atom's mass set
to granplug's sphere mass, ``fix nve/sphere`` + ``fix enforce2d``) with its velocity Verlet at
each ``--dt`` and at half of it. The columns:

- worst velocity error: the largest, over the samples every 10 µs, of the relative L2 error of
  the velocity field of every sphere (the striker's too), ||v_LAMMPS - v_granplug|| /
  ||v_granplug||;
- KE error: the relative error of the kinetic energy (every sphere) at the end;
- dissipated W/E0: the work the damping took out by the end (granplug's ledger), as a fraction
  of the initial energy E0; its error is LAMMPS's E0 - kinetic - elastic energy (the elastic
  energy of LAMMPS's positions by granplug's potential: LAMMPS's granular pair style reports no
  energy) against it, as a fraction of E0;
- ratio: the worst velocity error at dt over that at dt/2 (4: second order; 2: first order).

A second table says where LAMMPS's error comes from, by stepping granplug's own right-hand side
with LAMMPS's Verlet at the same dt: exactly as LAMMPS steps (positions kept as absolute
coordinates, the forces at the new positions and the half-step velocities), which LAMMPS should
match to round-off if the force laws are the same; the same Verlet in granplug's displacements
from the lattice sites (no absolute coordinates to round dt·v onto); and that, with the forces
taking a prediction of the full-step velocity, v(t + dt/2) + dt/2·a(t), instead of the half-step
one.

A last case runs LAMMPS without ``limit_damping`` (its force may then pull on an opening
contact, which granplug's clipped force never does), to show what the keyword is worth.

Set-up, once, from the repository root (LAMMPS is not a dependency of granplug: it goes into the
project's .venv by hand and stays out of pyproject.toml and uv.lock)::

    apt-get install -y libmpich12
    .venv/bin/uv pip install lammps
    mkdir -p .venv/lammps-mpi
    ln -sf /usr/lib/x86_64-linux-gnu/libmpich.so.12 .venv/lammps-mpi/libmpi.so.12

The PyPI wheel links against libmpi.so.12, which Debian's MPICH calls libmpich.so.12: the link's
folder goes on the loader's path (it must be set before Python starts). Then::

    LD_LIBRARY_PATH=$PWD/.venv/lammps-mpi OMP_NUM_THREADS=1 \\
        .venv/bin/python benchmarks/lammps_check.py [--dt 8e-9 1e-9] [--only WORD ...]

About 2½ minutes on the 2-core development machine under load (4.7 million LAMMPS steps of 62
atoms on one core, most of the time). Not a test: ``make test`` does not run it.
"""

from __future__ import annotations

import argparse
import math
import sys
import sysconfig
import time
from dataclasses import dataclass

import numba as nb
import numpy as np
from scipy.spatial import cKDTree

import granplug
from granplug import Geometry
from granplug.app.plugins import get_plugins
from granplug.physics.system import SystemBuilder

R = 9.025e-3
V0 = 0.4
ETA = 2.25e7  # 1/(m·s): restitution 0.90 for two beads at 0.4 m/s (hexagon_viscoelastic.toml)
SIZE = 5  # beads per edge: 61 beads
EVERY = 10e-6
RTOL_REF = 1e-13


@dataclass(frozen=True)
class Case:
    name: str
    walls: bool
    damping: float
    t_end: float
    limit_damping: bool = True


CASES = [
    Case("no walls, hertz", False, 0.0, 200e-6),
    Case("no walls, hertz-viscoelastic", False, ETA, 200e-6),
    Case("2 walls, hertz + wall-hertz", True, 0.0, 400e-6),
    Case("2 walls, hertz-viscoelastic + wall-hertz-viscoelastic", True, ETA, 400e-6),
    Case("no walls, hertz-viscoelastic; LAMMPS without limit_damping", False, ETA, 200e-6, False),
]


def _setup_lines() -> list[str]:
    multiarch = sysconfig.get_config_var("MULTIARCH") or "x86_64-linux-gnu"
    return [
        "apt-get install -y libmpich12",
        ".venv/bin/uv pip install lammps",
        "mkdir -p .venv/lammps-mpi",
        f"ln -sf /usr/lib/{multiarch}/libmpich.so.12 .venv/lammps-mpi/libmpi.so.12",
        "LD_LIBRARY_PATH=$PWD/.venv/lammps-mpi OMP_NUM_THREADS=1 "
        ".venv/bin/python benchmarks/lammps_check.py",
    ]


def import_lammps():
    """The lammps module, or the set-up instructions (one command a line) and exit 2."""
    try:
        import lammps

        probe = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        ok = probe.has_package("GRANULAR")
        probe.close()
        if not ok:
            raise ImportError("this LAMMPS was built without the GRANULAR package")
        return lammps
    except (ImportError, OSError) as exc:
        print(f"LAMMPS is not usable here ({exc}).", file=sys.stderr)
        print("Set it up from the repository root, one command a line:", file=sys.stderr)
        for line in _setup_lines():
            print(f"    {line}", file=sys.stderr)
        sys.exit(2)


def _num(x: float) -> str:
    """A float as LAMMPS reads it back exactly."""
    return repr(float(x))


def mass_convention(lammps, density: float) -> str:
    """What LAMMPS's own commands make a sphere's mass in ``dimension 2``, measured."""
    lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    lmp.commands_string(
        f"""
        units si
        dimension 2
        atom_style sphere
        boundary f f p
        region box block -1 1 -1 1 -0.5 0.5
        create_box 1 box
        create_atoms 1 single 0 0 0
        set atom 1 diameter {_num(2 * R)}
        """
    )
    created = float(lmp.numpy.extract_atom("rmass")[0])
    lmp.command(f"set atom 1 density {_num(density)}")
    dens = float(lmp.numpy.extract_atom("rmass")[0])
    lmp.command(f"set atom 1 density/disc {_num(density)}")
    disc = float(lmp.numpy.extract_atom("rmass")[0])
    version = lmp.version()
    lmp.close()
    sphere = density * 4.0 / 3.0 * math.pi * R**3
    kind = "a sphere's" if math.isclose(dens, sphere, rel_tol=1e-12) else "NOT a sphere's"
    return (
        f"LAMMPS {version} in dimension 2: create_atoms gives {created:.4g} kg (diameter 1, "
        f"density 1) and `set diameter` keeps it; `set density {density:g}` gives {dens:.6g} "
        f"kg, {kind} mass ρ·4/3·πR³ = {sphere:.6g} kg; only `set density/disc` gives a "
        f"disc's πR²ρ ({disc:.4g}, ρ read per m²). This script sets each atom's mass to "
        f"granplug's {sphere:.6g} kg with `set atom * mass`."
    )


def build_system(case: Case):
    """granplug's crystal of ``case``: the hexagon's sites, its top and bottom walls or none,
    a striker on the top edge's middle bead."""
    pl = get_plugins()
    steel = pl.get("material", "steel")
    hexagon = pl.get("basin", "hexagon")(size=SIZE, radius=R).geometry()
    walls = [w for w in hexagon.walls if w.name in ("top", "bottom")] if case.walls else []
    geom = Geometry("hexagon patch", hexagon.sites, R, walls, hexagon.edges, hexagon.corners)
    if case.damping:
        pair = pl.get("contact law", "hertz-viscoelastic")(damping=case.damping)
        wall = pl.get("contact law", "wall-hertz-viscoelastic")(damping=case.damping)
    else:
        pair = pl.get("contact law", "hertz")()
        wall = pl.get("contact law", "wall-hertz")()
    builder = SystemBuilder(geom, [steel] * geom.n_beads, steel, pair, wall)
    builder.add_striker(geom.edge("top").middle, (0.0, -1.0), V0)
    system = builder.build()
    assert not system.callbacks  # a striker from t = 0: nothing happens between the samples
    return system, steel, walls


def spheres_velocity(system, u: np.ndarray) -> np.ndarray:
    """(..., n_spheres, 2) velocities of beads and striker."""
    ns = len(system.sphere_sites)
    return u[..., system.nq : system.nq + 2 * ns].reshape(*u.shape[:-1], ns, 2)


def run_granplug(system, times: np.ndarray, rtol: float) -> np.ndarray:
    prob = system.ode_problem((0.0, float(times[-1])), rtol=rtol)
    sol = granplug.solve(prob, "cvode-adams", saveat=times, progress=False)
    if sol.retcode != "Success":
        raise RuntimeError(f"granplug's solve ended with {sol.retcode}")
    return np.asarray(sol.u)


def run_lammps(lammps, system, steel, walls, case: Case, dt: float, times: np.ndarray):
    """LAMMPS's positions and velocities (T, n_spheres, 2) at ``times``."""
    x0 = system.sphere_sites
    ns = len(x0)
    lo, hi = x0.min(axis=0) - 4 * R, x0.max(axis=0) + 4 * R
    mass = steel.sphere_mass(R)
    model = (
        f"hertz/material {_num(steel.youngs_modulus)} {_num(case.damping)} "
        f"{_num(steel.poisson_ratio)} damping viscoelastic tangential linear_nohistory 0.0 0.0"
        + (" limit_damping" if case.limit_damping else "")
    )
    lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    lmp.commands_string(
        f"""
        units si
        dimension 2
        atom_style sphere
        atom_modify map array sort 0 0
        boundary f f p
        comm_modify vel yes
        region box block {_num(lo[0])} {_num(hi[0])} {_num(lo[1])} {_num(hi[1])} -0.5 0.5
        create_box 1 box
        """
    )
    for px, py in x0:
        lmp.command(f"create_atoms 1 single {_num(px)} {_num(py)} 0.0 units box")
    v0 = spheres_velocity(system, system.u0)
    lmp.commands_string(
        f"""
        set atom * diameter {_num(2 * R)}
        set atom * mass {_num(mass)}
        pair_style granular
        pair_coeff * * {model}
        neighbor {_num(0.1 * R)} bin
        neigh_modify delay 0 every 1 check yes
        fix integrate all nve/sphere
        fix plane all enforce2d
        timestep {_num(dt)}
        """
    )
    for i in np.flatnonzero(np.any(v0 != 0.0, axis=1)):
        lmp.command(f"set atom {i + 1} vx {_num(v0[i, 0])} vy {_num(v0[i, 1])}")
    if walls:
        ys = sorted(w.start[1] for w in walls)
        lmp.command(f"group beads id 1:{system.n_beads}")
        planes = f"yplane {_num(ys[0])} {_num(ys[1])}"
        lmp.command(f"fix walls beads wall/gran granular {model} {planes}")
    rmass = lmp.numpy.extract_atom("rmass")
    if not np.allclose(rmass[:ns], mass, rtol=1e-15, atol=0.0):
        raise RuntimeError("LAMMPS did not take the masses it was given")

    def state() -> tuple[np.ndarray, np.ndarray]:
        order = np.argsort(lmp.numpy.extract_atom("id")[:ns])
        return (
            np.array(lmp.numpy.extract_atom("x")[order, :2]),
            np.array(lmp.numpy.extract_atom("v")[order, :2]),
        )

    xs, vs = [], []
    x, v = state()
    xs.append(x)
    vs.append(v)
    for k in range(1, len(times)):
        steps = round((times[k] - times[k - 1]) / dt)
        # one run as far as the integrator goes: after the first, no set-up between chunks
        lmp.command(f"run {steps} pre {'yes' if k == 1 else 'no'} post no")
        x, v = state()
        xs.append(x)
        vs.append(v)
    pe = lmp.get_thermo("pe")
    lmp.close()
    return np.array(xs), np.array(vs), pe


@nb.njit(cache=True)
def _verlet(rhs, y, dy, data, dt, steps, nq, sites, absolute, predict, z):  # pragma: no cover
    """LAMMPS's velocity Verlet on granplug's RHS (``dy`` holds the last forces): half kick,
    drift, forces at the new positions with the half-step velocities, half kick.

    ``absolute``: the positions are kept as LAMMPS keeps them, absolute coordinates x = site +
    q in ``z[:len(sites)]`` (each drift adds dt·v to x, and q is x − site), not as granplug's
    displacements q. ``predict``: the forces take the velocities v(t + dt/2) + dt/2·a(t), a
    prediction of v(t + dt), instead of the half-step ones (in ``z[nq:2nq]``)."""
    ns = len(sites)
    for _ in range(steps):
        for i in range(nq):
            y[nq + i] += 0.5 * dt * dy[nq + i]
        if absolute:
            for i in range(ns):
                z[i] += dt * y[nq + i]
                y[i] = z[i] - sites[i]
            for i in range(ns, nq):
                y[i] += dt * y[nq + i]
        else:
            for i in range(nq):
                y[i] += dt * y[nq + i]
        if predict:
            for i in range(nq):
                z[nq + i] = y[nq + i]
                y[nq + i] += 0.5 * dt * dy[nq + i]
            rhs(0.0, y, dy, data)
            for i in range(nq):
                y[nq + i] = z[nq + i]
        else:
            rhs(0.0, y, dy, data)
        for i in range(nq):
            y[nq + i] += 0.5 * dt * dy[nq + i]


def run_verlet(
    system, dt: float, times: np.ndarray, absolute: bool = True, predict: bool = False
) -> np.ndarray:
    """Sphere velocities (T, n_spheres, 2) of granplug's equations stepped as LAMMPS steps
    them: by default exactly so (absolute positions, half-step velocities in the forces);
    ``absolute=False`` keeps granplug's displacements instead, ``predict`` puts a predicted
    full-step velocity into the forces (see :func:`_verlet`)."""
    y = system.u0.copy()
    dy = np.zeros_like(y)
    z = np.zeros_like(y)
    sites = np.ascontiguousarray(system.sphere_sites.ravel())
    z[: len(sites)] = sites
    data = system.data
    system.kernels.rhs(0.0, y, dy, data)  # LAMMPS's set-up: forces at t = 0 with v(0)
    out = [spheres_velocity(system, y).copy()]
    for k in range(1, len(times)):
        steps = round((times[k] - times[k - 1]) / dt)
        _verlet(system.kernels.rhs, y, dy, data, dt, steps, system.nq, sites, absolute, predict, z)
        out.append(spheres_velocity(system, y).copy())
    return np.array(out)


def worst_velocity_error(v: np.ndarray, ref: np.ndarray) -> float:
    """max over samples t > 0 of ||v - ref|| / ||ref||."""
    num = np.linalg.norm((v - ref).reshape(len(ref), -1), axis=1)[1:]
    den = np.linalg.norm(ref.reshape(len(ref), -1), axis=1)[1:]
    return float(np.max(num / den))


def new_contacts(system, walls, x: np.ndarray) -> int:
    """Overlaps in LAMMPS's positions (T, n, 2) that granplug's fixed contact list does not
    hold (bead pairs not touching at t = 0, beads past a wall plane they did not touch)."""
    pairs = zip(system.arrays.pair_i, system.arrays.pair_j, strict=True)
    listed = {(min(i, j), max(i, j)) for i, j in pairs}
    on_wall = set(system.arrays.wall_bead.tolist())
    count = 0
    for xk in x:
        for i, j in cKDTree(xk).query_pairs(2 * R):
            count += (min(i, j), max(i, j)) not in listed
        for w in walls:
            gap = (xk[: system.n_beads] - np.asarray(w.start)) @ np.asarray(w.normal)
            count += sum(1 for b in np.flatnonzero(gap < R) if b not in on_wall)
    return count


def measure(lammps, case: Case, dts: list[float]) -> list[dict]:
    """One row per LAMMPS timestep of ``dts`` (each run at dt and dt/2) against one granplug
    reference."""
    system, steel, walls = build_system(case)
    times = np.arange(round(case.t_end / EVERY) + 1) * EVERY
    ref = run_granplug(system, times, RTOL_REF)
    loose = run_granplug(system, times, 10 * RTOL_REF)
    v_ref = spheres_velocity(system, ref)
    mass = system.masses[0::2][: len(system.sphere_sites), None]  # (n_spheres, 1), kg

    def kinetic(v):
        return 0.5 * np.sum(mass * v * v, axis=(-1, -2))

    e0 = float(system.total_energy(ref[0]))
    w_ref = float(system.dissipated_energy(ref[-1]))
    common = {
        "case": case,
        "reference": worst_velocity_error(spheres_velocity(system, loose), v_ref),
        "ledger": abs(float(system.total_energy(ref[-1])) + w_ref - e0) / e0,
        "w": w_ref / e0,
    }
    rows = []
    for dt in dts:
        row = {**common, "dt": dt}
        for key, step in (("dt", dt), ("half", dt / 2)):
            x, v, pe = run_lammps(lammps, system, steel, walls, case, step, times)
            if pe != 0.0:
                row["pe"] = pe
            row[f"{key}_v"] = worst_velocity_error(v, v_ref)
            row[f"{key}_ke"] = abs(kinetic(v[-1]) - kinetic(v_ref[-1])) / kinetic(v_ref[-1])
            row[f"{key}_new"] = new_contacts(system, walls, x)
            if key == "dt":
                # LAMMPS's state in granplug's variables: its mechanical energy by granplug's
                # laws (LAMMPS's granular pair style reports none), the rest dissipated
                u = np.zeros(len(system.u0))
                ns = len(system.sphere_sites)
                u[: 2 * ns] = (x[-1] - system.sphere_sites).ravel()
                u[system.nq : system.nq + 2 * ns] = v[-1].ravel()
                w_lammps = e0 - float(system.total_energy(u))
                row["w_err"] = abs(w_lammps - w_ref) / e0
                row["same_verlet"] = worst_velocity_error(v, run_verlet(system, step, times))
                if case.limit_damping:  # (without it, these two would repeat the row above)
                    relative = run_verlet(system, step, times, absolute=False)
                    row["displacements"] = worst_velocity_error(relative, v_ref)
                    if case.damping:
                        predicted = run_verlet(system, step, times, absolute=False, predict=True)
                        row["predicted"] = worst_velocity_error(predicted, v_ref)
        rows.append(row)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--dt",
        type=float,
        nargs="+",
        default=[8e-9, 1e-9],
        help="LAMMPS timesteps, s (each is also run halved)",
    )
    ap.add_argument(
        "--only", nargs="*", default=None, help="cases whose name contains one of these words"
    )
    args = ap.parse_args(argv)
    lammps = import_lammps()
    steel = get_plugins().get("material", "steel")
    cases = [c for c in CASES if args.only is None or any(word in c.name for word in args.only)]
    started = time.perf_counter()
    rows = [row for c in cases for row in measure(lammps, c, args.dt)]
    print(
        f"{SIZE * 3 * (SIZE - 1) + 1} steel beads (R = {R * 1e3:g} mm) and a striker at "
        f"{V0:g} m/s; errors relative, velocities sampled every {EVERY * 1e6:g} µs; "
        f"η = {ETA:g} 1/(m·s) where damped\n"
    )
    print(
        "| case | t_end (µs) | LAMMPS dt (s) | worst velocity error | KE error at t_end "
        "| dissipated W/E0 (granplug) | W/E0 error | worst velocity error at dt/2 "
        "| KE error at dt/2 | ratio |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        c = r["case"]
        print(
            f"| {c.name} | {c.t_end * 1e6:.0f} | {r['dt']:.3g} | {r['dt_v']:.2e} "
            f"| {r['dt_ke']:.2e} | {r['w']:.4f} | {r['w_err']:.1e} | {r['half_v']:.2e} "
            f"| {r['half_ke']:.2e} | {r['dt_v'] / r['half_v']:.2f} |"
        )
    print()
    print(
        f"granplug: cvode-adams at rtol {RTOL_REF:g}; at rtol {10 * RTOL_REF:g} its velocities "
        f"move by at most {max(r['reference'] for r in rows):.1e}, and its ledger closes to "
        f"{max(r['ledger'] for r in rows):.1e} of E0.\n"
    )
    print(
        "Where LAMMPS's error comes from: granplug's own RHS stepped by LAMMPS's Verlet at the "
        "same dt (worst velocity errors)\n"
    )
    print(
        "| case | LAMMPS dt (s) | LAMMPS vs granplug's RHS in LAMMPS's Verlet "
        "| that Verlet in displacements, vs the reference "
        "| and with the forces at a predicted v(t+dt), vs the reference |"
    )
    print("|---|---|---|---|---|")
    for r in rows:
        if not r["case"].limit_damping:
            shifted, predicted = "—", "—"
        else:
            shifted = f"{r['displacements']:.1e}"
            predicted = f"{r['predicted']:.1e}" if "predicted" in r else "(no damping)"
        print(
            f"| {r['case'].name} | {r['dt']:.3g} | {r['same_verlet']:.1e} | {shifted} "
            f"| {predicted} |"
        )
    print()
    new = sum(r["dt_new"] + r["half_new"] for r in rows)
    print(
        "contacts LAMMPS found that granplug's fixed list lacks: "
        + ("none" if not new else f"{new} (sample-contacts): the comparison is not like for like")
    )
    if any("pe" in r for r in rows):
        print("note: LAMMPS reported a pair energy; this script assumed granular reports none")
    print(mass_convention(lammps, steel.density))
    print(f"wall time {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
