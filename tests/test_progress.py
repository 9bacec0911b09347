"""What a run prints: the ETA only after a few steps, one line per tenth without a terminal
(no carriage returns), the simulated time in the problem's own unit, phase lines (logged, shown
as the command shows them) while outputs are written, SUNDIALS' own error lines turned into the
failure's message instead of being printed."""

from __future__ import annotations

import io
import logging

import numpy as np
import pytest
from conftest import hexagon_dict

import granplug
from granplug.app.scenario import scenario_from_dict
from granplug.ode import ODEProblem
from granplug.ode import progress as P


def oscillator(t, u, du, p):
    du[0] = u[1]
    du[1] = -p[0] * u[0]


class Clock:
    def __init__(self):
        self.now = 1000.0

    def __call__(self):
        return self.now


class Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.fixture
def clock(monkeypatch):
    c = Clock()
    monkeypatch.setattr(P.time, "perf_counter", c)
    return c


def test_the_eta_waits_for_a_few_steps_past_a_slow_start(clock):
    eta = P._Eta()
    clock.now += 60.0  # a minute of compiling before the first batch: 0.1 % done
    eta.update(0.001)
    assert eta.remaining(0.001) is None
    for k in range(1, P.ETA_AFTER_UPDATES):
        clock.now += 1.0
        eta.update(0.001 + 0.01 * k)
        assert eta.remaining(0.001 + 0.01 * k) is None  # too few updates yet
    clock.now += 1.0
    f = 0.001 + 0.01 * P.ETA_AFTER_UPDATES
    eta.update(f)
    # 1 % per second since the first update: the rest, 96.9 %, in 96.9 s (not hours)
    assert eta.remaining(f) == pytest.approx((1 - f) / 0.01, rel=1e-9)


MS = ("ms", 1e3)  # a crystal's unit: its time in seconds shown in ms


def test_without_a_terminal_one_line_per_tenth_and_no_carriage_return(clock):
    out = io.StringIO()
    bar = P.Bar(0.0, 1e-3, delay=0.0, stream=out, unit=MS)
    for k in range(1, 201):
        clock.now += 0.05
        bar.update(k * 5e-6)
    bar.close(1e-3)
    text = out.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) == 10
    assert lines[0].startswith("simulated:  10% (0.100/1.000 ms)")
    assert lines[-1].startswith("simulated: 100% (1.000/1.000 ms)")


def test_without_a_terminal_a_short_auto_run_prints_nothing(clock):
    out = io.StringIO()
    bar = P.Bar(0.0, 1e-3, delay=2.0, stream=out)
    for k in range(1, 11):
        clock.now += 0.1  # one second in all: under the two seconds of "auto"
        bar.update(k * 1e-4)
    bar.close(1e-3)
    assert out.getvalue() == ""


def test_a_problem_without_a_unit_shows_bare_times(clock):
    out = io.StringIO()
    bar = P.Bar(0.0, 20.0, delay=0.0, stream=out)
    for k in range(1, 5):
        clock.now += 1.0
        bar.update(5.0 * k)
    bar.close(20.0)
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("simulated:  25% (5/20) [")
    assert lines[-1].startswith("simulated: 100% (20/20) [")
    assert "ms" not in out.getvalue()


def test_a_stopped_run_says_where(clock):
    out = io.StringIO()
    bar = P.Bar(0.0, 1e-3, delay=0.0, stream=out, unit=MS)
    bar.update(0.45e-3)
    bar.close(0.45e-3)
    assert out.getvalue().splitlines()[-1] == "simulated: stopped at 45% (0.450/1.000 ms)"


def test_on_a_terminal_the_bar_says_eta_after_a_few_steps_first(clock):
    out = Terminal()
    bar = P.Bar(0.0, 1e-3, delay=0.0, stream=out, unit=MS)
    clock.now += 30.0
    bar.update(1e-6)
    bar.tqdm.refresh()
    assert "ETA after a few steps" in out.getvalue()
    for k in range(2, 50):
        clock.now += 0.1
        bar.update(k * 2e-5)
    bar.tqdm.refresh()
    last = out.getvalue().split("\r")[-1]
    assert "ETA 00:0" in last  # seconds, from the rate since the first update
    bar.close()


def test_solve_with_progress_to_a_log_has_no_carriage_returns(capsys):
    prob = ODEProblem(oscillator, np.array([1.0, 0.0]), (0.0, 10.0), np.array([1.0]))
    sol = granplug.solve(prob, saveat=0.01, progress=True)
    assert sol.success
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = [line for line in err.splitlines() if line.startswith("simulated")]
    assert 1 <= len(lines) <= 11
    # a plain ODEProblem says nothing of its time's unit: the bar shows the bare numbers
    assert lines[-1].startswith("simulated: 100% (10/10) [")
    assert " ms" not in err


def test_a_crystal_run_shows_its_time_in_ms(capsys):
    system = scenario_from_dict(hexagon_dict(4, t_end=1e-4, save_every=1e-5)).build_system()
    prob = system.ode_problem((0.0, 1e-4))
    assert prob.time_unit == ("ms", 1e3)
    granplug.solve(prob, saveat=1e-5, progress=True)
    lines = [x for x in capsys.readouterr().err.splitlines() if x.startswith("simulated")]
    assert lines[-1].startswith("simulated: 100% (0.100/0.100 ms) [")


def test_a_problem_names_its_time_unit():
    def prob(unit):
        return ODEProblem(oscillator, np.array([1.0, 0.0]), (0.0, 1.0), [1.0], time_unit=unit)

    assert prob(None).time_unit is None
    assert prob("h").time_unit == ("h", 1.0)
    assert prob(("µs", 1e6)).time_unit == ("µs", 1e6)
    assert granplug.remake(prob(("µs", 1e6)), tspan=(0.0, 2.0)).time_unit == ("µs", 1e6)
    for bad in [("ms", 0.0), ("ms", float("nan")), (3, 1.0), ("a", "b", "c"), 5]:
        with pytest.raises(ValueError, match="time_unit"):
            prob(bad)


def test_phase_lines_while_outputs_are_written(tmp_path, capsys):
    d = hexagon_dict(4, t_end=1e-4, save_every=1e-5)
    d["observers"] = [{"kind": "energy"}]
    with P.log_to_stderr():  # as the granplug command shows the library's messages
        scenario_from_dict(d).run(out=tmp_path / "out", progress=True)
    err = capsys.readouterr().err
    assert "granplug: writing the observers' outputs ..." in err
    assert "granplug: writing the observers' outputs: done (" in err
    assert "granplug: writing solution.npz and metrics.json: done (" in err
    assert "\r" not in err


def test_phase_lines_are_logged_not_printed(tmp_path, capsys, caplog):
    d = hexagon_dict(4, t_end=1e-4, save_every=1e-5)
    d["observers"] = [{"kind": "energy"}]
    with caplog.at_level(logging.INFO, logger="granplug"):
        scenario_from_dict(d).run(out=tmp_path / "out", progress=True)
    assert "granplug: writing" not in capsys.readouterr().err  # no handler of ours: silent
    phases = [r for r in caplog.records if r.name == "granplug.ode.progress"]
    messages = [r.getMessage() for r in phases]
    assert "writing the observers' outputs ..." in messages
    assert any(m.startswith("writing solution.npz and metrics.json: done (") for m in messages)
    assert {r.levelno for r in phases} == {logging.INFO}


def test_phase_on_a_terminal_is_one_line():
    out = Terminal()
    with P.log_to_stderr(stream=out), P.phase("writing things"):
        pass
    assert out.getvalue().startswith("granplug: writing things ... done (")
    assert out.getvalue().count("\n") == 1


def test_a_message_inside_a_phase_on_a_terminal_ends_its_line_first():
    out = Terminal()
    with P.log_to_stderr(stream=out), P.phase("writing things"):
        logging.getLogger("granplug.app.runner").warning("a disk is slow")
    lines = out.getvalue().splitlines()
    assert lines[0] == "granplug: writing things ..."
    assert lines[1] == "granplug: a disk is slow"
    assert lines[2].startswith("granplug: writing things: done (")


def test_log_to_stderr_leaves_the_logger_as_it_was():
    logger = logging.getLogger("granplug")
    before = (logger.level, list(logger.handlers))
    with P.log_to_stderr(stream=io.StringIO()) as handler:
        assert handler in logger.handlers and logger.getEffectiveLevel() <= logging.INFO
    assert (logger.level, list(logger.handlers)) == before


def test_cvode_error_lines_become_the_failures_message(capfd):
    prob = ODEProblem(oscillator, np.array([1.0, 0.0]), (0.0, 100.0), np.array([1.0]))
    sol = granplug.solve(prob, "cvode-adams", max_num_steps=5, progress=False)
    assert sol.retcode == "MaxIters"
    # SUNDIALS' own line ("[ERROR][rank 0][.../cvode.c:...][CVode] At t = ...") is not printed
    captured = capfd.readouterr()
    assert "CVode" not in captured.err and "mxstep" not in captured.err
    # its text is in the one message granplug reports
    assert sol.message.startswith("CVODE: CV_TOO_MUCH_WORK (-1): CVode: At t = ")
    assert "mxstep steps taken before reaching tout" in sol.message


class BatchEnds:
    """An observer that notes the last time of every batch of samples it is handed."""

    def __init__(self):
        self.ends = []

    def on_start(self, problem):
        pass

    def on_samples(self, ts, us):
        self.ends.append(float(ts[-1]))

    def on_sample(self, t, state):
        self.ends.append(float(t))

    def on_event(self, event):
        pass

    def on_finish(self, solution):
        pass


@pytest.mark.parametrize("observer_thread", [True, False])
def test_the_bar_follows_each_batch_of_samples(monkeypatch, observer_thread):
    """The bar is told the last time of each batch as it is integrated. (With the observers
    on a thread the batches alternate between two blocks; the bar once read the block that had
    just been handed over: the previous batch's times, or on the second block's first use
    uninitialised memory, which could make a run without a terminal loop for ever.)"""
    seen = []
    monkeypatch.setattr(P.Bar, "update", lambda self, t: seen.append(t))
    system = scenario_from_dict(hexagon_dict(5, t_end=2e-3, save_every=1e-6)).build_system()
    observer = BatchEnds()
    sol = granplug.solve(
        system.ode_problem((0.0, 2e-3)),
        "cvode-adams",
        saveat=1e-6,
        observers=[observer],
        observer_thread=observer_thread,
        progress=True,
    )
    # the first sample (t = 0) is handed over on its own, before the first batch
    batches = observer.ends[1:]
    assert sol.success and len(batches) == 8  # 2000 more samples in batches of 256
    assert seen[: len(batches)] == batches
    assert seen[-1] == sol.t[-1]  # and closed where the run ended


@pytest.mark.parametrize("t", [np.inf, 1e300, np.nan])
def test_a_wild_time_does_not_stop_the_bar(t):
    bar = P.Bar(0.0, 1.0, delay=0.0, stream=io.StringIO())
    bar.update(t)
    bar.update(0.5)
    bar.close(1.0)
