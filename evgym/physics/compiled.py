"""The compiler of evgym's physics (numba) and the scalar helpers every kernel shares.

The physics is written once, as scalar kernels compiled with numba
(docs/design.md "Compiled physics: the choice"): one function per component, plain
floats in and out, units in the names. A vehicle step is a loop over the batch
that calls them row by row (:mod:`evgym.vehicles.bev`); the numpy-facing functions
of the components broadcast the same kernels over arrays
(:func:`broadcast_kernel`).

Compilation is cached on disk (``cache=True``: numba's ``__pycache__`` next to the
sources, or ``NUMBA_CACHE_DIR``), so only the first process after an install or
a change pays it. ``fastmath`` stays off: the kernels follow IEEE arithmetic in
the order the formulas are written, which keeps results equal to the numpy
reference within rounding.

Kernels run without numba's reference counting (:func:`kernel`), and a batched step
can be split over threads by rows (:func:`run_rows`, :func:`set_num_threads`,
``EVGYM_NUM_THREADS``), with bitwise the same results (docs/design.md, "Reference
counts, one signature per kernel, row threads").

The helpers here reproduce numpy's semantics where numpy's differ from Python's:
``fmax``/``fmin`` propagate NaN as ``np.maximum``/``np.minimum`` do, ``clip`` is
``np.clip`` (max, then min), ``interp`` is ``np.interp`` (end values held).
"""

from __future__ import annotations

import hashlib
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numba
import numpy as np
from numba.core import caching as _caching

_EVGYM_DIR = Path(__file__).resolve().parents[1]


def _sources_digest(root: Path) -> bytes:
    """SHA-256 over every source file under ``root`` that defines or calls kernels."""
    h = hashlib.sha256(numba.__version__.encode())
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if path.name == "compiled.py" or b"evgym.physics.compiled" in text:
            h.update(str(path.relative_to(root)).encode())
            h.update(text)
    return h.digest()


def kernel_sources_digest() -> bytes:
    """SHA-256 over every evgym source file that defines or calls kernels (read once
    per process).

    numba stamps a cached function with its own file only, so a kernel whose callee
    (in another file) changed would load stale machine code; evgym's kernels are
    stamped with all of their files together instead (:class:`_EvgymInTreeLocator`).
    The disk cache of the physics' tables (:mod:`evgym.physics.disk_cache`) keys its
    entries with it too.
    """
    if not _DIGEST:
        _DIGEST.append(_sources_digest(_EVGYM_DIR))
    return _DIGEST[0]


_DIGEST: list[bytes] = []


class _EvgymStampMixin:
    """Cache stamp of an evgym kernel: the digest of all kernel sources."""

    @classmethod
    def from_function(cls, py_func, py_file):
        if not Path(py_file).resolve().is_relative_to(_EVGYM_DIR):
            return None
        return super().from_function(py_func, py_file)

    def get_source_stamp(self):
        return kernel_sources_digest()


class _EvgymUserProvidedLocator(_EvgymStampMixin, _caching.UserProvidedCacheLocator):
    """In ``NUMBA_CACHE_DIR`` when the user sets it, evgym's stamp."""


class _EvgymInTreeLocator(_EvgymStampMixin, _caching.InTreeCacheLocator):
    """In the package's ``__pycache__`` (numba's default place), evgym's stamp."""


class _EvgymUserWideLocator(_EvgymStampMixin, _caching.UserWideCacheLocator):
    """In the user's cache folder (a read-only install), evgym's stamp."""


def _install_locators() -> None:
    classes = getattr(getattr(_caching, "CacheImpl", None), "_locator_classes", None)
    if isinstance(classes, list) and _EvgymInTreeLocator not in classes:
        classes[0:0] = [_EvgymUserProvidedLocator, _EvgymInTreeLocator, _EvgymUserWideLocator]


_install_locators()

__all__ = ["SCRATCH_COLUMN", "allocating_kernel", "broadcast_kernel", "clip", "fmax", "fmin",
           "inline_kernel", "interp", "kernel", "num_threads", "run_rows", "set_num_threads",
           "sign"]


def kernel(fn):
    """Compile ``fn`` as an evgym physics kernel (nopython, cached on disk, no fastmath,
    the GIL released).

    Compiled without numba's reference-counted runtime (NRT): a kernel that takes
    arrays then passes and slices them with no atomic reference-count updates, which
    otherwise cost about as much as a component's arithmetic (measured: the Volt's
    vector env at batch 1024 steps 1.65-1.8x faster without them, with bitwise-equal
    results). Such a kernel cannot allocate an array; one that must is an
    :func:`allocating_kernel`.
    """
    return numba.njit(cache=True, nogil=True, error_model="numpy", _nrt=False)(fn)


def allocating_kernel(fn):
    """:func:`kernel` with numba's runtime, for a kernel that allocates (its scratch
    arrays); it should hand its loop to a :func:`kernel`."""
    return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)


def inline_kernel(fn):
    """:func:`kernel` for a small scalar kernel that takes arrays: inlined into its
    callers at numba's IR level (a call passes every field of each array argument,
    which costs more than such a kernel's arithmetic)."""
    return numba.njit(cache=True, nogil=True, error_model="numpy", inline="always", _nrt=False)(fn)


#: the column a kernel's one-column scratch arrays are written at, as an int64 value:
#: a literal 0 in the call would make numba compile the callee (a whole vehicle step)
#: a second time, specialised to the literal (the Volt's first compile: 15 s more)
SCRATCH_COLUMN = np.int64(0)


# ------------------------------------------------------------------ row threads

#: the fewest rows a thread of :func:`run_rows` is given by default (ASSUMPTION, chosen by
#: us: a hand-over to a pool thread and back measured 27-38 us on the idle 2-core machine
#: and 66 us beside a test suite, about 50-120 rows of the BEV's env step)
MIN_ROWS_PER_THREAD = 256
_THREADS_ENV = "EVGYM_NUM_THREADS"
_pool_lock = threading.Lock()
_pool: dict = {}  # "pid", "executor", "workers"
_threads: list[int] = []  # set_num_threads' value (empty: the environment's / the CPUs')


def _usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def num_threads() -> int:
    """Threads a batched kernel call may use: :func:`set_num_threads`'s value, else
    the ``EVGYM_NUM_THREADS`` environment variable, else the CPUs this process may
    run on."""
    if _threads:
        return _threads[0]
    raw = os.environ.get(_THREADS_ENV)
    if raw is None or raw.strip() == "":
        return _usable_cpus()
    try:
        value = int(raw)
    except ValueError:
        value = 0
    if value < 1:
        raise ValueError(f"{_THREADS_ENV} must be an integer >= 1, got {raw!r}")
    return value


def set_num_threads(n: int | None) -> None:
    """Use at most ``n`` threads (>= 1) per batched kernel call in this process; None:
    back to ``EVGYM_NUM_THREADS`` or the CPU count. 1 runs every call on the calling
    thread, as several processes that each step a large batch should."""
    if n is None:
        _threads.clear()
        return
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"set_num_threads needs an integer >= 1 or None, got {n!r}")
    _threads[:] = [int(n)]


def _executor(workers: int) -> ThreadPoolExecutor:
    """The process's pool of row threads (a new one after a fork: threads do not
    survive it, and a child that waited on its parent's pool would hang)."""
    with _pool_lock:
        if _pool.get("pid") != os.getpid() or _pool.get("workers", 0) < workers:
            _pool.update(pid=os.getpid(), workers=workers,
                         executor=ThreadPoolExecutor(max_workers=workers,
                                                     thread_name_prefix="evgym-rows"))
        return _pool["executor"]


def run_rows(fn, n: int, *args, min_rows: int = MIN_ROWS_PER_THREAD) -> None:
    """``fn(*args, lo, hi)`` over the rows ``0..n - 1``, split into contiguous chunks
    run at once on up to :func:`num_threads` threads (the calling thread takes the
    first), each of at least ``min_rows`` rows.

    ``fn`` is a kernel that steps rows ``lo..hi - 1`` and writes only their columns,
    so the result does not depend on the split: it is bitwise that of one call over
    all rows. Kernels release the GIL, so the chunks run in parallel.
    """
    chunks = n // max(int(min_rows), 1)
    threads = min(num_threads(), chunks) if chunks > 1 else 1  # no lookup for small batches
    if threads <= 1:
        fn(*args, 0, n)
        return
    pool = _executor(threads - 1)
    cut = [n * t // threads for t in range(threads + 1)]
    futures = [pool.submit(fn, *args, cut[t], cut[t + 1]) for t in range(1, threads)]
    try:
        fn(*args, cut[0], cut[1])
    finally:
        for f in futures:
            f.result()


@kernel
def fmax(a: float, b: float) -> float:
    """``np.maximum`` of two floats (NaN if either is NaN)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a >= b else b


@kernel
def fmin(a: float, b: float) -> float:
    """``np.minimum`` of two floats (NaN if either is NaN)."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a <= b else b


@kernel
def clip(x: float, lo: float, hi: float) -> float:
    """``np.clip(x, lo, hi)``: ``min(max(x, lo), hi)``."""
    return fmin(fmax(x, lo), hi)


@kernel
def sign(x: float) -> float:
    """``np.sign`` of a float (+0 at either zero, NaN at NaN)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x if x != x else 0.0


@inline_kernel
def interp(x: float, xp: np.ndarray, fp: np.ndarray) -> float:
    """``np.interp(x, xp, fp)`` for increasing ``xp``: linear, end values held."""
    n = xp.shape[0]
    if x != x:
        return x
    if x <= xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    lo, hi = 0, n - 1
    while hi - lo > 1:  # xp[lo] <= x < xp[hi]
        mid = (lo + hi) >> 1
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo])
    return slope * (x - xp[lo]) + fp[lo]


class broadcast_kernel:  # noqa: N801 (a decorator-like factory, named as a function)
    """A numpy ufunc (broadcasting, float64) that applies ``scalar_kernel`` elementwise.

    ``scalar_kernel`` is a plain Python function (not a compiled kernel: numba would
    cache both under one name) that calls the kernel.

    The numpy-facing component functions call it, so arrays (and batched
    parameters, which broadcast like any other argument) go through the very
    kernel the vehicle steps call. The ufunc is compiled on its first call (cached
    on disk like the kernels).
    """

    def __init__(self, scalar_kernel, n_args: int):
        self._fn = scalar_kernel
        self._sig = "float64(" + ", ".join(["float64"] * n_args) + ")"
        self._ufunc = None
        self.__doc__ = self._fn.__doc__

    def __call__(self, *args):
        if self._ufunc is None:
            self._ufunc = numba.vectorize([self._sig], cache=True, nopython=True)(self._fn)
        # numpy checks the FP status flags after the loop; the compiled loop leaves the
        # invalid flag set on inputs (inf / NaN rows of candidate grids that callers mask
        # out) where the former numpy arithmetic raised no warning, so it is not reported
        with np.errstate(invalid="ignore"):
            return self._ufunc(*args)
