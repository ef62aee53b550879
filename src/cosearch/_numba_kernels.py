"""The numba kernels of :mod:`cosearch._kernels` (imported only when numba is loaded).

Module-level functions, not closures: numba keys a closure's disk cache on the
dispatchers it captures, which differ in every process, so a closure that calls another
kernel (update3, csr_sums, block_sums) compiled again in each process and left one more
cache file each time.
"""

import numpy as np

from cosearch._kernels import njit_cached

jit = njit_cached(nogil=True)
# _kernels.FLUSH (tests/test_kernels.py checks they agree): a literal, since a cached
# kernel does not see a change in another module's value
FLUSH = 1e-250


@jit
def update(w, idx, vals, miss, total):  # type: ignore[no-untyped-def]  # pragma: no cover
    removed = 0.0
    for k in range(idx.size):
        removed += w[idx[k]] * vals[k]
    if removed >= total:
        return removed
    for k in range(idx.size):
        # 1 - vals[k] equals miss[k] bit for bit; not reading miss saves memory traffic
        new = w[idx[k]] * (1.0 - vals[k])
        w[idx[k]] = new if new >= FLUSH else 0.0
    return removed


@jit
def update3(w0, w1, w2, idx, vals, miss, t0, t1, t2):  # type: ignore[no-untyped-def]  # pragma: no cover
    return (
        update(w0, idx, vals, miss, t0),
        update(w1, idx, vals, miss, t1),
        update(w2, idx, vals, miss, t2),
    )


@jit
def broadcast(row, total, ev):  # type: ignore[no-untyped-def]  # pragma: no cover
    redundant = 0
    for k in range(ev.size):
        c = ev[k]
        if total[c] - row[c] > 0:
            redundant += 1
        row[c] += 1
        total[c] += 1
    return redundant


@jit
def deliver(counts, receivers, ev):  # type: ignore[no-untyped-def]  # pragma: no cover
    for j in receivers:
        for k in range(ev.size):
            counts[j, ev[k]] += 1


@jit
def scatter_scaled(out, cells, w, scale, clear):  # type: ignore[no-untyped-def]  # pragma: no cover
    if clear:
        out[:] = 0
    for k in range(cells.size):
        out[cells[k]] = w[k] * scale


@jit
def examined_fraction(frac, cells, plus, minus, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    one = np.float32(1.0)
    for k in range(cells.size):
        c = cells[k]
        e = np.float32(plus[c] - minus[c])
        frac[c] = e / (e + one)
    # a loop, not ``out[:] = frac``: numba's array-to-array slice assignment copies
    # through a temporary (it cannot rule out overlap), twice the memory traffic
    for c in range(out.size):
        out[c] = frac[c]


@jit
def examined_fraction_all(frac, plus, minus, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    one = np.float32(1.0)
    for c in range(out.size):
        e = np.float32(plus[c] - minus[c])
        frac[c] = e / (e + one)
        out[c] = frac[c]


@jit
def row_sums2(indptr, indices, data, weights, r, out, i):  # type: ignore[no-untyped-def]  # pragma: no cover
    # two running sums in registers (out could alias the inputs, so sums kept in out
    # would be stored at every step); the order of the additions is scipy's
    s0 = s1 = 0.0
    for jj in range(indptr[r], indptr[r + 1]):
        j, a = indices[jj], data[jj]
        s0 += a * weights[j, 0]
        s1 += a * weights[j, 1]
    out[i, 0] = s0
    out[i, 1] = s1


@jit
def csr_sums(indptr, indices, data, weights, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    for i in range(out.shape[0]):
        row_sums2(indptr, indices, data, weights, i, out, i)


@jit
def block_sums(indptr, indices, data, dests, weights, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    looks = out.shape[1]
    for m in range(dests.size):
        d = dests[m]
        if d < 0:
            out[m] = 0.0
        else:
            for f in range(looks):
                row_sums2(indptr, indices, data, weights, d * looks + f, out[m], f)


@jit
def nearest_square_distance(xyz, picks, out):  # type: ignore[no-untyped-def]  # pragma: no cover
    for r in range(out.shape[0]):
        for c in range(out.shape[1]):
            best = np.inf
            for s in range(picks.shape[1]):
                dx = xyz[0, c] - picks[r, s, 0]
                dy = xyz[1, c] - picks[r, s, 1]
                dz = xyz[2, c] - picks[r, s, 2]
                best = min(best, dx * dx + dy * dy + dz * dz)
            out[r, c] = best
