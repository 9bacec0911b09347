"""A fuzz of the scenario loader: random TOML trees from the documented keys, with values of any
type (NaN, inf and huge numbers among them). Each one loads, or is refused with a
ScenarioError / PluginError naming what is wrong: never another exception. Those that load and
build are run briefly, and their metrics.json is strict JSON (no NaN, no inf)."""

from __future__ import annotations

import json
import math
import tempfile

from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from granplug.app.runner import check_overlaps
from granplug.app.scenario import scenario_from_dict
from granplug.errors import GranplugError

ANY = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, 0.4, 2e-5, 1e-6]),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.sampled_from([0, 1, 2, 3, 5, 11, 10**6]),
    st.text(max_size=6),
    st.booleans(),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=3),
)


def maybe(name: str, values, noisy: bool) -> st.SearchStrategy:
    """A table entry: the key with a documented value, or absent; if ``noisy``, sometimes
    with any value at all."""
    documented = values.map(lambda v: {name: v})
    options = [documented, documented, documented, st.just({})]
    return st.one_of(*options, ANY.map(lambda v: {name: v})) if noisy else st.one_of(*options)


def table(*entries) -> st.SearchStrategy:
    return st.tuples(*entries).map(lambda ds: {k: v for d in ds for k, v in d.items()})


def scenarios(noisy: bool) -> st.SearchStrategy:
    """Scenario trees from the documented keys (``noisy``: with random values here and there)."""

    def m(name, values):
        return maybe(name, values, noisy)

    basin = table(
        m("shape", st.sampled_from(["hexagon", "triangle", "circle", "hexagon", "nope"])),
        m("size", st.integers(min_value=-1, max_value=9)),
        m("radius", st.sampled_from([9.025e-3, 1e-3, 0.0, -1e-3])),
        m("radius_spread", st.sampled_from([0.0, 0.01, 0.2, 0.3, -0.1])),
        m("seed", st.sampled_from([0, 7, -1])),
    )
    striker = table(
        m("kind", st.sampled_from(["single", "angled", "corner", "array", "interior", "x"])),
        m("edge", st.sampled_from(["top", "bottom", "left", "upper-left", "nowhere"])),
        m("corner", st.sampled_from(["left", "top", "lower-left"])),
        m("v0", st.sampled_from([0.4, 0.1, 7.0, 1000.0, -0.4, 0.0])),
        m("angle", st.sampled_from([0.0, 30.0, 60.0, 95.0])),
        m("at", st.sampled_from([0.0, 1e-6, 1.0])),
        m("site", st.sampled_from([[0.0, 0.0], [0.01, 0.0], [1.0, 1.0]])),
    )
    run = table(
        m("t_end", st.sampled_from([1e-6, 5e-6, 0.0, -1.0])),
        m("save_every", st.sampled_from([1e-6, 2.5e-7, 1e-12])),
        m("saveat", st.sampled_from([[0.0, 1e-6], [1e-6, 0.0], []])),
        m("rtol", st.sampled_from([1e-6, 1e-3, 0.0, 2.0])),
        m("solver", st.sampled_from(["cvode-adams", "scipy-rk45", "nope"])),
        m("keep_samples", st.booleans()),
    )
    observer = table(
        m("kind", st.sampled_from(["energy", "front", "snapshots", "probes", "nope"])),
        m("path", st.sampled_from(["x.csv", "metrics.json", "", "no/such/dir/x"])),
        m("times", st.sampled_from([[1e-6], [], [-1.0]])),
    )
    materials = table(
        m("beads", st.sampled_from(["steel", "polycarbonate", "cheese"])),
        m("walls", st.sampled_from(["steel", "polycarbonate"])),
    )
    return table(
        m("title", st.text(max_size=10)),
        basin.map(lambda b: {"basin": b}),
        m("materials", materials),
        m("contact", table(m("precompression", st.sampled_from([0.0, 1e-4, 5.0, -1.0])))),
        m("strikers", st.lists(striker, max_size=2)),
        m("run", run),
        m("observers", st.lists(observer, max_size=2)),
    )


SCENARIO = st.one_of(scenarios(noisy=False), scenarios(noisy=True))


def strict(text: str) -> dict:
    def refuse(token):
        raise AssertionError(f"{token} in metrics.json")

    return json.loads(text, parse_constant=refuse)


@settings(
    max_examples=400,
    deadline=None,
    derandomize=True,  # the same cases on every machine: a CI failure reproduces here
    suppress_health_check=[HealthCheck.too_slow],
)
@given(SCENARIO)
def test_a_random_scenario_loads_or_is_refused_by_name(data):
    try:
        scenario = scenario_from_dict(data)
        system = scenario.build_system()
        check_overlaps(scenario, system)
    except GranplugError as err:
        event(f"refused: {type(err).__name__}")
        return  # refused, with a message (the other tests check the messages)
    if system.n_beads > 400 or scenario.data["run"]["t_end"] > 1e-5:
        event("built, too long to run here")
        return
    with tempfile.TemporaryDirectory() as out:
        try:
            result = scenario.run(out, progress=False)
        except GranplugError as err:
            event(f"run refused or failed: {type(err).__name__}")
            return
        event("ran")
        metrics = strict((result.out / "metrics.json").read_text())
    for key in ("front_speed", "max_kinetic_energy", "energy_drift"):
        value = metrics[key]
        assert value is None or math.isfinite(value)
        if value is None:
            assert metrics[f"{key}_reason"], key
