"""Observers on a worker thread (``solve(..., observer_thread=True)``, the default with the
native CVODE's compiled batches): they see exactly what observers called in turn with the
integrator see, in the same order, from one thread that is not the caller's, and a failing
observer leaves the same partial solution."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from conftest import hexagon_dict

from granplug import ObserverError
from granplug.app.scenario import scenario_from_dict
from granplug.ode import solve


@pytest.fixture(scope="module")
def interior():
    """A hexagon of 5 per edge with an interior six-wall striker, whose walls freeze on their
    way back: events between the batches."""
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 5},
            "strikers": [{"kind": "interior", "site": [0.0, 0.0], "v0": 0.4}],
            "run": {"t_end": 1.5e-3},
        }
    )
    system = sc.build_system()
    return system.ode_problem((0.0, 1.5e-3), rtol=1e-8)


class Log:
    """Records every call with its thread; copies what it is given."""

    def __init__(self, batches: bool):
        self.calls: list[tuple] = []
        self.threads: dict[str, set] = {}
        if batches:
            self.on_samples = self._on_samples
        else:
            self.on_sample = self._on_sample

    def _seen(self, what: str) -> None:
        self.threads.setdefault(what, set()).add(threading.get_ident())

    def on_start(self, prob):
        self._seen("start")

    def _on_samples(self, ts, us):
        self._seen("samples")
        self.calls.extend(("sample", float(t), u.copy()) for t, u in zip(ts, us, strict=True))

    def _on_sample(self, t, u):
        self._seen("samples")
        self.calls.append(("sample", float(t), u.copy()))

    def on_event(self, event):
        self._seen("samples")
        self.calls.append(("event", event.t, event.u_after.copy()))

    def on_finish(self, sol):
        self._seen("finish")


def _same(a: list[tuple], b: list[tuple]) -> None:
    assert [c[:2] for c in a] == [c[:2] for c in b]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x[2], y[2])


@pytest.mark.parametrize("batches", [True, False], ids=["on_samples", "on_sample"])
@pytest.mark.parametrize("save_samples", [True, False], ids=["kept", "last-only"])
def test_threaded_observers_see_what_in_turn_observers_see(interior, batches, save_samples):
    runs = {}
    for threaded in (True, False):
        log = Log(batches)
        sol = solve(
            interior,
            saveat=2e-6,
            observers=[log],
            save_samples=save_samples,
            observer_thread=threaded,
            progress=False,
        )
        assert sol.retcode == "Success"
        runs[threaded] = (log, sol)
    (log_t, sol_t), (log_s, sol_s) = runs[True], runs[False]
    events = [c for c in log_s.calls if c[0] == "event"]
    assert len(events) == len(sol_s.events) >= 6  # the six walls freeze: events between batches
    assert sum(c[0] == "sample" for c in log_s.calls) == sol_s.stats["samples"] == 751
    _same(log_t.calls, log_s.calls)
    np.testing.assert_array_equal(sol_t.t, sol_s.t)
    np.testing.assert_array_equal(sol_t.u, sol_s.u)
    # the samples reach the observers from one worker thread, start and finish from this one
    me = threading.get_ident()
    assert log_t.threads["start"] == log_t.threads["finish"] == {me}
    assert len(log_t.threads["samples"]) == 1 and me not in log_t.threads["samples"]
    assert log_s.threads["samples"] == {me}


@pytest.mark.parametrize("batches", [True, False], ids=["on_samples", "on_sample"])
@pytest.mark.parametrize("save_samples", [True, False], ids=["kept", "last-only"])
def test_a_failing_threaded_observer_leaves_the_same_partial_solution(
    interior, batches, save_samples
):
    class Broken:
        name = "broken-observer"

        def __init__(self):
            self.finished = 0
            if batches:
                self.on_samples = lambda ts, us: self.check(ts[-1])
            else:
                self.on_sample = lambda t, u: self.check(t)

        def check(self, t):
            if t > 4.0e-4 + 1e-12:
                raise RuntimeError("disk full")

        def on_finish(self, sol):
            self.finished += 1

    kept = {}
    for threaded in (True, False):
        broken = Broken()
        with pytest.raises(ObserverError, match="'broken-observer'.*disk full") as err:
            solve(
                interior,
                saveat=1e-6,
                observers=[broken],
                save_samples=save_samples,
                observer_thread=threaded,
                progress=False,
            )
        assert broken.finished == 1  # it still finishes, once
        kept[threaded] = err.value.solution
    a, b = kept[True], kept[False]
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.u, b.u)
    if not batches and save_samples:  # one by one: up to and including the sample that failed
        assert a.t[-1] == pytest.approx(4.01e-4, rel=1e-12) and len(a.t) == 402
    assert a.t[-1] < 1.5e-3


def test_threaded_observers_of_a_plain_problem_run_in_turn():
    """Without compiled batches (a Python RHS, or scipy) nothing is gained by a thread: the
    observers are called in the caller's thread."""
    sc = scenario_from_dict(hexagon_dict(4, v0=0.4, t_end=1e-4))
    prob = sc.build_system().ode_problem((0.0, 1e-4))
    log = Log(batches=True)
    solve(prob, "scipy-rk45", saveat=1e-6, observers=[log], progress=False)
    assert log.threads["samples"] == {threading.get_ident()}
    assert sum(c[0] == "sample" for c in log.calls) == 101
