"""Runs the model cannot mean are refused before anything is computed, with the numbers: overlaps
beyond the Hertz law's range (δ/R ≤ 1e-2) from precompression or from the strike's peak (unless
run.allow_large_overlap), two strikers in one place, NaN or inf anywhere, a crystal too large
for the memory. The largest overlap a run reached is in metrics.json."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from granplug.app.cli import main
from granplug.app.scenario import load_scenario, scenario_from_dict
from granplug.errors import PhysicsWarning, ScenarioError

A_STEEL = 4 / 3 / (2 * (1 - 0.3**2) / 193e9) * math.sqrt(9.025e-3 / 2)  # N/m^1.5, equal beads
MASS = 8000 * 4 / 3 * math.pi * 9.025e-3**3  # kg


def peak_overlap(v0: float) -> float:
    """δ/R of a head-on collision of two free steel beads: ½μv0² = (2/5)Aδ^{5/2}, μ = M/2."""
    return (0.5 * (MASS / 2) * v0**2 / (0.4 * A_STEEL)) ** 0.4 / 9.025e-3


def hexagon(**run) -> dict:
    return {
        "basin": {"shape": "hexagon", "size": 5},
        "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
        "run": {"t_end": 2e-5, "save_every": 1e-6, **run},
    }


def refused(data: dict, tmp_path) -> str:
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(data).run(tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()  # nothing written
    return str(err.value)


def test_a_strike_too_fast_for_hertz_is_refused_with_the_numbers(tmp_path):
    data = hexagon()
    data["strikers"][0]["v0"] = 1000.0
    message = refused(data, tmp_path)
    match = re.fullmatch(
        r"\[strikers\.0\.v0\] the strike at v0 = 1000 m/s presses its bead by about "
        r"δ/R = ([0-9.]+) at its peak, beyond the Hertz model's range δ/R ≤ 0\.01; set "
        r"run\.allow_large_overlap = true \(or --allow-large-overlap\) to run anyway "
        r"\(here v0 up to about ([0-9.]+) m/s\)",
        message,
    )
    assert match, message
    assert float(match.group(1)) == pytest.approx(peak_overlap(1000.0), rel=1e-3)
    # the stated limit is where the two-bead estimate reaches the bound
    assert peak_overlap(float(match.group(2))) == pytest.approx(1e-2, rel=1e-2)


def test_the_papers_strike_is_well_inside_the_range_and_its_overlap_is_reported(tmp_path):
    res = scenario_from_dict(hexagon(t_end=6e-5)).run(tmp_path, progress=False)
    reached = json.loads((tmp_path / "metrics.json").read_text())["max_overlap_per_radius"]
    assert reached == res.metrics["max_overlap_per_radius"]
    # between a collision of two free beads (μ = M/2) and one against a fixed wall (μ = M, all
    # the striker's energy in one contact: 2^0.4 times the overlap); measured 1.005× the first
    assert peak_overlap(0.4) < reached < 2**0.4 * peak_overlap(0.4)
    assert reached < 1e-2


def test_allow_large_overlap_runs_and_warns(tmp_path):
    data = hexagon(t_end=4e-5, allow_large_overlap=True)
    data["strikers"][0]["v0"] = 100.0
    with pytest.warns(PhysicsWarning) as caught:
        res = scenario_from_dict(data).run(tmp_path, progress=False)
    reached = res.metrics["max_overlap_per_radius"]
    assert peak_overlap(100.0) < reached < 2**0.4 * peak_overlap(100.0)
    assert str(caught[0].message) == (
        f"the largest overlap reached, δ/R = {reached:.3g}, leaves the Hertz model's range "
        "δ/R ≤ 0.01"
    )


def test_a_precompression_beyond_the_range_is_refused(tmp_path):
    data = {"basin": {"shape": "hexagon", "size": 5}, "contact": {"precompression": 5.0}}
    message = refused(data, tmp_path)
    # for like walls δ_w = (√3 A/B)^(2/3) δ0 with A/B = 1/√2: 1.145 δ0
    wall = (math.sqrt(3) / math.sqrt(2)) ** (2 / 3) * 5.0
    assert message == (
        "[contact.precompression] precompression = 5 presses touching beads by δ0/R = 5 and "
        f"beads against the walls by δ/R = {wall:.3g}, beyond the Hertz model's range "
        "δ/R ≤ 0.01; set run.allow_large_overlap = true (or --allow-large-overlap) to run anyway"
    )


def test_a_strike_too_weak_to_resolve_is_refused(tmp_path):
    data = hexagon()
    data["strikers"][0]["v0"] = 1e-300
    assert refused(data, tmp_path) == (
        "[strikers.0.v0] v0 = 1e-300 m/s is too slow to resolve: its strike's peak overlap, "
        "δ/R = 0, is lost in double precision"
    )


def test_two_strikers_in_one_place_are_refused(tmp_path):
    data = hexagon()
    data["strikers"] = [
        {"kind": "single", "edge": "top", "v0": 0.4},
        {"kind": "angled", "edge": "top", "v0": 0.4, "angle": 30.0},
    ]
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(data).build_system()
    assert str(err.value) == (
        "[strikers.1] another striker already strikes bead 58 at t = 0 s from a direction "
        "30° away: the two spheres would start inside each other"
    )


def test_two_strikers_on_one_bead_far_enough_apart_are_allowed():
    # 60° apart, two spheres of radius R behind one bead of radius R just touch
    data = hexagon()
    data["strikers"] = [
        {"kind": "single", "edge": "top", "v0": 0.4},
        {"kind": "angled", "edge": "top", "v0": 0.4, "angle": 60.0},
    ]
    system = scenario_from_dict(data).build_system()
    assert [s.target for s in system.strikers] == [58, 58]


def test_two_strikers_at_different_times_are_allowed():
    data = hexagon()
    data["strikers"] = [
        {"kind": "single", "edge": "top", "v0": 0.4},
        {"kind": "single", "edge": "top", "v0": 0.4, "at": 1e-5},
    ]
    assert len(scenario_from_dict(data).build_system().strikers) == 2


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("run.t_end", math.inf),
        ("basin.radius", math.inf),
        ("strikers.0.v0", math.nan),
        ("strikers.0.angle", -math.inf),
        ("contact.precompression", math.nan),
    ],
)
def test_nan_and_inf_are_refused_naming_the_key(key, value):
    data = hexagon()
    data["strikers"][0]["angle"] = 0.0
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(data, overrides={key: value})
    assert str(err.value) == f"[{key}] {value} is not a finite number"


def test_nan_in_a_file_is_refused(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(
        '[basin]\nshape = "hexagon"\n[[materials.regions]]\nmaterial = "polycarbonate"\n'
        "normal = [0.0, -1.0]\noffset = nan\n"
    )
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == (
        f"granplug: error: {path}: [materials.regions.0.offset] nan is not a finite number\n"
    )


def test_a_crystal_too_large_for_the_memory_is_refused_before_it_is_built():
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict({"basin": {"shape": "hexagon", "size": 100_000}}).build_system()
    message = str(err.value)
    beads = 3 * 100_000 * 99_999 + 1
    samples = round(2e-3 / 2.5e-7) + 1  # the default t_end and save_every
    assert message.startswith(f"[basin.size] a run of {beads:,} beads and {samples:,} samples ")
    assert re.search(r"more than the [0-9.]+ GB available: lower basin.size", message)


def test_the_million_bead_example_passes_the_memory_check():
    scenario = load_scenario("examples/hexagon_million.toml")
    from granplug.app.scenario import check_memory

    check_memory(3 * 578 * 577 + 1, scenario.data["run"])  # 1,000,519 beads: no error
    assert np.isclose(3 * 578 * 577 + 1, 1_000_519)
