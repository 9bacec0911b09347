"""What ``import granplug`` loads: its public names resolve on first use, and the heavy
libraries stay unloaded until something needs them."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

import granplug

HEAVY = ("numba", "scipy", "matplotlib", "rerun", "pyarrow", "dask", "distributed", "tqdm")


def _loaded_after(code: str) -> set[str]:
    """The top-level packages of HEAVY loaded by ``code`` in a fresh interpreter."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(m for m in sys.modules)))"
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=300, check=True
    )
    modules = json.loads(done.stdout.splitlines()[-1])
    return {m for m in modules if m.split(".")[0] in HEAVY}


def test_every_public_name_is_the_object_of_its_module():
    for name in granplug.__all__:
        value = getattr(granplug, name)
        module = importlib.import_module(granplug._LAZY[name], "granplug")
        assert value is getattr(module, name), name
    assert set(granplug._LAZY) == set(granplug.__all__)
    assert set(granplug.__all__) <= set(dir(granplug))


def test_a_name_that_is_not_there_raises_attribute_error():
    try:
        granplug.NoSuchName  # noqa: B018
    except AttributeError as err:
        assert "NoSuchName" in str(err)
    else:
        raise AssertionError("granplug.NoSuchName did not raise")


def test_star_import_gives_every_public_name():
    namespace: dict = {}
    exec("from granplug import *", namespace)  # noqa: S102
    assert set(granplug.__all__) <= set(namespace)


def test_import_granplug_loads_no_heavy_library():
    assert _loaded_after("import granplug") == set()
    # a plugin module's usual imports: the hook marker and the observer base class
    assert _loaded_after("from granplug import hookimpl, Observer, ScenarioError") == set()


def test_a_name_that_needs_them_loads_them():
    loaded = _loaded_after("from granplug import System")
    assert {"numba", "scipy"} <= {m.split(".")[0] for m in loaded}


def test_the_ode_layer_alone_finds_the_plugins_solvers():
    """A process that imports only the ODE layer (a Dask worker unpickling a task) still
    solves with the plugins' solvers by name, as when granplug imported every name at once."""
    code = (
        "import numpy as np\n"
        "from granplug.ode import ODEProblem, solve\n"
        "from granplug.ode.registry import get_algorithm\n"
        "def f(t, u, du, p):\n"
        "    du[0] = -u[0]\n"
        "sol = solve(ODEProblem(f, np.array([1.0]), (0.0, 1.0)), 'cvode-adams', progress=False)\n"
        "print(get_algorithm('cvode-bdf').name, sol.retcode, round(float(sol.u[-1][0]), 4))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    # u(1) = e^-1 = 0.3679
    assert done.stdout.split() == ["cvode-bdf", "Success", "0.3679"]


def test_the_painter_loads_only_matplotlib():
    """The painter process (granplug.app.painter) draws with matplotlib alone: its warm-up
    figure (the pictures' imports and a drawing) loads no numba, scipy or rerun."""
    loaded = _loaded_after("from granplug.app.painter import _warm_up\n_warm_up()")
    assert {m.split(".")[0] for m in loaded} == {"matplotlib"}


def test_the_outlines_of_the_materials_need_no_matplotlib():
    """The snapshots observer computes the region and material outlines in the run's process,
    whose pictures the painter draws: computing them loads no matplotlib."""
    loaded = _loaded_after(
        "import numpy as np\n"
        "from granplug.app.outlines import material_outlines\n"
        "sites = np.array([[0.0, 0.0], [2.0, 0.0]])\n"
        "assert material_outlines(sites, 1.0, ['steel', 'polycarbonate']).shape == (1, 2, 2)"
    )
    assert "matplotlib" not in {m.split(".")[0] for m in loaded}


def test_building_and_solving_the_demo_loads_no_scipy_beyond_numba_s():
    """Building the demo's crystal (contacts on a neighbour grid, the contact scale by
    granplug's own root finder) and integrating it with the default solver loads none of
    scipy's spatial, optimize, sparse or integrate packages, nor scikit-sundae's Python side,
    beyond what numba's own use of scipy.linalg (its BLAS check) loads with some scipy
    versions (scipy 1.13's linalg imports scipy.sparse)."""
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "import json, sys\n"
            "import numba, scipy.linalg\n"
            "baseline = set(sys.modules)\n"
            "from granplug.app.scenario import load_scenario\n"
            "from granplug.ode import solve\n"
            "sc = load_scenario('examples/hexagon_edge_strike.toml', "
            "overrides={'run.t_end': 2e-5})\n"
            "sol = solve(sc.problem(sc.build_system()), sc.algorithm(), progress=False)\n"
            "print(json.dumps([str(sol.retcode), sorted(set(sys.modules) - baseline)]))",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    retcode, modules = json.loads(done.stdout.splitlines()[-1])
    assert retcode == "Success"
    unwanted = ("scipy.spatial", "scipy.optimize", "scipy.sparse", "scipy.integrate", "sksundae")
    assert [m for m in modules if m.startswith(unwanted)] == []
    assert "granplug.physics.neighbours" in modules and "granplug.physics.roots" in modules


def test_a_recording_s_colours_are_matplotlib_s_and_cached_without_it(tmp_path):
    """The recording's colour tables are matplotlib's colormaps; once computed they come
    from granplug's cache folder, so that a later run's process needs no matplotlib."""
    import matplotlib

    probe = (
        "import json, sys\n"
        "from granplug_plugins.observers.rerun import speed_colors\n"
        "tables = [speed_colors().tolist(), speed_colors('plasma', 7).tolist()]\n"
        "print(json.dumps(['matplotlib' in sys.modules, tables]))"
    )
    env = {**os.environ, "GRANPLUG_CACHE_DIR": str(tmp_path)}
    runs = []
    for _ in range(2):
        done = subprocess.run(
            [sys.executable, "-c", probe],
            capture_output=True, text=True, timeout=300, check=True, env=env,
        )  # fmt: skip
        runs.append(json.loads(done.stdout.splitlines()[-1]))
    (first_imported, first), (second_imported, second) = runs
    assert first_imported and not second_imported
    assert first == second
    for (name, n), table in zip((("viridis", 256), ("plasma", 7)), first, strict=True):
        rgba = np.rint(matplotlib.colormaps[name](np.linspace(0.0, 1.0, n)) * 255).astype(int)
        packed = (rgba[:, 0] << 24) | (rgba[:, 1] << 16) | (rgba[:, 2] << 8) | rgba[:, 3]
        assert table == packed.tolist()
    assert len(list((tmp_path / "colormaps").glob("*.npy"))) == 2
