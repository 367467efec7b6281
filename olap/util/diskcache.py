"""A disk cache of computed arrays that no process should compute twice (a two-track car's QSS
tables: ~1 s a car, up to several seconds with ideal brakes).

Each entry is one ``.npz`` file in the cache folder, named by its kind and a key: a hash of
everything the arrays depend on (the caller's inputs, e.g. the car's figures and the table
resolution, the source code of the modules that compute them, numpy's version). An entry holds
its arrays and a checksum of their bytes; one that cannot be read, misses an array or fails the
checksum is recomputed and written again, never trusted. Entries are written atomically
(``olap.util.fileio.atomic_path``): a reader sees the old file or the complete new one.

The folder: ``OLAP_CACHE_DIR`` if set (an empty value, ``0`` or ``off`` turns the cache off),
else the user's cache folder for olap (``platformdirs.user_cache_dir("olap")``: ~/.cache/olap on
Linux) / ``arrays``. A folder that cannot be written is warned about once and the arrays are
computed as without a cache.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import warnings
from functools import lru_cache
from pathlib import Path

import numpy as np

CACHE_ENV = "OLAP_CACHE_DIR"
FORMAT = 1  # of the entries: bump when the file layout changes
_OFF = ("", "0", "off", "none", "false")
_DIGEST = "__digest__"
_warned: set = set()


def cache_dir() -> Path | None:
    """The cache folder, or None when the cache is off (``OLAP_CACHE_DIR`` empty, 0 or off)."""
    env = os.environ.get(CACHE_ENV)
    if env is not None:
        if env.strip().lower() in _OFF:
            return None
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("olap")) / "arrays"


def canonical(obj) -> str:
    """A deterministic text of ``obj`` for hashing: dataclasses by class and fields, mappings
    by sorted keys, sequences, arrays by dtype, shape and values, floats by ``repr`` (which
    round-trips every bit)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        fields = ",".join(f"{f.name}={canonical(getattr(obj, f.name))}"
                          for f in dataclasses.fields(obj))
        return f"{type(obj).__module__}.{type(obj).__qualname__}({fields})"
    if isinstance(obj, dict):
        return "{" + ",".join(f"{canonical(k)}:{canonical(obj[k])}"
                              for k in sorted(obj, key=repr)) + "}"
    if isinstance(obj, (list, tuple)):
        return "[" + ",".join(canonical(x) for x in obj) + "]"
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        return f"array({a.dtype.str},{a.shape},{hashlib.blake2b(a.tobytes()).hexdigest()})"
    if isinstance(obj, (bool, np.bool_)):
        return repr(bool(obj))
    if isinstance(obj, (float, np.floating)):
        return repr(float(obj))
    if isinstance(obj, (int, np.integer)):
        return repr(int(obj))
    return repr(obj)


@lru_cache(maxsize=None)
def source_digest(*modules: str) -> str:
    """A hash of the source files of the named modules (so that an entry computed by other code
    is not found): once per process."""
    import importlib

    h = hashlib.blake2b(digest_size=16)
    for name in modules:
        path = getattr(importlib.import_module(name), "__file__", None)
        h.update(name.encode())
        if path:
            h.update(Path(path).read_bytes())
    return h.hexdigest()


def key(*parts) -> str:
    """The key of an entry: a hash of its parts (``canonical``), the entry format and numpy's
    version."""
    h = hashlib.blake2b(digest_size=20)
    h.update(canonical((FORMAT, np.__version__) + parts).encode())
    return h.hexdigest()


def _checksum(k: str, arrays: dict) -> np.ndarray:
    h = hashlib.blake2b(digest_size=16)
    h.update(k.encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return np.frombuffer(h.digest(), dtype=np.uint8)


def entry_path(kind: str, k: str) -> Path | None:
    """The file of an entry (None: the cache is off)."""
    folder = cache_dir()
    return None if folder is None else folder / f"{kind}-{k}.npz"


def load(kind: str, k: str, names) -> dict | None:
    """The arrays ``names`` of entry (kind, k), or None if there is no such entry or it is not
    whole (unreadable, an array missing, a checksum that does not match)."""
    path = entry_path(kind, k)
    if path is None:
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {n: np.array(z[n]) for n in names}
            stored = np.array(z[_DIGEST])
    except FileNotFoundError:
        return None
    except Exception:  # noqa: BLE001 - a truncated or foreign file: recompute it
        return None
    if stored.shape != (16,) or not np.array_equal(stored, _checksum(k, arrays)):
        return None
    return arrays


def store(kind: str, k: str, arrays: dict) -> bool:
    """Write entry (kind, k) atomically; False (and a warning, once per folder) if the folder
    cannot be written."""
    from .fileio import atomic_path
    from ..errors import OlapError, OlapWarning

    path = entry_path(kind, k)
    if path is None:
        return False
    try:
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez(f, **arrays, **{_DIGEST: _checksum(k, arrays)})
    except OlapError as exc:
        if str(path.parent) not in _warned:
            _warned.add(str(path.parent))
            warnings.warn(f"olap's cache is not written ({exc}); set {CACHE_ENV} to a "
                          f"writable folder, or to 'off'", OlapWarning, stacklevel=3)
        return False
    return True


def cached(kind: str, k: str, names, compute) -> dict:
    """The arrays of entry (kind, k) from the cache, else ``compute()`` (a dict with the arrays
    ``names``), stored for the next process."""
    arrays = load(kind, k, names)
    if arrays is None:
        arrays = compute()
        store(kind, k, {n: arrays[n] for n in names})
    return arrays
