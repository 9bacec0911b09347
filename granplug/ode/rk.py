"""Native explicit Runge–Kutta and symplectic integrators: the problem's numba ``f``, the
method's steps, the saving of samples, the dense output and the root finding of the events
compiled together into one loop (:func:`rk_batch`, :func:`symplectic_batch`), as the native
CVODE's sample loop is (:func:`granplug.ode.native.sample_batch`).

- Adaptive explicit RK (:class:`RKStepper`) with an embedded error estimate, Hairer's error
  norm (root mean square of ``err_i / (atol_i + rtol·max(|y0_i|, |y1_i|))``) and a PI step-size
  controller (``h_new = h · safety · err^−(1/(q+1) − 0.75β) · err_prev^β``, q the embedded
  order, clipped to [0.2, 10]× and never growing right after a rejection).
- Fixed-step symplectic compositions of velocity Verlet (:class:`SymplecticStepper`) for a
  second-order problem ``u = [q, v]``, ``dq/dt = v``, ``dv/dt = a(q)``: the problem's ``f`` gives
  the accelerations (its last ``nq`` outputs), one call per Verlet substep.

Every method interpolates each step (the RK methods with their own continuous extension, the
symplectic ones with the cubic Hermite of the step's ends), so a saved sample inside a step is
the interpolant there: the steps never land on a sample (only on a stop time, a preset
callback's time or the end). Events: after each step the compiled conditions ``g(t, u, out,
p)`` are evaluated at its end; a component that changed sign in its direction is located on
the step's interpolant by the Illinois method to CVODE's time tolerance (100 ε max(|t|, |h|)),
the time returned the first past the crossing, as CVODE does.

The interpolants go into :class:`granplug.ode.dense.NordsieckHistory` for ``dense=True`` (the
coefficients of each step's polynomial in s = (t − t_end)/h ∈ [−1, 0]).

Every state-sized array the loops use is allocated once, when the stepper is made: nothing
per step or per sample (two event-sized scratch arrays per batch). The loops take ``f`` and
``g`` as first-class functions and the parameters as an address (:func:`compiled`,
:func:`erased`): one machine code, cached on disk, serves every problem, whatever its
parameters' type; only a small wrapper of ``f`` and one of ``g`` are compiled per problem.
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np

from . import tableaux
from .algorithm import EventFunction, StepResult
from .native import params_at, structref_address

GROW = 100  # the history is full: grow it and call again (as native.dense_batch)
ROOT, TSTOP, FAIL_SMALL, FAIL_STEPS, FAIL_NAN = 2, 1, -1, -2, -3
MESSAGES = {
    FAIL_SMALL: "the step size fell below the time's rounding (16 ε |t|): the error test "
    "cannot be met",
    FAIL_STEPS: "max_num_steps steps taken without reaching the next sample",
    FAIL_NAN: "the state became non-finite",
}

# the stepper's scalar state (a float64 array) and counters (an int64 array)
T_LO, T_HI, H_NEXT, ERR_OLD, T_CHK, HAVE, COEF, FSAL_OK, T_RET, REJECTED = range(10)
NFEV, STEPS, NREJECT, NGEV = range(4)


@nb.njit(nogil=True, cache=True)
def _no_events(t, u, out, p):  # pragma: no cover - compiled
    pass


@nb.njit(nogil=True, cache=True)
def _horner(coef, deg, x, out):
    """out = Σ_j coef[j] x^j, by Horner's rule one contiguous pass per power."""
    n = out.shape[0]
    for a in range(n):
        out[a] = coef[deg, a]
    for j in range(deg - 1, -1, -1):
        row = coef[j]
        for a in range(n):
            out[a] = out[a] * x + row[a]


@nb.njit(nogil=True, cache=True)
def _crossed(ga, gb, d):
    """Whether a condition went from ``ga`` to ``gb`` across zero in direction ``d``."""
    if d < 0:
        return ga > 0.0 and gb <= 0.0
    if d > 0:
        return ga < 0.0 and gb >= 0.0
    return (ga > 0.0 and gb <= 0.0) or (ga < 0.0 and gb >= 0.0)


@nb.njit(nogil=True, cache=True)
def _any_crossed(ga, gb, dirs):
    for comp in range(ga.shape[0]):
        if _crossed(ga[comp], gb[comp], dirs[comp]):
            return True
    return False


@nb.njit(nogil=True, cache=True)
def _find_root(g, p, coef, deg, t_hi, h, ta, ga, gb, dirs, ybuf, gbuf, cnt):
    """The earliest crossing in (ta, t_hi] of a condition from ``ga`` (at ta) to ``gb`` (at
    t_hi), on the step's interpolant: ``(found, t)``; then ``ybuf`` holds the state and
    ``gbuf`` the conditions at t (the first time found past the crossing)."""
    m = ga.shape[0]
    best = np.inf
    ttol = 100.0 * 2.220446049250313e-16 * max(abs(t_hi), abs(h))
    for comp in range(m):
        if not _crossed(ga[comp], gb[comp], dirs[comp]):
            continue
        lo, hi = ta, t_hi
        glo, ghi = ga[comp], gb[comp]
        side = 0
        for _ in range(200):
            if hi - lo <= ttol:
                break
            tm = hi - ghi * (hi - lo) / (ghi - glo)
            # keep the trial strictly inside, away from the ends
            guard = 0.1 * ttol
            if not (tm > lo + guard and tm < hi - guard):
                tm = 0.5 * (lo + hi)
            _horner(coef, deg, (tm - t_hi) / h, ybuf)
            g(tm, ybuf, gbuf, p)
            cnt[NGEV] += 1
            gm = gbuf[comp]
            if _crossed(glo, gm, dirs[comp]) or (gm == 0.0):
                hi, ghi = tm, gm
                if side == -1:
                    glo *= 0.5  # Illinois: the end kept twice in a row counts half
                side = -1
            else:
                lo, glo = tm, gm
                if side == 1:
                    ghi *= 0.5
                side = 1
        if hi < best:
            best = hi
    if best == np.inf:
        return False, 0.0
    _horner(coef, deg, (best - t_hi) / h, ybuf)
    g(best, ybuf, gbuf, p)
    cnt[NGEV] += 1
    return True, best


@nb.njit(nogil=True, cache=True)
def _combine(out, base, h, w, m, k):
    """out = base + h Σ_{j < m} w_j k_j, one contiguous pass per nonzero weight (SIMD)."""
    n = out.shape[0]
    if out is not base:
        for a in range(n):
            out[a] = base[a]
    for j in range(m):
        c = h * w[j]
        if c != 0.0:
            row = k[j]
            for a in range(n):
                out[a] += c * row[a]


@nb.njit(nogil=True, cache=True)
def _norm(err, y0, y1, rtol, atol):
    s = 0.0
    n = err.shape[0]
    for a in range(n):
        sc = atol[a] + rtol * max(abs(y0[a]), abs(y1[a]))
        e = err[a] / sc
        s += e * e
    return np.sqrt(s / n)


STEP = -100  # _deliver's flag: no sample or event left in the step, the loop steps on


@nb.njit(nogil=True, cache=True)
def _check_events(g, p, y, st, cnt, gb, gtmp, dirs):
    """The conditions at the end ``st[T_HI]`` of the step, into ``gtmp``, unless there are none
    or they were checked there already: -1 (not evaluated), 0 (no sign change since ``gb``) or
    1 (a change: the step's interpolant is needed to locate it)."""
    if gb.shape[0] == 0 or st[T_CHK] >= st[T_HI]:
        return -1
    g(st[T_HI], y, gtmp, p)
    cnt[NGEV] += 1
    return 1 if _any_crossed(gb, gtmp, dirs) else 0


@nb.njit(nogil=True, cache=True)
def _needs_coef(st, checked, times, i, stop):
    """Whether the step's interpolant (not yet computed) is needed: to locate a crossing, or
    for a sample inside the step."""
    return st[COEF] == 0 and (checked > 0 or (i < stop and times[i] <= st[T_HI]))


@nb.njit(nogil=True, cache=True)
def _deliver(g, p, y, coef, deg, st, cnt, gb, gtmp, gbuf, gstart, dirs, ybuf, checked, times,
             i, stop, tstop, kk, out_t, out_u):  # fmt: skip
    """What the last step ``(st[T_LO], st[T_HI]]`` (its interpolant ``coef`` computed when
    :func:`_needs_coef` said so) gives the batch: the earliest crossing located if
    :func:`_check_events` found one, the samples before it (or up to the step's end) into
    ``out_t``/``out_u``. Returns ``(kk, i, flag)``: the samples written and the next sample's
    index, and the batch's return flag (ROOT, 0 for the last sample, TSTOP) or STEP to step
    on. Shared by :func:`rk_batch` and :func:`symplectic_batch`."""
    t_hi = st[T_HI]
    h = t_hi - st[T_LO]
    root = False
    troot = t_hi
    if checked > 0:
        root, troot = _find_root(
            g, p, coef, deg, t_hi, h, st[T_CHK], gb, gtmp, dirs, ybuf, gbuf, cnt
        )
    if checked >= 0 and not root:
        st[T_CHK] = t_hi
        gb[:] = gtmp
    while i < stop and (times[i] < troot if root else times[i] <= t_hi):
        if times[i] == t_hi:
            out_u[kk, :] = y
        else:
            _horner(coef, deg, (times[i] - t_hi) / h, out_u[kk])
        out_t[kk] = times[i]
        st[T_RET] = times[i]
        kk += 1
        i += 1
    if root:
        st[T_CHK] = troot
        gstart[:] = gb
        gb[:] = gbuf
        st[T_RET] = troot
        return kk, i, ROOT
    if i >= stop:
        return kk, i, 0
    if t_hi >= tstop:
        st[T_RET] = t_hi
        return kk, i, TSTOP
    return kk, i, STEP


@nb.njit(nogil=True, cache=True)
def _rk_coef(f, p, y, y0, tmp, k, t, h, a_m, c_v, s, dmat, nz, coef, cnt):
    """The interpolant of the step from ``(t, y0)`` to ``y`` as powers of s: coef[0] = y1,
    coef[j] = h Σ_i D[i, j] k_i, after computing the interpolant's own stages (from s on)."""
    for si in range(s, k.shape[0]):
        _combine(tmp, y0, h, a_m[si], si, k)
        f(t + c_v[si] * h, tmp, k[si], p)
        cnt[NFEV] += 1
    n = y.shape[0]
    deg = coef.shape[0] - 1
    for a in range(n):
        coef[0, a] = y[a]
    for j in range(1, deg + 1):
        out = coef[j]
        for a in range(n):
            out[a] = 0.0
        for q in range(nz[j, 0], nz[j, 1]):
            c = h * dmat[q, j]
            if c != 0.0:
                row = k[q]
                for a in range(n):
                    out[a] += c * row[a]


def rk_batch(f, g, p, tab, rtol, atol, ctl, y, work, coef, st, cnt, gb, gstart, dirs, times, start,
             stop, tstop, out_t, out_u, hist, dense):  # fmt: skip
    """Samples at ``times[start:stop]`` into ``out_t`` and the rows of ``out_u``, stepping an
    explicit RK method (``tab`` = (a, b, btilde, c, D, nz, fsal, stages)) from the state
    ``(st[T_HI], y)``. Returns ``(k, flag)``: samples written and 0 (the last sample), 1
    (``tstop`` reached), 2 (an event: the last row of ``work`` holds the state at
    ``st[T_RET]``), GROW (the dense history is full), or a failure (< 0)."""
    a_m, b_v, bt_v, c_v, dmat, nz, fsal, s = tab
    safety, qmin, qmax, beta, expo, hmax, max_steps, first = ctl
    big = b_v.shape[0]  # the step's s stages and the interpolant's own after them
    n = y.shape[0]
    deg = coef.shape[0] - 1
    m = gb.shape[0]
    k = work[:big]
    y0 = work[big]
    tmp = work[big + 1]
    ybuf = work[big + 2]
    gbuf = np.empty(0)  # replaced below when there are events
    gtmp = np.empty(0)
    if m > 0:
        gbuf = np.empty(m)
        gtmp = np.empty(m)
    h_end, h_h, h_q, h_off, h_z, counts = hist
    kk = 0
    i = start
    since = 0
    while True:
        if st[HAVE] > 0:
            checked = _check_events(g, p, y, st, cnt, gb, gtmp, dirs)
            if _needs_coef(st, checked, times, i, stop):  # the interpolant only when needed
                t_hi = st[T_HI]
                h = t_hi - st[T_LO]
                _rk_coef(f, p, y, y0, tmp, k, t_hi - h, h, a_m, c_v, s, dmat, nz, coef, cnt)
                st[COEF] = 1
            written = kk
            kk, i, flag = _deliver(
                g, p, y, coef, deg, st, cnt, gb, gtmp, gbuf, gstart, dirs, ybuf, checked,
                times, i, stop, tstop, kk, out_t, out_u,
            )  # fmt: skip
            if kk > written:
                since = 0
            if flag != STEP:
                return kk, flag
        # --- one step from (st[T_HI], y) -----------------------------------------------------
        if dense and (counts[0] >= h_end.shape[0] or counts[1] + deg + 1 > h_z.shape[0]):
            return kk, GROW
        if since >= max_steps:
            return kk, FAIL_STEPS
        t = st[T_HI]
        if st[FSAL_OK] > 0:
            k[0, :] = k[s - 1]
        else:
            f(t, y, k[0], p)
            cnt[NFEV] += 1
            st[FSAL_OK] = 1.0 if fsal else 0.0
        h = st[H_NEXT]
        if h <= 0.0 and first > 0.0:
            h = first
        elif h <= 0.0:
            h = _initial_step(f, p, t, y, k, tmp, ybuf, tstop, rtol, atol, expo, cnt)
        if hmax > 0.0 and h > hmax:
            h = hmax
        y0[:] = y
        rejected = False
        while True:
            landing = False
            if t + h >= tstop or tstop - (t + h) < 0.01 * h:
                h = tstop - t
                landing = True
            for si in range(1, s):
                if fsal and si == s - 1:
                    break
                _combine(tmp, y0, h, a_m[si], si, k)
                f(t + c_v[si] * h, tmp, k[si], p)
                cnt[NFEV] += 1
            # the new state, and for an FSAL method the last stage at it
            _combine(tmp, y0, h, b_v, s, k)
            if fsal:
                f(t + h, tmp, k[s - 1], p)
                cnt[NFEV] += 1
            ybuf[:] = 0.0
            _combine(ybuf, ybuf, h, bt_v, s, k)
            err = _norm(ybuf, y0, tmp, rtol, atol)
            if err <= 1.0:
                break
            cnt[NREJECT] += 1
            rejected = True
            if not np.isfinite(err):
                h *= 0.2
            else:
                h *= max(qmin, safety * err ** (-1.0 / (expo + 1.0)))
            if abs(h) < 16.0 * 2.220446049250313e-16 * max(abs(t), 1e-300):
                y[:] = y0
                st[T_RET] = t
                st[FSAL_OK] = 0.0
                return kk, FAIL_SMALL
        cnt[STEPS] += 1
        since += 1
        t_new = tstop if landing else t + h
        # PI control of the next step (Hairer & Wanner's, β the memory of the last error)
        e = max(err, 1e-4)
        fac = e ** (1.0 / (expo + 1.0) - 0.75 * beta) / st[ERR_OLD] ** beta
        fac = min(1.0 / qmin, max(1.0 / qmax, fac / safety))
        h_new = h / fac
        if rejected and h_new > h:
            h_new = h
        st[ERR_OLD] = e
        if not landing or h_new < st[H_NEXT] or st[H_NEXT] <= 0.0:
            st[H_NEXT] = h_new
        y[:] = tmp
        for a in range(n):
            if not np.isfinite(y[a]):
                st[T_RET] = t_new
                return kk, FAIL_NAN
        st[T_LO] = t
        st[T_HI] = t_new
        st[HAVE] = 1.0
        st[COEF] = 0.0
        if not fsal:
            st[FSAL_OK] = 0.0
        if dense:
            _rk_coef(f, p, y, y0, tmp, k, t, t_new - t, a_m, c_v, s, dmat, nz, coef, cnt)
            st[COEF] = 1.0
            _keep(coef, t_new, t_new - t, hist)


@nb.njit(nogil=True, cache=True)
def _keep(coef, t_end, h, hist):
    h_end, h_h, h_q, h_off, h_z, counts = hist
    deg = coef.shape[0] - 1
    sidx, r = counts[0], counts[1]
    h_end[sidx], h_h[sidx], h_q[sidx], h_off[sidx] = t_end, h, deg, r
    for j in range(deg + 1):
        h_z[r + j, :] = coef[j]
    counts[0] = sidx + 1
    counts[1] = r + deg + 1


@nb.njit(nogil=True, cache=True)
def _initial_step(f, p, t, y, k, tmp, scratch, tstop, rtol, atol, expo, cnt):
    """Hairer, Nørsett & Wanner's starting step (one extra RHS call): k[0] holds f(t, y)."""
    n = y.shape[0]
    d0 = 0.0
    d1 = 0.0
    for a in range(n):
        sc = atol[a] + rtol * abs(y[a])
        d0 += (y[a] / sc) ** 2
        d1 += (k[0, a] / sc) ** 2
    d0 = np.sqrt(d0 / n)
    d1 = np.sqrt(d1 / n)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, tstop - t)
    for a in range(n):
        tmp[a] = y[a] + h0 * k[0, a]
    f(t + h0, tmp, scratch, p)
    cnt[NFEV] += 1
    d2 = 0.0
    for a in range(n):
        sc = atol[a] + rtol * abs(y[a])
        d2 += ((scratch[a] - k[0, a]) / sc) ** 2
    d2 = np.sqrt(d2 / n) / h0
    big = max(d1, d2)
    if big <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / big) ** (1.0 / (expo + 2.0))
    return min(100.0 * h0, h1, tstop - t)


@nb.njit(nogil=True, cache=True)
def _hermite_coef(y0, f0, y1, f1, h, coef):
    """The cubic Hermite of a step's ends in s ∈ [−1, 0]: P(0) = y1, P'(0) = h f1,
    P(−1) = y0, P'(−1) = h f0."""
    for a in range(y0.shape[0]):
        aa = y0[a] - y1[a] + h * f1[a]
        bb = h * (f0[a] - f1[a])
        coef[0, a] = y1[a]
        coef[1, a] = h * f1[a]
        coef[2, a] = 3.0 * aa + bb
        coef[3, a] = bb + 2.0 * aa


def symplectic_batch(f, g, p, weights, dt, nq, y, work, coef, st, cnt, gb, gstart, dirs, times,
                     start, stop, tstop, out_t, out_u, hist, dense):  # fmt: skip
    """As :func:`rk_batch`, for a composition of velocity Verlet steps of ``weights`` × ``dt``
    on ``y = [q, v]`` (``nq`` coordinates), the accelerations the last ``nq`` outputs of ``f``
    (the first ``nq`` being v). ``work`` rows: f at the step's start, f at its end, the
    start's state, the interpolated state."""
    n = y.shape[0]
    deg = 3
    m = gb.shape[0]
    f0 = work[0]
    f1 = work[1]
    y0 = work[2]
    ybuf = work[3]
    gbuf = np.empty(0)
    gtmp = np.empty(0)
    if m > 0:
        gbuf = np.empty(m)
        gtmp = np.empty(m)
    h_end, h_h, h_q, h_off, h_z, counts = hist
    nw = weights.shape[0]
    kk = 0
    i = start
    while True:
        if st[HAVE] > 0:
            checked = _check_events(g, p, y, st, cnt, gb, gtmp, dirs)
            if _needs_coef(st, checked, times, i, stop):
                _hermite_coef(y0, f0, y, f1, st[T_HI] - st[T_LO], coef)
                st[COEF] = 1
            kk, i, flag = _deliver(
                g, p, y, coef, deg, st, cnt, gb, gtmp, gbuf, gstart, dirs, ybuf, checked,
                times, i, stop, tstop, kk, out_t, out_u,
            )  # fmt: skip
            if flag != STEP:
                return kk, flag
        if dense and (counts[0] >= h_end.shape[0] or counts[1] + deg + 1 > h_z.shape[0]):
            return kk, GROW
        t = st[T_HI]
        if st[FSAL_OK] > 0:
            f0[:] = f1
        else:
            f(t, y, f0, p)
            cnt[NFEV] += 1
            st[FSAL_OK] = 1.0
        h = dt
        landing = False
        if t + h >= tstop or tstop - (t + h) < 1e-6 * h:  # rounding of the sum of the steps
            h = tstop - t
            landing = True
        y0[:] = y
        # the accelerations at the step's start are f0's last nq outputs
        f1[:] = f0
        tc = t
        for w in range(nw):
            hw = weights[w] * h
            for a in range(nq):
                y[nq + a] += 0.5 * hw * f1[nq + a]
            for a in range(nq):
                y[a] += hw * y[nq + a]
            tc += hw
            f(tc, y, f1, p)
            cnt[NFEV] += 1
            for a in range(nq):
                y[nq + a] += 0.5 * hw * f1[nq + a]
        # f1 was evaluated before the last half kick: its first nq outputs are the velocities
        # then; the step's end slope is [v1, a(q1)]
        for a in range(nq):
            f1[a] = y[nq + a]
        for a in range(n):
            if not np.isfinite(y[a]):
                st[T_RET] = t
                return kk, FAIL_NAN
        cnt[STEPS] += 1
        t_new = tstop if landing else t + h
        st[T_LO] = t
        st[T_HI] = t_new
        st[HAVE] = 1.0
        st[COEF] = 0.0
        if dense:
            _hermite_coef(y0, f0, y, f1, t_new - t, coef)
            st[COEF] = 1.0
            _keep(coef, t_new, t_new - t, hist)


_COMPILED: dict = {}
_ERASED: dict = {}


def erased(fn, ref_type, boxed: bool):
    """``fn(t, u, out, p)`` as ``fn(t, u, out, address)``: ``p`` read from the address of
    the StructRef of numba type ``ref_type`` (:func:`granplug.ode.native.structref_address`),
    or, if ``boxed``, the parameters held in that :class:`granplug.ode.boxed.Box`. Compiled in
    memory once per process per function and type (a call and a read of the address: the
    loops see the same numbers)."""
    key = (fn, ref_type, boxed)
    wrapper = _ERASED.get(key)
    if wrapper is None:
        ty = ref_type  # a numba type as a global: typed TypeRef(ty) in the wrapper
        if boxed:
            from .boxed import _get_p

            def wrapper(t, u, out, address):  # pragma: no cover - compiled
                fn(t, u, out, _get_p(params_at(address, ty)))

        else:

            def wrapper(t, u, out, address):  # pragma: no cover - compiled
                fn(t, u, out, params_at(address, ty))

        wrapper = _ERASED[key] = nb.njit(nogil=True)(wrapper)
    return wrapper


def compiled(loop, args: tuple):
    """``loop`` (:func:`rk_batch` or :func:`symplectic_batch`) compiled for ``args``, its
    first two (the problem's ``f`` and the event conditions ``g``) typed as first-class
    functions ``(float64, float64[::1], float64[::1], p) -> none`` of the parameters' type
    (an int64 address, see :func:`erased`): one machine code for every problem, cached on
    disk, the functions called through their addresses (each compiled for that signature on
    first use)."""
    types_ = [nb.typeof(a) for a in args[2:]]
    key = (loop, tuple(types_))
    fn = _COMPILED.get(key)
    if fn is None:
        arr = nb.types.float64[::1]
        ftype = nb.types.FunctionType(nb.types.none(nb.types.float64, arr, arr, types_[0]))
        sig = (ftype, ftype, *types_)
        fn = _COMPILED[key] = nb.njit(sig, nogil=True, cache=True)(loop)
    return fn


# --- the steppers ---------------------------------------------------------------------------
class _NativeStepper:
    """What the RK and symplectic steppers share: the compiled problem, the state arrays,
    the events, the dense history, and the Stepper protocol around a compiled batch."""

    rows = 0  # work rows (the last: the state at an event)
    deg = 0  # the interpolant's degree
    batches = True  # advance_batch runs with no Python at all

    def __init__(self, prob: Any, events: EventFunction | None):
        f = prob.f.f
        self.p = prob.f.packed(prob.p)
        if not _is_dispatcher(f):
            raise ValueError(
                f"solver {self.name} runs the problem's f compiled in its own loop: f must be "
                "a numba function f(t, u, du, p) (use cvode-adams or a scipy-* solver for a "
                "Python right-hand side)"
            )
        try:
            nb.typeof(self.p)
        except ValueError:
            raise ValueError(
                f"solver {self.name}: the problem's (packed) parameters must be an object "
                f"numba can type, got {type(self.p).__name__}"
            ) from None
        self.f = f
        n = self.n = prob.u0.size
        # The loops take the parameters as an address: the StructRef itself (granplug's
        # KernelData) or a Box holding them, kept alive here for as long as the loops run.
        # Parameters a Box cannot hold go in as they are (loops compiled for their type).
        self._erasure = self._ref = None
        self._f, self._address = f, self.p
        try:
            ty = nb.typeof(self.p)
            boxed = not isinstance(ty, nb.types.StructRef)
            if boxed:
                from .boxed import box

                ref = box(self.p, np.zeros(2 + 2 * n))
                ty = nb.typeof(ref)
            else:
                ref = self.p
            address = int(structref_address(ref))
        except (nb.core.errors.NumbaError, TypeError, ValueError):
            pass
        else:
            self._erasure, self._ref, self._address = (ty, boxed), ref, address
            self._f = erased(f, ty, boxed)
        self.y = np.array(prob.u0, dtype=float)
        self.work = np.zeros((self.rows, n))
        self.coef = np.zeros((self.deg + 1, n))
        self.st = np.zeros(10)
        self.st[ERR_OLD] = 1e-4
        self.cnt = np.zeros(4, dtype=np.int64)
        self.restarts = -1
        self.events = events
        if events is not None:
            native = events.native
            g = getattr(native, "g", None) if native is not None else None
            if g is None or not _is_dispatcher(g):
                raise ValueError(
                    f"solver {self.name} locates events with their compiled conditions: the "
                    "event callback needs a native Condition with a numba g(t, u, out, p) "
                    "(granplug's freezing walls have one); use cvode-adams for Python "
                    "conditions"
                )
            self.g = g
            self._g = erased(g, *self._erasure) if self._erasure is not None else g
            m = events.n
        else:
            self.g = self._g = _no_events
            m = 0
        self.gb = np.zeros(m)  # the conditions where the events are checked up to
        self.gstart = np.zeros(m)  # ... and at the start of an event's interval
        self.dirs = np.asarray(events.directions if m else (), dtype=np.int64)
        self.history = None
        self._no_times = np.zeros(0)
        self._no_rows = np.zeros((0, n))
        self._no_history = (
            np.zeros(0),
            np.zeros(0),
            np.zeros(0, dtype=np.int32),
            np.zeros(0, dtype=np.int64),
            np.zeros((0, n)),
            np.zeros(2, dtype=np.int64),
        )

    def reset(self, t: float, u: np.ndarray) -> None:
        """(Re)start at ``(t, u)``: the next step starts there, with a fresh first stage."""
        self.y[:] = u
        st = self.st
        st[T_LO] = st[T_HI] = st[T_CHK] = st[T_RET] = float(t)
        st[HAVE] = st[COEF] = st[FSAL_OK] = 0.0
        self.restarts += 1
        if self.events is not None:
            self.g(float(t), self.y, self.gb, self.p)
            self.cnt[NGEV] += 1
        if self.history is not None:
            self.history.new_segment(t)

    def keep_dense(self) -> None:
        """Keep every step's interpolant (:class:`granplug.ode.dense.NordsieckHistory`)."""
        from .dense import NordsieckHistory

        self.history = NordsieckHistory(self.n)

    def dense_output(self):
        if self.history is not None:
            self.history.trim()
        return self.history

    def _call(self, times, start, stop, tstop, out_t, out_u) -> tuple[int, int]:
        done = 0
        while True:
            hist = self.history.arrays() if self.history is not None else self._no_history
            k, flag = self._batch(
                times, start + done, stop, float(tstop), out_t[done:], out_u[done:], hist
            )
            done += k
            if flag != GROW:
                return done, flag
            self.history.grow()

    def advance_batch(self, times, start, stop, tstop, out_t, out_u):
        """Samples at ``times[start:stop]`` (none past ``tstop``) in one compiled loop."""
        k, flag = self._call(times, start, stop, tstop, out_t, out_u)
        return k, self._result(flag, out_u[k - 1] if k else None)

    def advance(self, tout: float, tstop: float) -> StepResult:
        out = np.empty((1, self.n))
        k, flag = self._call(np.array([float(tout)]), 0, 1, tstop, np.empty(1), out)
        return self._result(flag, out[0] if k else None)

    def step(self, tstop: float) -> StepResult:
        """One step of the method from where it stands, not passing ``tstop`` (s): "ok" at
        the step's end (exactly ``tstop`` where it lands there), "root" at an event inside it
        (located on its interpolant), or "fail". For :func:`granplug.ode.init` and step-wise
        saving (``save_everystep``, a ``DiscreteCallback``); saved times are then stop times
        that the steps land on."""
        # the last step's events and samples were handled by the call that took it: from
        # its end, one new step (the compiled loop returns once it has checked its events)
        self.st[HAVE] = 0.0
        k, flag = self._call(self._no_times, 0, 0, float(tstop), self._no_times, self._no_rows)
        if flag == 0:
            return StepResult(float(self.st[T_HI]), self.y, "ok")
        return self._result(flag, None)

    def _result(self, flag: int, last) -> StepResult:
        t = float(self.st[T_RET])
        if flag < 0:
            return StepResult(t, self.y, "fail", message=f"{self.name}: {MESSAGES[flag]}")
        if flag == ROOT:
            roots = tuple(
                c
                for c in range(len(self.dirs))
                if _crossed_py(self.gstart[c], self.gb[c], int(self.dirs[c]))
            )
            return StepResult(t, self.work[self.rows - 1], "root", roots)
        if flag == TSTOP or last is None:
            return StepResult(t, self.y, "ok")
        return StepResult(t, last, "ok")

    def stats(self) -> dict:
        """``nfev`` RHS evaluations, ``steps`` accepted, ``netf`` rejected, ``ngev`` event
        condition evaluations, ``restarts``."""
        c = self.cnt
        return {
            "nfev": int(c[NFEV]),
            "steps": int(c[STEPS]),
            "netf": int(c[NREJECT]),
            "ngev": int(c[NGEV]),
            "restarts": max(self.restarts, 0),
            "python_callbacks": 0,
        }


class RKStepper(_NativeStepper):
    """An adaptive explicit RK method of :mod:`granplug.ode.tableaux` on a compiled problem.
    ``safety``, ``qmin``, ``qmax`` and ``beta`` are the step-size controller's (see the
    module's notes); ``max_step`` 0 is unbounded (s); ``max_num_steps`` the steps allowed
    between two saved samples; ``first_step`` the first step tried (s; 0: Hairer's
    estimate, one RHS call)."""

    def __init__(self, prob, *, rtol, atol, events, method="tsit5", safety=0.9, qmin=0.2,
                 qmax=10.0, beta=0.04, max_step=0.0, max_num_steps=1_000_000,
                 first_step=0.0):  # fmt: skip
        self.name = method
        tab = self.tableau = tableaux.tableau(method)
        self.rows = len(tab.b) + 3
        self.deg = tab.degree
        super().__init__(prob, events)
        d = tab.interpolant_at_end()
        nz = np.zeros((d.shape[1], 2), dtype=np.int64)  # each power's nonzero stage range
        for j in range(d.shape[1]):
            rows = np.flatnonzero(d[:, j])
            nz[j] = (rows.min(), rows.max() + 1) if rows.size else (0, 0)
        self._tab = (
            np.ascontiguousarray(tab.a),
            tab.b.copy(),
            tab.btilde.copy(),
            tab.c.copy(),
            np.ascontiguousarray(d),
            nz,
            bool(tab.fsal),
            int(tab.stages),
        )
        self.rtol = float(rtol)
        a = np.asarray(atol, dtype=float)
        self.atol = np.full(self.n, float(a)) if a.ndim == 0 else np.array(a, dtype=float)
        if self.atol.shape != (self.n,):
            raise ValueError(f"atol must be a scalar or have {self.n} values")
        self._ctl = (
            float(safety),
            float(qmin),
            float(qmax),
            float(beta),
            float(tab.embedded),
            float(max_step),
            int(max_num_steps),
            float(first_step),
        )

    def _batch(self, times, start, stop, tstop, out_t, out_u, hist):
        args = (
            self._f, self._g, self._address, self._tab, self.rtol, self.atol, self._ctl, self.y,
            self.work, self.coef, self.st, self.cnt, self.gb, self.gstart, self.dirs, times,
            start, stop, tstop, out_t, out_u, hist, self.history is not None,
        )  # fmt: skip
        return compiled(rk_batch, args)(*args)


class SymplecticStepper(_NativeStepper):
    """A fixed-step composition of velocity Verlet (``method`` "verlet" or "symplectic4") of
    step ``dt`` (s) on a second-order problem ``u = [q, dq/dt]`` of ``nq`` coordinates (0:
    from ``prob.f.second_order(p)``, which also says whether the accelerations depend on the
    velocities: such a problem is refused)."""

    rows = 4
    deg = 3

    def __init__(self, prob, *, events, method="verlet", dt=0.0, nq=0):
        self.name = method
        self.weights = {"verlet": tableaux.VERLET, "symplectic4": tableaux.YOSHIDA4}[method]
        if not dt > 0:
            raise ValueError(f"solver {method} takes a fixed step: give dt > 0 (s)")
        self.dt = float(dt)
        super().__init__(prob, events)
        nq = int(nq)
        if nq <= 0:
            second = getattr(prob.f, "second_order", None)
            if second is None:
                raise ValueError(
                    f"solver {method} needs a second-order problem u = [q, dq/dt]: give nq "
                    "(the number of coordinates) or a problem whose f says it "
                    "(f.second_order(p) -> (nq, velocity_dependent))"
                )
            nq, velocity_dependent = second(prob.p)
            if velocity_dependent:
                raise ValueError(
                    f"solver {method} integrates dv/dt = a(q) only, and this problem's "
                    "accelerations depend on the velocities (a dissipative or friction law, "
                    "whose state also holds the work done): use tsit5, cvode-adams or another "
                    "general method"
                )
        if 2 * nq != self.n:
            raise ValueError(
                f"solver {method}: the state must be [q, dq/dt] with {nq} coordinates each "
                f"(length {2 * nq}), got length {self.n}"
            )
        self.nq = int(nq)

    def _batch(self, times, start, stop, tstop, out_t, out_u, hist):
        args = (
            self._f, self._g, self._address, self.weights, self.dt, self.nq, self.y, self.work,
            self.coef, self.st, self.cnt, self.gb, self.gstart, self.dirs, times, start, stop,
            tstop, out_t, out_u, hist, self.history is not None,
        )  # fmt: skip
        return compiled(symplectic_batch, args)(*args)


def _crossed_py(ga: float, gb: float, d: int) -> bool:
    if d < 0:
        return ga > 0.0 and gb <= 0.0
    if d > 0:
        return ga < 0.0 and gb >= 0.0
    return (ga > 0.0 and gb <= 0.0) or (ga < 0.0 and gb >= 0.0)


def _is_dispatcher(f: Any) -> bool:
    from numba.core.registry import CPUDispatcher

    return isinstance(f, CPUDispatcher)
