"""solution.npz at a chosen precision: float32 rounded to ``run.sample_precision`` and
compressed by default, float64 on request; the error against the float64 samples is bounded
relative to the peak, the file is at least 3× smaller, and what the figures and measures need
(speeds, the front speed) survives."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest
from conftest import hexagon_dict

from granplug import ScenarioError
from granplug.app.scenario import scenario_from_dict
from granplug.app.store import round_samples
from granplug.physics import measures


def _run(tmp_path, name, **run):
    d = hexagon_dict(11, t_end=1.0e-3, save_every=1e-6, **run)
    res = scenario_from_dict(d).run(out=tmp_path / name, progress=False)
    return res, tmp_path / name / "solution.npz"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("precision")
    exact, exact_path = _run(tmp, "f64", sample_dtype="float64", compress=False)
    small, small_path = _run(tmp, "default")
    return exact, exact_path, small, small_path


def test_float64_stores_every_bit(runs):
    exact, path, _, _ = runs
    with np.load(path) as d:
        assert d["velocity"].dtype == np.float64
        np.testing.assert_array_equal(d["velocity"], exact.system.velocity(exact.solution.u))
        np.testing.assert_array_equal(
            d["displacement"], exact.system.displacement(exact.solution.u)
        )
    with zipfile.ZipFile(path) as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_STORED}


def test_default_is_float32_within_its_precision_of_the_float64_run(runs):
    exact, exact_path, small, path = runs
    assert small.system.velocity(small.solution.u).dtype == np.float64  # the solution itself
    with np.load(exact_path) as e, np.load(path) as d:
        for key in ("velocity", "displacement"):
            assert d[key].dtype == np.float32
            ref = e[key]
            err = np.max(np.abs(d[key].astype(np.float64) - ref)) / np.max(np.abs(ref))
            assert err <= 1e-5, key
            assert err > 0  # rounded, not exact: the bound is what is promised, not more
        peak = np.max(np.hypot(e["velocity"][..., 0], e["velocity"][..., 1]))
        speed = np.hypot(d["velocity"][..., 0], d["velocity"][..., 1]).astype(np.float64)
        ref_speed = np.hypot(e["velocity"][..., 0], e["velocity"][..., 1])
        assert np.max(np.abs(speed - ref_speed)) / peak <= 1.5e-5
        for key in ("t", "kinetic_energy", "total_energy", "position"):
            assert d[key].dtype == np.float64
            np.testing.assert_array_equal(d[key], e[key])
    with zipfile.ZipFile(path) as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_DEFLATED}


def test_default_file_is_at_least_three_times_smaller(runs):
    _, exact_path, _, path = runs
    assert exact_path.stat().st_size >= 3 * path.stat().st_size


def test_rounded_samples_are_stored_time_major(runs, tmp_path):
    """The default file holds the rounded arrays in Fortran order (a bead's samples next to
    each other: smaller once deflated), with the values of the same arrays in C order."""
    exact, exact_path, _, path = runs
    with np.load(path) as d, np.load(exact_path) as e:
        for key in ("velocity", "displacement"):
            assert d[key].flags.f_contiguous and not d[key].flags.c_contiguous
            assert e[key].flags.c_contiguous  # unrounded: as they come
            np.testing.assert_array_equal(d[key], round_samples(e[key], "float32", 1e-5))
            c_order = tmp_path / f"{key}.npz"
            np.savez_compressed(c_order, a=np.ascontiguousarray(d[key]))
            f_order = tmp_path / f"{key}_f.npz"
            np.savez_compressed(f_order, a=d[key])
            assert f_order.stat().st_size < c_order.stat().st_size


def test_the_front_speed_survives_the_rounding(runs):
    _, _, small, path = runs
    with np.load(path) as d:
        speed = np.hypot(d["velocity"][..., 0], d["velocity"][..., 1]).astype(np.float64)
        rows = d["row"]
        m = measures.row_maxima(speed, rows)
        front = measures.front_speed(d["t"], m, small.system.geometry.radius)
    # the first-peak times come from a parabola through three samples: 1.6e-5 here
    assert front == pytest.approx(small.metrics["front_speed"], rel=5e-5)


def test_precision_zero_keeps_float32s_every_bit():
    a = np.random.default_rng(1).normal(size=(50, 7, 2)) * 1e-3
    np.testing.assert_array_equal(round_samples(a, "float32", 0.0), a.astype(np.float32))
    r = round_samples(a, "float32", 1e-4)
    assert r.dtype == np.float32
    assert np.max(np.abs(r - a)) <= 1e-4 * np.max(np.abs(a))
    b = a.copy()
    b[0, 0, 0] = np.nan
    assert np.isnan(round_samples(b, "float32", 1e-4)[0, 0, 0])
    assert round_samples(np.zeros(3), "float32", 1e-5).dtype == np.float32


@pytest.mark.parametrize(
    ("key", "value"), [("sample_dtype", "float16"), ("sample_precision", 0.1), ("compress", 1)]
)
def test_bad_sample_options_are_refused(key, value):
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(hexagon_dict(4, **{key: value}))
    assert err.value.key == f"run.{key}"
