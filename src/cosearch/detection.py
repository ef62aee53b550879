"""The detection function b(c, f) over a region, with occlusion, and its bounded cache.

An operation's look is (pan, tilt, zoom, recognizer) at a viewpoint. Occlusion depends only on
the camera centre, so each viewpoint's visible cells are found once by exact voxel traversal;
every look at that viewpoint is then a cheap projection of those cells. The detection vectors
of all looks at a viewpoint are kept as one CSR matrix (one row per look), so scoring every
candidate look is one sparse product; matrices are evicted least-recently-used beyond a byte
budget.
"""

from __future__ import annotations

import functools
import math
import threading
import warnings
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import sparse

from cosearch import _kernels, table_cache
from cosearch._checks import as_index
from cosearch.region import Region
from cosearch.sensing import StandardDetection, camera_basis, zoom_transform_tan

__all__ = ["CACHE_BYTES", "DetectionModel", "LookTable", "Recognizer", "visible_cells"]

CACHE_BYTES = 512 * 2**20  # the look tables kept in memory per model, by default


@dataclass(frozen=True)
class Recognizer:
    """A recognition algorithm r: its time cost, its b0 at <w0, h0>, and the EV fraction."""

    name: str
    time: float
    b0: StandardDetection
    effective_fraction: float

    @property
    def ev_threshold(self) -> float:
        """b at or above this is inside the effective volume EV(f)."""
        return self.effective_fraction * self.b0.peak


def visible_cells(
    solid: np.ndarray, cell_size: float, origin: np.ndarray, cells: np.ndarray
) -> np.ndarray:
    """Which target cells are unoccluded from ``origin`` (metres).

    Exact voxel traversal (Amanatides and Woo) from the camera centre to each cell centre,
    vectorised over the rays; a ray is blocked by any solid cell it enters before its target
    cell. ``cells`` is (k, 3) integer (ix, iy, iz). Ties (a ray through an edge) step the
    lowest axis first.
    """
    shape = np.array(solid.shape[::-1])  # (nx, ny, nz)
    o = np.asarray(origin, dtype=np.float64) / cell_size
    start = np.floor(o).astype(np.int64)
    if np.any(start < 0) or np.any(start >= shape):
        raise ValueError(f"origin {origin!r} lies outside the grid")
    cells = np.asarray(cells, dtype=np.int64)
    k = len(cells)
    result = np.ones(k, dtype=bool)
    d = cells + 0.5 - o
    step = np.sign(d).astype(np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(step != 0, 1.0 / np.abs(d), np.inf)
        boundary = np.where(step > 0, start + 1 - o, o - start)
        t_max = np.where(step != 0, boundary * inv, np.inf)
    t_delta = inv
    vox = np.broadcast_to(start, (k, 3)).copy()
    flat_solid = solid.ravel()
    nx, ny = int(shape[0]), int(shape[1])
    rows = np.arange(k)
    active = np.any(vox != cells, axis=1)
    rows, vox, t_max, t_delta, step, tgt = (
        a[active] for a in (rows, vox, t_max, t_delta, step, cells)
    )
    while rows.size:
        axis = np.argmin(t_max, axis=1)
        r = np.arange(rows.size)
        vox[r, axis] += step[r, axis]
        t_max[r, axis] += t_delta[r, axis]
        arrived = np.all(vox == tgt, axis=1)
        blocked = ~arrived & flat_solid[(vox[:, 2] * ny + vox[:, 1]) * nx + vox[:, 0]]
        result[rows[blocked]] = False
        go = ~(arrived | blocked)
        if not go.all():
            rows, vox, t_max, t_delta, step, tgt = (
                a[go] for a in (rows, vox, t_max, t_delta, step, tgt)
            )
    return result


@dataclass(frozen=True)
class LookTable:
    """b(., f) for every look f at one viewpoint: row ``look`` of ``b`` (CSR, (looks, n))."""

    b: sparse.csr_matrix
    ev: sparse.csr_matrix  # 0/1 pattern of EV(f), same rows
    sensed: np.ndarray  # SS(x, y): cells any look here can sense (sorted flat indices)
    support: np.ndarray | None = None  # (n,) bool: the only cells a belief can weigh
    # Row cells in the kernels' index dtype (_kernels.INDEX): int32 halves the bytes every
    # operation reads under numba; numpy's fancy indexing wants intp.
    cells: np.ndarray = field(init=False)
    ev_flat: np.ndarray = field(init=False)

    # The rows restricted to ``support`` for Bayes updates: a cell off the support has zero
    # belief forever, so updating it is wasted work (~89 % of Omega(f) on office).
    upd_indptr: np.ndarray = field(init=False)
    upd_cells: np.ndarray = field(init=False)
    upd_vals: np.ndarray = field(init=False)
    upd_miss: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        cells = self.b.indices.astype(_kernels.INDEX, copy=False)
        object.__setattr__(self, "cells", cells)
        object.__setattr__(self, "ev_flat", self.ev.indices.astype(_kernels.INDEX, copy=False))
        if self.support is None:
            keep, position = np.ones(cells.size, bool), cells
        else:
            keep = self.support[cells]
            position = (np.cumsum(self.support) - 1)[cells]  # rank of a cell in the support
        kept = np.concatenate([[0], np.cumsum(keep)])
        indptr = kept[self.b.indptr].astype(np.int64)  # row r keeps kept[p[r]:p[r+1]]
        object.__setattr__(self, "upd_indptr", indptr)
        object.__setattr__(self, "upd_cells", position[keep].astype(_kernels.INDEX))
        object.__setattr__(self, "upd_vals", self.b.data[keep])
        object.__setattr__(self, "upd_miss", 1.0 - self.b.data[keep])  # one multiply per update

    @functools.cached_property
    def nbytes(self) -> int:
        """Bytes held by the arrays the table was built with (what the bounded cache
        counts), fixed at the first read: scipy may later swap a matrix's index arrays
        (which would change the identity test below), and the lazily derived ``omega`` and
        ``b_support`` are not counted."""
        m = (self.b, self.ev)
        extra = [self.sensed, self.upd_indptr, self.upd_cells, self.upd_vals, self.upd_miss]
        extra += [
            x for x, y in ((self.cells, self.b), (self.ev_flat, self.ev)) if x is not y.indices
        ]
        return sum(x.data.nbytes + x.indices.nbytes + x.indptr.nbytes for x in m) + sum(
            x.nbytes for x in extra
        )

    def row(self, look: int) -> tuple[np.ndarray, np.ndarray]:
        """(cells, values) of b(., f), the influence range Omega(f) and its b."""
        a, z = self.b.indptr[look], self.b.indptr[look + 1]
        return self.cells[a:z], self.b.data[a:z]

    def update_args(self, look: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(positions, b, 1 - b) of a look on the support only: the arguments of
        :meth:`Belief.update` for a belief kept over the support cells (positions index
        the sorted support; they are the cells themselves when there is no support)."""
        a, z = self.upd_indptr[look], self.upd_indptr[look + 1]
        return self.upd_cells[a:z], self.upd_vals[a:z], self.upd_miss[a:z]

    @functools.cached_property
    def omega(self) -> sparse.csr_matrix:
        """The 0/1 pattern of Omega(f) for every look (b's nonzeros, sharing b's index
        arrays): ES(f) sums E over it."""
        b = self.b
        return sparse.csr_matrix((np.ones(b.nnz), b.indices, b.indptr), shape=b.shape)

    @functools.cached_property
    def b_support(self) -> sparse.csr_matrix:
        """b restricted to the support, (looks, support size), columns in support order:
        scores a belief kept over the support in O(nnz on the support)."""
        k = self.b.shape[1] if self.support is None else int(self.support.sum())
        return sparse.csr_matrix(
            (self.upd_vals, self.upd_cells, self.upd_indptr), shape=(self.b.shape[0], k)
        )

    def effective_volume(self, look: int) -> np.ndarray:
        """EV(f): cells with b at or above the recognizer's EV threshold."""
        a, z = self.ev.indptr[look], self.ev.indptr[look + 1]
        return self.ev_flat[a:z]

    def ev_cells(self, look: int) -> np.ndarray:
        """Deprecated name of :meth:`effective_volume` (``ev_cells`` in infos is a count)."""
        warnings.warn(
            "LookTable.ev_cells is LookTable.effective_volume; the old name will go",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.effective_volume(look)


class DetectionModel:
    """b(c, f) for a region, a camera and recognizers, cached per viewpoint with bounded memory.

    Looks are indexed ``((pan * n_tilts + tilt) * n_zooms + zoom) * n_recognizers + rec``.
    """

    def __init__(
        self,
        region: Region,
        pans: tuple[float, ...],
        tilts: tuple[float, ...],
        zooms: tuple[tuple[float, float], ...],
        reference_zoom: tuple[float, float],
        recognizers: tuple[Recognizer, ...],
        cache_bytes: int = CACHE_BYTES,
        support: np.ndarray | None = None,
    ) -> None:
        self.region = region
        self.pans, self.tilts, self.zooms = tuple(pans), tuple(tilts), tuple(zooms)
        self.reference_zoom = reference_zoom
        self.recognizers = tuple(recognizers)
        self.cache_bytes = int(cache_bytes)
        self.support = None if support is None else np.asarray(support, dtype=bool)
        self._parts: list[tuple[int, int, int, int]] = [
            (int(p), int(t), int(z), int(r)) for p, t, z, r in np.ndindex(*self.shape)
        ]
        # the LRU cache of tables; the lock keeps it and its byte count consistent when
        # threads share one model (envs of a vector env in threads)
        self._tables: OrderedDict[int, LookTable] = OrderedDict()
        self._sizes: dict[int, int] = {}  # viewpoint -> the bytes counted for its table
        self._bytes = 0
        self._lock = threading.Lock()
        self._centres = region.cell_centres()
        self._free = np.flatnonzero(~region.solid.ravel())
        tw0, th0 = (math.tan(a / 2) for a in reference_zoom)
        # Farthest depth l any zoom brings into range, then the farthest cell centre that can
        # project inside the widest image at that depth.
        depth = 0.0
        for w, h in self.zooms:
            scale = math.sqrt(math.tan(w / 2) * math.tan(h / 2) / (tw0 * th0))
            depth = max(depth, max(r.b0.max_range for r in self.recognizers) / scale)
        widest = max(math.tan(w / 2) ** 2 + math.tan(h / 2) ** 2 for w, h in self.zooms)
        self.max_distance = depth * math.sqrt(1.0 + widest)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_lock"]  # a lock cannot be pickled (a model sent to a subprocess)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._lock = threading.Lock()

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """(pans, tilts, zooms, recognizers): the look grid."""
        return (len(self.pans), len(self.tilts), len(self.zooms), len(self.recognizers))

    @functools.cached_property
    def support_cells(self) -> np.ndarray | None:
        """Sorted flat indices of the support (None: every cell)."""
        return None if self.support is None else np.flatnonzero(self.support)

    @functools.cached_property
    def n_looks(self) -> int:
        """Number of looks at a viewpoint: pans x tilts x zooms x recognizers."""
        return int(np.prod(self.shape))

    def look_index(self, pan: int, tilt: int, zoom: int, rec: int) -> int:
        """The flat look index of (pan, tilt, zoom, recognizer) indices."""
        return int(np.ravel_multi_index((pan, tilt, zoom, rec), self.shape))

    def look_components(self, look: int) -> tuple[int, int, int, int]:
        """(pan, tilt, zoom, recognizer) indices of a look."""
        return self._parts[as_index(look, len(self._parts), "look")]

    def visible_from(self, viewpoint: int) -> tuple[np.ndarray, np.ndarray]:
        """Free cells within sensing distance and unoccluded from the viewpoint's camera:
        (flat indices, offsets from the camera centre (k, 3))."""
        as_index(viewpoint, len(self.region.viewpoints), "viewpoint")
        origin = self.region.camera_position(viewpoint)
        offsets = self._centres[self._free] - origin
        near = np.einsum("ij,ij->i", offsets, offsets) <= self.max_distance**2
        cand = self._free[near]
        nz, ny, nx = self.region.shape
        ijk = np.stack([cand % nx, (cand // nx) % ny, cand // (nx * ny)], axis=1)
        vis = visible_cells(self.region.solid, self.region.cell_size, origin, ijk)
        return cand[vis], offsets[near][vis]

    def _build(self, viewpoint: int) -> LookTable:
        cells, offsets = self.visible_from(viewpoint)
        n = self.region.n
        tw0, th0 = (math.tan(a / 2) for a in self.reference_zoom)
        b_rows, ev_rows = [], []
        for pan in self.pans:
            for tilt in self.tilts:
                cam = offsets @ camera_basis(pan, tilt).T
                z = cam[:, 2]
                front = z > 1e-9
                zf = np.where(front, z, 1.0)
                tx, ty = cam[:, 0] / zf, cam[:, 1] / zf
                for w, h in self.zooms:
                    tw, th = math.tan(w / 2), math.tan(h / 2)
                    inside = front & (np.abs(tx) <= tw) & (np.abs(ty) <= th)
                    sel = np.flatnonzero(inside)
                    theta0, delta0, l0 = zoom_transform_tan(
                        tx[sel], ty[sel], z[sel], tw, th, tw0, th0
                    )
                    for rec in self.recognizers:
                        # interpolation can overshoot 1 by an ulp; a probability cannot
                        b = np.minimum(rec.b0(theta0, delta0, l0), 1.0)
                        keep = b > 0.0
                        idx, val = cells[sel[keep]], b[keep]
                        b_rows.append((idx, val))
                        ev_rows.append(idx[val >= rec.ev_threshold])
        b_mat = _csr(b_rows, n)
        ev_mat = _csr([(e, np.ones(e.size)) for e in ev_rows], n)
        sensed = np.unique(b_mat.indices)
        return LookTable(b_mat, ev_mat, sensed, self.support)

    @functools.cached_property
    def cache_key(self) -> str:
        """The disk-cache key of this model's look tables: everything they depend on."""
        region = self.region
        cameras = np.array([region.camera_position(v) for v in range(len(region.viewpoints))])
        parts = [
            _TABLE_FORMAT,
            region.solid,
            region.cell_size,
            cameras,
            self.pans,
            self.tilts,
            self.zooms,
            self.reference_zoom,
            [(r.b0.fingerprint, r.ev_threshold) for r in self.recognizers],
            self.max_distance,
            np.zeros(0, bool) if self.support is None else self.support,
        ]
        return table_cache.model_key(parts)

    def _load_or_build(self, viewpoint: int) -> LookTable:
        """The table from the disk cache, or built (and then written there)."""
        key = self.cache_key
        cached = table_cache.load_table(key, viewpoint, self.n_looks, self.region.n)
        if cached is not None:
            return LookTable(*cached, self.support)
        tab = self._build(viewpoint)
        table_cache.save_table(key, viewpoint, tab.b, tab.ev, tab.sensed)
        return tab

    def table(self, viewpoint: int) -> LookTable:
        """All looks at ``viewpoint`` (built on first use, then cached)."""
        if not 0 <= viewpoint < len(self.region.viewpoints):
            raise ValueError(
                f"viewpoint must lie in [0, {len(self.region.viewpoints)}), got {viewpoint!r}"
            )
        with self._lock:
            tab = self._tables.get(viewpoint)
            if tab is not None:
                self._tables.move_to_end(viewpoint)
                return tab
        # built outside the lock: threads build different viewpoints in parallel
        built = self._load_or_build(viewpoint)
        with self._lock:
            tab = self._tables.get(viewpoint)
            if tab is not None:  # another thread built it meanwhile: keep one copy
                self._tables.move_to_end(viewpoint)
                return tab
            self._tables[viewpoint] = built
            # the count added is the count removed: exact whatever the table does meanwhile
            self._sizes[viewpoint] = size = built.nbytes
            self._bytes += size
            while self._bytes > self.cache_bytes and len(self._tables) > 1:
                old, _ = self._tables.popitem(last=False)
                self._bytes -= self._sizes.pop(old)
        return built

    @property
    def cached_bytes(self) -> int:
        """Bytes of the look tables held in memory now."""
        return self._bytes

    @functools.cached_property
    def sensed_matrix(self) -> sparse.csr_matrix:
        """(V, n) 0/1 matrix: row v is SS(x_v, y_v), the cells some look at v can sense
        (builds every viewpoint's table once)."""
        rows = [self.table(v).sensed for v in range(len(self.region.viewpoints))]
        indptr = np.concatenate([[0], np.cumsum([r.size for r in rows])])
        data = np.ones(int(indptr[-1]))
        return sparse.csr_matrix(
            (data, np.concatenate(rows), indptr), shape=(len(rows), self.region.n)
        )

    @functools.cached_property
    def b_support_stacked(self) -> sparse.csr_matrix:
        """Every viewpoint's :attr:`LookTable.b_support` stacked, (V * looks, support):
        row ``v * n_looks + f`` is look f at v (builds every viewpoint's table once; kept
        beside the bounded table cache), so one compiled call scores the looks of all of an
        agent's moves."""
        rows = [self.table(v).b_support for v in range(len(self.region.viewpoints))]
        return sparse.vstack(rows, format="csr")

    @functools.cached_property
    def sensed_support(self) -> sparse.csr_matrix:
        """:attr:`sensed_matrix` restricted to the support (columns in support order)."""
        cells = self.support_cells
        return self.sensed_matrix if cells is None else self.sensed_matrix[:, cells].tocsr()

    def detection(self, viewpoint: int, look: int) -> tuple[np.ndarray, np.ndarray]:
        """Sparse b(., f): (cell indices of Omega(f), their detection values)."""
        if not 0 <= look < self.n_looks:
            raise ValueError(f"look must lie in [0, {self.n_looks}), got {look!r}")
        return self.table(viewpoint).row(look)

    def dense(self, viewpoint: int, look: int) -> np.ndarray:
        """b(., f) as a dense length-n vector (for tests and reference computations)."""
        idx, val = self.detection(viewpoint, look)
        out = np.zeros(self.region.n)
        out[idx] = val
        return out


# bumped whenever _build computes different values for the same inputs (2: b clipped at 1)
_TABLE_FORMAT = 2


def _csr(rows: list[tuple[np.ndarray, np.ndarray]], n: int) -> sparse.csr_matrix:
    indptr = np.zeros(len(rows) + 1, dtype=np.int64)
    indptr[1:] = np.cumsum([r[0].size for r in rows])
    indices = np.concatenate([r[0] for r in rows]).astype(np.int32) if rows else np.zeros(0)
    data = np.concatenate([r[1] for r in rows]) if rows else np.zeros(0)
    return sparse.csr_matrix((data, indices, indptr), shape=(len(rows), n))
