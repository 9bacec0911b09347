"""Laws of overlap rate: the dissipative forces against hand calculations, their Jacobian against
finite differences, two-bead collisions against the facts of their restitution, and the energy
ledger (kinetic + elastic + dissipated = initial)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

import granplug
from granplug import Geometry, PairLaw, PluginError, Wall, hookimpl
from granplug.app.plugins import Plugins, get_plugins
from granplug.app.scenario import scenario_from_dict
from granplug.physics.jacobian import system_jacobian
from granplug.physics.system import SystemBuilder

R = 9.025e-3
E, NU, RHO = 193e9, 0.3, 8000.0  # stainless steel 316
A_HAND = 4 / 3 / (2 * (1 - NU**2) / E) * math.sqrt(R / 2)
B_HAND = 4 / 3 / (2 * (1 - NU**2) / E) * math.sqrt(R)
MASS = RHO * 4 / 3 * math.pi * R**3


def _laws(pair: str, wall: str, **options):
    """The two laws, each given the options it declares (as the scenario's [contact] does)."""
    pl = get_plugins()
    return tuple(
        cls(**{k: v for k, v in options.items() if k in cls.options})
        for cls in (pl.get("contact law", pair), pl.get("contact law", wall))
    )


def _system(sites, walls=(), pair="hertz-viscoelastic", wall="wall-hertz-viscoelastic", **opt):
    pl = get_plugins()
    steel = pl.get("material", "steel")
    geom = Geometry("test", np.asarray(sites, dtype=float), R, list(walls))
    return SystemBuilder(geom, [steel] * len(sites), steel, *_laws(pair, wall, **opt))


def test_kuwabara_kono_force_and_dissipated_power_by_hand():
    """Bead 1 pressed 1 µm into bead 0 along 60° and closing at 0.3 m/s: the force on it is
    A δ^{3/2} + η m_eff √(R_eff δ) δ̇ along e, and the work's rate is the damping times δ̇."""
    eta = 2.0e5
    e = np.array([0.5, math.sqrt(3) / 2])
    system = _system([[0.0, 0.0], 2 * R * e], damping=eta).build()
    assert system.n_work == 1 and len(system.u0) == 2 * system.nq + 1
    delta, rate = 1e-6, 0.3
    y = system.u0.copy()
    y[2:4] = -delta * e
    y[system.nq + 2 : system.nq + 4] = -rate * e  # bead 1 moves towards bead 0
    dy = np.zeros_like(y)
    system.kernels.rhs(0.0, y, dy, system.data)
    damping = eta * (MASS / 2) * math.sqrt(R / 2 * delta) * rate
    expected = (A_HAND * delta**1.5 + damping) * e
    np.testing.assert_allclose(dy[system.nq + 2 : system.nq + 4] * MASS, expected, rtol=1e-9)
    np.testing.assert_allclose(dy[system.nq : system.nq + 2] * MASS, -expected, rtol=1e-9)
    assert dy[-1] == pytest.approx(damping * rate, rel=1e-9)


def test_a_contact_opening_fast_does_not_pull_and_dissipates_the_elastic_force_s_work():
    """Opening at 5 m/s, the damping outweighs the elastic force: the force is clipped at zero
    (no attraction), and the power taken out is then the elastic force times the rate."""
    eta = 2.0e6
    system = _system([[0.0, 0.0], [2 * R, 0.0]], damping=eta).build()
    delta, rate = 1e-7, -5.0
    y = system.u0.copy()
    y[2] = -delta
    y[system.nq + 2] = -rate  # bead 1 moves away from bead 0
    assert eta * (MASS / 2) * math.sqrt(R / 2 * delta) * abs(rate) > A_HAND * delta**1.5
    dy = np.zeros_like(y)
    system.kernels.rhs(0.0, y, dy, system.data)
    assert np.all(dy[system.nq : 2 * system.nq] == 0.0)
    assert dy[-1] == pytest.approx(-A_HAND * delta**1.5 * rate, rel=1e-9)
    assert dy[-1] > 0


def test_wall_damping_uses_the_bead_s_own_mass_and_radius():
    eta = 3.0e5
    wall = Wall("floor", (-R, -R), (R, -R), (0.0, 1.0))
    system = _system([[0.0, 0.0]], [wall], damping=eta).build()
    delta, rate = 2e-6, 0.2
    y = system.u0.copy()
    y[1] = -delta
    y[system.nq + 1] = -rate  # falling onto the floor
    dy = np.zeros_like(y)
    system.kernels.rhs(0.0, y, dy, system.data)
    force = B_HAND * delta**1.5 + eta * MASS * math.sqrt(R * delta) * rate
    assert dy[system.nq + 1] * MASS == pytest.approx(force, rel=1e-12)


def _contact_states(builder: SystemBuilder, n: int = 6) -> tuple:
    """States of ``builder``'s crystal where every contact is clearly closed (overlaps of
    0.3–1 µm, rates of ±0.1–0.5 m/s), away from the kinks at δ = 0 that finite differences
    cannot see through."""
    system = builder.build()
    rng = np.random.default_rng(7)
    states = []
    for _ in range(n):
        y = system.u0.copy()
        y[: system.nq] = rng.uniform(-0.15e-6, 0.15e-6, system.nq)
        for st in system.strikers:  # pressed 0.6 µm into its target, as the crystal's contacts
            y[2 * st.sphere : 2 * st.sphere + 2] += 0.6e-6 * np.asarray(st.direction)
        y[system.nq : 2 * system.nq] = rng.uniform(-0.25, 0.25, system.nq)
        states.append(y)
    return system, states


def _pressed(kind: str, law: str, wall: str, **options) -> SystemBuilder:
    """Three beads in a row between two walls, or a bead pushed by a moving wall, all contacts
    pre-pressed by 0.6 µm (a precompressed row), with a striker on the first bead."""
    pl = get_plugins()
    steel = pl.get("material", "steel")
    if kind == "row":
        sites = [[-2 * R, 0.0], [0.0, 0.0], [2 * R, 0.0]]
        walls = [
            Wall("left", (-3 * R, -R), (-3 * R, R), (1.0, 0.0)),
            Wall("right", (3 * R, -R), (3 * R, R), (-1.0, 0.0)),
        ]
        b = SystemBuilder(
            Geometry("row", np.array(sites), R, walls),
            [steel] * 3,
            steel,
            *_laws(law, wall, **options),
            precompression=0.6e-6 / R,
        )
        b.add_striker(1, (0.0, -1.0), 0.3)  # from above
        return b
    geom = Geometry("pair", np.array([[0.0, 0.0], [2 * R, 0.0]]), R, [])
    b = SystemBuilder(geom, [steel] * 2, steel, *_laws(law, wall, **options))
    b.add_moving_wall(0, (0.0, 1.0), 0.2, mass=MASS, material=steel, gap=R - 0.6e-6)
    return b


@pytest.mark.parametrize(
    ("kind", "law", "wall", "options"),
    [
        ("row", "hertz-viscoelastic", "wall-hertz-viscoelastic", {"damping": 4e5}),
        ("row", "hertz-restitution", "wall-hertz-restitution", {"restitution": 0.6}),
        ("row", "hertz-viscoelastic", "wall-hertz", {"damping": 4e5}),
        ("row", "hertz", "wall-hertz-restitution", {"restitution": 0.6}),
        ("moving", "hertz", "wall-hertz-viscoelastic", {"damping": 4e5}),
    ],
)
def test_jvp_and_sparse_jacobian_equal_finite_differences_of_the_rhs(kind, law, wall, options):
    """J·v (the kernels' and the sparse matrix's) against central differences of the RHS along
    random v: agreement to 1e-7 of |J·v| (measured: 5e-9, as for the elastic law alone: the
    differences' own error at h = 1e-3); the last row is the dissipated power's."""
    system, states = _contact_states(_pressed(kind, law, wall, **options))
    assert system.dissipative
    jac = system_jacobian(system)
    rng = np.random.default_rng(3)
    h = 1e-3
    for y in states:
        n = len(y)
        v = np.concatenate(
            [rng.normal(scale=1e-7, size=system.nq), rng.normal(scale=0.1, size=system.nq), [0.0]]
        )
        jv = np.zeros(n)
        system.kernels.jvp(0.0, y, np.zeros(n), v, jv, system.data)
        fp, fm = np.zeros(n), np.zeros(n)
        system.kernels.rhs(0.0, y + h * v, fp, system.data)
        system.kernels.rhs(0.0, y - h * v, fm, system.data)
        fd = (fp - fm) / (2 * h)
        scale = np.abs(jv).max()
        np.testing.assert_allclose(jv, fd, rtol=0, atol=1e-7 * scale)
        assert abs(jv[-1] - fd[-1]) <= 1e-7 * max(abs(fd[-1]), 1e-300) + 1e-7 * scale
        np.testing.assert_allclose(
            jac.matrix(0.0, y, system.data) @ v, jv, rtol=0, atol=1e-12 * scale
        )


def _collision(law: str, wall: str, v: float, *, bead_wall: bool = False, **options) -> float:
    """The coefficient of restitution of a head-on collision at speed ``v`` (m/s): two free
    steel beads, or a bead and a fixed wall; from the velocities after the contact lets go."""
    if bead_wall:
        walls = [Wall("floor", (-R, -R), (R, -R), (0.0, 1.0))]
        b = _system([[0.0, 0.0]], walls, pair=law, wall=wall, **options)
    else:
        b = _system([[-R, 0.0], [R, 0.0]], pair=law, wall=wall, **options)
    system = b.build()
    u0 = system.u0.copy()
    u0[system.nq + (1 if bead_wall else 0)] = -v if bead_wall else v
    # Hertz's collision time of two steel beads at 0.01 m/s is about 0.2 ms
    t_end = 12 * 2.87 * ((MASS / 2) ** 2 / (A_HAND**2 * v)) ** 0.2
    prob = granplug.remake(system.ode_problem((0.0, t_end), rtol=1e-11), u0=u0)
    sol = granplug.solve(prob, saveat=[0.0, t_end], progress=False)
    vel = system.velocity(sol.u[-1])
    if bead_wall:
        return float(vel[0, 1] / v)
    return float((vel[1, 0] - vel[0, 0]) / v)


@pytest.mark.parametrize("e", [0.9, 0.5])
def test_the_restitution_law_rebounds_with_its_coefficient_at_every_speed(e):
    """Tsuji's form makes the restitution independent of the speed: two beads and a bead on
    a wall rebound at e to 1e-8 at speeds two decades apart (measured: within 1.1e-9)."""
    for v in (0.01, 0.1, 1.0):
        got = _collision("hertz-restitution", "wall-hertz-restitution", v, restitution=e)
        assert got == pytest.approx(e, abs=1e-8)
    wall = _collision(
        "hertz-restitution", "wall-hertz-restitution", 0.4, bead_wall=True, restitution=e
    )
    assert wall == pytest.approx(e, abs=1e-8)


def test_kuwabara_kono_restitution_falls_as_the_fifth_root_of_the_speed():
    """At small damping 1 − e grows as v^{1/5} (Kuwabara & Kono 1987; Ramírez, Pöschel et al.
    1999): the slope of log(1 − e) against log v over two decades is 1/5 to 1e-3 (measured:
    0.19999 at 1 − e ≈ 1e-4; it falls below 1/5 as the damping grows, 0.19986 at 1e-3)."""
    speeds = np.array([0.01, 0.1, 1.0])
    loss = np.array(
        [
            1.0 - _collision("hertz-viscoelastic", "wall-hertz-viscoelastic", v, damping=3e4)
            for v in speeds
        ]
    )
    assert np.all((loss > 5e-5) & (loss < 2e-4))
    slope = np.polyfit(np.log(speeds), np.log(loss), 1)[0]
    assert slope == pytest.approx(0.2, abs=1e-3)
    assert _collision("hertz", "wall-hertz", 0.1) == pytest.approx(1.0, abs=1e-9)


def _scenario(law="hertz-viscoelastic", wall="wall-hertz-viscoelastic", t_end=5e-4, **contact):
    return scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 6},
            "contact": {"law": law, "wall_law": wall, **contact},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": t_end, "save_every": 5e-6},
        }
    )


@pytest.mark.parametrize(
    ("law", "wall", "contact", "bound"),
    [
        # measured 2.4e-6 and 8.3e-6 at the default rtol 1e-7 (a conservative run drifts by
        # 1e-5 to 1e-4 at it, docs/model.md)
        ("hertz-viscoelastic", "wall-hertz-viscoelastic", {"damping": 3e5}, 2e-5),
        ("hertz-restitution", "wall-hertz-restitution", {"restitution": 0.9}, 4e-5),
    ],
)
def test_the_energy_ledger_closes(law, wall, contact, bound):
    """kinetic + elastic + dissipated stays the initial energy while a strike loses energy."""
    sc = _scenario(law, wall, **contact)
    system = sc.build_system()
    sol = granplug.solve(sc.problem(system), saveat=np.linspace(0, 5e-4, 101), progress=False)
    w = system.dissipated_energy(sol.u)
    ledger = system.total_energy(sol.u) + w
    e0 = ledger[0]
    assert e0 == pytest.approx(0.5 * MASS * 0.4**2, rel=1e-12)
    assert w[-1] > 1e-3 * e0 and np.all(np.diff(w) >= -1e-12 * e0)
    assert np.max(np.abs(ledger - e0)) / e0 < bound


def test_no_damping_is_the_elastic_law_bit_for_bit():
    """η = 0 and e = 1 run the conservative kernels: the same state, the same numbers."""
    ref = _scenario("hertz", "wall-hertz", t_end=2e-4)
    times = np.linspace(0, 2e-4, 21)
    base = granplug.solve(ref.problem(), saveat=times, progress=False)
    for law, wall, contact in (
        ("hertz-viscoelastic", "wall-hertz-viscoelastic", {"damping": 0.0}),
        ("hertz-restitution", "wall-hertz-restitution", {"restitution": 1.0}),
    ):
        sc = _scenario(law, wall, t_end=2e-4, **contact)
        system = sc.build_system()
        assert not system.dissipative and system.n_work == 0
        sol = granplug.solve(sc.problem(system), saveat=times, progress=False)
        assert np.array_equal(sol.u, base.u)


def test_a_dissipative_run_agrees_across_integrators():
    """CVODE Adams (fixed point), CVODE BDF (Newton on the J·v with the damping terms) and
    scipy's DOP853 give the same velocities and dissipated energy to 1e-4 (measured: 2e-6)."""
    sc = _scenario("hertz-restitution", "wall-hertz-restitution", t_end=2e-4, restitution=0.7)
    system = sc.build_system()
    prob = sc.problem(system)
    times = np.linspace(0, 2e-4, 11)
    pl = get_plugins()
    sols = {
        name: granplug.solve(prob, pl.get("solver", name)(), saveat=times, progress=False)
        for name in ("cvode-adams", "cvode-bdf")
    }
    ref = granplug.solve(prob, "scipy-dop853", saveat=times, rtol=1e-10, atol=1e-16, progress=False)
    vmax = np.abs(system.velocity(ref.u)).max()
    for sol in sols.values():
        np.testing.assert_allclose(
            system.velocity(sol.u), system.velocity(ref.u), rtol=0, atol=1e-4 * vmax
        )
        w, w_ref = system.dissipated_energy(sol.u), system.dissipated_energy(ref.u)
        np.testing.assert_allclose(w, w_ref, rtol=1e-4, atol=1e-12)
    assert sols["cvode-bdf"].p.calls[1] > 0  # BDF's Newton iterations multiplied by J


def test_metrics_and_outputs_carry_the_ledger(tmp_path):
    sc = _scenario(damping=3e5, t_end=3e-4)
    sc.data["observers"] = [{"kind": "energy", "path": "energy.csv", "plot": "", "dpi": 150}]
    result = sc.run(tmp_path / "out")
    m = result.metrics
    z = np.load(tmp_path / "out" / "solution.npz")
    assert m["energy_dissipated"] == pytest.approx(z["dissipated_energy"][-1], rel=1e-12)
    assert m["energy_dissipated"] > 0 and m["energy_drift"] < 2e-5
    table = np.loadtxt(tmp_path / "out" / "energy.csv", delimiter=",", skiprows=1)
    ledger = table[:, 2] + table[:, 3]
    drift = np.max(np.abs(ledger - ledger[0])) / np.max(np.abs(ledger))
    assert drift == pytest.approx(m["energy_drift"], rel=1e-9)


def test_a_conservative_run_dissipates_nothing(tmp_path):
    sc = _scenario("hertz", "wall-hertz", t_end=2e-4)
    sc.data["observers"] = []
    m = sc.run(tmp_path / "out").metrics
    assert m["energy_dissipated"] == 0.0
    assert np.all(np.load(tmp_path / "out" / "solution.npz")["dissipated_energy"] == 0.0)


@nb.njit
def _force(delta, k):
    return k * delta * math.sqrt(delta)


@nb.njit
def _potential(delta, k):
    return 0.4 * k * delta * delta * math.sqrt(delta)


@nb.njit
def _stiffness(delta, k):
    return 1.5 * k * math.sqrt(delta)


@nb.njit
def _pushing(delta, rate, k, c):
    return -c * rate  # gives energy to the motion


@nb.njit
def _pushing_gradient(delta, rate, k, c):
    return 0.0, -c


@nb.njit
def _dashpot(delta, rate, k, c):
    return c * rate


@nb.njit
def _wrong_gradient(delta, rate, k, c):
    return 0.0, 2.0 * c


def _law(damping, gradient):
    class Law(PairLaw):
        name = "checked"
        force, potential, stiffness = _force, _potential, _stiffness

        def coefficient(self, mat_i, r_i, mat_j, r_j):
            return A_HAND

        def damping_coefficient(self, mat_i, r_i, mat_j, r_j):
            return 10.0

    Law.damping = staticmethod(damping)
    Law.damping_gradient = staticmethod(gradient)
    return Law


@pytest.mark.parametrize(
    ("damping", "gradient", "words"),
    [
        (_pushing, _pushing_gradient, "does positive work"),
        (_dashpot, _wrong_gradient, "is not the derivative of its damping"),
    ],
)
def test_a_broken_dissipative_law_is_named_before_the_run(damping, gradient, words):
    class P:
        @hookimpl
        def register_contact_laws(self, register):
            register(_law(damping, gradient))

    pl = Plugins(entry_points=False)
    pl.add(P(), name="bad-plugin", distribution="bad-dist")
    sc = scenario_from_dict(
        {"basin": {"shape": "hexagon", "size": 3}, "contact": {"law": "checked"}}, plugins=pl
    )
    with pytest.raises(PluginError, match=words) as err:
        sc.build_system()
    assert "bad-plugin" in str(err.value) and "bad-dist" in str(err.value)


def test_the_viscoelastic_example_has_the_restitution_it_states():
    """examples/open-model/hexagon_viscoelastic.toml says its η gives a two-bead collision at
    0.4 m/s a restitution of 0.90: a collision with that η, integrated, rebounds at 0.90 to
    5e-3 (measured: 0.9000, η rounded to three digits)."""
    import tomllib
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples/open-model/hexagon_viscoelastic.toml"
    eta = tomllib.loads(path.read_text())["contact"]["damping"]
    e = _collision("hertz-viscoelastic", "wall-hertz-viscoelastic", 0.4, damping=eta)
    assert e == pytest.approx(0.90, abs=5e-3)


def test_a_viscoelastic_strike_agrees_with_the_independent_model():
    """tests/independent.py's model with Kuwabara–Kono damping (written again from the
    formulas; no friction): the hexagon of 3 beads per edge struck on its top edge at 0.4 m/s
    with η = 2.25e7, the example's, 0.15 ms. Velocities and the dissipated energy agree to
    1e-5 of their largest values (measured: 2.4e-9 and 4.6e-9; the contacts take 24%)."""
    import independent as ind

    n = 3
    x, _, top = ind.hexagon(n)
    h = (n - 1) * math.sqrt(3) * R
    outward = [
        np.array([math.cos(math.pi / 2 + k * math.pi / 3), math.sin(math.pi / 2 + k * math.pi / 3)])
        for k in range(6)
    ]
    lines = [(-o, h * o) for o in outward]
    times = np.linspace(0, 1.5e-4, 11)
    v_ref, _, work_ref = ind.simulate_friction(
        x, [ind.STEEL] * len(x), lines, times, target=top, eta=(0.0, -1.0), v0=0.4,
        mu=0.0, gamma=1.0, damping=2.25e7, rtol=1e-9,
    )  # fmt: skip
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": n},
            "contact": {
                "law": "hertz-viscoelastic",
                "wall_law": "wall-hertz-viscoelastic",
                "damping": 2.25e7,
            },
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": times[-1]},
        }
    )
    system = sc.build_system()
    sol = granplug.solve(
        system.ode_problem(times[[0, -1]], rtol=1e-10), saveat=times, progress=False
    )
    order = [int(np.argmin(np.hypot(*(system.geometry.sites - p).T))) for p in x]
    v = system.velocity(sol.u)[:, order]
    err_v = np.abs(v - v_ref).max() / np.abs(v_ref).max()
    err_w = np.abs(system.dissipated_energy(sol.u) - work_ref).max() / work_ref[-1]
    assert work_ref[-1] > 0.1 * system.total_energy(sol.u[0])
    assert max(err_v, err_w) < 1e-5, (err_v, err_w)
