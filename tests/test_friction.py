"""Friction and rotation against the facts: a sphere sliding on a wall starts rolling at 5/7 of
its speed at t = 2 m v0/(7 μ N); a free cluster keeps its linear and angular momentum; μ = 0 is
the frictionless model bit for bit; a perpendicular strike stays mirror-symmetric with the
spins changing sign; hand-computed forces and torques; J·v against finite differences."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

import granplug
from granplug import ContinuousCallback, Geometry, PairTangentialLaw, PluginError, Wall, hookimpl
from granplug.app.plugins import Plugins, get_plugins
from granplug.app.scenario import scenario_from_dict
from granplug.physics.jacobian import system_jacobian
from granplug.physics.system import SystemBuilder

R = 9.025e-3
E, NU, RHO = 193e9, 0.3, 8000.0  # stainless steel 316
A_HAND = 4 / 3 / (2 * (1 - NU**2) / E) * math.sqrt(R / 2)
B_HAND = 4 / 3 / (2 * (1 - NU**2) / E) * math.sqrt(R)
MASS = RHO * 4 / 3 * math.pi * R**3
INERTIA = 0.4 * MASS * R**2


def _law(kind: str, name: str, **options):
    cls = get_plugins().get(kind, name)
    return cls(**{k: v for k, v in options.items() if k in cls.options})


def _builder(sites, walls=(), *, mu=0.3, gamma=1e6, law="hertz", wall="wall-hertz", **kw):
    steel = get_plugins().get("material", "steel")
    opts = {"friction": mu, "slip_damping": gamma, **kw.pop("options", {})}
    return SystemBuilder(
        Geometry("test", np.asarray(sites, dtype=float), R, list(walls)),
        [steel] * len(sites),
        steel,
        _law("contact law", law, **opts),
        _law("contact law", wall, **opts),
        pair_tangential=_law("tangential law", "coulomb", **opts),
        wall_tangential=_law("tangential law", "wall-coulomb", **opts),
        **kw,
    )


def test_a_sliding_sphere_starts_rolling_at_five_sevenths_of_its_speed():
    """A bead pressed δ0 = 0.1 µm into a floor (its height held, so the load N = B δ0^{3/2}
    stays) slides at v0 = 0.1 m/s with μ = 0.3: Coulomb friction slows it and spins it up until
    it rolls, at v0·5/7, after 2 m v0/(7 μ N) (a solid sphere, I = 2/5 m R²). Both to 1e-4
    (measured: 1.2e-6 and 3.2e-6, from the contact point lying δ0/2 inside the bead; the
    slip law's viscous regime, 1/γ, shifts the time by a further 5e-6)."""
    mu, v0, d0 = 0.3, 0.1, 1e-7
    floor = Wall("floor", (-100 * R, -R), (100 * R, -R), (0.0, 1.0))
    system = _builder([[0.0, 0.0]], [floor], mu=mu, gamma=1e7).build()
    assert system.n_rot == 1 and system.nq == 3
    load = B_HAND * d0**1.5
    t_roll = 2 * MASS * v0 / (7 * mu * load)
    prob = system.ode_problem((0.0, 1.2 * t_roll), rtol=1e-10)
    u0 = prob.u0.copy()
    u0[1] = -d0  # pressed into the floor
    u0[system.nq] = v0  # sliding along +x, not turning
    prob = granplug.remake(prob, u0=u0)
    prob.p.inv_mass[1] = 0.0  # held at its height: a steady load
    # rolling starts where the slip v·t − dω (t = (−1, 0)) drops into the viscous regime
    gamma_t = 1e7 * MASS
    switch = mu * load / gamma_t

    def slip(t, u, integ=None):
        return abs(-u[system.nq] - R * u[system.nq + 2]) - switch

    sol = granplug.solve(
        prob,
        "cvode-bdf",
        saveat=[0.0, 1.2 * t_roll],
        callback=ContinuousCallback(slip, lambda integ: None, name="rolls"),
        progress=False,
    )
    assert sol.retcode == "Success"
    assert sol.events[0].t == pytest.approx(t_roll, rel=1e-4)
    v, omega = sol.u[-1][system.nq], sol.u[-1][system.nq + 2]
    assert v == pytest.approx(5 / 7 * v0, rel=1e-4)
    assert omega * R == pytest.approx(-v, rel=1e-4)  # rolling: turning clockwise


def _flower(mu=0.3):
    """Seven beads, a centre and its six neighbours, no walls, precompressed by 1e-4 R."""
    sites = [[0.0, 0.0]] + [
        [2 * R * math.cos(a), 2 * R * math.sin(a)] for a in np.arange(6) * math.pi / 3
    ]
    return _builder(sites, mu=mu, gamma=1e5, precompression=1e-4).build(), np.asarray(sites)


def test_a_free_cluster_keeps_its_momentum_and_angular_momentum_and_its_ledger():
    """No walls, no strikers: seven pressed beads set sliding and spinning at random exchange
    momentum and spin by friction; Σ m v and Σ m (x − x_c) × v + I ω stay to 1e-12 (measured:
    2.5e-16 and 6e-14), the ledger kinetic + rotational + elastic + friction's work to 1e-7 at
    rtol 1e-10 (measured 2.6e-9), while friction takes out over a tenth of the energy."""
    system, sites = _flower()
    rng = np.random.default_rng(2)
    u0 = system.u0.copy()
    nq = system.nq
    u0[nq : nq + 14] = rng.normal(scale=0.05, size=14)
    u0[nq + system.arrays.rot_dof] = rng.normal(scale=20.0, size=7)
    prob = granplug.remake(system.ode_problem((0.0, 3e-4), rtol=1e-10), u0=u0)
    sol = granplug.solve(prob, saveat=np.linspace(0, 3e-4, 31), progress=False)
    m = MASS * np.ones(7)
    centres = sites * (1 - 1e-4 / 2)  # the precompressed lattice: neighbours 2R − δ0 apart

    def momenta(u):
        x = centres + u[:14].reshape(7, 2)
        v = u[nq : nq + 14].reshape(7, 2)
        c = (m[:, None] * x).sum(0) / m.sum()
        spin = INERTIA * system.angular_velocity(u)
        r = x - c
        orbit = (m * (r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0])).sum()
        return (m[:, None] * v).sum(0), orbit + spin.sum()

    p0, l0 = momenta(sol.u[0])
    scale = np.sum(m * np.hypot(*u0[nq : nq + 14].reshape(7, 2).T))
    for u in sol.u[1:]:
        p, angular = momenta(u)
        assert np.abs(p - p0).max() < 1e-12 * scale
        assert abs(angular - l0) < 1e-12 * abs(l0)
    ledger = system.total_energy(sol.u) + system.dissipated_energy(sol.u)
    assert np.max(np.abs(ledger - ledger[0])) < 1e-7 * ledger[0]
    assert system.friction_work(sol.u[-1]) > 0.1 * ledger[0]
    assert np.all(system.rotational_energy(sol.u) >= 0)


def _scenario(mu, *, strike="angled", size=5, t_end=3e-4, **contact):
    striker = {"kind": strike, "edge": "top", "v0": 0.4}
    if strike == "angled":
        striker["angle"] = 30.0
    friction = {"tangential": "coulomb", "wall_tangential": "wall-coulomb", "friction": mu}
    return scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": size},
            "contact": {**friction, **contact},
            "strikers": [striker],
            "run": {"t_end": t_end},
        }
    )


def test_no_friction_is_the_frictionless_model_bit_for_bit():
    times = np.linspace(0.0, 3e-4, 16)
    sc = _scenario(0.0)
    system = sc.build_system()
    assert system.n_rot == 0 and system.n_work == 0
    free = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 5},
            "strikers": [{"kind": "angled", "edge": "top", "v0": 0.4, "angle": 30.0}],
            "run": {"t_end": 3e-4},
        }
    )
    a = granplug.solve(sc.problem(system), saveat=times, progress=False)
    b = granplug.solve(free.problem(), saveat=times, progress=False)
    assert np.array_equal(a.u, b.u)


def test_a_perpendicular_strike_with_friction_stays_mirror_symmetric():
    """The hexagon struck at its top edge's middle bead along −y with μ = 0.3: the mirror
    x → −x maps the run onto itself, v_x and the spins changing sign. To 1e-6 of the largest
    speed (measured: 9e-9, the integrator's rounding; the spins reach 0.12 of it)."""
    sc = _scenario(0.3, strike="single")
    system = sc.build_system()
    sol = granplug.solve(sc.problem(system), saveat=np.linspace(0, 3e-4, 7), progress=False)
    sites = system.geometry.sites
    mirror = [int(np.argmin(np.hypot(*(sites - [-x, y]).T))) for x, y in sites]
    assert np.allclose(sites[mirror], sites * [-1, 1], atol=1e-12)
    v = system.velocity(sol.u)
    spin = system.angular_velocity(sol.u) * R
    top = np.abs(v).max()
    assert np.abs(spin).max() > 1e-3 * top  # the beads do turn
    np.testing.assert_allclose(v[:, mirror, 0], -v[:, :, 0], atol=1e-6 * top)
    np.testing.assert_allclose(v[:, mirror, 1], v[:, :, 1], atol=1e-6 * top)
    np.testing.assert_allclose(spin[:, mirror], -spin, atol=1e-6 * top)
    angle = system.angle(sol.u)
    np.testing.assert_allclose(angle[:, mirror], -angle, atol=1e-6 * np.abs(angle).max())


def test_friction_force_and_torques_by_hand():
    """Bead 1 pressed 1 µm into bead 0 along x, sliding past it at 0.2 m/s along +y with no
    spin, μ = 0.3: the force on bead 1 is A δ^{3/2} along +x and μ A δ^{3/2} against its
    slip, along −y; both beads turn by −d f, d = R − δ/2 the arm to the contact point and f
    the friction force along the tangent t = (0, 1) on bead 1."""
    system = _builder([[0.0, 0.0], [2 * R, 0.0]], mu=0.3, gamma=1e6).build()
    delta, slide = 1e-6, 0.2
    y = system.u0.copy()
    y[2] = -delta
    nq = system.nq
    y[nq + 3] = slide  # bead 1 moves along +y
    dy = np.zeros_like(y)
    system.kernels.rhs(0.0, y, dy, system.data)
    normal = A_HAND * delta**1.5
    # n = +x from 0 to 1, t = (0, 1); slip of 0 against 1 = (v0 − v1)·t = −0.2: friction on
    # bead 0 is −f t with f = −μN (Coulomb limit: γ m_eff |slip| ≫ μN), i.e. +μN along y
    f = -0.3 * normal
    force = dy[nq : nq + 4] * MASS
    np.testing.assert_allclose(force, [-normal, -f, normal, f], rtol=1e-9)
    arm = R - delta / 2
    torques = dy[nq + system.arrays.rot_dof] * INERTIA
    np.testing.assert_allclose(torques, [-arm * f, -arm * f], rtol=1e-9)
    assert dy[-1] == pytest.approx(f * -slide, rel=1e-9)  # the power f · slip, > 0
    # in the viscous regime (a slow slip), f = γ m_eff slip
    y[nq + 3] = 1e-9
    system.kernels.rhs(0.0, y, dy, system.data)
    assert dy[nq + 3] * MASS == pytest.approx(-1e6 * MASS / 2 * 1e-9, rel=1e-9)


def test_wall_friction_turns_the_bead_towards_rolling():
    floor = Wall("floor", (-5 * R, -R), (5 * R, -R), (0.0, 1.0))
    system = _builder([[0.0, 0.0]], [floor], mu=0.5).build()
    y = system.u0.copy()
    delta = 2e-6
    y[1] = -delta
    y[system.nq] = 0.3  # sliding along +x
    dy = np.zeros_like(y)
    system.kernels.rhs(0.0, y, dy, system.data)
    normal = B_HAND * delta**1.5
    assert dy[system.nq] * MASS == pytest.approx(-0.5 * normal, rel=1e-9)
    assert dy[system.nq + 1] * MASS == pytest.approx(normal, rel=1e-9)
    torque = dy[system.nq + 2] * INERTIA
    assert torque == pytest.approx(-(R - delta / 2) * 0.5 * normal, rel=1e-9)  # clockwise


def _pressed_row(law="hertz", wall="wall-hertz", options=None, moving=False):
    sites = [[-2 * R, 0.0], [0.0, 0.0], [2 * R, 0.0]]
    if moving:
        b = _builder(sites[1:], law=law, wall=wall, options=options or {})
        steel = get_plugins().get("material", "steel")
        b.add_moving_wall(0, (0.0, 1.0), 0.2, mass=0.02, material=steel, gap=R - 0.6e-6)
        return b.build()
    walls = [
        Wall("left", (-3 * R, -R), (-3 * R, R), (1.0, 0.0)),
        Wall("right", (3 * R, -R), (3 * R, R), (-1.0, 0.0)),
    ]
    b = _builder(sites, walls, law=law, wall=wall, options=options or {}, precompression=0.6e-6 / R)
    b.add_striker(1, (0.0, -1.0), 0.3)
    return b.build()


@pytest.mark.parametrize(
    "case",
    [
        {},
        {
            "law": "hertz-viscoelastic",
            "wall": "wall-hertz-viscoelastic",
            "options": {"damping": 4e5},
        },
        {"moving": True},
        {"options": {"slip_damping": 1e3}},
    ],
    ids=["elastic", "viscoelastic", "moving wall", "viscous regime"],
)
def test_jvp_with_friction_equals_finite_differences_of_the_rhs(case):
    """J·v with the tangential terms (the slip's and the arms' dependence on positions, the
    friction's on the normal force) against central differences along random v, on states
    where every contact is closed: to 1e-6 of |J·v| (measured: ≤ 1.3e-7, the differences' own
    error at h = 1e-3)."""
    system = _pressed_row(**case)
    assert system.n_rot > 0
    rng = np.random.default_rng(7)
    nq, h = system.nq, 1e-3
    for _ in range(6):
        y = system.u0.copy()
        y[:nq] = rng.uniform(-0.15e-6, 0.15e-6, nq)
        for st in system.strikers:
            y[2 * st.sphere : 2 * st.sphere + 2] += 0.6e-6 * np.asarray(st.direction)
        y[nq : 2 * nq] = rng.uniform(-0.25, 0.25, nq)
        n = len(y)
        v = np.concatenate(
            [rng.normal(scale=1e-7, size=nq), rng.normal(scale=0.1, size=nq), np.zeros(n - 2 * nq)]
        )
        jv = np.zeros(n)
        system.kernels.jvp(0.0, y, np.zeros(n), v, jv, system.data)
        fp, fm = np.zeros(n), np.zeros(n)
        system.kernels.rhs(0.0, y + h * v, fp, system.data)
        system.kernels.rhs(0.0, y - h * v, fm, system.data)
        np.testing.assert_allclose(jv, (fp - fm) / (2 * h), rtol=0, atol=1e-6 * np.abs(jv).max())


def test_the_sparse_jacobian_says_it_holds_no_friction():
    with pytest.raises(ValueError, match="no friction terms"):
        system_jacobian(_pressed_row())


def test_outputs_carry_the_rotation_and_the_friction(tmp_path):
    sc = _scenario(0.3, t_end=2e-4)
    sc.data["observers"] = [{"kind": "energy", "path": "energy.csv", "plot": "", "dpi": 150}]
    m = sc.run(tmp_path / "out").metrics
    z = np.load(tmp_path / "out" / "solution.npz")
    assert z["angle"].shape == z["angular_velocity"].shape == (len(z["t"]), 61)
    assert m["energy_friction"] == pytest.approx(m["energy_dissipated"], rel=1e-12)
    assert m["energy_friction"] > 0 and m["max_rotational_energy"] > 0
    rows = np.loadtxt(tmp_path / "out" / "energy.csv", delimiter=",", skiprows=1)
    assert rows.shape[1] == 6 and rows[-1, 5] == pytest.approx(m["energy_friction"], rel=1e-12)


@nb.njit
def _pushing(slip, normal, a, b):
    return -a * normal  # always along −t: it drives slips the wrong way half the time


@nb.njit
def _pushing_gradient(slip, normal, a, b):
    return 0.0, -a


def test_a_friction_law_that_pushes_is_named_before_the_run():
    class Pushing(PairTangentialLaw):
        name = "pushing"
        force = _pushing
        force_gradient = _pushing_gradient

        def coefficients(self, mat_i, r_i, mat_j, r_j):
            return 0.3, 1.0

    class P:
        @hookimpl
        def register_tangential_laws(self, register):
            register(Pushing)

    pl = Plugins(entry_points=False)
    pl.add(P(), name="bad-plugin", distribution="bad-dist")
    sc = scenario_from_dict(
        {"basin": {"shape": "hexagon", "size": 3}, "contact": {"tangential": "pushing"}},
        plugins=pl,
    )
    with pytest.raises(PluginError, match="does not oppose the slip") as err:
        sc.build_system()
    assert "bad-plugin" in str(err.value)


def test_an_angled_strike_with_friction_agrees_with_the_independent_model():
    """tests/independent.py writes the model with friction and rotation again from the
    formulas (every pair and wall line, no contact list): the hexagon of 3 beads per edge struck
    30° from its top edge's normal with μ = 0.3 and Kuwabara–Kono damping, 0.15 ms, in which
    the contacts take 29% of the energy. Bead velocities, spins (as ωR) and the work done
    agree to 1e-5 of their largest values (measured: 4e-9, 1.2e-8 and 1.8e-9)."""
    import independent as ind

    n = 3
    x, _, top = ind.hexagon(n)
    h = (n - 1) * math.sqrt(3) * R
    lines = []
    for k in range(6):
        ang = math.pi / 2 + k * math.pi / 3
        out = np.array([math.cos(ang), math.sin(ang)])
        lines.append((-out, h * out))
    times = np.linspace(0, 1.5e-4, 11)
    eta_dir = (math.sin(math.radians(-30.0)), -math.cos(math.radians(30.0)))
    mu, gamma, damping = 0.3, 1e5, 2e6
    v_ref, w_ref, work_ref = ind.simulate_friction(
        x, [ind.STEEL] * len(x), lines, times, target=top, eta=eta_dir, v0=0.4,
        mu=mu, gamma=gamma, damping=damping, rtol=1e-9,
    )  # fmt: skip
    sc = _scenario(
        mu, size=n, t_end=times[-1], law="hertz-viscoelastic",
        wall_law="wall-hertz-viscoelastic", damping=damping, slip_damping=gamma,
    )  # fmt: skip
    system = sc.build_system()
    s = system.strikers[0]
    np.testing.assert_allclose(s.direction, eta_dir, atol=1e-12)
    sol = granplug.solve(
        system.ode_problem(times[[0, -1]], rtol=1e-10), saveat=times, progress=False
    )
    order = [int(np.argmin(np.hypot(*(system.geometry.sites - p).T))) for p in x]
    v = system.velocity(sol.u)[:, order]
    w = system.angular_velocity(sol.u)[:, order]
    scale = np.abs(v_ref).max()
    err_v = np.abs(v - v_ref).max() / scale
    err_w = np.abs(w - w_ref).max() * R / scale
    err_work = np.abs(system.dissipated_energy(sol.u) - work_ref).max() / work_ref[-1]
    assert max(err_v, err_w, err_work) < 1e-5, (err_v, err_w, err_work)
