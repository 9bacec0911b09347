"""What is measured: ``granplug.physics.measures`` on synthetic signals whose answers are known (the
half-maximum rule, the parabola refinement, "the last sample is no peak", drift between events),
then the ``front`` and ``energy`` observers and ``metrics.json`` of a real run against the same
quantities recomputed here from the saved samples with independently derived rows, masses and
contact energies."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from independent import STEEL, R, a_coefficient, b_coefficient, hexagon, sphere_mass

from granplug.app.scenario import scenario_from_dict
from granplug.physics.measures import energy_drift, first_peak_time, front_speed, row_maxima

H = math.sqrt(3.0) * R


# --- first_peak_time ---------------------------------------------------------------------------
def test_a_sampled_parabola_peak_is_found_between_samples():
    t = np.linspace(0.0, 1.0, 11)
    m = 1.0 - (t - 0.37) ** 2  # the refinement is exact for a parabola
    assert first_peak_time(t, m) == pytest.approx(0.37, abs=1e-14)


def test_peaks_below_half_the_maximum_are_skipped():
    t = np.linspace(0.0, 1.0, 101)

    def bumps(first):
        return first * np.exp(-(((t - 0.2) / 0.03) ** 2)) + np.exp(-(((t - 0.6) / 0.03) ** 2))

    assert first_peak_time(t, bumps(0.49)) == pytest.approx(0.6, abs=1e-3)
    assert first_peak_time(t, bumps(0.51)) == pytest.approx(0.2, abs=1e-3)


def test_the_last_sample_is_no_peak():
    t = np.linspace(0.0, 1.0, 11)
    assert math.isnan(first_peak_time(t, t**2))  # still rising when the run ends
    # a small early bump and then a rise to the end: no peak reaches half the maximum
    m = np.r_[0.0, 0.2, 0.1, 0.3, 0.5, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2]
    assert math.isnan(first_peak_time(t, m))
    assert math.isnan(first_peak_time(t, np.zeros(11)))
    assert math.isnan(first_peak_time(t[:2], np.array([0.0, 1.0])))


def test_no_refinement_on_an_uneven_grid():
    t = np.array([0.0, 0.1, 0.25, 0.3, 0.4])
    m = np.array([0.0, 0.5, 1.0, 0.8, 0.0])
    assert first_peak_time(t, m) == 0.25


# --- front_speed and row_maxima ---------------------------------------------------------------
def _rows(tau: float, n_rows: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Row maxima whose row k peaks (a parabola) at t = 10 µs + (k − 1)·tau."""
    t = np.arange(0.0, 2e-4, 5e-7)
    peaks = 1e-5 + tau * np.arange(n_rows)
    m = np.clip(1.0 - ((t[:, None] - peaks[None, :]) / 4e-6) ** 2, 0.0, None)
    return t, m


def test_front_speed_is_nine_row_spacings_over_the_first_to_tenth_row_time():
    t, m = _rows(2.1e-5)
    assert front_speed(t, m, R) == pytest.approx(H / 2.1e-5, rel=1e-12)
    # rows beyond the tenth do not matter; fewer than ten: undefined
    t, m = _rows(2.1e-5, n_rows=12)
    m[:, 10:] = 0.0
    assert front_speed(t, m, R) == pytest.approx(H / 2.1e-5, rel=1e-12)
    assert math.isnan(front_speed(t, m[:, :9], R))
    # a tenth row that never peaks: undefined
    m[:, 9] = 0.0
    assert math.isnan(front_speed(t, m[:, :10], R))


def test_row_maxima_take_each_rows_largest_speed():
    speed = np.array([[0.1, 0.5, 0.2, 0.7], [0.3, 0.1, 0.9, 0.0]])
    rows = np.array([1, 1, 2, 3])
    np.testing.assert_array_equal(
        row_maxima(speed, rows, n_rows=4), [[0.5, 0.2, 0.7, 0], [0.3, 0.9, 0, 0]]
    )


# --- energy_drift ------------------------------------------------------------------------------
def test_energy_drift_restarts_at_each_event():
    t = np.arange(7.0)
    e = np.array([1.0, 1.0, 1.01, 1.0, 0.5, 0.5, 0.502])
    # with the freeze at t = 3.5 the reference is E(4) = 0.5 afterwards
    assert energy_drift(e, t, [3.5]) == pytest.approx(0.01 / 1.01, rel=1e-12)
    assert energy_drift(e, t, []) == pytest.approx(0.5 / 1.01, rel=1e-12)
    assert energy_drift(e) == pytest.approx(0.5 / 1.01, rel=1e-12)
    # an event exactly on a sample: that sample belongs to the stretch before
    assert energy_drift(e, t, [3.0]) == pytest.approx(0.01 / 1.01, rel=1e-12)
    assert math.isnan(energy_drift(np.zeros(3)))


# --- the observers and metrics of a real run ----------------------------------------------------
def _peak(t, m):
    """First local maximum reaching half of max(m), refined by a parabola (written again)."""
    half = 0.5 * m.max()
    for k in range(1, len(m) - 1):
        if m[k - 1] < m[k] >= m[k + 1] and m[k] >= half:
            y0, y1, y2 = m[k - 1 : k + 2]
            return t[k] + 0.5 * (t[1] - t[0]) * (y0 - y2) / (y0 - 2 * y1 + y2)
    return math.nan


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    """The paper's strike, 0.9 ms, with the front and energy observers."""
    out = tmp_path_factory.mktemp("front")
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 11},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            # float64 samples in solution.npz: the measures are recomputed from them exactly
            "run": {"t_end": 0.9e-3, "save_every": 2.5e-7, "sample_dtype": "float64"},
            "observers": [{"kind": "front"}, {"kind": "energy", "plot": ""}],
        }
    )
    res = sc.run(out, progress=False)
    return res, out


def test_front_json_is_the_front_recomputed_from_the_saved_samples(paper_run):
    res, out = paper_run
    front = json.loads((out / "front.json").read_text())
    data = np.load(out / "solution.npz")
    t, v, x = data["t"], data["velocity"], data["position"]
    # rows counted down from the top row (the struck one is row 1), from the positions alone
    rows = np.rint((x[:, 1].max() - x[:, 1]) / H).astype(int) + 1
    speed = np.hypot(v[..., 0], v[..., 1])
    peaks = [_peak(t, speed[:, rows == k].max(axis=1)) for k in range(1, 11)]
    np.testing.assert_allclose(front["row_peak_times"], peaks, rtol=1e-12)
    want = 9 * H / (peaks[9] - peaks[0])
    assert front["front_speed"] == pytest.approx(want, rel=1e-12)
    assert res.metrics["front_speed"] == pytest.approx(want, rel=1e-12)
    # the peaks arrive row by row
    assert np.all(np.diff(peaks) > 0)


def test_energy_csv_holds_the_energies_of_the_saved_samples(paper_run):
    res, out = paper_run
    with (out / "energy.csv").open() as f:
        header = next(csv.reader(f))
    assert header == [
        "t_s",
        "kinetic_energy_J",
        "total_energy_J",
        "dissipated_energy_J",
        "rotational_energy_J",
        "friction_work_J",
    ]
    table = np.loadtxt(out / "energy.csv", delimiter=",", skiprows=1)
    # elastic, frictionless laws: nothing dissipated, nothing turning
    assert np.all(table[:, 3:] == 0.0)
    sol, system = res.solution, res.system
    np.testing.assert_array_equal(table[:, 0], sol.t)
    # kinetic energy of the basin's beads, ½ Σ M|v|², M from the density
    v = np.load(out / "solution.npz")["velocity"]
    ke = 0.5 * sphere_mass(STEEL) * np.sum(v**2, axis=(1, 2))
    np.testing.assert_allclose(table[:, 1], ke, rtol=1e-12, atol=1e-12 * ke.max())
    # total energy: every body's kinetic energy plus 2/5 A δ^{5/2} and 2/5 B δ^{5/2} per
    # contact, from the independent neighbours and coefficients
    te = _independent_total_energy(system, sol.u[::400])
    # measured 2.0e-12 (rounding of 2R − |l| differs: centres against granplug's rest vectors)
    np.testing.assert_allclose(table[::400, 2], te, rtol=5e-11)
    assert table[0, 2] == pytest.approx(0.5 * sphere_mass(STEEL) * 0.4**2, rel=1e-14)
    assert res.metrics["max_kinetic_energy"] == pytest.approx(ke.max(), rel=1e-12)
    drift = np.max(np.abs(table[:, 2] - table[0, 2])) / np.max(np.abs(table[:, 2]))
    assert res.metrics["energy_drift"] == pytest.approx(drift, rel=1e-12)


def _independent_total_energy(system, u):
    x, walls, top = hexagon(11)
    order = [int(np.argmin(np.hypot(*(system.geometry.sites - p).T))) for p in x]
    nq, nb = system.nq, system.n_beads
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    i, j = np.nonzero(np.triu(np.isclose(d, 2 * R, rtol=1e-9), 1))
    a, b = a_coefficient(STEEL, STEEL), b_coefficient(STEEL, STEEL)
    (s,) = system.strikers
    out = []
    for y in u:
        q = y[: 2 * nb].reshape(nb, 2)[order]
        qs = y[2 * nb : 2 * nb + 2]
        ke = 0.5 * sphere_mass(STEEL) * np.sum(y[nq:] ** 2)
        dl = np.linalg.norm(x[j] - x[i] + q[j] - q[i], axis=1)
        pe = np.sum(0.4 * a * np.clip(2 * R - dl, 0, None) ** 2.5)
        for bead, n in walls:
            pe += 0.4 * b * max(-(q[bead] @ n), 0.0) ** 2.5
        ls = x[top] + q[top] - (x[top] + 2 * R * np.array([0.0, 1.0]) + qs)
        pe += 0.4 * a * max(2 * R - np.hypot(*ls), 0.0) ** 2.5
        out.append(ke + pe)
    assert s.target == order[top]
    return np.array(out)


def test_metrics_count_contacts_calls_and_events(tmp_path):
    """n_contacts from the lattice rule, rhs_calls equal to the solver's own count (scipy's
    DOP853 calls the right-hand side once per evaluation), no J·v for an explicit method, and
    the events as the solution has them."""
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4, "at": 2e-5}],
            "run": {"t_end": 6e-5, "save_every": 1e-5, "solver": "scipy-dop853"},
        }
    )
    res = sc.run(tmp_path, progress=False)
    m = json.loads((tmp_path / "metrics.json").read_text())
    counts = [7 - abs(k) for k in range(-3, 4)]
    lattice = sum(c - 1 for c in counts) + sum(
        2 * min(p, q) for p, q in zip(counts, counts[1:], strict=False)
    )
    assert (m["n_beads"], m["n_contacts"], m["n_wall_contacts"]) == (37, lattice + 1, 6 * 4)
    assert m["solver"]["rhs_calls"] == m["solver"]["nfev"] > 0
    assert m["solver"]["jvp_calls"] == 0
    assert m["events"] == [{"t": 2e-5, "name": "strike", "index": 0, "striker": 37}]
    assert res.solution.events[0].info == {"striker": 37}


def test_batch_row_maxima_is_row_maxima_of_the_speeds():
    """The compiled pass gives exactly numpy's maxima of hypot(vx, vy) per row, for
    speeds over hundreds of orders of magnitude (squares that underflow or overflow),
    near-ties a few ulp apart, NaN and inf, and a row with no bead (0)."""
    from granplug.physics.measures import batch_row_maxima, row_maxima, row_members

    rng = np.random.default_rng(7)
    n, nq, m = 60, 130, 40
    rows = rng.integers(-1, 13, n)
    rows[rows == 4] = 20  # row 4 has no bead
    members = row_members(rows)
    for trial in range(60):
        us = rng.standard_normal((m, 2 * nq)) * 10.0 ** rng.uniform(-200, 200, (m, 1))
        if trial % 3 == 0:
            with np.errstate(over="ignore"):
                us[:, nq:] *= 10.0 ** rng.integers(-330, 300, (m, nq)).astype(float)
        if trial % 4 == 0:  # near-ties: |v| a few ulp apart
            us[:, nq : nq + 2 * n : 2] = 1.0 + rng.integers(0, 3, (m, n)) * 2.2e-16
            us[:, nq + 1 : nq + 2 * n : 2] = 1e-9 * rng.random((m, n))
        if trial % 5 == 0:
            us[rng.integers(m), nq + 2 * rng.integers(n)] = np.nan
        if trial % 7 == 0:
            us[rng.integers(m), nq + 2 * rng.integers(n) + 1] = np.inf
        v = us[:, nq : nq + 2 * n].reshape(m, n, 2)
        with np.errstate(all="ignore"):
            expected = row_maxima(np.hypot(v[..., 0], v[..., 1]), rows)
        got = batch_row_maxima(us, nq, members)
        assert np.array_equal(got, expected, equal_nan=True), trial
    assert np.all(got[:, 3] == 0.0)


def test_energy_and_recording_agree_on_every_sample(tmp_path):
    """The energy observer and the recording share each batch's total energy: both hold,
    for every sample, the kinetic energy of the beads and the total energy of the crystal
    computed from the saved states (an elastic strike on a hexagon of size 4)."""
    from granplug.app.recording import load_recording

    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 2e-4, "save_every": 1e-6},
            "observers": [
                {"kind": "energy", "plot": ""},
                {"kind": "rerun", "path": "run.rrd", "batch": 100},
            ],
        }
    )
    res = sc.run(tmp_path, progress=False)
    s, sol = res.system, res.solution
    nb2 = 2 * s.n_beads
    v = sol.u[:, s.nq :]
    kinetic = 0.5 * np.sum(v[:, :nb2] ** 2 * s.masses[:nb2], axis=1)
    rows = list(csv.DictReader((tmp_path / "energy.csv").open()))
    assert len(rows) == len(sol.t) == 201
    csv_ke = np.array([float(r["kinetic_energy_J"]) for r in rows])
    csv_te = np.array([float(r["total_energy_J"]) for r in rows])
    rec = load_recording(tmp_path / "run.rrd")
    np.testing.assert_allclose(csv_ke, kinetic, rtol=1e-12, atol=1e-30)
    np.testing.assert_allclose(rec["kinetic_energy"], kinetic, rtol=1e-12, atol=1e-30)
    # the strike's energy, ½ m v0², is kept to the solver's accuracy at every sample
    e0 = 0.5 * s.masses[s.nq - 1] * 0.4**2
    np.testing.assert_allclose(csv_te, e0, rtol=1e-3)
    np.testing.assert_array_equal(rec["total_energy"], csv_te)


def test_batch_total_energy_is_computed_once_per_batch():
    from granplug.app.observers import batch_total_energy

    sc = scenario_from_dict(
        {"basin": {"shape": "hexagon", "size": 4}, "strikers": [{"kind": "single", "v0": 0.4}]}
    )
    s = sc.build_system()
    us = np.tile(s.u0, (3, 1))
    us[1, : s.nq] += 1e-7  # a displaced state: some elastic energy
    first = batch_total_energy(s, us)
    np.testing.assert_array_equal(first, s.total_energy(us))
    assert batch_total_energy(s, us) is first  # the same batch: not computed again
    again = batch_total_energy(s, us.copy())  # another array: computed for it
    assert again is not first
    np.testing.assert_array_equal(again, first)
    assert not first.flags.writeable
