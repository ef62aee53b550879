"""Look tables on disk: b(., f) of every look at a viewpoint, built once and read back (and,
by :func:`save_arrays` / :func:`load_arrays`, other built arrays: the regions' floor and paths).

A table depends on the region (solid cells, cell size, camera positions), the camera (pans,
tilts, zooms, reference zoom), the recognizers (their b0 and EV threshold) and the support;
the cache key is a SHA-256 of all of them and of ``FORMAT``, so a change to any gives a new
key and the old files are never read. A file that is unreadable, truncated, of another key
or of inconsistent shape is rebuilt (and rewritten), never trusted. Files are written to a
temporary name and renamed, so a reader never sees half a file.

The directory is ``$COSEARCH_CACHE`` if set (``off`` disables the disk cache), else
``$XDG_CACHE_HOME/cosearch`` or ``~/.cache/cosearch``.
"""

from __future__ import annotations

import hashlib
import io
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from scipy import sparse

FORMAT = 1  # bump whenever DetectionModel._build computes something else

__all__ = [
    "FORMAT",
    "cache_dir",
    "load_arrays",
    "load_table",
    "model_key",
    "save_arrays",
    "save_table",
    "write_atomic",
]


def cache_dir() -> Path | None:
    """Where tables are kept, or None when the disk cache is off."""
    env = os.environ.get("COSEARCH_CACHE")
    if env is not None:
        return None if env.strip().lower() == "off" else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "cosearch"


def model_key(parts: list[Any], kind: str = "look tables", version: int = FORMAT) -> str:
    """SHA-256 of everything a table (or another cached ``kind``, of its format
    ``version``) depends on: arrays by dtype, shape and bytes, the rest by repr."""
    h = hashlib.sha256(f"cosearch {kind}, format {version}".encode())
    for part in parts:
        if isinstance(part, np.ndarray):
            arr = np.ascontiguousarray(part)
            h.update(f"{arr.dtype.str}{arr.shape}".encode())
            h.update(arr.tobytes())
        else:
            h.update(repr(part).encode())
        h.update(b"|")
    return h.hexdigest()


def _path(key: str, viewpoint: int) -> Path | None:
    root = cache_dir()
    return None if root is None else root / key[:32] / f"viewpoint_{viewpoint}.npz"


def load_table(
    key: str, viewpoint: int, n_looks: int, n: int
) -> tuple[sparse.csr_matrix, sparse.csr_matrix, np.ndarray] | None:
    """(b, EV pattern, sensed cells) of a cached table, or None if absent, stale or corrupt."""
    path = _path(key, viewpoint)
    if path is None or not path.is_file():
        return None
    # b and EV: at most one entry per look and cell; sensed: one per cell
    if not _fits_in(path, 8 * (3 * n_looks * n + 2 * n_looks + n) + _SLACK):
        return None
    try:
        with np.load(path, allow_pickle=False) as f:
            if str(f["key"]) != key or int(f["viewpoint"]) != viewpoint:
                return None
            b = _csr(f["b_data"], f["b_indices"], f["b_indptr"], n_looks, n)
            ev_indices, ev_indptr = f["ev_indices"], f["ev_indptr"]
            ev = _csr(np.ones(ev_indices.size), ev_indices, ev_indptr, n_looks, n)
            sensed = f["sensed"]
    except _CORRUPT:  # unreadable, truncated, or a header that claims more than there is
        return None
    if (
        b is None
        or ev is None
        or sensed.ndim != 1
        or not np.array_equal(sensed, np.unique(b.indices))
    ):
        return None
    if b.data.size and not (np.all(b.data > 0.0) and np.all(b.data <= 1.0)):
        return None
    return b, ev, sensed


def _csr(
    data: np.ndarray, indices: np.ndarray, indptr: np.ndarray, rows: int, n: int
) -> sparse.csr_matrix | None:
    """The CSR matrix of these arrays if they are consistent, else None."""
    if data.ndim != 1 or indices.ndim != 1 or indptr.shape != (rows + 1,):
        return None
    if not (np.issubdtype(indices.dtype, np.integer) and np.issubdtype(indptr.dtype, np.integer)):
        return None
    if data.size != indices.size or indptr[0] != 0 or indptr[-1] != indices.size:
        return None
    if np.any(np.diff(indptr) < 0) or (
        indices.size and not 0 <= indices.min() <= indices.max() < n
    ):
        return None
    if not np.all(np.isfinite(data)):
        return None
    # each row's cells strictly increasing: the compiled kernels bisect them
    rising = np.diff(indices) > 0
    bounds = indptr[1:-1]
    rising[bounds[(bounds > 0) & (bounds < indices.size)] - 1] = True
    if not rising.all():
        return None
    return sparse.csr_matrix((data, indices, indptr), shape=(rows, n))


def _arrays_path(kind: str, key: str) -> Path | None:
    root = cache_dir()
    return None if root is None else root / kind / f"{key[:32]}.npz"


def load_arrays(
    kind: str, key: str, names: tuple[str, ...], max_bytes: int
) -> dict[str, np.ndarray] | None:
    """The arrays ``names`` saved under ``key`` by :func:`save_arrays`, or None if absent,
    of another key, unreadable or larger than ``max_bytes`` uncompressed (the caller checks
    that they are consistent)."""
    path = _arrays_path(kind, key)
    if path is None or not path.is_file() or not _fits_in(path, max_bytes + _SLACK):
        return None
    try:
        with np.load(path, allow_pickle=False) as f:
            if str(f["key"]) != key:
                return None
            return {name: f[name] for name in names}
    except _CORRUPT:
        return None


# a cache file that cannot be read as what it should hold: rebuilt, never fatal
_CORRUPT = (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, MemoryError)
_SLACK = 1 << 16  # the key, the .npy headers and the zip's own records


def _fits_in(path: Path, max_bytes: int) -> bool:
    """Whether the archive's members, uncompressed, hold at most ``max_bytes``. A member is
    never read past the size its record states, so this bounds what loading it inflates."""
    try:
        with zipfile.ZipFile(path) as z:
            return sum(info.file_size for info in z.infolist()) <= max_bytes
    except (OSError, zipfile.BadZipFile, ValueError):
        return False


def save_arrays(kind: str, key: str, arrays: dict[str, np.ndarray]) -> None:
    """Write named arrays under ``key`` atomically; a failure to write only costs the next
    process a rebuild."""
    _save_npz(_arrays_path(kind, key), {"key": np.array(key), **arrays})


def _save_npz(path: Path | None, arrays: dict[str, Any]) -> None:
    """np.savez of ``arrays`` to ``path`` (None: the cache is off), atomically; an OSError
    is swallowed: a cache that cannot be written is only slower next time."""
    if path is None:
        return
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, buffer.getvalue())
    except OSError:
        pass


def save_table(key: str, viewpoint: int, b: sparse.csr_matrix, ev: sparse.csr_matrix,
               sensed: np.ndarray) -> None:  # fmt: skip
    """Write a table atomically (temporary file, then rename); a failure to write only
    costs the next process a rebuild."""
    arrays = {
        "key": np.array(key),
        "viewpoint": np.array(viewpoint),
        "b_data": b.data,
        "b_indices": b.indices,
        "b_indptr": b.indptr,
        "ev_indices": ev.indices,
        "ev_indptr": ev.indptr,
        "sensed": sensed,
    }
    _save_npz(_path(key, viewpoint), arrays)


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, fsync, then rename it over
    ``path``: a reader, or a process killed while writing, never leaves or sees a torn file
    under the final name (the temporary file is removed on an error)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
