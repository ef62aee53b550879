"""The search region: a 3D grid of cubic cells, solid cells, navigable floor and viewpoints.

Cells are indexed in C order of the (nz, ny, nx) map, flat index (iz * ny + iy) * nx + ix;
c_out is index n = nx * ny * nz of a belief vector.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix

from cosearch import table_cache
from cosearch.scenario import (
    FurnitureSpec,
    RegionSpec,
    RobotSpec,
    ScenarioError,
    WallSpec,
    grid_shape,
)

__all__ = ["MOVES", "Region", "build_region", "random_office_layout"]

FREE, WALL = 0, 1  # labels; furniture k has label 2 + k

# Move 0 stays; moves 1..8 step to the neighbouring lattice point in that direction.
MOVES = ((0, 0), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))
# A lattice step is allowed when the free path is at most this factor times its length:
# a step through a wall would need a detour via a distant door.
_DETOUR = 1.5


@dataclass(eq=False)
class Region:
    """The grid, what is solid, where a robot can stand and the viewpoint lattice."""

    shape: tuple[int, int, int]  # (nz, ny, nx)
    cell_size: float
    labels: np.ndarray  # (nz, ny, nx) int16: FREE, WALL, or 2 + furniture index
    furniture_kinds: tuple[str, ...]
    camera_height: float
    navigable: np.ndarray  # (ny, nx) bool
    viewpoints: np.ndarray  # (V, 2) int (iy, ix) floor cell of each viewpoint
    lattice: np.ndarray  # (V, 2) int (j, i) lattice coordinates
    neighbours: np.ndarray  # (V, len(MOVES)) int: target viewpoint of each move, -1 invalid
    path_length: np.ndarray  # (V, V) float: shortest free path in metres (inf unreachable)

    @functools.cached_property
    def n(self) -> int:
        """Number of cells, nx * ny * nz."""
        return int(np.prod(self.shape))

    @property
    def solid(self) -> np.ndarray:
        """(nz, ny, nx) bool: walls and furniture."""
        return self.labels != FREE

    def cell_centres(self) -> np.ndarray:
        """(n, 3) world coordinates (x, y, z) of every cell centre, in flat order (read-only)."""
        return self._centres

    @functools.cached_property
    def _centres(self) -> np.ndarray:
        nz, ny, nx = self.shape
        iz, iy, ix = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
        out = (np.stack([ix, iy, iz], axis=-1).reshape(-1, 3) + 0.5) * self.cell_size
        out.flags.writeable = False
        return out

    def camera_position(self, viewpoint: int) -> np.ndarray:
        """(x, y, z) in metres of the camera at ``viewpoint``."""
        iy, ix = self.viewpoints[viewpoint]
        cs = self.cell_size
        return np.array([(ix + 0.5) * cs, (iy + 0.5) * cs, self.camera_height])

    def viewpoint_xy(self) -> np.ndarray:
        """(V, 2) floor positions (x, y) in metres of all viewpoints."""
        return (self.viewpoints[:, ::-1] + 0.5) * self.cell_size

    def nearest_viewpoint(self, x: float, y: float) -> int:
        """The viewpoint closest to the floor position (x, y), in metres."""
        d = np.hypot(*(self.viewpoint_xy() - np.array([x, y])).T)
        return int(np.argmin(d))

    @functools.cached_property
    def max_step(self) -> float:
        """The longest lattice step in metres (1.0 on a lattice without moves): the scale of
        the ``closer`` action feature."""
        nb = self.neighbours
        steps = [self.path_length[v, t] for v in range(len(nb)) for t in nb[v, 1:] if t >= 0]
        return float(max(steps, default=1.0))

    @functools.cached_property
    def lattice_routes(self) -> tuple[np.ndarray, np.ndarray]:
        """(next_move, distance), both (V, V): the move index of the first lattice step from
        v towards g along shortest free paths (0 where g is v or unreachable), and the
        lattice path length in metres (inf: unreachable). Moves are lattice steps only, so
        this distance can exceed ``path_length``."""
        nb = self.neighbours
        V = len(nb)
        rows, cols, w = [], [], []
        for v in range(V):
            for m in range(1, nb.shape[1]):
                t = nb[v, m]
                if t >= 0:
                    rows.append(v)
                    cols.append(t)
                    w.append(self.path_length[v, t])
        graph = csr_matrix((w, (rows, cols)), shape=(V, V))
        from scipy.sparse.csgraph import dijkstra  # here: ~0.1 s to import

        dist, pred = dijkstra(graph, directed=True, return_predecessors=True)
        move_to = {(v, int(nb[v, m])): m for v in range(V) for m in range(1, nb.shape[1])}
        nxt = np.zeros((V, V), dtype=np.int64)
        for v in range(V):
            for g in range(V):
                if v == g or not np.isfinite(dist[v, g]):
                    continue
                step = g
                while pred[v, step] != v:
                    step = pred[v, step]
                nxt[v, g] = move_to[(v, int(step))]
        return nxt, dist


def _rasterise(spec: RegionSpec) -> tuple[np.ndarray, tuple[str, ...]]:
    cs = spec.cell_size
    nx, ny, nz = grid_shape(spec.size, cs)
    labels = np.zeros((nz, ny, nx), dtype=np.int16)
    x = (np.arange(nx) + 0.5) * cs
    y = (np.arange(ny) + 0.5) * cs
    z = (np.arange(nz) + 0.5) * cs
    for w in spec.walls:
        _add_wall(labels, w, x, y, z)
    for k, f in enumerate(spec.furniture):
        _add_box(labels, f, x, y, z, 2 + k)
    return labels, tuple(f.kind for f in spec.furniture)


def _add_wall(labels: np.ndarray, w: WallSpec, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> None:
    (x0, y0), (x1, y1) = w.start, w.end
    half = w.thickness / 2
    along_x = y0 == y1 and x0 != x1
    if along_x:
        lo, hi, at = min(x0, x1), max(x0, x1), y0
        s_along, s_across = x, y
    else:
        lo, hi, at = min(y0, y1), max(y0, y1), x0
        s_along, s_across = y, x
    in_along = (s_along >= lo - half) & (s_along <= hi + half)
    in_across = np.abs(s_across - at) <= half
    origin = x0 if along_x else y0
    sign = 1.0 if (x1 if along_x else y1) >= origin else -1.0
    pos = (s_along - origin) * sign  # distance along the wall from its start
    door = np.zeros_like(in_along)
    for a, b in w.doors:
        door |= (pos >= a) & (pos <= b)
    below_door = z < w.door_height
    for iz in range(labels.shape[0]):
        free_along = in_along & ~(door & below_door[iz])
        mask = np.outer(in_across, free_along) if along_x else np.outer(free_along, in_across)
        labels[iz][mask & (labels[iz] == FREE)] = WALL


def _add_box(
    labels: np.ndarray, f: FurnitureSpec, x: np.ndarray, y: np.ndarray, z: np.ndarray, label: int
) -> None:
    mx = (x >= f.min[0]) & (x <= f.max[0])
    my = (y >= f.min[1]) & (y <= f.max[1])
    mz = (z >= f.min[2]) & (z <= f.max[2])
    box = mz[:, None, None] & my[None, :, None] & mx[None, None, :]
    labels[box & (labels == FREE)] = label


REGION_FORMAT = 1  # bump whenever build_region computes its floor or paths differently
_FLOOR = ("navigable", "viewpoints", "lattice", "neighbours", "path_length")


def build_region(spec: RegionSpec, robot: RobotSpec) -> Region:
    """Rasterise walls and furniture, find the navigable floor and the viewpoint lattice.

    The floor, the lattice and its paths (the costly part: a distance transform and
    shortest paths) are kept in the disk cache of the look tables, keyed by everything they
    depend on; a cached entry that does not fit the region is rebuilt, never trusted."""
    labels, kinds = _rasterise(spec)
    parts = [spec, robot.camera_height, robot.clearance, robot.viewpoint_spacing]
    key = table_cache.model_key(parts, "regions", REGION_FORMAT)
    floor = labels.shape[1] * labels.shape[2]  # the viewpoints and paths lie on the floor
    cached = table_cache.load_arrays("regions", key, _FLOOR, 8 * floor * (floor + 64))
    if cached is not None and _fits(cached, labels.shape):
        return Region(
            shape=labels.shape,
            cell_size=spec.cell_size,
            labels=labels,
            furniture_kinds=kinds,
            camera_height=robot.camera_height,
            **cached,
        )
    region = _build_region(spec, robot, labels, kinds)
    table_cache.save_arrays("regions", key, {name: getattr(region, name) for name in _FLOOR})
    return region


def _fits(arrays: dict[str, np.ndarray], shape: tuple[int, ...]) -> bool:
    """Whether cached floor arrays are consistent with a grid of ``shape`` (nz, ny, nx)."""
    nav, vps, lattice = arrays["navigable"], arrays["viewpoints"], arrays["lattice"]
    nb, path = arrays["neighbours"], arrays["path_length"]
    _, ny, nx = shape
    V = len(vps)
    if nav.dtype != bool or nav.shape != (ny, nx) or V == 0:
        return False
    if vps.dtype != np.int64 or vps.shape != (V, 2) or lattice.dtype != np.int64:
        return False
    if lattice.shape != (V, 2) or nb.dtype != np.int64 or nb.shape != (V, len(MOVES)):
        return False
    if path.dtype != np.float64 or path.shape != (V, V):
        return False
    inside = (vps >= 0).all() and (vps[:, 0] < ny).all() and (vps[:, 1] < nx).all()
    return bool(
        inside
        and nav[vps[:, 0], vps[:, 1]].all()
        and ((nb >= -1) & (nb < V)).all()
        and not np.isnan(path).any()
        and (path >= 0).all()
        and (np.diag(path) == 0).all()
    )


def _build_region(
    spec: RegionSpec, robot: RobotSpec, labels: np.ndarray, kinds: tuple[str, ...]
) -> Region:
    nz, ny, nx = labels.shape
    cs = spec.cell_size
    cam_layer = int(robot.camera_height // cs)
    column_free = ~np.any(labels[: cam_layer + 1] != FREE, axis=0)
    # Distance from a free cell centre to the nearest blocked cell's face; outside the grid
    # counts as blocked.
    padded = np.pad(column_free, 1, constant_values=False)
    from scipy import ndimage  # here: ~0.12 s to import, needed only to build a region

    clearance = (ndimage.distance_transform_edt(padded)[1:-1, 1:-1] - 0.5) * cs
    navigable = column_free & (clearance >= robot.clearance)
    if not navigable.any():
        raise ScenarioError(
            f"region has no free floor for robot.clearance {robot.clearance!r} and "
            f"robot.camera_height {robot.camera_height!r} (see region.size, region.walls, "
            "region.furniture)"
        )
    side = max(nx, ny) * cs
    if robot.viewpoint_spacing > side:  # also keeps the lattice step a machine integer
        raise ScenarioError(
            f"robot.viewpoint_spacing {robot.viewpoint_spacing!r} m must be at most the "
            f"region's longest side, {side:g} m"
        )
    step = round(robot.viewpoint_spacing / cs)
    if step < 1:
        raise ScenarioError(
            f"robot.viewpoint_spacing {robot.viewpoint_spacing!r} is below cell_size {cs!r}"
        )
    off = step // 2
    jj, ii = np.meshgrid(np.arange(off, ny, step), np.arange(off, nx, step), indexing="ij")
    cand = np.stack([jj.ravel(), ii.ravel()], axis=1)
    keep = navigable[cand[:, 0], cand[:, 1]]
    viewpoints = cand[keep]
    if len(viewpoints) == 0:
        raise ScenarioError(
            f"no viewpoint of robot.viewpoint_spacing {robot.viewpoint_spacing!r} m lies on "
            "the free floor of the region (see region.size, region.walls, region.furniture, "
            "robot.clearance)"
        )
    lattice = (viewpoints - off) // step
    path = _floor_paths(navigable, viewpoints, cs)
    neighbours = _lattice_moves(lattice, path, robot.viewpoint_spacing)
    return Region(
        shape=(nz, ny, nx),
        cell_size=cs,
        labels=labels,
        furniture_kinds=kinds,
        camera_height=robot.camera_height,
        navigable=navigable,
        viewpoints=viewpoints,
        lattice=lattice,
        neighbours=neighbours,
        path_length=path,
    )


def _floor_paths(navigable: np.ndarray, viewpoints: np.ndarray, cs: float) -> np.ndarray:
    """Shortest 8-connected free paths (no corner cutting) between viewpoints, metres."""
    ny, nx = navigable.shape
    node = np.full((ny, nx), -1, dtype=np.int64)
    node[navigable] = np.arange(navigable.sum())
    rows, cols, lens = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = navigable[max(0, -dy) : ny - max(0, dy), max(0, -dx) : nx - max(0, dx)]
        sl_b = (slice(max(0, dy), ny - max(0, -dy)), slice(max(0, dx), nx - max(0, -dx)))
        b = navigable[sl_b]
        ok = a & b
        if dy and dx:  # diagonal: both orthogonal neighbours must be free too
            ok &= navigable[sl_b[0], max(0, -dx) : nx - max(0, dx)]
            ok &= navigable[max(0, -dy) : ny - max(0, dy), sl_b[1]]
        ia = node[max(0, -dy) : ny - max(0, dy), max(0, -dx) : nx - max(0, dx)][ok]
        ib = node[sl_b][ok]
        rows.append(ia)
        cols.append(ib)
        lens.append(np.full(ia.size, cs * math.hypot(dy, dx)))
    n = int(navigable.sum())
    graph = coo_matrix(
        (np.concatenate(lens), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    ).tocsr()
    src = node[viewpoints[:, 0], viewpoints[:, 1]]
    from scipy.sparse.csgraph import dijkstra  # here: ~0.1 s to import, only to build a region

    dist = dijkstra(graph, directed=False, indices=src)
    return dist[:, src]


def _lattice_moves(lattice: np.ndarray, path: np.ndarray, spacing: float) -> np.ndarray:
    index = {tuple(p): k for k, p in enumerate(lattice.tolist())}
    out = np.full((len(lattice), len(MOVES)), -1, dtype=np.int64)
    for k, (j, i) in enumerate(lattice.tolist()):
        for m, (di, dj) in enumerate(MOVES):
            t = index.get((j + dj, i + di))
            if t is not None and path[k, t] <= _DETOUR * spacing * math.hypot(di, dj) + 1e-9:
                out[k, m] = t
    return out


def random_office_layout(
    rng: np.random.Generator,
    size: tuple[float, float, float] = (10.0, 8.0, 2.5),
    cell_size: float = 0.25,
    rooms: int = 3,
    tables_per_room: int = 2,
    shelves_per_room: int = 1,
) -> RegionSpec:
    """A seeded random office: ``rooms`` side by side along x, each wall with a doorway,
    tables (0.75 m high) and shelves (1.2 m high, against the back wall) in every room."""
    if rooms < 1:
        raise ValueError(f"rooms must be >= 1, got {rooms}")
    sx, sy, _ = size
    # Room boundaries at distinct random positions, at least 2 m apart.
    cuts = np.sort(rng.uniform(0.2, 0.8, size=rooms - 1)) * sx
    bounds = np.concatenate([[0.0], cuts, [sx]])
    if np.any(np.diff(bounds) < 2.0):
        bounds = np.linspace(0.0, sx, rooms + 1)
    walls, furniture = [], []
    for x in bounds[1:-1]:
        x = round(float(x) / cell_size) * cell_size + cell_size / 2
        door_at = float(rng.uniform(0.5, sy - 1.5))
        walls.append(WallSpec((x, 0.0), (x, sy), cell_size, ((door_at, door_at + 1.0),), 2.0))
    for r in range(rooms):
        x0, x1 = float(bounds[r]) + 0.5, float(bounds[r + 1]) - 0.5
        for _ in range(tables_per_room):
            w, d = rng.uniform(0.8, 1.4), rng.uniform(0.6, 0.9)
            if x1 - x0 <= w:
                continue
            tx = rng.uniform(x0, x1 - w)
            ty = rng.uniform(1.0, sy - 1.0 - d)
            furniture.append(FurnitureSpec("table", (tx, ty, 0.0), (tx + w, ty + d, 0.75)))
        for _ in range(shelves_per_room):
            w = rng.uniform(0.8, 1.5)
            if x1 - x0 <= w:
                continue
            tx = rng.uniform(x0, x1 - w)
            furniture.append(FurnitureSpec("shelf", (tx, sy - 0.5, 0.0), (tx + w, sy, 1.2)))
    sz = float(size[2])
    return RegionSpec((float(sx), float(sy), sz), cell_size, tuple(walls), tuple(furniture))
