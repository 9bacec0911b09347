"""Work–precision of the paper's strikes: the hexagon (331 beads, 2 ms) and the circle (1615
beads, 1 ms), granplug's CVODE settings against scipy's solve_ivp (RK45, DOP853, LSODA) on a
vectorised numpy RHS and on granplug's own compiled RHS, all in one run.

Error: the worst relative L2 error of the bead velocity field at the sample times against a
reference run (DOP853, rtol 1e-12, on the compiled RHS). Wall times are medians of
``--repeats`` runs (one run where a single run takes over half a second). Every entry uses the same
per-component absolute tolerances (``System.default_atol``) unless it says otherwise.

Each granplug run's time is split into the kernels (call counts × the kernels' own time per
call), the Python between CVODE and the kernels (every scikit-sundae callback, counted, × the
cost of one callback measured on a tiny crystal, plus granplug's driver outside CVODE) and
CVODE's own work (the rest: its vector operations and linear algebra). Every row also has its
floor: the kernel calls it made × the kernels' own time per call, the time it would take if
nothing but the kernels ran.

With CyRK installed (``.venv/bin/uv sync --locked --inexact --extra test --extra bench``; a
benchmark-only dependency), CyRK's ``nbsolve_ivp`` RK45 and DOP853 (a numba-compiled
Runge–Kutta loop) run on the same compiled kernel, called out of place as CyRK wants it
(``dy = diffeq(t, y, *args)``: one allocation per call). ``nbsolve_ivp`` keeps every step and
gives ``t_eval`` samples by linear interpolation, so it is run from each sample time to the
next (split into ``segments`` equal parts per interval on the large case, which bounds the
steps kept in memory) and its samples are the states it ends at.

``--large`` adds a hexagon of 99,919 beads (0.25 ms, fewer tolerances, a looser reference,
the compiled entries only); ``--cases`` picks the cases (default: hexagon and circle).

    python benchmarks/work_precision.py [--repeats 3] [--quick] [--markdown table.md]
        [--plot docs/figures/work_precision.png] [--cases hexagon circle] [--large]
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import granplug_plugins.solvers.cvode as cvode_plugin
import numba as nb
import numpy as np
from scipy.integrate import solve_ivp

import granplug
from granplug.app.scenario import scenario_from_dict
from granplug.physics.jacobian import system_jacobian

CASES = {
    "hexagon": ({"shape": "hexagon", "size": 11}, [0.275e-3, 0.525e-3, 1.0e-3, 2.0e-3]),
    "circle": ({"shape": "circle", "size": 43}, [0.25e-3, 0.5e-3, 1.0e-3]),
    # 3·183·182 + 1 = 99,919 beads: --large
    "hexagon-100k": ({"shape": "hexagon", "size": 183}, [0.125e-3, 0.25e-3]),
}
LARGE = "hexagon-100k"
# the large case: its tolerances, reference tolerance and the parts each CyRK interval is cut
# into (steps kept in memory: each is 4 × 99,919 values)
LARGE_RTOLS = [1e-5, 1e-6, 1e-7]
LARGE_REF_RTOL = 1e-10
LARGE_SEGMENTS = 4
TARGETS = (1e-2, 1e-3, 1e-4)
DEFAULT = "cvode Adams native, fixed point, convergence coefficient 1 (default)"
NEWTON = {"nonlinear_solver": "newton", "jacobian": "none", "nonlinear_conv_coef": 0.1}
GRANPLUG_RK45 = "granplug scipy-rk45 (compiled RHS, granplug's driver)"


@dataclass
class Case:
    name: str
    system: object
    times: np.ndarray
    jac: object = None
    ref: np.ndarray | None = None
    costs: dict = field(default_factory=dict)
    segments: int = 1  # CyRK's runs: parts of each sample interval

    @property
    def t_end(self) -> float:
        return float(self.times[-1])


def make_case(name: str) -> Case:
    basin, times = CASES[name]
    sc = scenario_from_dict(
        {
            "basin": basin,
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": times[-1]},
        }
    )
    system = sc.build_system()
    if name == LARGE:  # no sparse-Jacobian entry runs on it
        return Case(name, system, np.array([0.0, *times]), segments=LARGE_SEGMENTS)
    return Case(name, system, np.array([0.0, *times]), jac=system_jacobian(system))


def numpy_rhs(system):
    """The equations as a user would vectorise them with numpy (same arrays, no numba)."""
    a = system.arrays
    nq = system.nq
    pi, pj, rest, reach, kp = a.pair_i, a.pair_j, a.pair_rest, a.pair_reach, a.pair_k
    wb, wn, wg, wr, kw = a.wall_bead, a.wall_normal, a.wall_gap, a.wall_radius, a.wall_k
    inv_m = a.inv_mass
    n_sph = nq // 2

    def f(t, y):
        q = y[:nq].reshape(-1, 2)
        lvec = rest + q[pj] - q[pi]
        r = np.sqrt(np.einsum("ij,ij->i", lvec, lvec))
        over = np.maximum(reach - r, 0.0)
        fij = (kp * over * np.sqrt(over) / r)[:, None] * lvec  # force on j
        fx = np.bincount(pj, fij[:, 0], n_sph) - np.bincount(pi, fij[:, 0], n_sph)
        fy = np.bincount(pj, fij[:, 1], n_sph) - np.bincount(pi, fij[:, 1], n_sph)
        wover = np.maximum(wr - (wg + np.einsum("ij,ij->i", wn, q[wb])), 0.0)
        fw = (kw * wover * np.sqrt(wover))[:, None] * wn
        fx += np.bincount(wb, fw[:, 0], n_sph)
        fy += np.bincount(wb, fw[:, 1], n_sph)
        acc = np.column_stack([fx, fy]).ravel() * inv_m
        return np.concatenate([y[nq:], acc])

    return f


def compiled_fun(system):
    rhs, p = system.kernels.rhs, system.data

    def f(t, y):
        dy = np.empty_like(y)
        rhs(t, y, dy, p)
        return dy

    return f


_CYRK_FUNS: dict = {}


def cyrk_fun(system):
    """granplug's compiled RHS as CyRK's ``nbsolve_ivp`` calls it: ``dy = diffeq(t, y, p,
    calls)``, ``calls[0]`` counting the calls (one per process per kernel)."""
    rhs = system.kernels.rhs
    if rhs not in _CYRK_FUNS:

        @nb.njit
        def diffeq(t, y, p, calls):
            dy = np.empty_like(y)
            rhs(t, y, dy, p)
            calls[0] += 1
            return dy

        _CYRK_FUNS[rhs] = diffeq
    return _CYRK_FUNS[rhs]


def velocity_error(case: Case, u: np.ndarray) -> float:
    s = case.system
    worst = 0.0
    for k in range(1, len(case.times)):
        v, vr = s.velocity(u[k]), s.velocity(case.ref[k])
        worst = max(worst, float(np.linalg.norm(v - vr) / np.linalg.norm(vr)))
    return worst


# --- granplug runs ----------------------------------------------------------------------------
class _Timed:
    """An algorithm whose stepper's calls are timed: what ``granplug.solve`` spends outside
    them (building the CVODE object included) is the driver's Python."""

    def __init__(self, alg):
        self.alg, self.name, self.opts = alg, alg.name, alg.opts
        self.inside = 0.0

    def stepper(self, prob, **kw):
        st = self.alg.stepper(prob, **kw)
        for method in ("advance", "reset", "advance_batch"):
            inner = getattr(st, method, None)
            if inner is None:
                continue

            def timed(*args, inner=inner, **kw):
                t0 = time.perf_counter()
                try:
                    return inner(*args, **kw)
                finally:
                    self.inside += time.perf_counter() - t0

            setattr(st, method, timed)
        return st


class _Counts:
    """Counts the calls of the plugin's own callbacks (zero J·v, identity preconditioner) by
    swapping them for counting Python functions while a counting run builds its solver."""

    NAMES = ("_zero_jv", "_identity_psolve", "_psetup")

    def __enter__(self):
        self.n = 0
        self.saved = {k: getattr(cvode_plugin, k) for k in self.NAMES}
        zero_jv, psolve, psetup = self.saved.values()

        def count_jv(t, y, fy, v, jv, p):
            self.n += 1
            zero_jv(t, y, fy, v, jv, p)

        def count_psolve(t, y, fy, r, z, gamma, delta, lr, p):
            self.n += 1
            psolve(t, y, fy, r, z, gamma, delta, lr, p)

        def count_psetup(t, y, fy, jok, jcur, gamma, p):
            self.n += 1
            psetup(t, y, fy, jok, jcur, gamma, p)

        for k, fn in zip(self.NAMES, (count_jv, count_psolve, count_psetup), strict=True):
            setattr(cvode_plugin, k, fn)
        return self

    def __exit__(self, *exc):
        for k, fn in self.saved.items():
            setattr(cvode_plugin, k, fn)


@dataclass(frozen=True)
class GranplugEntry:
    label: str
    solver: str = "cvode-adams"
    options: dict = field(default_factory=dict)
    atol_scale: float = 0.1
    sparse: bool = False
    min_rtol: float = 0.0

    def problem(self, case: Case, rtol: float):
        prob = case.system.ode_problem((0.0, case.t_end), rtol=rtol, atol_scale=self.atol_scale)
        if self.sparse:
            f = dataclasses.replace(prob.f, jac=case.jac.fill, jac_prototype=case.jac.pattern)
            prob = granplug.ode.remake(prob, f=f)
        return prob

    def run(self, case: Case, rtol: float, count: bool = False) -> dict:
        prob = self.problem(case, rtol)
        alg = granplug.app.plugins.get_solver(self.solver)(**self.options)
        if count:
            with _Counts() as c:
                sol = granplug.solve(prob, alg, saveat=case.times, progress=False)
            calls = sol.p.calls
            return {
                "callbacks": int(calls[0] + calls[1] + sol.stats.get("njev", 0) + c.n),
                "rhs": int(calls[0]),
                "jvp": int(calls[1]),
                "jac": int(sol.stats.get("njev", 0)) if self.sparse else 0,
            }
        timed = _Timed(alg)
        sol = granplug.solve(prob, timed, saveat=case.times, progress=False)
        if sol.retcode != "Success":
            raise RuntimeError(f"{self.label}: {sol.message}")
        wall = sol.stats["wall_time"]
        return {
            "u": sol.u,
            "time": wall,
            "driver": wall - timed.inside,
            "nfev": int(sol.p.calls[0]),
        }


@dataclass(frozen=True)
class FixedStepEntry(GranplugEntry):
    """A fixed-step method (``verlet``, ``symplectic4``), rtol standing for its step: dt at
    rtol 1e-4, times (rtol / 1e-4)^(1/order), so that its rows sweep the error as the others'."""

    dt: float = 1e-7
    order: int = 4
    min_rtol: float = 1e-6

    def run(self, case: Case, rtol: float, count: bool = False) -> dict:
        step = self.dt * (rtol / 1e-4) ** (1.0 / self.order)
        entry = GranplugEntry(self.label, self.solver, {**self.options, "dt": step})
        return entry.run(case, rtol, count)


@dataclass(frozen=True)
class ScipyEntry:
    label: str
    method: str
    numpy: bool
    min_rtol: float = 0.0

    def run(self, case: Case, rtol: float) -> dict:
        s = case.system
        fun = numpy_rhs(s) if self.numpy else compiled_fun(s)
        atol = s.default_atol(rtol)
        t0 = time.perf_counter()
        res = solve_ivp(
            fun,
            (0.0, case.t_end),
            s.u0,
            method=self.method,
            rtol=rtol,
            atol=atol,
            t_eval=case.times,
        )
        wall = time.perf_counter() - t0
        if res.status != 0:
            raise RuntimeError(f"{self.label}: {res.message}")
        return {"u": res.y.T, "time": wall, "nfev": int(res.nfev)}


@dataclass(frozen=True)
class CyRKEntry:
    """CyRK's ``nbsolve_ivp`` (``rk_method`` 1: RK45, 2: DOP853) on the compiled kernel, from
    each sample time to the next (see the module's docstring)."""

    label: str
    rk_method: int
    min_rtol: float = 0.0

    def run(self, case: Case, rtol: float) -> dict:
        from CyRK import nbsolve_ivp

        s = case.system
        diffeq, calls = cyrk_fun(s), np.zeros(1, dtype=np.int64)
        atol = s.default_atol(rtol)
        y = np.array(s.u0)
        out = [y]
        t0 = time.perf_counter()
        for a, b in zip(case.times[:-1], case.times[1:], strict=True):
            cuts = np.linspace(a, b, case.segments + 1)
            for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
                res = nbsolve_ivp(
                    diffeq,
                    (float(lo), float(hi)),
                    y,
                    args=(s.data, calls),
                    rtol=rtol,
                    atols=atol,
                    rk_method=self.rk_method,
                    warnings=False,
                )
                if not res.success:
                    raise RuntimeError(f"{self.label}: {res.message}")
                y = np.ascontiguousarray(res.y[:, -1])
                del res  # every step it kept
            out.append(y)
        wall = time.perf_counter() - t0
        return {"u": np.array(out), "time": wall, "nfev": int(calls[0])}


def _has_cyrk() -> bool:
    import importlib.util

    return importlib.util.find_spec("CyRK") is not None


CYRK_RK45 = "CyRK nbsolve_ivp RK45, compiled RHS"
CYRK_DOP853 = "CyRK nbsolve_ivp DOP853, compiled RHS"
CYRK_ENTRIES = [CyRKEntry(CYRK_RK45, 1), CyRKEntry(CYRK_DOP853, 2)] if _has_cyrk() else []

ENTRIES = [
    GranplugEntry(DEFAULT),
    GranplugEntry(
        "cvode Adams native, fixed point, convergence coefficient 0.1",
        options={"nonlinear_conv_coef": 0.1},
    ),
    GranplugEntry("cvode Adams native, Newton J·v = 0 (former default)", options=NEWTON),
    GranplugEntry("cvode BDF native, SPGMR analytic J·v", solver="cvode-bdf"),
    GranplugEntry("sksundae Adams, GMRES J·v = 0 (former default)", solver="sksundae-adams"),
    GranplugEntry(
        "sksundae Adams, J·v = 0, identity preconditioner",
        solver="sksundae-adams",
        options={"preconditioner": "identity"},
    ),
    GranplugEntry(
        "sksundae Adams, GMRES analytic J·v",
        solver="sksundae-adams",
        options={"jacobian": "analytic"},
    ),
    GranplugEntry(
        "sksundae Adams, sparse direct, analytic J",
        solver="sksundae-adams",
        options={"linear_solver": "sparse"},
        sparse=True,
        min_rtol=1e-7,  # about 1 s a run at 1e-7 already
    ),
    GranplugEntry("sksundae BDF, GMRES analytic J·v", solver="sksundae-bdf"),
    GranplugEntry("cvode Adams, max order 3", options={"max_order": 3}),
    GranplugEntry("cvode Adams, max order 4", options={"max_order": 4}),
    GranplugEntry("cvode Adams, max order 5", options={"max_order": 5}),
    GranplugEntry("cvode Adams, atol scale 1", atol_scale=1.0),
    GranplugEntry("cvode Adams, atol scale 0.01", atol_scale=0.01),
    GranplugEntry(GRANPLUG_RK45, solver="scipy-rk45"),
    # granplug's native explicit RK and symplectic methods (granplug.ode.rk)
    GranplugEntry("granplug tsit5 (native, compiled loop)", solver="tsit5"),
    GranplugEntry("granplug vern6 (native, compiled loop)", solver="vern6"),
    GranplugEntry("granplug bs3 (native, compiled loop)", solver="bs3", min_rtol=1e-7),
    FixedStepEntry("granplug symplectic4, dt 1.2e-6 (rtol/1e-4)^¼", "symplectic4", dt=1.2e-6),
    FixedStepEntry("granplug verlet, dt 3.2e-7 (rtol/1e-4)^½", "verlet", dt=3.2e-7, order=2),
    ScipyEntry("scipy RK45, numpy RHS", "RK45", True),
    ScipyEntry("scipy DOP853, numpy RHS", "DOP853", True),
    ScipyEntry("scipy LSODA, numpy RHS", "LSODA", True),
    ScipyEntry("scipy RK45, compiled RHS", "RK45", False),
    ScipyEntry("scipy DOP853, compiled RHS", "DOP853", False),
    ScipyEntry("scipy LSODA, compiled RHS", "LSODA", False),
    *CYRK_ENTRIES,
]
# the large case's entries: compiled RHS only, no Python per call, no sparse Jacobian
LARGE_ENTRIES = (
    DEFAULT,
    "cvode BDF native, SPGMR analytic J·v",
    GRANPLUG_RK45,
    "scipy RK45, compiled RHS",
    "scipy DOP853, compiled RHS",
    CYRK_RK45,
    CYRK_DOP853,
    "granplug tsit5 (native, compiled loop)",
    "granplug vern6 (native, compiled loop)",
    "granplug symplectic4, dt 1.2e-6 (rtol/1e-4)^¼",
)


def entries_for(case_name: str) -> list:
    if case_name == LARGE:
        return [e for e in ENTRIES if e.label in LARGE_ENTRIES]
    return list(ENTRIES)


# --- per-call costs ---------------------------------------------------------------------------
@nb.njit
def _rhs_loop(rhs, y, dy, p, n):
    for _ in range(n):
        rhs(0.0, y, dy, p)


@nb.njit
def _jvp_loop(jvp, y, dy, v, jv, p, n):
    for _ in range(n):
        jvp(0.0, y, dy, v, jv, p)


def _per_call(fn, reps, seconds: float = 1.0, batches: int = 5):
    """Time per call of ``fn(n)`` (n calls): the fastest of ``batches`` batches of ``reps``
    calls each, or fewer (all the batches about ``seconds``). The fastest, since the machine
    is shared: other jobs only ever slow a batch down, and the floor is the kernel alone."""
    fn(10)  # compiled here
    t0 = time.perf_counter()
    fn(10)
    per = (time.perf_counter() - t0) / 10
    reps = int(min(reps, max(20, seconds / batches / per)))
    best = float("inf")
    for _ in range(batches):
        t0 = time.perf_counter()
        fn(reps)
        best = min(best, (time.perf_counter() - t0) / reps)
    return best


def kernel_costs(case: Case, reps: int = 5000) -> dict:
    """The kernels' own time per call (s) at the state halfway through the run."""
    s = case.system
    half = case.t_end / 2
    sol = granplug.solve(s.ode_problem((0, half)), saveat=[half], progress=False)
    y = np.array(sol.u[-1])
    dy, jv = np.zeros_like(y), np.zeros_like(y)
    v = np.random.default_rng(0).normal(size=y.size)
    p, k = s.data, s.kernels
    out = {
        "rhs": _per_call(lambda n: _rhs_loop(k.rhs, y, dy, p, n), reps),
        "jvp": _per_call(lambda n: _jvp_loop(k.jvp, y, dy, v, jv, p, n), reps),
        "jac": float("nan"),
    }
    if case.jac is not None:
        values = np.zeros(case.jac.pattern.nnz)
        fill = case.jac.fill
        out["jac"] = _per_call(lambda n: [fill(0.0, y, dy, values, p) for _ in range(n)], 200)
    return out


def _profile_key(entry: GranplugEntry) -> tuple:
    """Entries that make the same kinds of callbacks share one profile."""
    opts = {k: v for k, v in entry.options.items() if k != "max_order"}
    return (entry.solver, tuple(sorted(opts.items())), entry.sparse)


def _py_spy() -> str | None:
    here = Path(sys.executable).with_name("py-spy")
    return str(here) if here.exists() else shutil.which("py-spy")


def profile_shares(case_name: str, index: int, rtol: float, seconds: float) -> dict | None:
    """Kernel, CVODE and Python shares of entry ``index``'s runs at ``rtol``, from a py-spy
    native profile of a child process repeating the run for ``seconds``: a sample whose
    innermost frame is numba-compiled code (unsymbolised) is the kernel; one inside a
    scikit-sundae callback wrapper, or in granplug's or scipy's Python, is Python; one in the
    SUNDIALS (or SuperLU_MT, OpenMP) libraries is CVODE's own work."""
    spy = _py_spy()
    if spy is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "profile.txt"
        cmd = [spy, "record", "--native", "-r", "200", "-f", "raw", "-o", str(out), "--"]
        cmd += [sys.executable, __file__, "--profile-child", case_name, str(index), str(rtol)]
        cmd += [str(seconds)]
        subprocess.run(cmd, capture_output=True, check=False)
        if not out.exists():
            return None
        counts = {"kernel": 0, "cvode": 0, "python": 0}
        for line in out.read_text().splitlines():
            stack, _, n = line.rpartition(" ")
            if "_profile_loop (" not in stack or "solve (granplug/ode/solve.py" not in stack:
                continue
            frames = stack.split(";")
            if re.match(r"\s*0x[0-9a-f]+ \(\?\)", frames[-1]):
                kind = "kernel"
            elif any("_wrapper (" in f and "_cy_" in f for f in frames):
                kind = "python"
            elif any(re.search(r"libsundials|superlu|libgomp|libomp", f, re.I) for f in frames):
                kind = "cvode"
            else:
                kind = "python"
            counts[kind] += int(n)
    total = sum(counts.values())
    return {k: v / total for k, v in counts.items()} if total else None


def _profile_loop(solve_once, seconds: float) -> None:
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        solve_once()


def _profile_child(case_name: str, index: int, rtol: float, seconds: float) -> None:
    """Repeat one granplug entry's solve (the problem built once, as the table's wall times
    exclude building it)."""
    case = make_case(case_name)
    entry = ENTRIES[index]
    prob = entry.problem(case, rtol)
    alg = granplug.app.plugins.get_solver(entry.solver)(**entry.options)

    def solve_once():
        granplug.solve(prob, alg, saveat=case.times, progress=False)

    solve_once()
    _profile_loop(solve_once, seconds)


# --- tables -----------------------------------------------------------------------------------
def time_at_error(rows: list[dict], target: float) -> float:
    """Wall time at ``target`` error from a least-squares line through log(time) against
    log(error) over the rows within a factor 30 of the target; NaN where the rows do not
    reach within a factor 2 of it. The error of this chaotic system scatters by about 2× from
    one tolerance to the next, so a fit is steadier than interpolating two neighbours."""
    err = np.array([r["error"] for r in rows])
    if not (err.min() <= 2 * target and err.max() >= target / 2):
        return float("nan")
    near = [r for r in rows if target / 30 <= r["error"] <= target * 30]
    if len(near) < 2:
        return float("nan")
    x = np.log([r["error"] for r in near])
    y = np.log([r["time"] for r in near])
    slope, intercept = np.polyfit(x, y, 1)
    return float(np.exp(intercept + slope * np.log(target)))


def measure(case: Case, rtols: list[float], repeats: int) -> dict:
    table = {}
    for entry in entries_for(case.name):
        rows = []
        for rtol in [r for r in rtols if r >= entry.min_rtol]:
            first = entry.run(case, rtol)
            more = repeats - 1 if first["time"] < 0.5 else 0
            runs = [first] + [entry.run(case, rtol) for _ in range(more)]
            row = {
                "rtol": rtol,
                "error": velocity_error(case, first["u"]),
                "time": statistics.median(r["time"] for r in runs),
                "runs": len(runs),
                "nfev": first["nfev"],
            }
            if isinstance(entry, GranplugEntry):
                row["driver"] = statistics.median(r["driver"] for r in runs)
                row.update(entry.run(case, rtol, count=True))
            rows.append(row)
        table[entry.label] = rows
        print(f"  {case.name}: {entry.label} done", flush=True)
    return table


PROFILE_RTOL = 1e-7


def calibrate(case: Case, table: dict, seconds: float) -> tuple[dict, list[str]]:
    """Python time per callback for each kind of granplug entry, from a profile of its run at
    PROFILE_RTOL (or its tightest tolerance) and the counts of that run; and the sampled
    shares as table rows."""
    per_cb, lines = {}, []
    for i, entry in enumerate(ENTRIES):
        if entry.label not in table:
            continue
        key = _profile_key(entry) if isinstance(entry, GranplugEntry) else None
        if key is None or key in per_cb:
            continue
        rows = table[entry.label]
        row = min(rows, key=lambda r: abs(np.log(r["rtol"] / PROFILE_RTOL)))
        shares = profile_shares(case.name, i, row["rtol"], seconds)
        if shares is None:
            per_cb[key] = None
            continue
        per_cb[key] = shares["python"] * row["time"] / row["callbacks"]
        k, c, p = (100 * shares[x] for x in ("kernel", "cvode", "python"))
        lines.append(
            f"| {entry.label} | {row['rtol']:.0e} | {k:.0f}% | {c:.0f}% | {p:.0f}% | "
            f"{row['callbacks']} | {per_cb[key] * 1e6:.2f} |"
        )
    head = [
        "| method | rtol | kernel | CVODE (SUNDIALS libraries) | Python | callbacks | "
        "Python per callback (µs) |",
        "|---|---|---|---|---|---|---|",
    ]
    return per_cb, head + lines


def breakdown(entry, row: dict, costs: dict, per_cb: dict) -> tuple[float, float, float] | None:
    """Kernel, CVODE and Python seconds of a granplug run: kernel calls × their cost; the
    callbacks × the profiled Python per callback; CVODE the rest (for scipy-rk45 the rest is
    scipy's Python)."""
    cb = per_cb.get(_profile_key(entry))
    kernel = floor(row, costs)
    if entry.solver.startswith("scipy"):
        return kernel, 0.0, row["time"] - kernel
    if cb is None:
        return None
    python = row["callbacks"] * cb
    return kernel, row["time"] - kernel - python, python


def floor(row: dict, costs: dict) -> float:
    """A run's floor (s): its kernel calls × the kernels' time per call. granplug's runs
    count their RHS, J·v and sparse-Jacobian calls; the others' RHS evaluations are theirs."""
    if "rhs" not in row:
        return row["nfev"] * costs["rhs"]
    jac = row["jac"] * costs["jac"] if row["jac"] else 0.0
    return row["rhs"] * costs["rhs"] + row["jvp"] * costs["jvp"] + jac


def report(case: Case, table: dict, per_cb: dict) -> list[str]:
    entries = {e.label: e for e in ENTRIES}
    out = [
        "| method | rtol | error | wall time (s) | floor (s) | wall ÷ floor | runs | RHS evals | "
        "kernel | CVODE | Python |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    python_shares = []
    for name, rows in table.items():
        for r in rows:
            split = "– | – | –"
            parts = breakdown(entries[name], r, case.costs, per_cb) if "rhs" in r else None
            if parts is not None:
                k, c, p = (100 * x / r["time"] for x in parts)
                split = f"{k:.0f}% | {c:.0f}% | {p:.0f}%"
                if not entries[name].solver.startswith("scipy"):
                    python_shares.append(p)
            fl = floor(r, case.costs)
            out.append(
                f"| {name} | {r['rtol']:.0e} | {r['error']:.2e} | {r['time']:.4f} | {fl:.4f} | "
                f"{r['time'] / fl:.2f} | {r['runs']} | {r['nfev']} | {split} |"
            )
    t_at = {name: [time_at_error(rows, e) for e in TARGETS] for name, rows in table.items()}
    best = [np.nanmin([t[i] for t in t_at.values()]) for i in range(len(TARGETS))]
    ours = t_at[DEFAULT]
    head = " | ".join(f"error {e:g}" for e in TARGETS)
    out += [
        "",
        f"Wall time (s, fitted) at each error, in brackets its ratio to granplug's default "
        f"({case.name}):",
        "",
        f"| method | {head} |",
        "|---|" + "---|" * len(TARGETS),
    ]
    for name, ts in t_at.items():
        cells = " | ".join(
            "–" if np.isnan(t) else f"{t:.4f} ({t / o:.2f})" for t, o in zip(ts, ours, strict=True)
        )
        out.append(f"| {name} | {cells} |")
    numpy_names = [n for n in table if "numpy RHS" in n]
    if not numpy_names or GRANPLUG_RK45 not in table:  # the large case: no goal rows
        return out
    out += ["", f"| goal ({case.name}) | " + head + " |", "|---|" + "---|" * len(TARGETS)]
    for label, short in ((DEFAULT, "cvode default"), (GRANPLUG_RK45, "granplug scipy-rk45")):
        mine = t_at[label]
        vs_numpy = [np.nanmin([t_at[n][i] for n in numpy_names]) / mine[i] for i in range(3)]
        vs_best = [mine[i] / best[i] for i in range(len(TARGETS))]
        out += [
            f"| fastest scipy entry on the numpy RHS ÷ {short} (goal ≥ 5) | "
            + " | ".join(f"{x:.2f}" for x in vs_numpy)
            + " |",
            f"| {short} ÷ fastest entry of the table (goal ≤ 1.2) | "
            + " | ".join(f"{x:.2f}" for x in vs_best)
            + " |",
        ]
    out.append(
        "| fastest entry | " + " | ".join(_fastest(t_at, i) for i in range(len(TARGETS))) + " |"
    )
    if python_shares:
        out.append(
            f"| Python share of the CVODE runs (goal ≤ 10%) | {min(python_shares):.0f}–"
            f"{max(python_shares):.0f}% over all CVODE rows | | |"
        )
    return out


def _fastest(t_at: dict, i: int) -> str:
    return min(t_at, key=lambda n: np.nan_to_num(t_at[n][i], nan=np.inf))


def plot(
    cases: list[Case],
    tables: dict,
    path: str | None = None,
    *,
    width=None,
    font_size: float | None = None,
    style=None,
):
    """The work–precision figure: per case a log–log panel of the error against the wall time
    of every entry (``tables[case.name]``: entry label -> rows with ``time`` and ``error``),
    each entry in a colour, line style and marker of its own
    (:func:`granplug.app.pictures.series_styles`: 21 entries stay apart), the default entry
    in thick black. ``width`` (inches, "17cm", "double", ...), ``font_size`` and ``style`` as
    for granplug's pictures. Writes ``path`` if given; returns the Figure."""
    from matplotlib.figure import Figure

    from granplug.app.pictures import style as pstyle

    with pstyle.styled(style, font_size):
        size = pstyle.figure_size((7.0 * len(cases), 7.5), width)
        fig = Figure(figsize=size, layout="constrained")
        axes = fig.subplots(1, len(cases), squeeze=False)
        # one look per entry over every panel (the large case runs only some of them)
        every = list(dict.fromkeys(name for case in cases for name in tables[case.name]))
        looks = dict(zip(every, pstyle.series_styles(len(every)), strict=True))
        for ax, case in zip(axes[0], cases, strict=True):
            for name in tables[case.name]:
                look = looks[name]
                rows = tables[case.name][name]
                if name == DEFAULT:
                    look = {**look, "color": "black", "linestyle": "-"}
                ax.loglog(
                    [r["time"] for r in rows],
                    [r["error"] for r in rows],
                    ms=4,
                    lw=2.5 if name == DEFAULT else 1.2,
                    label=name,
                    **look,
                )
            ax.axhspan(1e-4, 1e-2, color="0.93", zorder=0)
            s = case.system
            ax.set_title(f"{case.name}: {s.n_beads} beads, {case.t_end * 1e3:g} ms")
            ax.set_xlabel("wall time (s)")
            ax.set_ylabel("velocity-field error (relative $L_2$, worst sample)")
            ax.grid(True, which="both", alpha=0.3)
        seen: dict = {}  # every entry once, from whichever panel has it
        for ax in axes[0]:
            for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
                seen.setdefault(label, handle)
        labels = [name for name in every if name in seen]
        handles = [seen[name] for name in labels]
        fig.legend(
            handles, labels, loc="outside lower center", ncols=3, fontsize="small", frameon=False
        )
        return pstyle.finish(fig, path, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="two tolerances, one run, hexagon only")
    ap.add_argument("--markdown", help="also write the tables to this Markdown file")
    ap.add_argument("--plot", help="write the work–precision figure (PNG) here")
    ap.add_argument(
        "--cases", nargs="+", choices=list(CASES), help="the cases (default: hexagon circle)"
    )
    ap.add_argument(
        "--large", action="store_true", help=f"add {LARGE} (99,919 beads, 0.25 ms, ~10 min)"
    )
    ap.add_argument("--profile-child", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.profile_child:
        name, index, rtol, seconds = args.profile_child
        _profile_child(name, int(index), float(rtol), float(seconds))
        return

    names = args.cases or (["hexagon"] if args.quick else ["hexagon", "circle"])
    if args.large and LARGE not in names:
        names = [*names, LARGE]
    repeats = 1 if args.quick else args.repeats
    all_rtols = [1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 1e-9]
    if args.quick:
        all_rtols = [1e-6, 1e-8]
    t_start = time.perf_counter()
    with open("/proc/loadavg") as fh:
        load = " ".join(fh.read().split()[:3])
    cases, tables, lines = [], {}, [f"Load average at the start: {load}.", ""]
    if not CYRK_ENTRIES:
        lines += ["CyRK is not installed: no CyRK entries (uv sync --extra bench).", ""]
    for name in names:
        large = name == LARGE
        rtols = LARGE_RTOLS if large else all_rtols
        ref_rtol = LARGE_REF_RTOL if large else (1e-10 if args.quick else 1e-12)
        case = make_case(name)
        s = case.system
        y = s.u0 + 1e-7 * np.random.default_rng(1).normal(size=s.u0.size)
        assert np.allclose(compiled_fun(s)(0.0, y), numpy_rhs(s)(0.0, y), rtol=1e-9, atol=1e-9)
        print(f"{name}: reference DOP853 rtol {ref_rtol:g} ...", flush=True)
        refs = []
        for r in (ref_rtol, ref_rtol * 10):
            res = solve_ivp(
                compiled_fun(s),
                (0, case.t_end),
                s.u0,
                method="DOP853",
                rtol=r,
                atol=s.default_atol(r),
                t_eval=case.times,
            )
            refs.append(res.y.T)
        case.ref = refs[0]
        ref_err = velocity_error(case, refs[1])
        case.costs = kernel_costs(case)
        for entry in entries_for(name):  # compile everything outside the timings
            entry.run(case, 1e-4)
        tables[name] = measure(case, rtols, 1 if large else repeats)
        per_cb, sampled = {}, []
        if not large:  # a profile of 100k-bead runs would take minutes per kind of run
            per_cb, sampled = calibrate(case, tables[name], 1.5 if args.quick else 4.0)
        cases.append(case)
        c = case.costs
        lines += [
            f"### {name}: {s.n_beads} beads, {s.u0.size} unknowns, {s.n_contacts} contacts, "
            f"{case.t_end * 1e3:g} ms",
            "",
            *report(case, tables[name], per_cb),
            "",
            *(
                [
                    "Where a CVODE run's time goes, sampled by py-spy (--native) at one "
                    "tolerance per kind of run:",
                    "",
                    *sampled,
                    "",
                ]
                if sampled
                else []
            ),
            f"Reference check: DOP853 at rtol {ref_rtol * 10:g} differs from the reference by "
            f"{ref_err:.1e}. Kernels per call: RHS {c['rhs'] * 1e6:.2f} µs, J·v "
            f"{c['jvp'] * 1e6:.2f} µs, sparse Jacobian fill {c['jac'] * 1e6:.1f} µs.",
            *(
                [f"CyRK runs: each sample interval in {case.segments} parts."]
                if case.segments > 1 and CYRK_ENTRIES
                else []
            ),
            "",
        ]
    lines.append(f"Whole benchmark: {time.perf_counter() - t_start:.0f} s.")
    out = "\n".join(lines)
    print(out)
    if args.markdown:
        with open(args.markdown, "w") as fh:
            fh.write(out + "\n")
    if args.plot:
        plot(cases, tables, args.plot)


if __name__ == "__main__":
    main()
