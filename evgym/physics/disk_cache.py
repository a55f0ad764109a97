"""A disk cache for the tables the physics builds once per parameter set.

Some tables cost seconds to build and depend only on a frozen parameter object and
the physics code: the engine's transient penalty map (about 5 s of MVEM runs) is
the one that matters, since every process that steps a Volt needs it. Numba caches
the compiled kernels on disk; this caches such tables beside them, so that a
process after the first starts in well under a second.

An entry is an ``.npz`` of float arrays, named after a SHA-256 over the table's
name, the parameters' ``repr`` (a frozen dataclass: every field, floats written
exactly), numpy's version and the digest of every evgym kernel source
(:func:`evgym.physics.compiled.kernel_sources_digest`), so an edit to the physics
or other parameters never read a stale table. The full key is stored inside the
entry and checked on load. A missing, unreadable or foreign entry is rebuilt; a
folder that cannot be written is skipped (the table is then built in memory, as
without a cache). Writes go to a temporary file that is renamed into place, so
processes that build the same table at once do not read each other's half-written
files.

Where: ``EVGYM_CACHE_DIR`` when set (``EVGYM_CACHE_DIR=off`` turns the cache off),
else ``$XDG_CACHE_HOME/evgym``, else ``~/.cache/evgym``.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from evgym.physics.compiled import kernel_sources_digest

ENV_VAR = "EVGYM_CACHE_DIR"
_KEY_FIELD = "__key__"


def cache_dir() -> Path | None:
    """The cache folder, or None when ``EVGYM_CACHE_DIR`` is ``off``."""
    env = os.environ.get(ENV_VAR)
    if env is not None and env.strip():
        if env.strip().lower() in ("off", "0", "none", "false"):
            return None
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg and xdg.strip() else Path.home() / ".cache"
    return base / "evgym"


def entry_key(name: str, params) -> str:
    """Hex SHA-256 naming the entry of table ``name`` built from ``params``."""
    h = hashlib.sha256(kernel_sources_digest())
    for part in (name, np.__version__, repr(params)):
        h.update(b"\0" + part.encode())
    return h.hexdigest()


def _load(path: Path, key: str) -> dict[str, np.ndarray] | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            if _KEY_FIELD not in z.files or str(z[_KEY_FIELD]) != key:
                return None
            return {k: z[k] for k in z.files if k != _KEY_FIELD}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None


def _store(folder: Path, path: Path, key: str, arrays: Mapping[str, np.ndarray]) -> None:
    tmp = None
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.stem + ".", suffix=".tmp", dir=folder)
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **{_KEY_FIELD: np.array(key)}, **arrays)
        os.replace(tmp, path)
        tmp = None
    except OSError:
        pass  # a read-only or full cache folder: the table stays in memory only
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def cached_arrays(name: str, params,
                  build: Callable[[], Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """The arrays ``build()`` returns for ``params``, read from the disk cache when an
    entry for (``name``, ``params``, this physics code) is there, else built and stored.

    ``build`` returns a mapping of names to numpy arrays of a numeric dtype (no
    objects: entries are read without pickle).
    """
    folder = cache_dir()
    if folder is None:
        return dict(build())
    key = entry_key(name, params)
    path = folder / f"{name}-{key[:32]}.npz"
    hit = _load(path, key)
    if hit is not None:
        return hit
    arrays = {k: np.asarray(v) for k, v in build().items()}
    _store(folder, path, key, arrays)
    return arrays
