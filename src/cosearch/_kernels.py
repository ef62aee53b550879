"""The per-operation hot loops, in numba when it is installed, else in numpy.

Both paths compute the same thing bit for bit (the same operations in the same order;
tests/test_kernels.py checks it); numba fuses each into one pass and saves the ~1 us
dispatch of every numpy call. A process starts on the numpy path and loads numba after
SWITCH_AFTER kernel calls (or at :func:`use_numba`). Set the environment variable
COSEARCH_NUMPY_KERNELS=1 to stay on the numpy path.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

FLUSH = 1e-250  # weights below this are dropped: subnormal floats make updates ~8x slower


def update_numpy(
    w: np.ndarray, idx: np.ndarray, vals: np.ndarray, miss: np.ndarray, total: float
) -> float:
    """removed = sum(w[idx] * vals); unless that empties the ``total`` (then w is left as
    it is), w[idx] *= miss with weights below FLUSH set to 0. Returns removed."""
    old = w[idx]
    # summed in index order, as numba's loop does: the two paths agree bit for bit (a dot
    # product's blocked sums would not)
    removed = float(np.cumsum(old * vals)[-1]) if old.size else 0.0
    if removed >= total:
        return removed
    new = old * miss
    new[new < FLUSH] = 0.0
    w[idx] = new
    return removed


def update3_numpy(
    w0: np.ndarray,
    w1: np.ndarray,
    w2: np.ndarray,
    idx: np.ndarray,
    vals: np.ndarray,
    miss: np.ndarray,
    t0: float,
    t1: float,
    t2: float,
) -> tuple[float, float, float]:
    """:func:`update_numpy` of one look on three weight vectors (one dispatch, not three)."""
    return (
        update_numpy(w0, idx, vals, miss, t0),
        update_numpy(w1, idx, vals, miss, t1),
        update_numpy(w2, idx, vals, miss, t2),
    )


def broadcast_numpy(row: np.ndarray, total: np.ndarray, ev: np.ndarray) -> int:
    """Count the cells of ``ev`` that others (total - row) examined, then add ``ev`` to the
    sender's ``row`` and the ``total``."""
    redundant = int(np.count_nonzero(total[ev] - row[ev]))
    row[ev] += 1
    total[ev] += 1
    return redundant


def deliver_numpy(counts: np.ndarray, receivers: np.ndarray, ev: np.ndarray) -> None:
    """counts[j, ev] += 1 for every receiver j (``ev`` distinct cells)."""
    for j in receivers:
        counts[j, ev] += 1


def scatter_scaled_numpy(
    out: np.ndarray, cells: np.ndarray, w: np.ndarray, scale: float, clear: bool
) -> None:
    """out[:] = 0 (if ``clear``), then out[cells] = w[:-1] * scale (the product in float64,
    stored in out's dtype): a belief over a support written as a map of all n cells."""
    if clear:
        out[:] = 0
    out[cells] = w[:-1] * scale


def examined_fraction_numpy(
    frac: np.ndarray, cells: np.ndarray, plus: np.ndarray, minus: np.ndarray, out: np.ndarray
) -> None:
    """frac[cells] = E / (1 + E) in float32 for the counts E = plus - minus there (cells may
    repeat), then out[:] = frac."""
    e = (plus[cells] - minus[cells]).astype(np.float32)
    frac[cells] = e / (e + np.float32(1.0))
    out[:] = frac


def examined_fraction_all_numpy(
    frac: np.ndarray, plus: np.ndarray, minus: np.ndarray, out: np.ndarray
) -> None:
    """:func:`examined_fraction_numpy` at every cell: frac = E / (1 + E), then out[:] = frac."""
    np.copyto(frac, plus - minus, casting="unsafe")
    np.divide(frac, frac + np.float32(1.0), out=frac)
    out[:] = frac


def look_sums_numpy(matrix: Any, weights: np.ndarray, out: np.ndarray) -> None:
    """out[:] = matrix @ weights for a CSR ``matrix`` (rows, cols) and float64 ``weights``
    (cols, 2) (the belief and the belief on unexamined cells): each entry summed over the
    row's entries in index order, as scipy does."""
    out[:] = matrix @ weights


def move_look_sums_numpy(
    detection: Any, dests: np.ndarray, weights: np.ndarray, out: np.ndarray
) -> None:
    """out[m] = :func:`look_sums_numpy` of the looks at viewpoint dests[m] (``detection`` a
    DetectionModel), 0 where dests[m] < 0 (an invalid move): out (moves, looks, 2)."""
    for m, d in enumerate(dests.tolist()):
        if d >= 0:
            look_sums_numpy(detection.table(d).b_support, weights, out[m])
        else:
            out[m] = 0.0


def nearest_square_distance_numpy(xyz: np.ndarray, picks: np.ndarray, out: np.ndarray) -> None:
    """out[r, c] = min over s of the squared distance from cell c (coordinates ``xyz`` (3,
    k)) to picks[r, s] ((a, spots, 3)), each square summed x + y + z; inf without picks."""
    x, y, z = xyz
    out[:] = np.inf
    for s in range(picks.shape[1]):  # per axis: ~5x faster than broadcasting (k, spots, 3)
        px, py, pz = (picks[:, s, j, None] for j in range(3))
        np.minimum(out, (x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2, out=out)


Kernel = Callable[..., Any]


def njit_cached(**options: Any) -> Callable[[Kernel], Any]:
    """``numba.njit(cache=True, **options)`` with a best-effort disk cache, as the look
    tables' cache is: numba raises from the call that compiles when a cache file cannot be
    written (a full disk) and from the call that loads when its index is truncated or
    corrupt. Here a cache that cannot be written costs a compile in the next process, and
    one that cannot be read is a miss whose index is removed, so the compile rewrites it
    (one warning per process)."""
    import numba

    def jit(fn: Kernel) -> Any:
        dispatcher = numba.njit(cache=True, **options)(fn)
        cache = getattr(dispatcher, "_cache", None)  # numba's FunctionCache of this kernel
        load = getattr(cache, "load_overload", None)
        save = getattr(cache, "save_overload", None)
        if load is None or save is None:  # another numba: its own behaviour
            return dispatcher

        def load_overload(sig: Any, target_context: Any) -> Any:
            try:
                return load(sig, target_context)
            except Exception as exc:  # unpickling errors, EOF, OSError: a miss
                index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
                if index is not None:
                    with contextlib.suppress(OSError):
                        os.unlink(index)
                _warn_cache(fn, "read", exc)
                return None

        def save_overload(sig: Any, data: Any) -> None:
            try:
                save(sig, data)
            except Exception as exc:  # a full disk, or an index that cannot be read
                _warn_cache(fn, "write", exc)

        cache.load_overload = load_overload  # type: ignore[union-attr]
        cache.save_overload = save_overload  # type: ignore[union-attr]
        return dispatcher

    return jit


def _warn_cache(fn: Kernel, what: str, exc: BaseException) -> None:
    if not _state["cache_warned"]:
        _state["cache_warned"] = True
        warnings.warn(
            f"numba could not {what} its cache of {fn.__name__} ({type(exc).__name__}: {exc}); "
            "the kernels compile in this process instead",
            RuntimeWarning,
            stacklevel=3,
        )


def _compile() -> dict[str, Kernel] | None:
    try:
        import numba  # noqa: F401  (a missing or broken numba keeps the numpy kernels)
    except ImportError:
        return None

    from cosearch import _numba_kernels as nb

    def look_sums(matrix, weights, out):  # type: ignore[no-untyped-def]
        nb.csr_sums(matrix.indptr, matrix.indices, matrix.data, weights, out)

    def move_look_sums(detection, dests, weights, out):  # type: ignore[no-untyped-def]
        b = detection.b_support_stacked
        nb.block_sums(b.indptr, b.indices, b.data, dests, weights, out)

    return {
        "update": nb.update,
        "broadcast": nb.broadcast,
        "deliver": nb.deliver,
        "update3": nb.update3,
        "scatter_scaled": nb.scatter_scaled,
        "examined_fraction": nb.examined_fraction,
        "examined_fraction_all": nb.examined_fraction_all,
        "look_sums": look_sums,
        "move_look_sums": move_look_sums,
        "nearest_square_distance": nb.nearest_square_distance,
    }


_NUMPY: dict[str, Kernel] = {
    "update": update_numpy,
    "broadcast": broadcast_numpy,
    "deliver": deliver_numpy,
    "update3": update3_numpy,
    "scatter_scaled": scatter_scaled_numpy,
    "examined_fraction": examined_fraction_numpy,
    "examined_fraction_all": examined_fraction_all_numpy,
    "look_sums": look_sums_numpy,
    "move_look_sums": move_look_sums_numpy,
    "nearest_square_distance": nearest_square_distance_numpy,
}
_NAMES = tuple(_NUMPY)
_LAZY = ("HAVE_NUMBA", "INDEX", *_NAMES)
# Kernel calls on the numpy path before numba is loaded (importing it and loading its cached
# kernels costs ~0.6 s, more than 50,000 numpy calls lose against it): a short process never
# pays it, a long one switches early. The two paths agree bit for bit, so when the switch
# happens changes no result.
SWITCH_AFTER = 50_000
_state = {"calls": 0, "numba": False, "cache_warned": False}


def _counted(name: str) -> Kernel:
    fn = _NUMPY[name]

    def kernel(*args: Any) -> Any:
        if _state["numba"]:  # a caller that kept this function: hand it on
            return globals()[name](*args)
        _state["calls"] += 1
        if _state["calls"] >= SWITCH_AFTER:
            use_numba()
        return fn(*args)

    kernel.__name__ = kernel.__qualname__ = f"{name}_until_numba"
    return kernel


def _load() -> None:
    """Pick the kernels on first use: numpy's at first, counted, where numba is installed
    and not switched off (COSEARCH_NUMPY_KERNELS); ``import cosearch.envs`` pays neither."""
    off = os.environ.get("COSEARCH_NUMPY_KERNELS")
    have = not off and importlib.util.find_spec("numba") is not None
    globals().update(
        HAVE_NUMBA=have,
        # Index dtype of the detection rows: numba loops read int32 as fast as int64 (half
        # the bytes), numpy's fancy indexing is ~2x slower on int32 (it converts to intp).
        INDEX=np.int32 if have else np.intp,
        **{name: _counted(name) if have else _NUMPY[name] for name in _NAMES},
    )


def use_numba() -> bool:
    """Load the numba kernels now (benchmarks of warm speed call this first); False where
    numba is not installed or switched off. Idempotent."""
    if "HAVE_NUMBA" not in globals():
        _load()
    if not globals()["HAVE_NUMBA"]:
        return False
    if not _state["numba"]:
        compiled = _compile()
        if compiled is None:  # found but not importable (a broken install): stay on numpy
            globals().update(HAVE_NUMBA=False, **_NUMPY)
            return False
        globals().update(compiled)
        _state["numba"] = True
    return True


def compiled() -> bool:
    """Whether the numba kernels are in use now (after :func:`use_numba` or SWITCH_AFTER
    calls): other modules' compiled passes follow the same switch."""
    return bool(_state["numba"])


def __getattr__(name: str) -> Any:
    if name in _LAZY:  # the first read loads them all; later reads are plain globals
        _load()
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
