"""The compiled hot path: numba's ``njit`` with an on-disk cache, and MuJoCo's ``mj_step`` callable
from compiled code.

One implementation: the circuit, the drive, the plant step and the compiled controllers are plain
Python functions decorated with :func:`njit`. With ``NUMBA_DISABLE_JIT=1`` numba leaves them as
they are and the same code runs as Python (the suite runs a case both ways and compares).
Two things keep the compiled step near MuJoCo's own cost: the step's functions that take the
coefficient tuples are inlined into the closed loop (:func:`njit_inline`), and the loop's arrays
are borrowed views that numba does not reference-count (:func:`borrowed`).

``mj_step`` is MuJoCo's C function from the shared library next to the bindings: compiled code
calls it by name (numba ``ExternalFunction``, resolved when the code is linked, so the compiled
code can be cached on disk); plain Python calls it through ctypes. Both take the raw
``mjModel*`` and ``mjData*`` addresses (``MjModel._address``, ``MjData._address``); the Python
objects must stay alive while they are used.

The on-disk cache is keyed by the package's own sources: numba checks only the file a compiled
function is defined in, so a changed plant step (twin/physics/coupling.py) would otherwise be read
back inlined in a cached closed loop (twin/simulation/runner.py) that did not change. The cache
therefore lives in a folder named by a hash of every twin/**/*.py file and the MuJoCo and numba
versions (``$NUMBA_CACHE_DIR``, else
``$XDG_CACHE_HOME/ddh-twin``, else ``~/.cache/ddh-twin``, then ``numba-<hash>``); any edit of the
package compiles afresh once.
"""

from __future__ import annotations

import ctypes
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

#: True when NUMBA_DISABLE_JIT=1: the decorated functions run as plain Python.
DISABLED = bool(numba.config.DISABLE_JIT)  # type: ignore[attr-defined]


def _cache_dir() -> Path:
    """The compiled-code cache of this exact source tree (module doc)."""
    import hashlib
    digest = hashlib.sha256()
    here = Path(__file__).resolve().parent.parent        # the package twin/
    # the libraries the compiled code binds to: another MuJoCo or numba compiles afresh
    digest.update(f"mujoco {mujoco.__version__} numba {numba.__version__}".encode())
    for f in sorted(here.rglob("*.py")):
        digest.update(f.relative_to(here).as_posix().encode())
        digest.update(f.read_bytes())
    base = os.environ.get("NUMBA_CACHE_DIR") or str(
        Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ddh-twin")
    folder = Path(base) / f"numba-{digest.hexdigest()[:16]}"
    try:                                   # a read-only home: the temporary folder instead
        folder.mkdir(parents=True, exist_ok=True)
        if not os.access(folder, os.W_OK):
            raise OSError
    except OSError:
        import tempfile
        folder = Path(tempfile.gettempdir()) / "ddh-twin" / folder.name
        folder.mkdir(parents=True, exist_ok=True)
    return folder


CACHE_DIR = _cache_dir()
numba.config.CACHE_DIR = str(CACHE_DIR)  # type: ignore[attr-defined]


def njit(fn: Callable[..., Any]) -> Any:
    """numba.njit with the on-disk cache (``cache=True``), releasing the GIL while it runs
    (``nogil=True``: runs on threads proceed in parallel); the function itself when disabled."""
    return numba.njit(cache=True, nogil=True)(fn)


def njit_inline(fn: Callable[..., Any]) -> Any:
    """:func:`njit` whose body numba inlines into its compiled callers (``inline="always"``),
    for the step's functions that take the coefficients (the circuit's ~60, the mechanics' ~20)
    as arguments: called, every call copies them all (measured: the twin's own compiled code
    37 % of a `full` run called, 19 % inlined); inlined, they stay where they are. The price
    is compile time: the closed loop then holds the whole step (its first compile about 8 s
    longer, once, cached on disk). Still callable from Python as itself."""
    return numba.njit(cache=True, nogil=True, inline="always")(fn)


def njit_parallel(fn: Callable[..., Any]) -> Any:
    """:func:`njit` whose ``numba.prange`` loops run on numba's own threads (``parallel=True``;
    ``numba.set_num_threads`` sets how many)."""
    return numba.njit(cache=True, nogil=True, parallel=True)(fn)


def _mujoco_library() -> Path:
    here = Path(mujoco.__file__).parent
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll"):
        found = sorted(here.glob(pattern))
        if found:
            return found[0]
    raise ImportError(f"ddh-twin: MuJoCo's shared library not found next to {mujoco.__file__}")


_LIB = _mujoco_library()
#: MuJoCo's shared library, as the bindings loaded it (for the C functions they do not wrap).
MUJOCO_LIBRARY = _LIB
#: MuJoCo's C functions the compiled step calls, each (const mjModel*, mjData*) -> void:
#: mj_step, and for a step whose forward pass is already done (twin.physics.coupling) its
#: remaining parts, mj_checkAcc and the integrators mj_Euler and mj_implicit.
mj_step: Any
mj_forward: Any
mj_checkAcc: Any  # noqa: N816 (MuJoCo's names)
mj_Euler: Any  # noqa: N816
mj_implicit: Any
_C_FUNCTIONS = ("mj_step", "mj_forward", "mj_checkAcc", "mj_Euler", "mj_implicit")
if DISABLED:
    _c = ctypes.CDLL(str(_LIB))
    for _name in _C_FUNCTIONS:
        _f = getattr(_c, _name)
        _f.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        _f.restype = None
        globals()[_name] = _f
else:
    import llvmlite.binding as _llvm  # type: ignore[import-untyped]

    _llvm.load_library_permanently(str(_LIB))
    for _name in _C_FUNCTIONS:
        globals()[_name] = types.ExternalFunction(_name, types.void(types.intp, types.intp))


if DISABLED:
    def borrowed(a: Any) -> Any:
        """The array itself: plain Python counts no references."""
        return a

    def pointer(a: Any) -> Any:
        """The array itself: plain Python passes arrays to a controller law."""
        return a
else:
    @intrinsic
    def borrowed(typingctx: Any, a: Any) -> Any:
        """The array ``a`` as a view that owns no reference (a null meminfo): numba's reference
        counting then skips it, where it would otherwise pay two atomic operations for each
        array argument of every call of the step (about 20 a physics step, 0.1-0.2 us). Only
        for arrays the caller keeps alive for as long as the view is used: a run's arrays,
        held by the Python caller of the compiled loop."""
        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            src = context.make_array(a)(context, builder, value=args[0])
            view = context.make_array(a)(context, builder)
            for field in ("data", "shape", "strides", "itemsize", "nitems"):
                setattr(view, field, getattr(src, field))
            view.meminfo = view.meminfo.type(None)      # null: no owner, no counting
            view.parent = view.parent.type(None)
            return view._getvalue()
        return a(a), codegen

    @numba.njit(inline="always")
    def pointer(a: Any) -> Any:
        """The array's data pointer, as a controller's cfunc takes it (twin/control/base.py)."""
        return a.ctypes


_TIMER: list[int | None] = []


def mujoco_timer(enabled: bool) -> None:
    """Turn MuJoCo's internal timers (``MjData.timer``) on or off for the whole process.

    ``import mujoco`` installs a clock callback (``mjcb_time``) that ``mj_step`` reads about 16
    times a step; with it cleared the step is 1.4-1.7x faster and every trajectory is bit for bit
    the same (only ``MjData.timer`` stays zero; nothing in the twin reads it). The plant clears
    it when it is built (twin.physics.plant.Plant, once per process) unless
    ``DDH_TWIN_MUJOCO_TIMERS=1``;
    ``mujoco_timer(True)`` puts the bindings' callback back. The bindings' own
    ``set_mjcb_time(None)`` does not clear it: the C global is set here (ctypes)."""
    cell = ctypes.c_void_p.in_dll(ctypes.CDLL(str(_LIB)), "mjcb_time")
    if not _TIMER:
        _TIMER.append(cell.value)           # the bindings' callback, to put back
    cell.value = _TIMER[0] if enabled else None


def settle_mujoco_timer() -> None:
    """The plant's default, once per process: the timers off unless the user keeps them
    (``DDH_TWIN_MUJOCO_TIMERS=1``) or has already chosen with :func:`mujoco_timer`."""
    if not _TIMER:
        mujoco_timer(keep_mujoco_timers())


def keep_mujoco_timers() -> bool:
    """Whether the user asked to keep MuJoCo's timers (``DDH_TWIN_MUJOCO_TIMERS=1``)."""
    return os.environ.get("DDH_TWIN_MUJOCO_TIMERS", "") not in ("", "0")


def entry(dispatcher: Any, *args: Any) -> Callable[..., Any]:
    """The compiled function for ``args``' types, callable without numba's per-call type
    dispatch (0.8 us instead of about 5 us for a call with named-tuple arguments). The first
    call compiles (or loads the cache); :func:`announce` says so on the terminal."""
    if DISABLED:
        return dispatcher   # type: ignore[no-any-return]
    try:                    # numba.typeof of ~40 arguments costs ~1 ms a run: keyed cheaper
        key = (dispatcher, tuple(_type_key(a) for a in args))
    except TypeError:
        key = None
    if key is not None and key in _ENTRIES:
        return _ENTRIES[key]  # type: ignore[no-any-return]
    announce(dispatcher)
    sig = tuple(numba.typeof(a) for a in args)  # type: ignore[no-untyped-call]
    dispatcher.compile(sig)
    found = dispatcher.overloads[sig].entry_point
    if key is not None:
        _ENTRIES[key] = found
    return found  # type: ignore[no-any-return]


#: Entry points found by :func:`entry`, by dispatcher and the arguments' :func:`_type_key`.
_ENTRIES: dict[Any, Any] = {}


_PLAIN = frozenset((bool, int, float, complex))


def _type_key(a: Any) -> Any:
    """What decides numba's type of an argument, cheaply: an array's dtype, dimensions,
    layout, writability and alignment; a scalar's Python type; a tuple's type and its items'
    keys; a cfunc's signature. TypeError for anything else (then typed by numba itself)."""
    if isinstance(a, np.ndarray):
        f = a.flags
        return ("array", a.dtype.str, a.ndim, f.c_contiguous, f.f_contiguous, f.writeable,
                f.aligned)
    if isinstance(a, (bool, int, float, complex)):
        return type(a)
    if isinstance(a, tuple):
        kinds = tuple(map(type, a))     # a tuple of plain scalars (a plant's coefficients,
        if _PLAIN.issuperset(kinds):    # 10-53 of them) keyed at C speed: the same key
            return (type(a),) + kinds
        return (type(a),) + tuple(_type_key(x) for x in a)
    sig = getattr(a, "_sig", None)
    if sig is not None and type(a).__name__ == "CFunc":
        return ("cfunc", str(sig))
    raise TypeError(type(a).__name__)


_said = [False]


def announce(dispatcher: Any) -> None:
    """Print one line to stderr (once per process) before a function is compiled that has no
    cache on this machine yet; later runs load the cache silently."""
    if DISABLED or _said[0] or dispatcher.signatures:
        return
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    index = getattr(cache_file, "_index_path", None)      # numba's cache index of the function
    if index is not None and os.path.exists(index):
        return
    _said[0] = True
    print("ddh-twin: compiling the hot loop (first use; cached for later runs) ...",
          file=sys.stderr, flush=True)
