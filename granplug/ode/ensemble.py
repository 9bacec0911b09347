"""Ensembles of runs in the style of DifferentialEquations.jl: ``EnsembleProblem``,
``EnsembleSerial`` / ``EnsembleThreads`` / ``EnsembleDask`` and :func:`solve_ensemble`.

``EnsembleProblem(prob, prob_func, output_func, reduction)`` describes many solves of one
problem: trajectory ``i`` (0-based, unlike Julia's 1-based) solves ``prob_func(prob, i, repeat)``
and keeps ``output_func(sol, i) -> (result, rerun)``. ``solve_ensemble(ensemble, alg,
ensemble_alg=EnsembleDask(), trajectories=n)`` runs them and gathers the results, in trajectory
order, into an :class:`EnsembleSolution`.

A trajectory's problem is anything :func:`~granplug.ode.solve` takes: an
:class:`~granplug.ode.ODEProblem`, pickled (by cloudpickle on Dask) with whatever its functions
close over, or a problem of a kind registered with ``solve`` (``@solve.register(Kind)``), such
as granplug's ``ScenarioProblem``, which travels as data (a scenario's TOML structure) and is
built where it runs. Such a kind may also define ``ensemble_output(sol)``, what an ensemble
keeps of its solution by default (else the solution itself), and ``warm_up()``, which compiles
what its solves need (run by :meth:`EnsembleAlgorithm.warm_up` wherever trajectories run).

On Dask a worker that dies mid-run costs nothing but time: the scheduler runs the trajectory
again on another worker (a trajectory that kills every worker it lands on fails with
``KilledWorker`` after a few tries).
"""

from __future__ import annotations

import contextlib
import copy
import logging
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import NoWorkersError
from .problem import ODEProblem, remake
from .solve import solve

__all__ = [
    "EnsembleAlgorithm",
    "EnsembleDask",
    "EnsembleProblem",
    "EnsembleSerial",
    "EnsembleSolution",
    "EnsembleThreads",
    "TrajectoryFailure",
    "iter_ensemble",
    "solve_ensemble",
]

# granplug.ode.solve's defaults: a caller may pass any of them, and only the ones it changed
# are forwarded to each trajectory's solve.
_SOLVE_DEFAULTS: dict[str, Any] = {
    "saveat": None,
    "callback": None,
    "rtol": None,
    "atol": None,
    "observers": (),
    "save_samples": True,
    "progress": "auto",
    "dense": False,
}


# --- problems --------------------------------------------------------------------------------
@dataclass
class EnsembleProblem:
    """Many solves of ``prob`` (an :class:`~granplug.ode.ODEProblem`, or any problem ``solve``
    takes).

    - ``prob_func(prob, i, repeat)`` returns the problem of trajectory ``i`` (0-based);
      ``repeat`` counts from 1 and grows each time ``output_func`` asks for a rerun. Default:
      ``prob`` itself.
    - ``output_func(sol, i)`` returns ``(result, rerun)``: what to keep of the solution and
      whether to solve trajectory ``i`` again. Default: the problem's ``ensemble_output(sol)``
      if it has one (a scenario run's ``metrics`` dict), else the solution, never rerun.
    - ``reduction(u, batch, I)`` returns ``(u, converged)``: folds the results ``batch`` of
      trajectories ``I`` (a range) into ``u``, which starts as ``u_init``; the ensemble stops at
      the first converged batch. Default: append the batch to a list.

    On Dask the functions are pickled with cloudpickle and run on the workers: keep them small
    (module-level functions or small callable objects), and let ``prob`` be data.
    """

    prob: Any
    prob_func: Callable[[Any, int, int], Any] | None = None
    output_func: Callable[[Any, int], tuple[Any, bool]] | None = None
    reduction: Callable[[Any, list, range], tuple[Any, bool]] | None = None
    u_init: Any = None
    safetycopy: bool = False  # prob_func gets a deep copy of prob (as Julia's safetycopy)


@dataclass(frozen=True)
class TrajectoryFailure:
    """A trajectory that raised: its index ``i``, the exception's ``kind`` (class name) and
    ``message``. Returned in place of a result when failures are caught."""

    i: int
    kind: str
    message: str
    t_reached: float | None = None
    retcode: str | None = None

    def __str__(self) -> str:
        return f"{self.kind}: {self.message}" if self.message else self.kind


@dataclass(frozen=True)
class _Task:
    """What a worker needs to run trajectory ``i``: all data, no open resources."""

    ensemble: EnsembleProblem
    alg: Any
    kwargs: dict
    catch: bool


def _output(prob: Any, sol: Any) -> tuple[Any, bool]:
    """What an ensemble keeps of ``sol`` when it has no ``output_func``."""
    keep = getattr(prob, "ensemble_output", None)
    return (keep(sol) if keep is not None else sol), False


def run_trajectory(task: _Task, i: int) -> tuple[Any, dict]:
    """Solve trajectory ``i`` of ``task.ensemble`` here (in a worker or in this process), with
    its reruns. Returns ``(result, info)``; ``info`` has ``reruns``, ``wall_time`` (s) and the
    process id ``pid``. With ``task.catch`` an exception becomes a :class:`TrajectoryFailure`
    result instead of propagating."""
    ens = task.ensemble
    t0 = time.perf_counter()
    repeat = 1
    try:
        while True:
            base = copy.deepcopy(ens.prob) if ens.safetycopy else ens.prob
            prob = ens.prob_func(base, i, repeat) if ens.prob_func is not None else base
            sol = solve(prob, task.alg, **{"progress": False, **task.kwargs})
            if ens.output_func is not None:
                result, rerun = ens.output_func(sol, i)
            else:
                result, rerun = _output(prob, sol)
            if not rerun:
                break
            repeat += 1
    except Exception as exc:  # noqa: BLE001 - handed back as data or re-raised by the caller
        if not task.catch:
            raise
        # a solver failure says how far it got
        sol = getattr(exc, "solution", None)
        result = TrajectoryFailure(
            i,
            type(exc).__name__,
            str(exc),
            t_reached=getattr(exc, "t_reached", None),
            retcode=getattr(sol, "retcode", None),
        )
    info = {"reruns": repeat - 1, "wall_time": time.perf_counter() - t0, "pid": os.getpid()}
    return result, info


# --- how ------------------------------------------------------------------------------------
class EnsembleAlgorithm:
    """How trajectories are spread: ``imap(task, indices)`` yields ``(i, result, info)`` as each
    trajectory finishes (in any order). An algorithm used as a context manager keeps its
    resources (threads, a Dask cluster) across several solves."""

    name = "ensemble"

    def __enter__(self) -> EnsembleAlgorithm:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Release what the algorithm started (nothing by default)."""

    @contextlib.contextmanager
    def session(self) -> Iterator[EnsembleAlgorithm]:
        """Hold the algorithm's resources for one solve: those it had already (a ``with``
        block's) are kept, those it starts here are released at the end."""
        yield self

    def imap(self, task: _Task, indices: Sequence[int]) -> Iterator[tuple[int, Any, dict]]:
        raise NotImplementedError

    def warm_up(self, prob: Any, alg: Any = None) -> None:
        """Run ``prob.warm_up()`` (a scenario problem builds its crystal), if it has one, or
        evaluate an :class:`~granplug.ode.ODEProblem`'s right-hand side once and, given the
        ensemble's ``alg``, solve it over the first thousandth of its span, wherever
        trajectories will run, so that numba's compilation (or loading from its disk cache)
        and the solver's set-up are not charged to the first trajectories. The problem itself
        is left as it was (the short solve runs on a copy of its parameters)."""
        if _can_warm_up(prob):
            _warm_up(prob, alg)


class EnsembleSerial(EnsembleAlgorithm):
    """One trajectory after the other in this process."""

    name = "serial"

    def imap(self, task: _Task, indices: Sequence[int]) -> Iterator[tuple[int, Any, dict]]:
        for i in indices:
            result, info = run_trajectory(task, i)
            yield i, result, info


class EnsembleThreads(EnsembleAlgorithm):
    """Trajectories on a pool of ``n_threads`` threads in this process (default: the number of
    cores). The force kernels release the GIL, the rest of a solve does not: processes
    (:class:`EnsembleDask`) scale better."""

    name = "threads"

    def __init__(self, n_threads: int | None = None):
        self.n_threads = n_threads or os.cpu_count() or 1

    def imap(self, task: _Task, indices: Sequence[int]) -> Iterator[tuple[int, Any, dict]]:
        with ThreadPoolExecutor(self.n_threads, thread_name_prefix="granplug") as pool:
            pending = {pool.submit(run_trajectory, task, i): i for i in indices}
            try:
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        i = pending.pop(fut)
                        result, info = fut.result()
                        yield i, result, info
            finally:
                for fut in pending:
                    fut.cancel()


# What the LocalCluster we start runs with (benchmarks/ensemble.py, 16 hexagon runs on 2
# workers: 1.55x -> 1.67x against serial). Dask's workers sample their own stacks every 10 ms
# for the dashboard's profile; their event loops wake every 20 ms to measure their own lag,
# every 500 ms for system statistics and every 100 ms for memory. Each wake-up takes the GIL
# from a run, which hands it over at every one of scikit-sundae's Python callbacks. None of it
# is shown without a dashboard; memory is still watched, once a second.
_QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


@contextlib.contextmanager
def _signals_ignored():
    """SIGINT and SIGTERM ignored while worker processes start, which inherit that: a Ctrl-C
    in the terminal reaches the whole process group, and the client alone should answer it
    (closing the cluster), not every worker with a traceback."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _quiet_shutdown() -> None:
    """On a worker of a cluster about to close: what its closing causes is not logged."""
    for name in ("distributed.worker", "distributed.core", "distributed.comm", "distributed.nanny"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


class EnsembleDask(EnsembleAlgorithm):
    """Trajectories as tasks on a Dask cluster (``dask.distributed``).

    With no ``address`` a :class:`~distributed.LocalCluster` is started on 127.0.0.1 (no
    dashboard) with ``n_workers`` worker processes (default: the number of cores) of one thread
    each, and closed again when the solve ends, or, if the algorithm is used as a context
    manager, when the ``with`` block ends. With ``address`` (``"tcp://host:8786"``) the
    algorithm connects to an existing scheduler, whose workers must have granplug (and any
    plugin the scenarios name) installed; the cluster is left running. ``client`` uses an
    existing :class:`~distributed.Client` as is.

    When the scheduler has no worker at all for ``no_workers_timeout`` seconds (every worker
    died, or none was ever started for ``address``) while trajectories wait, the solve stops
    with :class:`~granplug.errors.NoWorkersError` saying so, instead of waiting for ever;
    the trajectories finished so far have been handed on (a sweep keeps their rows). None
    waits for ever.
    """

    name = "dask"

    def __init__(
        self,
        address: str | None = None,
        n_workers: int | None = None,
        *,
        client: Any = None,
        scatter_over: int = 16_000,
        no_workers_timeout: float | None = 60.0,
    ):
        self.address = address
        self.no_workers_timeout = no_workers_timeout
        self.n_workers = n_workers
        # bytes: a task (the ensemble's problem and functions, the solver, the solve's options)
        # that pickles bigger goes to the cluster once per solve, and each trajectory's task
        # then only names it and its index: deserialized once per worker, the same objects
        # serve all its trajectories, as one process serves them serially
        self.scatter_over = scatter_over
        self._client = client
        self._own_client = client is None
        self._cluster = None

    @property
    def client(self):
        """The Dask client, started on first use."""
        if self._client is None:
            self._start()
        return self._client

    def _start(self) -> None:
        # deferred for start-up time: only a Dask ensemble needs dask and distributed
        import dask
        from distributed import Client, LocalCluster

        if self.address is not None:
            self._client = Client(self.address, set_as_default=False)
            return
        with dask.config.set(_QUIET_WORKERS), _signals_ignored():
            self._cluster = LocalCluster(
                n_workers=self.n_workers or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                # no dashboard, and the scheduler's small HTTP server (health, metrics) on a
                # port the system picks: without this it tries 8787 and warns "Port 8787 is
                # already in use" whenever another cluster or notebook holds it
                scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                # the workers' warnings (a task cancelled as an interrupted sweep closes them)
                # are not the user's business; their errors still show
                silence_logs=logging.ERROR,
            )
        self._client = Client(self._cluster, set_as_default=False)

    def __enter__(self) -> EnsembleDask:
        if self._client is None:
            self._start()
        return self

    @contextlib.contextmanager
    def session(self) -> Iterator[EnsembleDask]:
        started = self._client is None
        if started:
            self._start()
        try:
            yield self
        finally:
            if started:
                self.close()

    def close(self) -> None:
        """Close the client and the LocalCluster if this algorithm started them."""
        if self._cluster is not None and self._client is not None:
            # a worker whose heartbeat meets the scheduler already gone logs an error with a
            # traceback (seen once in a fresh clone's slow tests, after a Ctrl-C to a sweep):
            # noise of the shutdown itself, which our own workers keep to themselves
            with contextlib.suppress(Exception):
                self._client.run(_quiet_shutdown)
        if self._own_client and self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def warm_up(self, prob: Any, alg: Any = None) -> None:
        """Warm ``prob`` up once on every worker, as :meth:`EnsembleAlgorithm.warm_up` (a
        scenario problem compiles its kernels there; an ODE problem is unpickled there, which
        for a crystal's loads its compiled kernels, then evaluated and briefly solved)."""
        if _can_warm_up(prob):
            self.client.run(_warm_up, prob, alg)

    def imap(self, task: _Task, indices: Sequence[int]) -> Iterator[tuple[int, Any, dict]]:
        import cloudpickle
        from distributed import as_completed

        client = self.client
        payload: Any = task
        if len(cloudpickle.dumps(task)) > self.scatter_over:
            # a task of its own whose result every trajectory takes, rather than scattered
            # data: a worker fetches it once, and a copy lost with its worker is computed
            # again from what the scheduler keeps (scattered data would be gone for good)
            payload = client.submit(
                _hold, task, pure=False, key=f"granplug-ensemble-{os.urandom(6).hex()}"
            )
        # every trajectory in one graph (a submit each is a message and an update each)
        tag = os.urandom(6).hex()
        indices = list(indices)
        submitted = client.map(
            run_trajectory,
            [payload] * len(indices),
            indices,
            pure=False,
            key=[f"granplug-trajectory-{i}-{tag}" for i in indices],
        )
        futures = dict(zip(submitted, indices, strict=True))
        try:
            for batch in self._completed(client, list(futures), as_completed):
                # the results of a batch of finished trajectories in one request (one each
                # cost the scheduler a round trip to the worker per trajectory)
                ok = [fut for fut in batch if fut.status == "finished"]
                got = dict(zip(ok, client.gather(ok), strict=True)) if ok else {}
                for fut in batch:
                    i = futures[fut]
                    if fut.status == "error":
                        exc = fut.exception()
                        if not task.catch:
                            raise exc
                        kind = type(exc).__name__
                        message = str(exc)
                        if kind == "KilledWorker":
                            message = f"the worker process died while running it ({message})"
                        yield i, TrajectoryFailure(i, kind, message), {"reruns": 0}
                    else:
                        result, info = got[fut] if fut in got else fut.result()
                        yield i, result, info
                    fut.release()
        finally:
            for fut in futures:
                if not fut.done():
                    fut.cancel()

    def _completed(self, client, futures: list, as_completed) -> Iterator[list]:
        """The futures as they finish, in batches of those finished together; raises
        :class:`NoWorkersError` when the scheduler has had no worker for
        ``no_workers_timeout`` s with some still waiting."""
        finished = as_completed(futures, loop=client.loop)
        limit = self.no_workers_timeout
        if limit is None:
            yield from finished.batches()
            return
        total, done = len(futures), 0
        alone_since: float | None = None
        every = min(1.0, limit / 4)  # how often the scheduler is asked for its workers
        asked = time.monotonic()
        while not finished.is_empty():
            if finished.has_ready():
                batch = finished.next_batch(block=False)
                done += len(batch)
                alone_since = None
                yield batch
                continue
            time.sleep(0.01)  # a result is taken within 10 ms of finishing
            now = time.monotonic()
            if now - asked < every:
                continue
            asked = now
            if client.scheduler_info().get("workers"):
                alone_since = None
                continue
            alone_since = now if alone_since is None else alone_since
            if now - alone_since >= limit:
                where = self.address or "the local cluster"
                raise NoWorkersError(
                    f"no Dask worker connected to {where} for {limit:g} s: "
                    f"{done} of {total} trajectories finished, {total - done} wait (start "
                    f"workers, e.g. `dask worker {self.address or 'SCHEDULER'}`, and run "
                    "again: a sweep resumes)",
                    done=done,
                    total=total,
                )


def _hold(task: _Task) -> _Task:
    """The ensemble's task as a Dask result (what big ensembles' trajectories depend on)."""
    return task


def _can_warm_up(prob: Any) -> bool:
    return hasattr(prob, "warm_up") or isinstance(prob, ODEProblem)


def _warm_up(prob: Any, alg: Any = None) -> None:
    if hasattr(prob, "warm_up"):
        prob.warm_up()
        return
    p = copy.deepcopy(prob.p)  # the right-hand side may count its calls in p
    du = np.empty_like(prob.u0)
    prob.f(prob.tspan[0], prob.u0.copy(), du, p)
    if alg is not None:
        t0, t1 = prob.tspan
        short = remake(prob, tspan=(t0, t0 + 1e-3 * (t1 - t0)), p=p)
        solve(short, alg, saveat=1e-4 * (t1 - t0), progress=False)


# --- results --------------------------------------------------------------------------------
@dataclass
class EnsembleSolution:
    """The ensemble's results: ``u`` lists each trajectory's output in trajectory order (or is
    the reduction's result), ``failures`` the trajectories that raised (only when they are
    caught), ``info`` per trajectory its ``wall_time`` (s), ``reruns`` and worker ``pid``, and
    ``stats`` the ensemble's ``trajectories``, ``wall_time`` (s, the whole ensemble),
    ``run_time`` (s, summed over trajectories), ``reruns``, ``converged`` and ``ensemble_alg``.
    ``converged`` is whether the ``reduction`` said so, or None for an ensemble without one.
    """

    u: Any
    failures: list[TrajectoryFailure] = field(default_factory=list)
    info: list[dict] = field(default_factory=list)
    stats: dict = field(default_factory=dict)
    converged: bool | None = False

    def __len__(self) -> int:
        return len(self.u)

    def __getitem__(self, k: int) -> Any:
        return self.u[k]

    def __iter__(self):
        return iter(self.u)

    @property
    def success(self) -> bool:
        return not self.failures


def _append(u: list, batch: list, indices: range) -> tuple[list, bool]:
    return (u or []) + list(batch), False


def iter_ensemble(
    ensemble: EnsembleProblem,
    alg: Any = None,
    *,
    indices: Iterable[int],
    ensemble_alg: EnsembleAlgorithm | None = None,
    catch: bool = False,
    **solve_kwargs: Any,
) -> Iterator[tuple[int, Any, dict]]:
    """Run trajectories ``indices`` of ``ensemble`` and yield ``(i, result, info)`` as each one
    finishes (in any order), so a caller can record it at once. ``catch`` turns a trajectory's
    exception (or its worker's death) into a :class:`TrajectoryFailure` result; otherwise the
    first one is raised and the trajectories not yet finished are cancelled."""
    ensemble_alg = ensemble_alg or EnsembleSerial()
    task = _Task(ensemble, alg, _changed(solve_kwargs), catch)
    with ensemble_alg.session(), contextlib.closing(ensemble_alg.imap(task, list(indices))) as it:
        yield from it


def _changed(kwargs: dict) -> dict:
    return {
        k: v
        for k, v in kwargs.items()
        if not (k in _SOLVE_DEFAULTS and _same(v, _SOLVE_DEFAULTS[k]))
    }


def _same(a: Any, b: Any) -> bool:
    try:
        return a is b or (type(a) is type(b) and bool(a == b))
    except (TypeError, ValueError):  # numpy arrays compare elementwise
        return False


def solve_ensemble(
    ensemble: EnsembleProblem,
    alg: Any = None,
    *,
    ensemble_alg: EnsembleAlgorithm | None = None,
    trajectories: int,
    batch_size: int | None = None,
    catch: bool = False,
    **solve_kwargs: Any,
) -> EnsembleSolution:
    """Solve ``trajectories`` trajectories of ``ensemble`` with ``alg`` (an ODE problem's
    algorithm or solver name; a scenario problem's solver name, default its ``run.solver``) on
    ``ensemble_alg`` (default :class:`EnsembleSerial`); ``solve_kwargs`` go to each
    trajectory's :func:`~granplug.ode.solve` (not allowed for scenario problems).
    ``solve(ensemble, ...)`` is this function.

    Trajectories run in batches of ``batch_size`` (default: all at once); after each batch the
    ensemble's ``reduction`` folds the batch's results in trajectory order and may stop the
    ensemble. ``catch`` records failing trajectories in ``failures`` (their results are
    :class:`TrajectoryFailure`) instead of raising the first trajectory's exception.
    """
    if trajectories < 1:
        raise ValueError(f"trajectories must be ≥ 1, got {trajectories}")
    batch_size = batch_size or trajectories
    reduction = ensemble.reduction or _append
    ensemble_alg = ensemble_alg or EnsembleSerial()
    u = ensemble.u_init
    infos: list[dict] = []
    failures: list[TrajectoryFailure] = []
    converged = False
    t0 = time.perf_counter()
    with ensemble_alg.session():
        for start in range(0, trajectories, batch_size):
            batch_ix = range(start, min(start + batch_size, trajectories))
            got: dict[int, tuple[Any, dict]] = {}
            runs = iter_ensemble(
                ensemble,
                alg,
                indices=batch_ix,
                ensemble_alg=ensemble_alg,
                catch=catch,
                **solve_kwargs,
            )
            with contextlib.closing(runs):
                for i, result, info in runs:
                    got[i] = (result, {"i": i, **info})
            batch = [got[i][0] for i in batch_ix]
            infos.extend(got[i][1] for i in batch_ix)
            failures.extend(r for r in batch if isinstance(r, TrajectoryFailure))
            u, converged = reduction(u, batch, batch_ix)
            if converged:
                break
    stats = {
        "trajectories": len(infos),
        "wall_time": time.perf_counter() - t0,
        "run_time": sum(x.get("wall_time", 0.0) for x in infos),
        "reruns": sum(x.get("reruns", 0) for x in infos),
        "failures": len(failures),
        # None without a reduction: there is nothing to converge, and False would read as
        # "did not converge"
        "converged": converged if ensemble.reduction is not None else None,
        "ensemble_alg": ensemble_alg.name,
    }
    return EnsembleSolution(
        u=u, failures=failures, info=infos, stats=stats, converged=stats["converged"]
    )


solve.register(EnsembleProblem, solve_ensemble)
