"""The painter: a second process that draws a run's pictures while the run goes on.

Drawing a picture costs most of its time in matplotlib: importing it (half a second), laying out
text and rasterising. In a one-off ``granplug run`` that time came after the integration, on one
core, while the other core idled. With a painter (``Scenario.run(..., painter=True)``, as
``granplug run`` does) the run starts a second Python process as soon as it knows that one of
its observers writes a picture. That process imports matplotlib and the picture functions and
draws a small figure once (fonts and the mathtext parser loaded), on the other core, while the
run builds its system and integrates. An observer hands it a picture with
:meth:`granplug.Observer.draw`; the run goes on at once, and its last ``on_finish`` waits until
every picture is written.

What does not change: the pictures are the same files, each written whole (atomically); a
picture that fails is that observer's :class:`~granplug.errors.ObserverError`, after every
other observer finished; a signal while the pictures are drawn lets them finish (the painter
ignores SIGINT and SIGTERM, which a terminal or a job manager sends to the whole process group,
and ends when the run's end of its pipe closes). What cannot reach the painter (arguments that
cannot be pickled, or a painter that does not start or dies) is drawn in the run's own process
instead, so a picture is never lost to the painter.

The protocol, over two pipes (``multiprocessing.connection.Connection``'s messages): a job is its
number (8 bytes) and the pickle of ``("module:function", args, kwargs)``; a reply is the
pickle of ``(number, None)`` when the picture is written, ``(number, error)`` when the
function raised (the exception, pickled when it can be, with the painter's traceback as a
note), or ``(number, _UNREACHABLE)`` when the job could not be unpickled or its function not
found there (it is then drawn in the run's process).
"""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import queue
import signal
import struct
import subprocess
import sys
import threading
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from ..errors import ObserverError

log = logging.getLogger(__name__)

_NUMBER = struct.Struct("<q")  # a job's number, ahead of its pickle
_UNREACHABLE = "unreachable"
_READY = -1  # the reply number saying the painter has imported and warmed up

START_TIMEOUT = 60.0
"""Seconds :meth:`Painter.wait` waits for a painter that has not said it is ready (imported
and warmed up) before it ends it and draws the pictures in the run's own process."""


def resolve_function(ref: Callable[..., Any] | str) -> Callable[..., Any]:
    """``ref`` itself, or the function a ``"module:qualified.name"`` string names."""
    if callable(ref):
        return ref
    import importlib

    module, _, name = str(ref).partition(":")
    obj: Any = importlib.import_module(module)
    for part in name.split("."):
        obj = getattr(obj, part)
    return obj


@dataclass
class _Job:
    owner: str  # the observer's name, for its ObserverError
    function: Callable | str
    args: tuple
    kwargs: dict
    done: threading.Event = field(default_factory=threading.Event)
    error: BaseException | None = None
    inline: bool = False  # to be drawn in the run's process (the painter could not)


class Painter:
    """A painter process and the run's end of its pipes (see the module's docs).

    :meth:`start` launches it; :meth:`submit` hands it a picture; :meth:`wait` (also the
    ``on_finish`` of the ODE-layer observer the runner places last) waits until every picture
    is written and raises the first failure as the owner's
    :class:`~granplug.errors.ObserverError`; :meth:`close` ends the process.
    """

    name = "painter"

    def __init__(self, proc: subprocess.Popen | None, jobs_fd: int, replies_fd: int):
        self.proc = proc
        self._to_painter = Connection(jobs_fd, readable=False)
        self._from_painter = Connection(replies_fd, writable=False)
        self._jobs: dict[int, _Job] = {}
        self._outbox: queue.Queue = queue.Queue()
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._dead = threading.Event()  # the painter's end of the pipe closed
        self._next = 0
        self._closed = False
        self._sender = threading.Thread(
            target=self._send, name="granplug-painter-send", daemon=True
        )
        self._reader = threading.Thread(
            target=self._receive, name="granplug-painter-recv", daemon=True
        )
        self._sender.start()
        self._reader.start()

    @classmethod
    def start(cls) -> Painter | None:
        """Launch a painter; None (the pictures are then drawn in this process) if it cannot
        be started."""
        jobs_r = jobs_w = replies_r = replies_w = -1
        try:
            jobs_r, jobs_w = os.pipe()
            replies_r, replies_w = os.pipe()
            proc = subprocess.Popen(
                [sys.executable, "-m", "granplug.app.painter", str(jobs_r), str(replies_w)],
                pass_fds=(jobs_r, replies_w),
                stdin=subprocess.DEVNULL,
                close_fds=True,
                env=_environment(),
            )
        except (OSError, ValueError) as err:  # ValueError: no pass_fds (not POSIX)
            log.info("no painter process (%s): the pictures are drawn in this one", err)
            for fd in (jobs_r, jobs_w, replies_r, replies_w):
                if fd >= 0:
                    with contextlib.suppress(OSError):
                        os.close(fd)
            return None
        os.close(jobs_r)
        os.close(replies_w)
        os.set_inheritable(jobs_w, False)
        os.set_inheritable(replies_r, False)
        return cls(proc, jobs_w, replies_r)

    # -- the run's side -------------------------------------------------------------------

    def submit(self, owner: str, function: Callable | str, args: tuple = (), kwargs=None) -> None:
        """Hand the painter ``function(*args, **kwargs)``: a picture function that writes its
        file, importable by its module and name (or that name, ``"module:function"``); drawn
        in this process instead if its arguments cannot be pickled or the painter is gone."""
        job = _Job(owner, function, tuple(args), dict(kwargs or {}))
        with self._lock:
            number = self._next
            self._next += 1
            self._jobs[number] = job
        payload = None
        if not self._closed and not self._dead.is_set():
            try:
                ref = (
                    function
                    if isinstance(function, str)
                    else f"{function.__module__}:{function.__qualname__}"
                )
                # the number ahead of the pickle: a job that does not unpickle there is
                # still answered (and drawn here)
                payload = _NUMBER.pack(number) + pickle.dumps(
                    (ref, job.args, job.kwargs), protocol=pickle.HIGHEST_PROTOCOL
                )
            except Exception as err:  # noqa: BLE001 - drawn here instead
                log.info("picture of %r drawn in this process: %s", owner, err)
        if payload is None:
            job.inline = True
            job.done.set()
            return
        self._outbox.put(payload)

    def wait(self) -> None:
        """Wait until every picture handed over is written (those the painter could not draw
        are drawn here now); the first that failed raises its owner's ObserverError."""
        if not self._ready.wait(START_TIMEOUT) and not self._dead.is_set():
            # a machine so loaded that the painter is no help: ended, so that no picture is
            # drawn twice, and its pictures are drawn here
            log.info("the painter did not start in %.0f s: pictures drawn here", START_TIMEOUT)
            if self.proc is not None:
                with contextlib.suppress(OSError):
                    self.proc.kill()
            self._give_up()
        failure: ObserverError | None = None
        with self._lock:
            jobs = sorted(self._jobs.items())
        for _, job in jobs:
            while not job.done.wait(0.1):
                if self._dead.is_set():
                    break
            if not job.done.is_set() or job.inline:
                job.inline = False
                try:
                    resolve_function(job.function)(*job.args, **job.kwargs)
                except Exception as err:  # noqa: BLE001 - the owner's failure
                    job.error = err
                job.done.set()
            if job.error is not None and failure is None:
                failure = ObserverError(job.owner, job.error)
                failure.__cause__ = job.error
        with self._lock:
            self._jobs.clear()
        if failure is not None:
            raise failure

    def on_finish(self, solution) -> None:
        """The ODE layer's last ``on_finish``: :meth:`wait`, its failure carrying ``solution``."""
        try:
            self.wait()
        except ObserverError as err:
            err.solution = solution
            raise

    def close(self) -> None:
        """End the painter: close its pipe, give it a moment to exit, then kill it."""
        if self._closed:
            return
        self._closed = True
        if self._next == 0:  # never given a picture (a run that failed first): not waited for
            self.kill()
        self._outbox.put(None)
        self._sender.join(5.0)
        with contextlib.suppress(OSError):
            self._to_painter.close()
        if self.proc is not None:
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(5.0)
        with contextlib.suppress(OSError):
            self._from_painter.close()

    def kill(self) -> None:
        """End the painter at once (a run aborted by a second signal): a picture it was
        writing is not renamed into place afterwards."""
        if self.proc is not None and self.proc.poll() is None:
            with contextlib.suppress(OSError):
                self.proc.kill()
            with contextlib.suppress(Exception):
                self.proc.wait(5.0)
        self._dead.set()

    def __enter__(self) -> Painter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _give_up(self) -> None:
        """The painter is gone (or ended): the pictures it has not written are drawn here."""
        self._dead.set()
        with self._lock:
            for job in self._jobs.values():
                if not job.done.is_set():
                    job.inline = True

    def _send(self) -> None:
        while True:
            payload = self._outbox.get()
            if payload is None:
                return
            try:
                self._to_painter.send_bytes(payload)
            except OSError:  # the painter is gone: its jobs are drawn here
                self._give_up()
                return

    def _receive(self) -> None:
        try:
            while True:
                try:
                    message = self._from_painter.recv_bytes()
                except EOFError:  # the painter ended
                    break
                number, outcome = pickle.loads(message)
                if number == _READY:
                    self._ready.set()
                    continue
                with self._lock:
                    job = self._jobs.get(number)
                if job is None:
                    continue
                if isinstance(outcome, str) and outcome == _UNREACHABLE:
                    job.inline = True
                elif outcome is not None:
                    job.error = outcome
                job.done.set()
        except Exception as err:  # noqa: BLE001 - a broken pipe or reply: drawn here instead
            log.info("the painter's replies stopped: %s", err)
        finally:
            self._give_up()
            self._ready.set()


def _environment() -> dict[str, str]:
    """The run's environment, with the folder this process imports granplug from first on the
    painter's path (a run from a source tree draws with the same code)."""
    import site

    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    installed = {str(Path(p).resolve()) for p in site.getsitepackages()}
    if root in installed:  # an installed granplug: found as it is (no site folder up front)
        return env
    rest = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p and p != root]
    env["PYTHONPATH"] = os.pathsep.join([root, *rest])
    return env


# -- the painter's side -------------------------------------------------------------------


WARM_UP = "granplug.app.pictures:arrival_plot"
"""The picture the painter draws once as it starts, into memory: importing it loads matplotlib
and the picture functions, and drawing it loads the fonts, the mathtext parser (its labels
are mathtext) and the Agg renderer, so that the first real picture finds them loaded."""


def _warm_up() -> None:
    import io

    figure = resolve_function(WARM_UP)([1e-4, 2e-4, 3e-4], None, row_spacing=1e-2, speed=100.0)
    figure.savefig(io.BytesIO(), format="png", dpi=30)


def _reply(replies: Connection, number: int, outcome: Any) -> None:
    try:
        payload = pickle.dumps((number, outcome), protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # noqa: BLE001 - an exception that does not pickle: its words
        payload = pickle.dumps((number, RuntimeError(_words(outcome))))
    replies.send_bytes(payload)


def _words(err: BaseException) -> str:
    return f"{type(err).__name__}: {err}"


def _serve(jobs: Connection, replies: Connection) -> None:
    # A terminal's Ctrl-C and a job manager's SIGTERM reach the whole process group: the run
    # decides what a signal means (its first lets the pictures finish); the painter ends when
    # the run's end of the pipe closes.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        _warm_up()
    except Exception:  # noqa: BLE001 - the jobs will say what is wrong
        log.debug("painter warm-up failed", exc_info=True)
    replies.send_bytes(pickle.dumps((_READY, None)))
    while True:
        try:
            message = jobs.recv_bytes()
        except EOFError:  # the run closed its end: every picture it gave is written
            return
        (number,) = _NUMBER.unpack_from(message)
        try:
            ref, args, kwargs = pickle.loads(message[_NUMBER.size :])
            function = resolve_function(ref)
        except Exception:  # noqa: BLE001 - drawn in the run's process instead
            _reply(replies, number, _UNREACHABLE)
            continue
        try:
            function(*args, **kwargs)
        except Exception as err:  # noqa: BLE001 - the observer's failure, sent back
            with contextlib.suppress(Exception):
                err.add_note("in the painter process:\n" + traceback.format_exc().rstrip())
            _reply(replies, number, err)
        else:
            _reply(replies, number, None)


def main(argv: list[str] | None = None) -> None:
    """``python -m granplug.app.painter JOBS_FD REPLIES_FD``: serve pictures until the end of
    the jobs pipe (started by :meth:`Painter.start`, never by hand)."""
    args = sys.argv[1:] if argv is None else argv
    jobs = Connection(int(args[0]), writable=False)
    replies = Connection(int(args[1]), readable=False)
    try:
        _serve(jobs, replies)
    except (BrokenPipeError, KeyboardInterrupt):
        pass
    # every picture is written and closed: skip the interpreter's teardown of matplotlib
    # (a fifth of a second the run would wait for)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
