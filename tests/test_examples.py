"""Every scenario under examples/ loads, builds the crystal it promises and runs end to end.

The runs are cut to t_end = 20 us with three samples, so the whole file costs a few seconds
after the kernels are compiled once for the process. A file whose crystal is huge (the million
bead hexagon) is built at full size but run on the paper's 11-bead-per-edge hexagon; its full-size
run is the ``slow`` test at the end.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import granplug

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
PAPER = EXAMPLES / "paper"
# scenario files: examples/plugins/ holds packages, examples/paper/sweeps/ sweep files
FILES = sorted(
    p
    for p in EXAMPLES.rglob("*.toml")
    if not {"plugins", "sweeps"} & set(p.relative_to(EXAMPLES).parts)
)
PAPER_FILES = sorted(PAPER.glob("*.toml"))

T_END = 2e-5
SAVEAT = [0.0, 1e-5, 2e-5]
DELAYED_AT = 1e-5
"""A delayed strike (``at`` > 0, e.g. 10 ms in WaveHexCompressed) would start after the short
run's end, which is an error: the test moves it to this time, inside the run."""
HUGE = 100_000
"""Beads above which the quick run uses a small basin instead (a million beads take ~20 s even
for 20 us)."""
SMALL_SIZE = 11


def _raw(path: Path) -> dict:
    return tomllib.loads(path.read_text())


def _delayed(path: Path) -> list[int]:
    """Indices of the file's strikers that start later than t = 0."""
    return [n for n, s in enumerate(_raw(path).get("strikers", [])) if s.get("at", 0.0) > 0]


def _is_huge(path: Path) -> bool:
    basin = _raw(path)["basin"]
    default = 43 if basin["shape"] == "circle" else 11
    return expected_beads(basin["shape"], basin.get("size", default)) > HUGE


def _id(path: Path) -> str:
    return str(path.relative_to(EXAMPLES))


def _run_id(path: Path) -> str:
    name = _id(path)
    if _delayed(path):
        name += f" (delayed strike moved to at={DELAYED_AT:g} s)"
    if _is_huge(path):
        name += f" (run on size {SMALL_SIZE}: full size is the slow test)"
    return name


def _quick_overrides(path: Path) -> dict:
    overrides = {"run.t_end": T_END, "run.saveat": SAVEAT}
    overrides.update({f"strikers.{n}.at": DELAYED_AT for n in _delayed(path)})
    return overrides


def _run_and_check(scenario, out: Path):
    result = scenario.run(out, progress=False)
    assert (out / "solution.npz").is_file()
    assert (out / "metrics.json").is_file()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["t_reached"] == pytest.approx(T_END)
    assert metrics["n_beads"] == result.system.n_beads
    # the energy ledger: nothing dissipated by elastic laws, and kinetic + elastic +
    # dissipated kept to 1e-5 of the largest energy over the short run (measured: ≤ 3.2e-7)
    if result.system.dissipative:
        assert metrics["energy_dissipated"] > 0
    else:
        assert metrics["energy_dissipated"] == 0.0
    if metrics["energy_drift"] is not None:
        assert metrics["energy_drift"] < 1e-5
    with np.load(out / "solution.npz") as sol:
        # keep_samples = false keeps only the last state (the million-bead example)
        expected = SAVEAT if scenario.data["run"]["keep_samples"] else SAVEAT[-1:]
        np.testing.assert_allclose(sol["t"], expected)
        assert np.all(np.isfinite(sol["velocity"]))


def _circle_beads(size: int) -> int:
    """Lattice sites (m·R, k·√3R), m ≡ k mod 2, within (size − 1)·R of the origin."""
    rho2 = (size - 1) ** 2
    kmax = math.isqrt(rho2 // 3)
    return sum(
        1
        for k in range(-kmax, kmax + 1)
        for m in range(-(size - 1), size)
        if (m - k) % 2 == 0 and m * m + 3 * k * k <= rho2
    )


def expected_beads(shape: str, size: int) -> int:
    if shape == "hexagon":
        return 3 * size * (size - 1) + 1
    if shape == "triangle":
        return size * (size + 1) // 2
    if shape == "circle":
        return _circle_beads(size)
    raise AssertionError(f"no bead count known for basin {shape!r}")


def test_bead_count_formulas_match_the_paper():
    assert expected_beads("hexagon", 11) == 331
    assert expected_beads("triangle", 21) == 231
    assert expected_beads("circle", 43) == 1615


def test_the_examples_are_found():
    assert EXAMPLES / "hexagon_edge_strike.toml" in FILES
    assert len(PAPER_FILES) >= 19


def _build_param(path: Path):
    """A huge crystal is built only by the slow tests; the quick check counts it by formula."""
    return pytest.param(path, id=_id(path), marks=[pytest.mark.slow] if _is_huge(path) else [])


@pytest.mark.parametrize("path", [p for p in FILES if _is_huge(p)], ids=_id)
def test_huge_example_promises_its_formula_count(path):
    """The bead count in a huge example's title is the basin formula's, checked without
    building it; the formula itself is checked against built basins above and below."""
    import re

    raw = _raw(path)
    basin = raw["basin"]
    stated = int(re.search(r"([\d,]{7,}) beads", raw["title"]).group(1).replace(",", ""))
    assert expected_beads(basin["shape"], basin["size"]) == stated


@pytest.mark.parametrize("path", [_build_param(p) for p in FILES])
def test_example_builds_the_promised_crystal(path):
    scenario = granplug.load_scenario(path)
    system = scenario.build_system()
    basin = scenario.data["basin"]
    n_interior = sum(s["kind"] == "interior" for s in scenario.data["strikers"])
    assert system.n_beads == expected_beads(basin["shape"], basin["size"]) - n_interior


@pytest.mark.parametrize("path", FILES, ids=_run_id)
def test_example_runs_end_to_end(path, tmp_path):
    overrides = _quick_overrides(path)
    if _is_huge(path):
        overrides["basin.size"] = SMALL_SIZE
    _run_and_check(granplug.load_scenario(path, overrides=overrides), tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("path", [p for p in FILES if _is_huge(p)], ids=_id)
def test_huge_example_runs_end_to_end_at_full_size(path, tmp_path):
    _run_and_check(granplug.load_scenario(path, overrides=_quick_overrides(path)), tmp_path)


@pytest.mark.parametrize("path", PAPER_FILES, ids=lambda p: p.name)
def test_paper_file_matches_its_figure(path):
    """t_end is the last panel's time, and the pictures and recording are named after the
    figure's label (the file's name); the file opens with its comment block."""
    raw = _raw(path)
    label = path.stem
    assert path.read_text().startswith("# Fig. ")
    observers = {o["kind"]: o for o in raw["observers"]}
    assert {"snapshots", "energy", "rerun"} <= observers.keys()
    assert observers["snapshots"]["path"] == f"{label}.png"
    assert observers["rerun"]["path"] == f"{label}.rrd"
    assert max(observers["snapshots"]["times"]) == pytest.approx(raw["run"]["t_end"])
    for striker in raw.get("strikers", []):
        assert striker["v0"] == 0.4


def test_the_paper_readme_lists_every_file():
    readme = (PAPER / "README.md").read_text()
    for path in PAPER_FILES:
        assert f"granplug run examples/paper/{path.name} --out out/{path.stem}" in readme
