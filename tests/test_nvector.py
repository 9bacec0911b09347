"""The fused N_Vector (granplug.ode.nvector): CVODE's element-wise vector operations queued
and run block by block give the serial vector's numbers bit for bit — operation by
operation against SUNDIALS' own serial functions, and over whole trajectories (events, dense
output, Newton + SPGMR) — and free their memory."""

from __future__ import annotations

import ctypes
import gc
import os
from ctypes import POINTER, byref, c_double, c_void_p

import numpy as np
import pytest
from conftest import hexagon_dict

from granplug.app.scenario import scenario_from_dict
from granplug.ode import solve, sundials
from granplug.ode.cvode import FUSED_MIN_LENGTH, CVodeStepper


def _generic():
    """SUNDIALS' generic N_Vector functions (sundials_nvector.h), which dispatch through a
    vector's operations table as CVODE does."""
    lib = sundials.load()
    core = ctypes.CDLL(str(sundials._find(lib.folder, "sundials_core")))
    vp, d = c_void_p, c_double
    decl = {
        "N_VLinearSum": (None, [d, vp, d, vp, vp]),
        "N_VScale": (None, [d, vp, vp]),
        "N_VConst": (None, [d, vp]),
        "N_VProd": (None, [vp, vp, vp]),
        "N_VDiv": (None, [vp, vp, vp]),
        "N_VAbs": (None, [vp, vp]),
        "N_VInv": (None, [vp, vp]),
        "N_VAddConst": (None, [vp, d, vp]),
        "N_VCompare": (None, [d, vp, vp]),
        "N_VWrmsNorm": (d, [vp, vp]),
        "N_VWrmsNormMask": (d, [vp, vp, vp]),
        "N_VMin": (d, [vp]),
        "N_VMaxNorm": (d, [vp]),
        "N_VDotProd": (d, [vp, vp]),
        "N_VL1Norm": (d, [vp]),
        "N_VClone": (vp, [vp]),
        "N_VDestroy": (None, [vp]),
        "N_VGetArrayPointer": (vp, [vp]),
    }
    out = {}
    for name, (res, args) in decl.items():
        f = getattr(core, name)
        f.restype, f.argtypes = res, args
        out[name] = f
    return lib, out


def _script(fn, vs, c):
    """A sequence of every queued operation and reduction, with the coefficients that take
    each of the serial linear sum's special cases (±1, equal, opposite, zero)."""
    got = []
    for a, b in [(1, 1), (1, -1), (-1, 1), (0.5, 0.5), (0.3, -0.3), (-1, 2.5), (2.0, 1.0)]:
        fn["N_VLinearSum"](a, vs[0], b, vs[1], vs[2])
        fn["N_VLinearSum"](a, vs[2], b, vs[3], vs[3])  # z is y
        fn["N_VLinearSum"](a, vs[0], 1.0, vs[1], vs[0])  # z is x
        fn["N_VLinearSum"](1.0, c, b, vs[1], c)
        fn["N_VLinearSum"](0.7, vs[4], 0.0, vs[1], vs[5])
        fn["N_VScale"](a, vs[2], vs[2])
        fn["N_VScale"](-1.0, vs[3], vs[4])
        fn["N_VScale"](1.0, vs[3], vs[1])
        fn["N_VScale"](0.25, vs[3], vs[1])
    fn["N_VAbs"](vs[4], vs[5])
    fn["N_VAddConst"](vs[5], 0.5, vs[5])
    got.append(fn["N_VWrmsNorm"](vs[2], vs[5]))
    fn["N_VInv"](vs[5], vs[5])
    fn["N_VProd"](vs[5], vs[1], vs[3])
    fn["N_VDiv"](vs[3], vs[5], vs[4])
    got.append(fn["N_VMin"](vs[4]))
    fn["N_VCompare"](0.6, vs[1], vs[2])
    got.append(fn["N_VDotProd"](vs[4], vs[3]))
    fn["N_VConst"](-2.0, vs[0])
    fn["N_VLinearSum"](0.1, vs[0], 0.1, vs[1], vs[1])
    got.append(fn["N_VMaxNorm"](vs[1]))
    fn["N_VLinearSum"](0.3, vs[2], 0.3, vs[1], vs[1])
    got.append(fn["N_VWrmsNormMask"](vs[1], vs[5], vs[2]))
    fn["N_VLinearSum"](1.5, vs[2], -1.5, vs[3], vs[3])
    got.append(fn["N_VL1Norm"](vs[3]))
    fn["N_VScale"](3.0, vs[3], vs[3])
    return got


@pytest.mark.parametrize("block", [1, 7, 4096])
def test_every_operation_is_the_serial_vectors_bit_for_bit(block):
    from granplug.ode.nvector import Queue

    lib, fn = _generic()
    ctx = c_void_p()
    lib.check(lib.SUNContext_Create(0, byref(ctx)), "SUNContext_Create")
    n = 10_007
    data = np.random.default_rng(3).standard_normal((6, n))

    def run(fused):
        arrays = [row.copy() for row in data]
        queue = Queue(lib, n, block=block) if fused else None
        vs = [
            queue.make(a, ctx)
            if fused
            else lib.N_VMake_Serial(n, a.ctypes.data_as(POINTER(c_double)), ctx)
            for a in arrays
        ]
        c = fn["N_VClone"](vs[0])  # a clone is fused too, and owns its data
        fn["N_VScale"](1.0, vs[1], c)
        got = _script(fn, vs, c)
        clone = np.ctypeslib.as_array(
            ctypes.cast(fn["N_VGetArrayPointer"](c), POINTER(c_double)), (n,)
        ).copy()
        stats = queue.stats() if fused else {}
        pending = queue.pending if fused else 0
        fn["N_VDestroy"](c)
        for v in vs:
            fn["N_VDestroy"](v)
        return arrays, clone, got, stats, pending

    serial, fused = run(False), run(True)
    for a, b in zip(serial[0], fused[0], strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(serial[1], fused[1])
    assert serial[2] == fused[2]
    stats = fused[3]
    assert stats["queued"] > 60 and stats["fused_reductions"] >= 4 and stats["flushes"] >= 5
    assert fused[4] == 0  # reading the clone's data flushed everything
    lib.SUNContext_Free(byref(ctx))


def test_a_table_with_an_unknown_operation_is_refused(monkeypatch):
    from granplug.ode import nvector

    lib = sundials.load()
    monkeypatch.setattr(nvector, "_TABLE", None)
    ctx = c_void_p()
    lib.check(lib.SUNContext_Create(0, byref(ctx)), "SUNContext_Create")
    v = lib.N_VMake_Serial(4, np.zeros(4).ctypes.data_as(POINTER(c_double)), ctx)
    try:
        ops = ctypes.cast(v, POINTER(c_void_p))[sundials.OPS_OFFSET // 8]
        slots = ctypes.cast(ops, POINTER(c_void_p))
        slots[31] = ctypes.cast(ctypes.CDLL(None).malloc, c_void_p).value  # a fused-op slot
        with pytest.raises(sundials.SundialsError, match="does not know"):
            nvector.table(lib, ops)
        slots[31] = None
    finally:
        lib.N_VDestroy(v)
        lib.SUNContext_Free(byref(ctx))
    monkeypatch.setattr(nvector, "_TABLE", None)


def _interior(size: int, t_end: float, rtol: float):
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": size},
            "strikers": [{"kind": "interior", "site": [0.0, 0.0], "v0": 0.4}],
            "run": {"t_end": t_end},
        }
    )
    system = sc.build_system()
    return system, system.ode_problem((0.0, t_end), rtol=rtol)


def _same(a, b):
    assert a.retcode == b.retcode == "Success"
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.u, b.u)
    assert [(e.name, e.t) for e in a.events] == [(e.name, e.t) for e in b.events]
    for key in ("nfev", "steps", "ngev", "netf", "nniters"):
        assert a.stats[key] == b.stats[key], key


def test_a_small_hexagons_trajectory_is_the_serial_vectors_exactly():
    system = scenario_from_dict(hexagon_dict(4, v0=0.4, t_end=4e-4)).build_system()
    prob = system.ode_problem((0.0, 4e-4))
    times = np.linspace(0.0, 4e-4, 41)
    runs = {v: solve(prob, saveat=times, progress=False, vector=v) for v in ("serial", "fused")}
    _same(runs["serial"], runs["fused"])


@pytest.mark.parametrize(
    "opts",
    [{}, {"dense": True}, {"alg": "cvode-bdf"}],
    ids=["adams", "adams-dense", "bdf-newton-spgmr"],
)
def test_thousands_of_beads_with_freezes_run_the_serial_vectors_trajectory(opts):
    # an interior strike in a 2,611-bead hexagon: its six walls freeze as the striker's
    # neighbours come back (CVODE's root finding), samples at 0.01 ms
    opts = dict(opts)
    alg = opts.pop("alg", "cvode-adams")
    system, prob = _interior(30, 4e-4, rtol=1e-7)
    assert prob.u0.size > 10_000
    times = np.linspace(0.0, 4e-4, 41)
    runs = {
        v: solve(prob, alg, saveat=times, progress=False, vector=v, **opts)
        for v in ("serial", "fused")
    }
    _same(runs["serial"], runs["fused"])
    assert len([e for e in runs["fused"].events if e.name == "freeze"]) == 6
    if opts.get("dense"):
        at = np.sort(np.random.default_rng(5).uniform(1e-6, 4e-4, 25))
        np.testing.assert_array_equal(runs["serial"](at), runs["fused"](at))


def test_the_stepper_fuses_and_leaves_nothing_queued():
    system, prob = _interior(8, 3e-4, rtol=1e-7)
    with CVodeStepper(prob, rtol=1e-7, atol=1e-9, events=None, vector="fused") as st:
        st.reset(0.0, prob.u0)
        assert st.advance(3e-4, 3e-4).status == "ok"
        stats = st.vector_stats()
        # about ten queued operations per flush: the prediction, the corrector's sums
        assert stats["queued"] > 5 * stats["flushes"] > 0
        assert st._queue.pending == 0
        with_dky = st.dky(3e-4 - 1e-8)
        assert st._queue.pending == 0
    with CVodeStepper(prob, rtol=1e-7, atol=1e-9, events=None, vector="serial") as st:
        st.reset(0.0, prob.u0)
        st.advance(3e-4, 3e-4)
        np.testing.assert_array_equal(st.dky(3e-4 - 1e-8), with_dky)
        assert st.vector_stats() == {}


def test_the_vector_option_is_validated_and_auto_picks_by_size():
    system = scenario_from_dict(hexagon_dict(4, v0=0.4, t_end=1e-5)).build_system()
    prob = system.ode_problem((0.0, 1e-5))
    with pytest.raises(ValueError, match="vector"):
        solve(prob, progress=False, vector="parallel")
    with pytest.raises(ValueError, match="vector must be one of"):
        CVodeStepper(prob, rtol=1e-6, atol=1e-9, events=None, vector="parallel")
    assert prob.u0.size < FUSED_MIN_LENGTH
    with CVodeStepper(prob, rtol=1e-6, atol=1e-9, events=None) as st:
        assert st.vector == "serial"
    with CVodeStepper(prob, rtol=1e-6, atol=1e-9, events=None, vector="fused") as st:
        assert st.vector == "fused"


def _rss_bytes() -> int:
    with open(f"/proc/{os.getpid()}/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs /proc")
def test_a_thousand_fused_solves_leave_memory_flat():
    # each solve makes a context, CVODE memory, a fixed-point solver, a queue and some 20
    # fused vectors with reallocated contents: 1,000 leaked ones would add about 40 MB
    system = scenario_from_dict(hexagon_dict(4, v0=0.4, t_end=2e-6)).build_system()
    prob = system.ode_problem((0.0, 2e-6))

    def solves(k):
        for _ in range(k):
            sol = solve(prob, progress=False, vector="fused")
            assert sol.retcode == "Success"

    solves(200)
    gc.collect()
    before = _rss_bytes()
    solves(1000)
    gc.collect()
    grown = _rss_bytes() - before
    assert grown < 4 * 2**20, f"RSS grew by {grown / 2**20:.1f} MB over 1,000 solves"
