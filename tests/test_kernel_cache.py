"""Kernels cached on disk between processes, and the in-memory path for laws that are closures.

A second process (a new ``granplug run``, a Dask worker) must load the kernels numba compiled in
the first instead of compiling them again, and get the same numbers; laws whose functions cannot
be imported by name are compiled in memory and give the hand-computed Hertz force.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numba as nb
import numpy as np

from granplug.app.scenario import scenario_from_dict
from granplug.physics import kernels

PAPER = {
    "basin": {"shape": "hexagon", "size": 4},
    "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
    "run": {"t_end": 1e-4},
}

# In the second process: build the same system, evaluate the kernels and report what numba's
# cache did for each of them.
_CHILD = """
import json, sys
import numpy as np
from granplug.app.scenario import scenario_from_dict
system = scenario_from_dict(json.loads(sys.argv[1])).build_system()
y = np.array(json.loads(sys.argv[2]))
dy = np.zeros_like(y)
system.kernels.rhs(0, y, np.zeros_like(y), system.data)  # a second overload (int t)
system.kernels.rhs(0.0, y, dy, system.data)
energy = system.kernels.potential(y[: system.nq], system.data)
stats = {
    name: [len(fn.stats.cache_hits), len(fn.stats.cache_misses)]
    for name, fn in (("rhs", system.kernels.rhs), ("potential", system.kernels.potential))
}
module = sys.modules[system.kernels.rhs.py_func.__module__].__file__
cv = system.kernels.cvode  # CVODE's callbacks: loaded (cache_hits 1) or compiled (0)
cfuncs = {name: getattr(cv, name).cache_hits for name in ("rhs", "jtimes", "roots")}
print(json.dumps({"dy": dy.tolist(), "energy": energy, "stats": stats, "module": module,
                  "cfuncs": cfuncs}))
"""


def test_a_second_process_loads_the_kernels_from_disk(tmp_path):
    sc = scenario_from_dict(PAPER)
    system = sc.build_system()
    # compiled here, into tmp_path
    built = kernels._build(system.kernels.laws, tmp_path / "kernels")
    rng = np.random.default_rng(1)
    y = np.concatenate([rng.normal(scale=2e-6, size=system.nq), rng.normal(size=system.nq)])
    dy = np.zeros_like(y)
    built.rhs(0, y, np.zeros_like(y), system.data)  # numba once crashed loading this overload
    built.rhs(0.0, y, dy, system.data)
    energy = built.potential(y[: system.nq], system.data)
    assert energy > 0 and np.count_nonzero(dy[system.nq :]) > system.nq // 2
    # CVODE's J·v callback is compiled when first used (Newton's iteration), not with the set
    assert built.cvode.jtimes._compiled is None
    assert built.cvode.jtimes.address != 0 and built.cvode.jtimes._compiled is not None

    env = {**os.environ, "GRANPLUG_CACHE_DIR": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps(PAPER), json.dumps(y.tolist())],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    child = json.loads(out.stdout.splitlines()[-1])
    assert child["module"].startswith(str(tmp_path / "kernels"))
    for name, (hits, misses) in child["stats"].items():
        assert misses == 0 and hits >= 1, f"{name} was compiled again instead of loaded"
    assert child["cfuncs"] == {"rhs": 1, "jtimes": 1, "roots": 1}
    np.testing.assert_array_equal(np.array(child["dy"]), dy)
    assert child["energy"] == energy


def _closure_law(exponent: float):
    """A power law F = k δ^exponent whose functions are closures (not importable by name)."""

    @nb.njit
    def force(delta, k):
        return k * delta**exponent

    @nb.njit
    def potential(delta, k):
        return k * delta ** (exponent + 1.0) / (exponent + 1.0)

    @nb.njit
    def stiffness(delta, k):
        return exponent * k * delta ** (exponent - 1.0)

    return force, potential, stiffness


def _two_beads(k: float, radius: float, gap: float) -> kernels.KernelArrays:
    """Two beads of radius ``radius`` side by side on x, centres ``2 radius − gap`` apart (an
    overlap of ``gap``), unit masses, no walls."""
    f1 = np.zeros(0)
    i1 = np.zeros(0, dtype=np.int64)
    f2 = np.zeros((0, 2))
    return kernels.KernelArrays(
        inv_mass=np.ones(4),
        pair_i=np.array([0]),
        pair_j=np.array([1]),
        pair_rest=np.array([[2 * radius - gap, 0.0]]),
        pair_reach=np.array([2 * radius]),
        pair_k=np.array([k]),
        pair_c=f1,
        wall_bead=i1,
        wall_normal=f2,
        wall_gap=f1,
        wall_radius=f1,
        wall_k=f1,
        wall_c=f1,
        mwall_dof=i1,
        mwall_bead=i1,
        mwall_normal=f2,
        mwall_gap=f1,
        mwall_radius=f1,
        mwall_k=f1,
        mwall_c=f1,
        pair_t=f2,
        wall_t=f2,
        mwall_t=f2,
        sphere_radius=f1,
        rot_dof=i1,
        calls=np.zeros(2, dtype=np.int64),
        pair_chunks=np.zeros(1, dtype=np.int64),
    )


def test_closure_laws_compile_in_memory_and_give_the_hand_computed_force(tmp_path):
    fns = _closure_law(1.5)
    assert kernels._import_path(fns[0]) is None
    built = kernels._build((*fns, None, None, *fns, None, None, None, None, None, None), tmp_path)
    assert not list(tmp_path.glob("*.py")), "nothing is written for closure laws"
    k, radius, gap = 5.0e9, 4.0e-3, 1.0e-5
    data = kernels.pack(_two_beads(k, radius, gap))
    out = np.zeros(4)
    built.forces(np.zeros(4), out, data)
    f = k * gap * math.sqrt(gap)  # Hertz: k δ^{3/2}, pushing bead 0 to −x and bead 1 to +x
    # δ = 2R − |centre distance| loses ~3 digits to cancellation (δ/R ≈ 1e-3)
    np.testing.assert_allclose(out, [-f, 0.0, f, 0.0], rtol=1e-11)
    assert math.isclose(built.potential(np.zeros(4), data), 0.4 * k * gap**2.5, rel_tol=1e-11)


def test_the_cache_folder_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANPLUG_CACHE_DIR", str(tmp_path / "here"))
    assert kernels.cache_dir() == tmp_path / "here" / "kernels"
    for off in ("off", "0", ""):
        monkeypatch.setenv("GRANPLUG_CACHE_DIR", off)
        assert kernels.cache_dir() is None
    monkeypatch.delenv("GRANPLUG_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert kernels.cache_dir() == tmp_path / "xdg" / "granplug" / "kernels"


# In a later process: the hexagon's kernels from the disk cache (GRANPLUG_CACHE_DIR), then
# the force and energy of two beads pressed together by ``gap``, through them.
_DAMAGED_CHILD = """
import json, sys, warnings
import numpy as np
warnings.simplefilter("always")
from granplug.app.scenario import scenario_from_dict
from granplug.physics import kernels
sys.path.insert(0, sys.argv[3])
from test_kernel_cache import _two_beads
k, radius, gap = json.loads(sys.argv[2])
system = scenario_from_dict(json.loads(sys.argv[1])).build_system()
data = kernels.pack(_two_beads(k, radius, gap))
out = np.zeros(4)
system.kernels.forces(np.zeros(4), out, data)
energy = system.kernels.potential(np.zeros(4), data)
stats = {name: [len(getattr(system.kernels, name).stats.cache_hits),
                len(getattr(system.kernels, name).stats.cache_misses)]
         for name in ("forces", "potential")}
print(json.dumps({"forces": out.tolist(), "energy": energy, "stats": stats}))
"""


def _later_process(cache: Path) -> tuple[dict, list[str]]:
    """Run _DAMAGED_CHILD with ``cache`` as granplug's cache folder: what it computed, and the
    CacheWarning lines it printed."""
    k, radius, gap = 5.0e9, 4.0e-3, 1.0e-5
    done = subprocess.run(
        [sys.executable, "-c", _DAMAGED_CHILD, json.dumps(PAPER), json.dumps([k, radius, gap])]
        + [str(Path(__file__).parent)],
        env={**os.environ, "GRANPLUG_CACHE_DIR": str(cache)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    child = json.loads(done.stdout.splitlines()[-1])
    # Hertz: F = k δ^{3/2} pushing the beads apart, U = 2/5 k δ^{5/2} (δ/R ≈ 1e-3 loses ~3
    # digits to the cancellation in δ = 2R − |centre distance|)
    f = k * gap**1.5
    np.testing.assert_allclose(child["forces"], [-f, 0.0, f, 0.0], rtol=1e-11)
    assert math.isclose(child["energy"], 0.4 * k * gap**2.5, rel_tol=1e-11)
    warned = [line for line in done.stderr.splitlines() if "CacheWarning" in line]
    return child, warned


def test_a_damaged_kernel_cache_is_warned_about_once_and_compiled_again(tmp_path):
    system = scenario_from_dict(PAPER).build_system()
    built = kernels._build(system.kernels.laws, tmp_path / "kernels")  # compiled, and cached
    data = kernels.pack(_two_beads(5.0e9, 4.0e-3, 1.0e-5))
    built.forces(np.zeros(4), np.zeros(4), data)
    built.potential(np.zeros(4), data)
    numba_cache = Path(built.forces._cache._cache_path)

    # cut short: the forces' index, the energy's machine code
    (index,) = numba_cache.glob(f"{built.forces.__module__}.forces-*.nbi")
    (code,) = numba_cache.glob(f"{built.potential.__module__}.potential-*.nbc")
    for damaged in (index, code):
        damaged.write_bytes(damaged.read_bytes()[: damaged.stat().st_size // 2])
    child, warned = _later_process(tmp_path)
    assert len(warned) == 1 and "the compiled kernels' cache was damaged: " in warned[0]
    assert f"{index} (" in warned[0] and "): removed, compiled again" in warned[0]
    assert child["stats"] == {"forces": [0, 1], "potential": [0, 1]}  # compiled again

    # the generated module garbled (a SyntaxError to import): written again as it was made
    module = tmp_path / "kernels" / f"{built.forces.__module__}.py"
    source = module.read_text()
    module.write_text("def forces(:\n" + source[: len(source) // 3])
    child, warned = _later_process(tmp_path)
    assert warned == [
        f"{kernels.__file__}:{warned[0].split(':')[1]}: CacheWarning: the compiled kernels' "
        f"cache was damaged: {module} is not the source it was generated as: written again"
    ]
    assert module.read_text() == source
