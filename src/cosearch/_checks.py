"""Argument validation shared by the public numeric functions.

Every check raises ``ValueError`` naming the argument, so a bad array never turns into a
NaN further down.
"""

from __future__ import annotations

import numpy as np

BELIEF_TOL = 1e-9


def as_finite(x: object, name: str, *, ndim: int | None = None) -> np.ndarray:
    """Return ``x`` as a float64 array, raising if it is not finite or has the wrong rank."""
    raw = np.asarray(x)
    # a cast to float64 would drop imaginary parts and parse strings, both silently
    if raw.dtype.kind not in "biufO":
        raise ValueError(f"{name} must hold real numbers, got dtype {raw.dtype}")
    try:
        arr = raw.astype(np.float64, copy=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {type(x).__name__}") from exc
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got non-finite values")
    return arr


def as_nonnegative(x: object, name: str, *, ndim: int | None = None) -> np.ndarray:
    arr = as_finite(x, name, ndim=ndim)
    if np.any(arr < 0):
        raise ValueError(f"{name} must be non-negative, got minimum {arr.min()!r}")
    return arr


def as_belief(p: object, name: str = "p") -> np.ndarray:
    """A 1-D distribution over the n cells and c_out (last entry) that sums to 1."""
    arr = as_nonnegative(p, name, ndim=1)
    if arr.size < 2:
        raise ValueError(f"{name} must hold n >= 1 cells plus c_out, got length {arr.size}")
    total = arr.sum()
    if abs(total - 1.0) > BELIEF_TOL:
        raise ValueError(f"{name} must sum to 1 (within {BELIEF_TOL}), got {total!r}")
    return arr


def as_detection(b: object, name: str = "b", *, ndim: int = 1) -> np.ndarray:
    """Detection probabilities: finite values in [0, 1]."""
    arr = as_finite(b, name, ndim=ndim)
    if arr.size and (arr.min() < 0.0 or arr.max() > 1.0):
        raise ValueError(f"{name} must lie in [0, 1], got range [{arr.min()!r}, {arr.max()!r}]")
    return arr


def check_cells(p: np.ndarray, b: np.ndarray, p_name: str = "p", b_name: str = "b") -> None:
    """b covers the n cells of p (which has n + 1 entries, the last being c_out)."""
    if b.shape[-1] != p.shape[0] - 1:
        raise ValueError(
            f"{b_name} must have n = {p.shape[0] - 1} columns (len({p_name}) - 1), "
            f"got shape {b.shape}"
        )


def as_indices(x: object, size: int, name: str, *, distinct: bool = False) -> np.ndarray:
    """A 1-D integer index array with every entry in [0, size) (numpy would wrap a negative
    index silently, a numba kernel would write out of bounds); O(len(x))."""
    arr = np.asarray(x)
    if arr.size == 0 and arr.ndim == 1:
        return arr.astype(np.intp)
    if arr.ndim != 1 or arr.dtype.kind not in "iu":
        raise ValueError(
            f"{name} must be a 1-D integer array, got dtype {arr.dtype} and shape {arr.shape}"
        )
    lo, hi = int(arr.min()), int(arr.max())
    if lo < 0 or hi >= size:
        raise ValueError(f"{name} must lie in [0, {size}), got values in [{lo}, {hi}]")
    # rows are sorted in practice: the O(k) test first, the sort only when it fails
    if distinct and arr.size > 1 and not np.all(arr[1:] > arr[:-1]):
        if np.unique(arr).size != arr.size:
            raise ValueError(f"{name} must hold distinct indices")
    return arr


BOOLS = (bool, np.bool_)
INTEGERS = (int, np.integer)  # a tuple, not ``int | np.integer``: that builds a union per call


def as_index(x: object, size: int, name: str) -> int:
    """One integer index in [0, size) (a bool or a float is refused, not truncated)."""
    if isinstance(x, BOOLS) or not isinstance(x, INTEGERS):
        raise ValueError(f"{name} must be an integer, got {x!r} of type {type(x).__name__}")
    if not 0 <= x < size:
        raise ValueError(f"{name} must lie in [0, {size}), got {x!r}")
    return int(x)


def as_count(x: object, name: str, expected: str = "an integer >= 1") -> int:
    """An integer >= 1 (a bool or a float is refused, not truncated); ``expected`` is what
    the error says the argument must be."""
    if isinstance(x, BOOLS) or not isinstance(x, INTEGERS) or x < 1:
        raise ValueError(f"{name} must be {expected}, got {x!r}")
    return int(x)
