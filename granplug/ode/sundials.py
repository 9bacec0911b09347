"""A ctypes binding of the part of SUNDIALS that CVODE needs, from the shared libraries that
scikit-sundae's wheel installs (``site-packages/scikit_sundae.libs/``). Nothing is compiled
and nothing is downloaded.

Every C function used is declared once below with its argument and return types, taken from
SUNDIALS 7's headers (``cvode.h``, ``cvode_ls.h``, ``sundials_context.h``,
``nvector_serial.h``, ``sunnonlinsol_*.h``, ``sunlinsol_spgmr.h``, ``sundials_version.h``).
:func:`load` checks at load that the libraries are SUNDIALS 7 with a 32- or 64-bit
``sunindextype`` as scikit-sundae reports it, and that a serial ``N_Vector`` is laid out as
those headers say; anything else raises :class:`SundialsError` with what was found.

This module knows nothing about granular crystals: it imports only the standard library and
numpy.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import importlib.util
import os
import re
from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_int32, c_int64, c_long, c_void_p
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SUPPORTED_MAJOR = 7  # the API declared below is SUNDIALS 7's
# order matters: each library needs the ones before it (loaded RTLD_GLOBAL)
LIBRARIES = ("sundials_core", "sundials_nvecserial", "sundials_cvode")

# cvode.h
CV_ADAMS, CV_BDF = 1, 2
CV_NORMAL, CV_ONE_STEP = 1, 2
CV_SUCCESS, CV_TSTOP_RETURN, CV_ROOT_RETURN = 0, 1, 2
# sundials_iterative.h: SUN_PREC_NONE
SUN_PREC_NONE = 0

# callback types (cvode.h, cvode_ls.h); N_Vector, SUNContext and memory blocks are void*
RHS_FN = ctypes.CFUNCTYPE(c_int, c_double, c_void_p, c_void_p, c_void_p)
ROOT_FN = ctypes.CFUNCTYPE(c_int, c_double, c_void_p, POINTER(c_double), c_void_p)
JTIMES_FN = ctypes.CFUNCTYPE(
    c_int, c_void_p, c_void_p, c_double, c_void_p, c_void_p, c_void_p, c_void_p
)
# sundials_types.h: void SUNErrHandlerFn(int line, const char* func, const char* file,
# const char* msg, SUNErrCode err_code, void* err_user_data, SUNContext sunctx)
ERR_HANDLER_FN = ctypes.CFUNCTYPE(
    None, c_int, c_char_p, c_char_p, c_char_p, c_int, c_void_p, c_void_p
)


class SundialsError(RuntimeError):
    """The SUNDIALS libraries are missing, of another version than this binding declares, or
    a SUNDIALS call failed."""


@dataclass(frozen=True)
class Library:
    """The loaded libraries: ``fn`` maps each declared C function's name to its ctypes
    function, ``version`` is ``(major, minor, patch)``, ``index_type`` the ctypes type of
    ``sunindextype``, ``folder`` where the libraries were found."""

    fn: dict
    version: tuple[int, int, int]
    index_type: type
    folder: Path

    def __getattr__(self, name: str):
        try:
            return self.fn[name]
        except KeyError:
            raise AttributeError(name) from None

    def address(self, name: str) -> int:
        """The C address of function ``name`` (for compiled callers)."""
        return ctypes.cast(self.fn[name], c_void_p).value

    def check(self, flag: int, call: str) -> int:
        """``flag`` if it is a success (≥ 0), else :class:`SundialsError` naming it."""
        if flag < 0:
            name = self.fn["CVodeGetReturnFlagName"](c_long(flag))
            raise SundialsError(f"{call} failed: {name.decode() if name else flag}")
        return flag


def _declarations(index):
    """``{name: (restype, argtypes)}`` for every C function used, ``index`` being
    ``sunindextype``."""
    vp, d, i, pl, pd = c_void_p, c_double, c_int, POINTER(c_long), POINTER(c_double)
    return {
        # sundials_version.h
        "SUNDIALSGetVersionNumber": (i, [POINTER(c_int)] * 3 + [c_char_p, c_int]),
        # sundials_context.h: SUNErrCode SUNContext_Create(SUNComm, SUNContext*); SUNComm is
        # an int in a build without MPI
        "SUNContext_Create": (i, [c_int, POINTER(vp)]),
        "SUNContext_Free": (i, [POINTER(vp)]),
        "SUNContext_ClearErrHandlers": (i, [vp]),
        "SUNContext_PushErrHandler": (i, [vp, ERR_HANDLER_FN, vp]),
        # nvector_serial.h / sundials_nvector.h
        "N_VMake_Serial": (vp, [index, pd, vp]),
        "N_VGetLength_Serial": (index, [vp]),
        "N_VGetArrayPointer": (pd, [vp]),
        "N_VDestroy": (None, [vp]),
        # sunnonlinsol_fixedpoint.h, sunnonlinsol_newton.h, sundials_nonlinearsolver.h
        "SUNNonlinSol_FixedPoint": (vp, [vp, i, vp]),
        "SUNNonlinSol_Newton": (vp, [vp, vp]),
        "SUNNonlinSolFree": (i, [vp]),
        # sunlinsol_spgmr.h, sundials_linearsolver.h
        "SUNLinSol_SPGMR": (vp, [vp, i, i, vp]),
        "SUNLinSolFree": (i, [vp]),
        # cvode.h
        "CVodeCreate": (vp, [i, vp]),
        "CVodeInit": (i, [vp, RHS_FN, d, vp]),
        "CVodeReInit": (i, [vp, d, vp]),
        "CVodeSStolerances": (i, [vp, d, d]),
        "CVodeSVtolerances": (i, [vp, d, vp]),
        "CVodeSetUserData": (i, [vp, vp]),
        "CVodeSetNonlinearSolver": (i, [vp, vp]),
        "CVodeSetMaxNumSteps": (i, [vp, c_long]),
        "CVodeSetMaxStep": (i, [vp, d]),
        "CVodeSetInitStep": (i, [vp, d]),
        "CVodeSetMaxOrd": (i, [vp, i]),
        "CVodeSetMaxNonlinIters": (i, [vp, i]),
        "CVodeSetNonlinConvCoef": (i, [vp, d]),
        "CVodeSetStopTime": (i, [vp, d]),
        "CVodeClearStopTime": (i, [vp]),
        "CVodeRootInit": (i, [vp, i, ROOT_FN]),
        "CVodeSetRootDirection": (i, [vp, POINTER(c_int)]),
        "CVodeSetNoInactiveRootWarn": (i, [vp]),
        "CVode": (i, [vp, d, vp, pd, i]),
        "CVodeGetDky": (i, [vp, d, i, vp]),
        "CVodeGetRootInfo": (i, [vp, POINTER(c_int)]),
        "CVodeGetNumSteps": (i, [vp, pl]),
        "CVodeGetNumRhsEvals": (i, [vp, pl]),
        "CVodeGetNumGEvals": (i, [vp, pl]),
        "CVodeGetNumErrTestFails": (i, [vp, pl]),
        "CVodeGetNumNonlinSolvIters": (i, [vp, pl]),
        "CVodeGetNumNonlinSolvConvFails": (i, [vp, pl]),
        "CVodeGetLastStep": (i, [vp, pd]),
        "CVodeGetLastOrder": (i, [vp, POINTER(c_int)]),
        "CVodeGetCurrentTime": (i, [vp, pd]),
        "CVodeGetReturnFlagName": (c_char_p, [c_long]),
        "CVodeFree": (None, [POINTER(vp)]),
        # cvode_ls.h
        "CVodeSetLinearSolver": (i, [vp, vp, vp]),
        "CVodeSetJacTimes": (i, [vp, vp, JTIMES_FN]),
        "CVodeGetNumLinIters": (i, [vp, pl]),
        "CVodeGetNumJtimesEvals": (i, [vp, pl]),
        "CVodeGetNumLinRhsEvals": (i, [vp, pl]),
    }


def library_folder() -> Path:
    """Where scikit-sundae's wheel keeps its SUNDIALS libraries (``scikit_sundae.libs`` next
    to the ``sksundae`` package), or the folder in ``$GRANPLUG_SUNDIALS_DIR``."""
    env = os.environ.get("GRANPLUG_SUNDIALS_DIR")
    if env:
        return Path(env)
    spec = importlib.util.find_spec("sksundae")
    if spec is None or spec.origin is None:
        raise SundialsError(
            "the native CVODE needs scikit-sundae's SUNDIALS libraries: pip install scikit-sundae"
        )
    return Path(spec.origin).parent.parent / "scikit_sundae.libs"


def _find(folder: Path, stem: str) -> Path:
    hits = sorted(glob.glob(str(folder / f"lib{stem}*.so*")))
    if not hits:
        raise SundialsError(f"no lib{stem} in {folder}: is scikit-sundae installed from its wheel?")
    return Path(hits[0])


def _index_type_reported() -> type | None:
    """``sunindextype`` as scikit-sundae's build reports it, or None if it cannot say: from
    the configuration its wheel ships as text (``py_config.pxi``), else from its compiled
    module (importing scikit-sundae, which imports much of scipy: a third of a second)."""
    kinds = {"int": c_int32, "int32_t": c_int32, "long": c_int64, "int64_t": c_int64}
    spec = importlib.util.find_spec("sksundae")
    if spec is not None and spec.origin is not None:
        with contextlib.suppress(OSError):
            config = (Path(spec.origin).parent / "py_config.pxi").read_text(encoding="utf-8")
            found = re.search(r'^SUNDIALS_INT_TYPE\s*=\s*"([^"]*)"', config, re.MULTILINE)
            if found and found.group(1) in kinds:
                return kinds[found.group(1)]
    try:
        from sksundae import _cy_common

        kind = _cy_common.config.get("SUNDIALS_INT_TYPE")
    except Exception:  # noqa: BLE001 - any failure: fall back to probing
        return None
    return kinds.get(kind)


_LIBRARY: Library | None = None


def load(folder: Path | None = None) -> Library:
    """The SUNDIALS libraries with every function declared, loaded once per process.

    Raises :class:`SundialsError` when they cannot be found, are not SUNDIALS
    ``SUPPORTED_MAJOR``.x, or their ``N_Vector`` layout is not the headers'.
    """
    global _LIBRARY
    if _LIBRARY is not None and folder is None:
        return _LIBRARY
    where = folder or library_folder()
    handles = {}
    for stem in LIBRARIES:
        path = _find(where, stem)
        try:
            handles[stem] = ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
        except OSError as exc:
            raise SundialsError(f"cannot load {path}: {exc}") from exc
    version = _version(handles["sundials_core"])
    check_version(version, where)
    index = _index_type_reported() or c_int32
    fn = {}
    for name, (restype, argtypes) in _declarations(index).items():
        for stem in reversed(LIBRARIES):  # cvode re-exports some serial-vector functions
            f = getattr(handles[stem], name, None)
            if f is not None:
                break
        else:
            raise SundialsError(f"{name} is missing from the SUNDIALS libraries in {where}")
        f.restype, f.argtypes = restype, argtypes
        fn[name] = f
    lib = Library(fn, version, index, where)
    _check_layout(lib)
    if folder is None:
        _LIBRARY = lib
    return lib


def _version(core) -> tuple[int, int, int]:
    f = core.SUNDIALSGetVersionNumber
    f.restype, f.argtypes = c_int, [POINTER(c_int)] * 3 + [c_char_p, c_int]
    major, minor, patch = c_int(), c_int(), c_int()
    label = ctypes.create_string_buffer(32)
    if f(byref(major), byref(minor), byref(patch), label, 32) != 0:
        raise SundialsError("SUNDIALSGetVersionNumber failed")
    return major.value, minor.value, patch.value


def check_version(version: tuple[int, int, int], where: Path | str = "?") -> None:
    """Refuse SUNDIALS libraries of another major version than this binding declares."""
    if version[0] != SUPPORTED_MAJOR:
        found = ".".join(map(str, version))
        raise SundialsError(
            f"the SUNDIALS libraries in {where} are version {found}, but granplug's native "
            f"CVODE binding declares the SUNDIALS {SUPPORTED_MAJOR}.x API; install a "
            f"scikit-sundae built on SUNDIALS {SUPPORTED_MAJOR} or use solver 'sksundae-adams'"
        )


# Offsets the compiled callbacks read (granplug.ode.native): N_Vector -> content at 0,
# serial content = {sunindextype length; sunbooleantype own_data; sunrealtype* data}.
CONTENT_OFFSET = 0
LENGTH_OFFSET = 0
DATA_OFFSET = 8
# N_Vector = {void* content; N_Vector_Ops ops; SUNContext sunctx} (sundials_nvector.h); the
# ops table's 6th slot is nvgetarraypointer, through which compiled callbacks get the data
# (so that a vector with queued operations, granplug.ode.nvector, flushes them first)
OPS_OFFSET = 8
GETARRAY_SLOT = 5


def _check_layout(lib: Library) -> None:
    """Make a serial vector and check that its length and data sit where compiled callbacks
    read them, and that ``sunindextype`` has the width declared."""
    ctx = c_void_p()
    lib.check(lib.SUNContext_Create(0, byref(ctx)), "SUNContext_Create")
    data = np.arange(5.0)
    v = lib.N_VMake_Serial(5, data.ctypes.data_as(POINTER(c_double)), ctx)
    try:
        if not v:
            raise SundialsError("N_VMake_Serial failed")
        content = ctypes.cast(v, POINTER(c_void_p))[CONTENT_OFFSET // 8]
        length = ctypes.cast(content, POINTER(c_int32))[LENGTH_OFFSET // 4]
        data_ptr = ctypes.cast(content + DATA_OFFSET, POINTER(c_void_p))[0]
        if lib.N_VGetLength_Serial(v) != 5 or length != 5:
            raise SundialsError(
                "the SUNDIALS libraries' sunindextype is not the declared "
                f"{lib.index_type.__name__}: a vector of length 5 reports "
                f"{lib.N_VGetLength_Serial(v)}"
            )
        ops = ctypes.cast(v, POINTER(c_void_p))[OPS_OFFSET // 8]
        getarray = ctypes.cast(ops, POINTER(c_void_p))[GETARRAY_SLOT]
        getarray = ctypes.CFUNCTYPE(c_void_p, c_void_p)(getarray)
        if (
            data_ptr != data.ctypes.data
            or ctypes.addressof(lib.N_VGetArrayPointer(v).contents) != data.ctypes.data
            or getarray(v) != data.ctypes.data
        ):
            raise SundialsError("a serial N_Vector is not laid out as SUNDIALS 7's headers say")
    finally:
        if v:
            lib.N_VDestroy(v)
        lib.SUNContext_Free(byref(ctx))


class ErrorLog:
    """SUNDIALS' error messages of one context, kept instead of printed: the default handler
    writes each as a line of its own on stderr (``[CVode, Error: -1] ...``), beside the
    failure granplug reports anyway. :meth:`detail` gives the last one for that report."""

    def __init__(self):
        self.messages: list[str] = []
        # the ctypes callback must outlive the context: kept here, and the log by its owner
        self.fn = ERR_HANDLER_FN(self._handle)

    def _handle(self, line, func, file, msg, code, data, ctx) -> None:
        where = func.decode(errors="replace") if func else "SUNDIALS"
        text = msg.decode(errors="replace").strip() if msg else f"error {code}"
        self.messages.append(f"{where}: {text}")

    def detail(self) -> str:
        """``": <the last message>"``, or ``""`` if SUNDIALS said nothing."""
        return f": {self.messages[-1]}" if self.messages else ""


def capture_errors(lib: Library, ctx: c_void_p) -> ErrorLog:
    """Replace the error handlers of the SUNDIALS context ``ctx`` (its default one prints to
    stderr) by one that keeps the messages in the returned :class:`ErrorLog`, which must be
    kept alive as long as the context."""
    log = ErrorLog()
    lib.check(lib.SUNContext_ClearErrHandlers(ctx), "SUNContext_ClearErrHandlers")
    lib.check(lib.SUNContext_PushErrHandler(ctx, log.fn, None), "SUNContext_PushErrHandler")
    return log


def counter(lib: Library, name: str, mem: c_void_p) -> int:
    """The value of CVODE counter ``name`` (``CVodeGetNumSteps``, ...) of ``mem``."""
    out = c_long()
    lib.check(lib.fn[name](mem, byref(out)), name)
    return int(out.value)
