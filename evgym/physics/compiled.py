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

The helpers here reproduce numpy's semantics where numpy's differ from Python's:
``fmax``/``fmin`` propagate NaN as ``np.maximum``/``np.minimum`` do, ``clip`` is
``np.clip`` (max, then min), ``interp`` is ``np.interp`` (end values held).
"""

from __future__ import annotations

import hashlib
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

__all__ = ["broadcast_kernel", "clip", "fmax", "fmin", "inline_kernel", "interp", "kernel",
           "sign"]


def kernel(fn):
    """Compile ``fn`` as an evgym physics kernel (nopython, cached on disk, no fastmath)."""
    return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)


def inline_kernel(fn):
    """:func:`kernel` for a small scalar kernel that takes arrays: inlined into its
    callers at numba's IR level (a call with array arguments costs tens of ns in
    reference counting, more than the kernel's arithmetic)."""
    return numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(fn)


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
