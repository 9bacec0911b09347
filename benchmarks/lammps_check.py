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

**Friction and rotation.** Three more cases strike the patch with granplug's ``angled`` striker
at 30° (from above the top edge's middle bead, moving along (−sin 30°, −cos 30°)) and give the
contacts Coulomb friction: ``coulomb`` at μ = 0.3 with γ = ``slip_damping`` 1e5 and 1e6 1/s
without walls, and with ``wall-coulomb`` too between the two walls at 1e6 1/s, the normal force
``hertz-dashpot`` / ``wall-hertz-dashpot`` of granplug-labkit with a small dashpot η_n0 = 1e2
1/s (its force c δ̇ is about 0.2% of the Hertz force). LAMMPS runs them as::

    pair_coeff * * hertz/material E η_n0 ν damping mass_velocity &
        tangential linear_nohistory x_γt μ limit_damping

(and ``fix wall/gran granular`` with the same model), x_γt = γ/η_n0: LAMMPS's tangential damping
is x_γt times the normal damping's prefactor η_n0 m_eff, so it is granplug's γ_t = γ m_eff.
``fix nve/sphere`` turns a sphere with I = 2/5 m R² in ``dimension 2`` too (granplug's; the
script measures it, and ``disc``'s 1/2 m R²). At 30° the striker also starts touching the
target's neighbour (zero overlap, closing); granplug's striker pushes its target only, so LAMMPS
leaves the striker's other pairs out of its neighbour list (``neigh_modify exclude group``, in
every case: without friction they never touch). The friction table adds the worst error of
every sphere's angular velocity ω (against the run's largest ω field, as the spins grow from
nothing), the worst errors over the samples of the kinetic energy of translation and of the
rotational energy (against its largest), and the dissipated energy with friction's share.

LAMMPS's arms are not granplug's (src/GRANULAR/granular_model.cpp and fix_wall_gran.cpp): its
slip takes the radii themselves, (v_i − v_j)·t + R_i ω_i + R_j ω_j, where granplug's takes the
arms d = R − δ/2; its pair torques act at R − δ/2 (``dist_to_contact``) as granplug's; at a wall
its slip v·t − R ω and its torque R f both take R. Its Coulomb limit is μ |F_n| of the damped
normal force after ``limit_damping``'s clipping (``Fncrit = |Fntot|``), as granplug's. The
friction cases' second table splits the difference: LAMMPS against granplug's equations with
LAMMPS's arms (:func:`_lammps_arms_forces`, overlaps from absolute coordinates as LAMMPS's)
stepped by LAMMPS's Verlet, which it matches to round-off; against granplug's own RHS so
stepped; the arms alone (both equations by CVODE at rtol 1e-13); LAMMPS's Verlet alone (LAMMPS
against the equations with its arms); and that Verlet, in displacements, with the forces at a
predicted full-step velocity.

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

About 2½ minutes on the 2-core development machine (7.4 million LAMMPS steps of 62 atoms on
one core, most of the time; ``--only coulomb`` runs the friction cases alone, about a minute).
Not a test: ``make test`` does not run it.
"""

from __future__ import annotations

import argparse
import math
import sys
import sysconfig
import time
from dataclasses import dataclass, replace

import numba as nb
import numpy as np
from granplug_labkit.law import dashpot_force, hertz_force
from granplug_plugins.laws.coulomb import coulomb_force
from scipy.spatial import cKDTree

import granplug
from granplug import Geometry, ODEFunction
from granplug.app.plugins import get_plugins
from granplug.physics.overlaps import largest_overlap, pair_overlap, wall_overlap
from granplug.physics.system import SystemBuilder

R = 9.025e-3
V0 = 0.4
ETA = 2.25e7  # 1/(m·s): restitution 0.90 for two beads at 0.4 m/s (hexagon_viscoelastic.toml)
SIZE = 5  # beads per edge: 61 beads
EVERY = 10e-6
RTOL_REF = 1e-13
# the friction cases
MU = 0.3
ANGLE = 30.0  # degrees: the angled striker's, clockwise from the top edge's inward normal
DASHPOT = 1e2  # 1/s: hertz-dashpot's η_n0 (LAMMPS's mass_velocity), small: it only feeds the
# tangential damping x_γt η_n0 m_eff (its force c δ̇ also jumps on as a contact closes)


@dataclass(frozen=True)
class Case:
    name: str
    walls: bool
    damping: float
    t_end: float
    limit_damping: bool = True
    friction: float = 0.0  # μ of coulomb (and of wall-coulomb with wall_friction); > 0: turns
    slip_damping: float = 0.0  # γ of the coulomb laws, 1/s; LAMMPS's x_γt = γ / dashpot
    dashpot: float = 0.0  # η_n0 of hertz-dashpot / wall-hertz-dashpot, 1/s
    angle: float = 0.0  # the striker: granplug's angled striker on the top edge at this angle
    wall_friction: bool = False

    @property
    def rotating(self) -> bool:
        return self.friction > 0.0


CASES = [
    Case("no walls, hertz", False, 0.0, 200e-6),
    Case("no walls, hertz-viscoelastic", False, ETA, 200e-6),
    Case("2 walls, hertz + wall-hertz", True, 0.0, 400e-6),
    Case("2 walls, hertz-viscoelastic + wall-hertz-viscoelastic", True, ETA, 400e-6),
    Case("no walls, hertz-viscoelastic; LAMMPS without limit_damping", False, ETA, 200e-6, False),
]
_FRICTION = {"friction": MU, "dashpot": DASHPOT, "angle": ANGLE}
FRICTION_CASES = [
    Case("no walls, 30°, hertz-dashpot + coulomb, γ = 1e5", False, 0.0, 200e-6,
         slip_damping=1e5, **_FRICTION),
    Case("no walls, 30°, hertz-dashpot + coulomb, γ = 1e6", False, 0.0, 200e-6,
         slip_damping=1e6, **_FRICTION),
    Case("2 walls, 30°, hertz-dashpot + coulomb + wall-coulomb, γ = 1e6", True, 0.0, 400e-6,
         slip_damping=1e6, wall_friction=True, **_FRICTION),
]  # fmt: skip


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


def inertia_convention(lammps, steel) -> str:
    """The moment of inertia ``fix nve/sphere`` gives a sphere in ``dimension 2``, measured:
    one sphere sliding on a ``fix wall/gran`` plane with friction for one step, I = dt (τ0 +
    τ1) / (2 ω1) from LAMMPS's own torques before and after the step."""
    mass = steel.sphere_mass(R)
    found = {}
    for keyword in ("", "disc"):
        lmp = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        lmp.commands_string(
            f"""
            units si
            dimension 2
            atom_style sphere
            boundary f f p
            region box block -1 1 -1 1 -0.5 0.5
            create_box 1 box
            create_atoms 1 single 0.0 {_num(R * (1.0 - 1e-6))} 0.0 units box
            set atom 1 diameter {_num(2 * R)}
            set atom 1 mass {_num(mass)}
            set atom 1 vx 0.1
            fix integrate all nve/sphere {keyword}
            fix plane all enforce2d
            fix wall all wall/gran granular hertz/material {_num(steel.youngs_modulus)} 1e2 &
                {_num(steel.poisson_ratio)} damping mass_velocity &
                tangential linear_nohistory 1e4 0.3 yplane 0.0 NULL
            timestep 1e-9
            run 0 post no
            """
        )
        tau0 = float(lmp.numpy.extract_atom("torque")[0, 2])
        lmp.command("run 1 post no")
        tau1 = float(lmp.numpy.extract_atom("torque")[0, 2])
        omega1 = float(lmp.numpy.extract_atom("omega")[0, 2])
        lmp.close()
        found[keyword] = 1e-9 * (tau0 + tau1) / (2.0 * omega1) / (mass * R * R)
    return (
        f"moment of inertia in dimension 2, measured: fix nve/sphere gives I = "
        f"{found['']:.6f} m R² (a sphere's 2/5, granplug's), `fix nve/sphere disc` "
        f"{found['disc']:.6f} m R² (a disc's 1/2); this script uses the default."
    )


def build_system(case: Case):
    """granplug's crystal of ``case``: the hexagon's sites, its top and bottom walls or none,
    a striker on the top edge's middle bead (with friction: granplug's ``angled`` striker at
    ``case.angle``)."""
    pl = get_plugins()
    steel = pl.get("material", "steel")
    hexagon = pl.get("basin", "hexagon")(size=SIZE, radius=R).geometry()
    walls = [w for w in hexagon.walls if w.name in ("top", "bottom")] if case.walls else []
    geom = Geometry("hexagon patch", hexagon.sites, R, walls, hexagon.edges, hexagon.corners)
    if case.rotating:
        # hertz-dashpot: the normal damping LAMMPS's x_γt multiplies (mass_velocity)
        pair = pl.get("contact law", "hertz-dashpot")(dashpot=case.dashpot)
        wall = pl.get("contact law", "wall-hertz-dashpot")(dashpot=case.dashpot)
        opts = {"friction": case.friction, "slip_damping": case.slip_damping}
        pair_t = pl.get("tangential law", "coulomb")(**opts)
        wall_t = pl.get("tangential law", "wall-coulomb")(**opts) if case.wall_friction else None
        builder = SystemBuilder(
            geom, [steel] * geom.n_beads, steel, pair, wall,
            pair_tangential=pair_t, wall_tangential=wall_t,
        )  # fmt: skip
        pl.get("striker", "angled")(v0=V0, edge="top", angle=case.angle).apply(builder)
        system = builder.build()
        assert not system.callbacks and system.n_rot == len(system.sphere_sites)
        return system, steel, walls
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


def spheres_omega(system, u: np.ndarray) -> np.ndarray:
    """(..., n_spheres) angular velocities of beads and striker, rad/s (counter-clockwise)."""
    return u[..., system.nq + system.arrays.rot_dof]


def run_granplug(system, times: np.ndarray, rtol: float, rhs=None) -> np.ndarray:
    """granplug's states at ``times``; ``rhs``: another right-hand side on the same state and
    kernel data (:func:`lammps_arms_rhs`)."""
    prob = system.ode_problem((0.0, float(times[-1])), rtol=rtol)
    if rhs is not None:
        prob = replace(prob, f=ODEFunction(rhs, pack=prob.f.pack))
    sol = granplug.solve(prob, "cvode-adams", saveat=times, progress=False)
    if sol.retcode != "Success":
        raise RuntimeError(f"granplug's solve ended with {sol.retcode}")
    return np.asarray(sol.u)


def lammps_model(case: Case, steel, wall: bool = False) -> str:
    """The ``pair_coeff`` / ``fix wall/gran granular`` model of ``case`` (docs/model.md's
    mappings): Kuwabara–Kono as ``damping viscoelastic`` with no friction; with friction
    hertz-dashpot as ``damping mass_velocity`` (η_n0 = ``case.dashpot``) and coulomb as
    ``tangential linear_nohistory x_γt μ``, x_γt = γ / η_n0."""
    elastic = f"hertz/material {_num(steel.youngs_modulus)}"
    if not case.rotating:
        return (
            f"{elastic} {_num(case.damping)} {_num(steel.poisson_ratio)} damping viscoelastic "
            "tangential linear_nohistory 0.0 0.0" + (" limit_damping" if case.limit_damping else "")
        )
    xt, mu = case.slip_damping / case.dashpot, case.friction
    if wall and not case.wall_friction:
        xt, mu = 0.0, 0.0
    return (
        f"{elastic} {_num(case.dashpot)} {_num(steel.poisson_ratio)} damping mass_velocity "
        f"tangential linear_nohistory {_num(xt)} {_num(mu)}"
        + (" limit_damping" if case.limit_damping else "")
    )


def run_lammps(lammps, system, steel, walls, case: Case, dt: float, times: np.ndarray):
    """LAMMPS's positions and velocities (T, n_spheres, 2), angular velocities (T, n_spheres)
    and its pair energy at ``times``."""
    x0 = system.sphere_sites
    ns = len(x0)
    lo, hi = x0.min(axis=0) - 4 * R, x0.max(axis=0) + 4 * R
    mass = steel.sphere_mass(R)
    model = lammps_model(case, steel)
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
    # granplug's striker touches its target only (an angled one starts touching the target's
    # neighbour too, at zero overlap): LAMMPS leaves its other pairs out of the neighbour list
    strikers = " ".join(str(s.sphere + 1) for s in system.strikers)
    targets = " ".join(str(s.target + 1) for s in system.strikers)
    lmp.commands_string(
        f"""
        set atom * diameter {_num(2 * R)}
        set atom * mass {_num(mass)}
        group beads id 1:{system.n_beads}
        group strikers id {strikers}
        group struck id {targets}
        group unstruck subtract beads struck
        pair_style granular
        pair_coeff * * {model}
        neighbor {_num(0.1 * R)} bin
        neigh_modify delay 0 every 1 check yes exclude group strikers unstruck
        fix integrate all nve/sphere
        fix plane all enforce2d
        timestep {_num(dt)}
        """
    )
    for i in np.flatnonzero(np.any(v0 != 0.0, axis=1)):
        lmp.command(f"set atom {i + 1} vx {_num(v0[i, 0])} vy {_num(v0[i, 1])}")
    if walls:
        ys = sorted(w.start[1] for w in walls)
        planes = f"yplane {_num(ys[0])} {_num(ys[1])}"
        lmp.command(
            f"fix walls beads wall/gran granular {lammps_model(case, steel, True)} {planes}"
        )
    rmass = lmp.numpy.extract_atom("rmass")
    if not np.allclose(rmass[:ns], mass, rtol=1e-15, atol=0.0):
        raise RuntimeError("LAMMPS did not take the masses it was given")

    def state() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        order = np.argsort(lmp.numpy.extract_atom("id")[:ns])
        return (
            np.array(lmp.numpy.extract_atom("x")[order, :2]),
            np.array(lmp.numpy.extract_atom("v")[order, :2]),
            np.array(lmp.numpy.extract_atom("omega")[order, 2]),
        )

    out = [state()]
    for k in range(1, len(times)):
        steps = round((times[k] - times[k - 1]) / dt)
        # one run as far as the integrator goes: after the first, no set-up between chunks
        lmp.command(f"run {steps} pre {'yes' if k == 1 else 'no'} post no")
        out.append(state())
    pe = lmp.get_thermo("pe")
    lmp.close()
    xs, vs, ws = (np.array(a) for a in zip(*out, strict=True))
    return xs, vs, ws, pe


@nb.njit(cache=True)
def _lammps_arms_forces(y, out, p, x, wall_start, absolute):  # pragma: no cover
    """The generalised forces (N; N·m on the angles) of hertz-dashpot + coulomb between beads
    and wall-hertz-dashpot + wall-coulomb at fixed walls, the laws' own functions, at state
    ``y``, into ``out`` (nq), with LAMMPS GRANULAR's arms instead of granplug's:

    - bead pairs: the slip takes the radii themselves, (v_i − v_j)·t + R_i ω_i + R_j ω_j
      (LAMMPS's relative rotational velocity R_i ω_i + R_j ω_j), while the torques act at
      R − δ/2 as in granplug (LAMMPS's dist_to_contact);
    - walls: slip v·t − R ω and torque R f, both at the radius.

    The normal force is the damped one, clipped (limit_damping), and it sets the Coulomb
    limit in both codes (LAMMPS's Fncrit = |Fntot|). ``absolute``: the overlaps come from the
    absolute coordinates ``x`` (as LAMMPS's) and, for walls, the walls' points ``wall_start``
    (c, 2), so that a contact touching at zero overlap counts as touching exactly when it does
    in LAMMPS (hertz-dashpot's force jumps to c δ̇ as a contact closes)."""
    nq = p.inv_mass.shape[0]
    for a in range(nq):
        out[a] = 0.0
    for c in range(p.pair_i.shape[0]):
        k = p.pair_k[c]
        if k == 0.0:
            continue
        i, j, lx, ly, r, delta = pair_overlap(y, p, c)
        if absolute:
            lx = x[2 * j] - x[2 * i]
            ly = x[2 * j + 1] - x[2 * i + 1]
            r = math.sqrt(lx * lx + ly * ly)
            delta = p.pair_reach[c] - r
        if delta <= 0.0:
            continue
        dvx = y[nq + 2 * j] - y[nq + 2 * i]
        dvy = y[nq + 2 * j + 1] - y[nq + 2 * i + 1]
        rate = -(lx * dvx + ly * dvy) / r
        f = hertz_force(delta, k) + dashpot_force(delta, rate, k, p.pair_c[c])
        f = f if f > 0.0 else 0.0
        tx = -ly / r
        ty = lx / r
        ai = p.rot_dof[i]
        aj = p.rot_dof[j]
        slip = -(dvx * tx + dvy * ty)
        slip += p.sphere_radius[i] * y[nq + ai] + p.sphere_radius[j] * y[nq + aj]
        ft = coulomb_force(slip, f, p.pair_t[c, 0], p.pair_t[c, 1])
        fx = f * lx / r + ft * tx
        fy = f * ly / r + ft * ty
        out[2 * i] -= fx
        out[2 * i + 1] -= fy
        out[2 * j] += fx
        out[2 * j + 1] += fy
        out[ai] -= (p.sphere_radius[i] - 0.5 * delta) * ft
        out[aj] -= (p.sphere_radius[j] - 0.5 * delta) * ft
    for c in range(p.wall_bead.shape[0]):
        i, nx, ny, delta = wall_overlap(y, p, c)
        if absolute:
            gap = nx * (x[2 * i] - wall_start[c, 0]) + ny * (x[2 * i + 1] - wall_start[c, 1])
            delta = p.wall_radius[c] - gap
        if delta <= 0.0:
            continue
        rate = -(nx * y[nq + 2 * i] + ny * y[nq + 2 * i + 1])
        k = p.wall_k[c]
        f = hertz_force(delta, k) + dashpot_force(delta, rate, k, p.wall_c[c])
        f = f if f > 0.0 else 0.0
        tx = -ny
        ty = nx
        rot = p.rot_dof[i]
        arm = p.wall_radius[c]
        slip = y[nq + 2 * i] * tx + y[nq + 2 * i + 1] * ty - arm * y[nq + rot]
        ft = coulomb_force(slip, f, p.wall_t[c, 0], p.wall_t[c, 1])
        out[2 * i] += f * nx - ft * tx
        out[2 * i + 1] += f * ny - ft * ty
        out[rot] += arm * ft


@nb.njit(cache=True)
def lammps_arms_rhs(t, y, dy, p):  # pragma: no cover
    """granplug's right-hand side of the friction cases with LAMMPS's arms
    (:func:`_lammps_arms_forces`); the work components stand still."""
    nq = p.inv_mass.shape[0]
    for a in range(nq):
        dy[a] = y[nq + a]
    _lammps_arms_forces(y, dy[nq : 2 * nq], p, y[:0], np.empty((0, 2)), False)
    for a in range(nq):
        dy[nq + a] *= p.inv_mass[a]
    for a in range(2 * nq, dy.shape[0]):
        dy[a] = 0.0


@nb.njit(cache=True)
def _verlet_forces(rhs, y, dy, data, arms, absolute, z, wall_start):  # pragma: no cover
    if not arms:
        rhs(0.0, y, dy, data)
        return
    nq = data.inv_mass.shape[0]
    _lammps_arms_forces(y, dy[nq : 2 * nq], data, z, wall_start, absolute)
    for a in range(nq):
        dy[nq + a] *= data.inv_mass[a]


@nb.njit(cache=True)
def _verlet(
    rhs, y, dy, data, dt, steps, nq, sites, absolute, predict, z, arms, wall_start
):  # pragma: no cover
    """LAMMPS's velocity Verlet on granplug's RHS (``dy`` holds the last forces): half kick,
    drift, forces at the new positions with the half-step velocities, half kick.

    ``absolute``: the positions are kept as LAMMPS keeps them, absolute coordinates x = site +
    q in ``z[:len(sites)]`` (each drift adds dt·v to x, and q is x − site), not as granplug's
    displacements q. ``predict``: the forces take the velocities v(t + dt/2) + dt/2·a(t), a
    prediction of v(t + dt), instead of the half-step ones (in ``z[nq:2nq]``). ``arms``: the
    forces of :func:`_lammps_arms_forces` (LAMMPS's arms; with ``absolute``, its overlaps
    too) instead of ``rhs``. Angles and angular velocities step as positions and
    velocities (LAMMPS's fix nve/sphere)."""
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
            _verlet_forces(rhs, y, dy, data, arms, absolute, z, wall_start)
            for i in range(nq):
                y[nq + i] = z[nq + i]
        else:
            _verlet_forces(rhs, y, dy, data, arms, absolute, z, wall_start)
        for i in range(nq):
            y[nq + i] += 0.5 * dt * dy[nq + i]


def run_verlet(
    system,
    dt: float,
    times: np.ndarray,
    absolute: bool = True,
    predict: bool = False,
    arms: bool = False,
) -> np.ndarray:
    """States (T, n) of granplug's equations stepped as LAMMPS steps them: by default exactly
    so (absolute positions, half-step velocities in the forces); ``absolute=False`` keeps
    granplug's displacements instead, ``predict`` puts a predicted full-step velocity into the
    forces, ``arms`` takes LAMMPS's arms (see :func:`_verlet`). The work components are
    not stepped."""
    y = system.u0.copy()
    dy = np.zeros_like(y)
    z = np.zeros_like(y)
    sites = np.ascontiguousarray(system.sphere_sites.ravel())
    z[: len(sites)] = sites
    walls = system.geometry.walls
    wall_start = np.array([walls[w].start for w in system.wall_index], dtype=float).reshape(-1, 2)
    data = system.data
    rhs = system.kernels.rhs
    # LAMMPS's set-up: forces at t = 0 with v(0)
    _verlet_forces(rhs, y, dy, data, arms, absolute, z, wall_start)
    out = [y.copy()]
    for k in range(1, len(times)):
        steps = round((times[k] - times[k - 1]) / dt)
        _verlet(
            rhs, y, dy, data, dt, steps, system.nq, sites, absolute, predict, z, arms, wall_start
        )
        out.append(y.copy())
    return np.array(out)


def worst_velocity_error(v: np.ndarray, ref: np.ndarray) -> float:
    """max over samples t > 0 of ||v - ref|| / ||ref||."""
    num = np.linalg.norm((v - ref).reshape(len(ref), -1), axis=1)[1:]
    den = np.linalg.norm(ref.reshape(len(ref), -1), axis=1)[1:]
    return float(np.max(num / den))


def worst_field_error(w: np.ndarray, ref: np.ndarray) -> float:
    """max over samples of ||w - ref|| over the largest ||ref|| of the run: for a field that
    grows from nothing (the spins), the error against the field at its largest."""
    num = np.linalg.norm((w - ref).reshape(len(ref), -1), axis=1)
    return float(np.max(num) / np.max(np.linalg.norm(ref.reshape(len(ref), -1), axis=1)))


def new_contacts(system, walls, x: np.ndarray) -> tuple[int, int]:
    """Overlaps in LAMMPS's positions (T, n, 2) that granplug's fixed contact list does not
    hold (bead pairs not touching at t = 0, beads past a wall plane they did not touch), and
    apart from them the overlaps of a striker with a bead other than its target (left out of
    both: LAMMPS excludes those pairs)."""
    pairs = zip(system.arrays.pair_i, system.arrays.pair_j, strict=True)
    listed = {(min(i, j), max(i, j)) for i, j in pairs}
    on_wall = set(system.arrays.wall_bead.tolist())
    count = striker = 0
    for xk in x:
        for i, j in cKDTree(xk).query_pairs(2 * R):
            if (min(i, j), max(i, j)) in listed:
                continue
            if max(i, j) >= system.n_beads:
                striker += 1
            else:
                count += 1
        for w in walls:
            gap = (xk[: system.n_beads] - np.asarray(w.start)) @ np.asarray(w.normal)
            count += sum(1 for b in np.flatnonzero(gap < R) if b not in on_wall)
    return count, striker


def striker_ghost_overlap(system, u: np.ndarray) -> float:
    """The deepest overlap (m) of a striker with a bead other than its target over the states
    ``u`` (T, n): granplug's striker pushes its target only and passes through the rest."""
    ns = len(system.sphere_sites)
    x = system.sphere_sites + u[:, : 2 * ns].reshape(len(u), ns, 2)
    deepest = 0.0
    for s in system.strikers:
        others = np.array([b for b in range(system.n_beads) if b != s.target])
        gap = np.linalg.norm(x[:, s.sphere, None, :] - x[:, others, :], axis=-1)
        deepest = max(deepest, float(np.max(s.radius + R - gap)))
    return deepest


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
            x, v, _, pe = run_lammps(lammps, system, steel, walls, case, step, times)
            if pe != 0.0:
                row["pe"] = pe
            row[f"{key}_v"] = worst_velocity_error(v, v_ref)
            row[f"{key}_ke"] = abs(kinetic(v[-1]) - kinetic(v_ref[-1])) / kinetic(v_ref[-1])
            row[f"{key}_new"], row[f"{key}_striker"] = new_contacts(system, walls, x)
            if key == "dt":
                # LAMMPS's state in granplug's variables: its mechanical energy by granplug's
                # laws (LAMMPS's granular pair style reports none), the rest dissipated
                u = np.zeros(len(system.u0))
                ns = len(system.sphere_sites)
                u[: 2 * ns] = (x[-1] - system.sphere_sites).ravel()
                u[system.nq : system.nq + 2 * ns] = v[-1].ravel()
                w_lammps = e0 - float(system.total_energy(u))
                row["w_err"] = abs(w_lammps - w_ref) / e0
                same = spheres_velocity(system, run_verlet(system, step, times))
                row["same_verlet"] = worst_velocity_error(v, same)
                if case.limit_damping:  # (without it, these two would repeat the row above)
                    relative = run_verlet(system, step, times, absolute=False)
                    row["displacements"] = worst_velocity_error(
                        spheres_velocity(system, relative), v_ref
                    )
                    if case.damping:
                        predicted = run_verlet(system, step, times, absolute=False, predict=True)
                        row["predicted"] = worst_velocity_error(
                            spheres_velocity(system, predicted), v_ref
                        )
        rows.append(row)
    return rows


def measure_friction(lammps, case: Case, dts: list[float]) -> list[dict]:
    """A friction case: one row per LAMMPS timestep of ``dts`` (each run at dt and dt/2)
    against granplug's reference, with velocities, spins and energies, and what the difference
    is made of (LAMMPS's arms, LAMMPS's Verlet)."""
    system, steel, walls = build_system(case)
    times = np.arange(round(case.t_end / EVERY) + 1) * EVERY
    ref = run_granplug(system, times, RTOL_REF)
    loose = run_granplug(system, times, 10 * RTOL_REF)
    arms = run_granplug(system, times, RTOL_REF, rhs=lammps_arms_rhs)  # LAMMPS's arms
    arms_loose = run_granplug(system, times, 10 * RTOL_REF, rhs=lammps_arms_rhs)
    v_ref, w_ref = spheres_velocity(system, ref), spheres_omega(system, ref)
    v_arms, w_arms = spheres_velocity(system, arms), spheres_omega(system, arms)
    ns = len(system.sphere_sites)
    mass = system.masses[0::2][:ns]  # kg
    inertia = system.masses[system.arrays.rot_dof]  # kg m², 2/5 m R²

    def energies(v, w):  # translational and rotational kinetic energy of every sphere, (T,)
        return (
            0.5 * np.sum(mass[:, None] * v * v, axis=(-1, -2)),
            0.5 * np.sum(inertia * w * w, axis=-1),
        )

    ke_ref, rot_ref = energies(v_ref, w_ref)
    e0 = float(system.total_energy(ref[0]))
    w_total = float(system.dissipated_energy(ref[-1]))

    def both(v, w, v0, w0) -> tuple[float, float]:
        return worst_velocity_error(v, v0), worst_field_error(w, w0)

    common = {
        "case": case,
        "reference": both(spheres_velocity(system, loose), spheres_omega(system, loose), v_ref,
                          w_ref),
        "arms_reference": both(spheres_velocity(system, arms_loose),
                               spheres_omega(system, arms_loose), v_arms, w_arms),
        "ledger": abs(float(system.total_energy(ref[-1])) + w_total - e0) / e0,
        "w": w_total / e0,
        "wf": float(system.friction_work(ref[-1])) / e0,
        "rot_max": float(np.max(rot_ref)) / e0,
        "overlap": float(largest_overlap(ref, system.nq, system.data)),
        "ghost": striker_ghost_overlap(system, ref),
        "arms": both(v_arms, w_arms, v_ref, w_ref),
    }  # fmt: skip
    rows = []
    for dt in dts:
        row = {**common, "dt": dt}
        for key, step in (("dt", dt), ("half", dt / 2)):
            x, v, w, pe = run_lammps(lammps, system, steel, walls, case, step, times)
            if pe != 0.0:
                row["pe"] = pe
            ke, rot = energies(v, w)
            row[f"{key}_v"], row[f"{key}_w"] = both(v, w, v_ref, w_ref)
            row[f"{key}_ke"] = float(np.max(np.abs(ke - ke_ref)[1:] / ke_ref[1:]))
            row[f"{key}_rot"] = float(np.max(np.abs(rot - rot_ref)) / np.max(rot_ref))
            row[f"{key}_new"], row[f"{key}_striker"] = new_contacts(system, walls, x)
            if key == "dt":
                u = np.zeros(len(system.u0))
                u[: 2 * ns] = (x[-1] - system.sphere_sites).ravel()
                u[system.nq : system.nq + 2 * ns] = v[-1].ravel()
                u[system.nq + system.arrays.rot_dof] = w[-1]
                row["w_err"] = abs(e0 - float(system.total_energy(u)) - w_total) / e0

                def states(u, system=system):
                    return spheres_velocity(system, u), spheres_omega(system, u)

                row["same_arms"] = both(v, w, *states(run_verlet(system, step, times, arms=True)))
                row["same_verlet"] = both(v, w, *states(run_verlet(system, step, times)))
                row["verlet"] = both(v, w, v_arms, w_arms)
                predicted = run_verlet(system, step, times, absolute=False, predict=True, arms=True)
                row["predicted"] = both(*states(predicted), v_arms, w_arms)
        rows.append(row)
    return rows


def _pair(x: tuple[float, float]) -> str:
    return f"{x[0]:.1e} / {x[1]:.1e}"


def print_friction(rows: list[dict]) -> None:
    """The friction cases' two tables and what stands under them."""
    print(
        f"Friction: the same patch struck at {V0:g} m/s by granplug's angled striker ({ANGLE:g}° "
        f"from the top edge's normal), coulomb (and wall-coulomb) at μ = {MU:g}, normal force "
        f"hertz-dashpot with η_n0 = {DASHPOT:g} 1/s; LAMMPS: damping mass_velocity, tangential "
        "linear_nohistory x_γt μ with x_γt = γ/η_n0, fix nve/sphere + fix enforce2d. ω: every "
        "sphere's angular velocity, its error against the run's largest ω field; energies: the "
        "worst over the samples (rotational: against its largest)\n"
    )
    print(
        "| case | t_end (µs) | LAMMPS dt (s) | worst velocity error | worst ω error "
        "| worst KE error | worst rotational-energy error | dissipated W/E0 (friction's) "
        "| W/E0 error | velocity / ω error at dt/2 | ratio (velocity / ω) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        c = r["case"]
        print(
            f"| {c.name} | {c.t_end * 1e6:.0f} | {r['dt']:.3g} | {r['dt_v']:.2e} "
            f"| {r['dt_w']:.2e} | {r['dt_ke']:.1e} | {r['dt_rot']:.1e} "
            f"| {r['w']:.4f} ({r['wf']:.4f}) | {r['w_err']:.1e} "
            f"| {r['half_v']:.2e} / {r['half_w']:.2e} "
            f"| {r['dt_v'] / r['half_v']:.2f} / {r['dt_w'] / r['half_w']:.2f} |"
        )
    print()
    print(
        "Where it comes from (velocity / ω errors): LAMMPS against granplug's equations with "
        "LAMMPS's arms (slip R_i ω_i + R_j ω_j, torque at R − δ/2; at walls both at R) stepped "
        "by LAMMPS's Verlet, and against granplug's own RHS so stepped; the arms alone (the two "
        "equations, each at rtol 1e-13); LAMMPS's Verlet alone (against the equations with its "
        "arms); and that Verlet in displacements with the forces at a predicted v(t+dt)\n"
    )
    print(
        "| case | LAMMPS dt (s) | LAMMPS vs its arms in its Verlet "
        "| LAMMPS vs granplug's RHS in its Verlet | the arms alone | LAMMPS's Verlet alone "
        "| Verlet with a predicted v(t+dt) |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['case'].name} | {r['dt']:.3g} | {_pair(r['same_arms'])} "
            f"| {_pair(r['same_verlet'])} | {_pair(r['arms'])} | {_pair(r['verlet'])} "
            f"| {_pair(r['predicted'])} |"
        )
    print()
    overlap = max(r["overlap"] for r in rows)
    print(
        f"largest overlap δ/R {overlap:.2e}: LAMMPS's slip arm R is longer than granplug's "
        f"R − δ/2 by up to δ/2R = {overlap / 2:.1e} of R (and at walls its torque arm too); "
        f"largest rotational energy {max(r['rot_max'] for r in rows):.1e} of E0."
    )
    print(
        f"granplug at rtol {10 * RTOL_REF:g} moves its velocities / ω by at most "
        f"{_pair(tuple(max(r['reference'][k] for r in rows) for k in (0, 1)))} (with LAMMPS's "
        f"arms {_pair(tuple(max(r['arms_reference'][k] for r in rows) for k in (0, 1)))}); "
        f"its ledger closes to {max(r['ledger'] for r in rows):.1e} of E0."
    )
    ghost = max(r["ghost"] for r in rows)
    print(
        "granplug's striker pushes its target only (Leonard et al.'s model): at this angle it "
        f"starts touching the target's neighbour too and runs up to {ghost * 1e6:.2g} µm "
        f"(δ/R = {ghost / R:.1e}) into it; LAMMPS leaves that pair out as well (neigh_modify "
        f"exclude): {sum(r['dt_striker'] + r['half_striker'] for r in rows)} sample-contacts "
        "in neither model."
    )
    print()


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

    def chosen(pool):
        return [c for c in pool if args.only is None or any(w in c.name for w in args.only)]

    started = time.perf_counter()
    rows = [row for c in chosen(CASES) for row in measure(lammps, c, args.dt)]
    friction = [row for c in chosen(FRICTION_CASES) for row in measure_friction(lammps, c, args.dt)]
    if rows:
        print_frictionless(rows)
    if friction:
        print_friction(friction)
    everything = rows + friction
    new = sum(r["dt_new"] + r["half_new"] for r in everything)
    print(
        "contacts LAMMPS found that granplug's fixed list lacks: "
        + ("none" if not new else f"{new} (sample-contacts): the comparison is not like for like")
    )
    if any("pe" in r for r in everything):
        print("note: LAMMPS reported a pair energy; this script assumed granular reports none")
    print(mass_convention(lammps, steel.density))
    if friction:
        print(inertia_convention(lammps, steel))
    print(f"wall time {time.perf_counter() - started:.0f} s")


def print_frictionless(rows: list[dict]) -> None:
    """The frictionless cases' two tables."""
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


if __name__ == "__main__":
    main()
