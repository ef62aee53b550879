"""Scenario descriptions: frozen, validated dataclasses loaded from YAML.

Every key is checked by the one config loader (:mod:`cosearch.config`: :func:`build` for the
sections its dataclasses describe, ``robot``, ``communication`` and each prior, and a
:class:`~cosearch.config.Section` for the rest): an unknown key, a wrong type or an
out-of-range value raises ``ScenarioError`` naming the key path (``region.cell_size``) and
the value. Angles in the
files are in degrees (keys end in ``_deg``); the dataclasses hold radians.
"""

from __future__ import annotations

import copy
import functools
import math
import os
import stat
from collections.abc import Mapping
from dataclasses import dataclass
from dataclasses import field as _field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from cosearch.config import ConfigError, Section, between, build, check_fields, number, vector
from cosearch.config import key_text as _key_text
from cosearch.config import preview as _preview

__all__ = [
    "LIMITS",
    "REPEAT_LOOKS",
    "SPLITS",
    "AgentsSpec",
    "CameraSpec",
    "CommunicationSpec",
    "FurnitureSpec",
    "LayoutsSpec",
    "Limits",
    "PriorSpec",
    "RecognizerSpec",
    "RegionSpec",
    "RobotSpec",
    "Scenario",
    "ScenarioError",
    "TargetSpec",
    "WallSpec",
    "configs_dir",
    "load_scenario",
    "merge_mappings",
    "read_yaml",
    "scenario_names",
]


class ScenarioError(ConfigError):
    """A scenario file or override is malformed; the message names the key and value."""


@dataclass(frozen=True)
class Limits:
    """Bounds on what a scenario may ask for, checked before anything is allocated.

    Each bound has at least 8x headroom over the shipped scenarios (``warehouse``: 115,200
    cells, 185 viewpoints, 144 looks, 8 agents); together they keep a model's arrays within
    a few GB. Pass a larger ``Limits`` to :func:`load_scenario` for bigger instances.
    """

    cells: int = 2_000_000  # n = nx ny nz
    agent_cells: int = 20_000_000  # m n: every agent holds maps over all cells
    viewpoints: int = 4_096  # lattice points (upper bound from the grid)
    viewpoint_floor: int = 50_000_000  # viewpoints x floor cells: the shortest-path table
    looks: int = 4_096  # pans x tilts x zooms x recognizers
    look_cells: int = 50_000_000  # looks x n: the worst-case look table of one viewpoint
    agents: int = 64
    items: int = 10_000  # walls + furniture
    item_cells: int = 200_000_000  # (walls + furniture) x n: the rasterisation work
    doors: int = 1_000  # per wall
    operations: int = 100_000  # budget / shortest operation time, per agent
    table_points: int = 10_000_000  # entries of a recognizer's b0 table (.npz)
    layouts: int = 1_024  # procedural layouts of one split
    yaml_bytes: int = 1_048_576
    yaml_depth: int = 32
    yaml_nodes: int = 100_000  # counting every alias expansion


LIMITS = Limits()


class _Section(Section):
    """A scenario section: its mistakes are ScenarioErrors."""

    error = ScenarioError


_number = functools.partial(number, error=ScenarioError)
_vector = functools.partial(vector, error=ScenarioError)


def _angle_deg(value: Any, key: str, *, lo: float, hi: float) -> float:
    """A config angle in degrees in the open interval (lo, hi) -> radians."""
    return math.radians(_number(value, key, lo, hi, lo_open=True, hi_open=True))


@dataclass(frozen=True)
class WallSpec:
    """An axis-aligned wall from ``start`` to ``end`` (metres), full height, with doorways.

    ``doors`` are intervals [a, b] in metres along the wall measured from ``start``; the
    cells of a doorway are free below ``door_height``.
    """

    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float
    doors: tuple[tuple[float, float], ...]
    door_height: float


@dataclass(frozen=True)
class FurnitureSpec:
    """A solid box [min, max] in metres; its top surface is where a target may rest."""

    kind: str
    min: tuple[float, float, float]
    max: tuple[float, float, float]


@dataclass(frozen=True)
class RegionSpec:
    """The ``region`` section: size (x, y, z) and cell size in metres, walls, furniture."""

    size: tuple[float, float, float]
    cell_size: float
    walls: tuple[WallSpec, ...]
    furniture: tuple[FurnitureSpec, ...]


@dataclass(frozen=True)
class RobotSpec:
    """The ``robot`` section: camera height, clearance, speed (m/s), viewpoint spacing."""

    camera_height: float = _field(metadata=between(lo=0.0, lo_open=True))
    clearance: float = _field(metadata=between(lo=0.0))
    speed: float = _field(metadata=between(lo=0.0, lo_open=True))
    viewpoint_spacing: float = _field(metadata=between(lo=0.0, lo_open=True))

    def __post_init__(self) -> None:
        check_fields(self, lambda k: f"robot.{k}", ScenarioError)


@dataclass(frozen=True)
class CameraSpec:
    """The ``camera`` section: pans, tilts and zooms (radians), slew rates and times."""

    pans: tuple[float, ...]
    tilts: tuple[float, ...]
    zooms: tuple[tuple[float, float], ...]
    reference_zoom: tuple[float, float]
    pan_rate: float
    tilt_rate: float
    zoom_time: float
    picture_time: float
    update_time: float


@dataclass(frozen=True)
class RecognizerSpec:
    """A recognition algorithm: its time cost, its b0 and the EV threshold fraction."""

    name: str
    time: float
    effective_fraction: float
    kind: str  # "analytic" or "table"
    peak: float = 1.0
    near: float = 0.0
    far: float = 1.0
    border_falloff: float = 0.3
    table: str | None = None


@dataclass(frozen=True)
class TargetSpec:
    """The ``target`` section: p_out and the surface weights of the true distribution."""

    p_out: float
    surface_weights: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class PriorSpec:
    """An agent's prior: the truth mixed with a misleading map, ``reliability`` in [0, 1]."""

    reliability: float = _field(metadata=between(0.0, 1.0))
    p_out: float = _field(metadata=between(0.0, 1.0, hi_open=True))

    def __post_init__(self) -> None:
        check_fields(self, error=ScenarioError)


@dataclass(frozen=True)
class AgentsSpec:
    """The ``agents`` section: team size, priors, starts and (optional) speeds."""

    count: int
    priors: tuple[PriorSpec, ...]
    starts: tuple[tuple[float, float], ...] | None  # None: random viewpoints per episode
    # m/s per agent, a heterogeneous team; None: every robot moves at robot.speed
    speeds: tuple[float, ...] | None = None


@dataclass(frozen=True)
class CommunicationSpec:
    """How a broadcast reaches each teammate (object_search_v1; v0 is instant and lossless).

    ``delay``: seconds from send to delivery; ``range``: metres between sender and receiver
    at send time beyond which the message is lost (None: unlimited); ``loss``: probability
    that one receiver misses one message (drawn independently per receiver and message).
    The defaults are the paper's: instant, unlimited, lossless.
    """

    delay: float = _field(default=0.0, metadata=between(lo=0.0))
    range: float | None = _field(default=None, metadata=between(lo=0.0))
    loss: float = _field(default=0.0, metadata=between(0.0, 1.0))

    def __post_init__(self) -> None:
        check_fields(self, lambda k: f"communication.{k}", ScenarioError)


REPEAT_LOOKS = ("none", "independent")
SPLITS = ("train", "test")
LAYOUT_KINDS = ("table", "shelf")  # the furniture random_office_layout places


@dataclass(frozen=True)
class LayoutsSpec:
    """Procedural layouts: each episode's region is one of ``count`` seeded random offices
    (:func:`cosearch.random_office_layout` over ``region.size`` and ``region.cell_size``) of
    ``split``. Layout i of a split draws from the stream (``seed``, split, i): the train
    and test layouts of one seed are disjoint, and a layout's index names it for good."""

    split: str = "train"
    count: int = 64
    seed: int = 0
    rooms: int = 3
    tables_per_room: int = 2
    shelves_per_room: int = 1


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: every section of the YAML file as a frozen spec."""

    name: str
    region: RegionSpec
    robot: RobotSpec
    camera: CameraSpec
    recognizers: tuple[RecognizerSpec, ...]
    target: TargetSpec
    agents: AgentsSpec
    budget: float
    base_dir: str = "."
    communication: CommunicationSpec = CommunicationSpec()
    # "none": an exact repeat of an operation the team executed carries no new information
    # (the paper: "repeated actions are avoided"); "independent": a fresh i.i.d. trial;
    # None (unset): the env version's own rule (v1: "none"; v0 knows only "independent")
    repeat_looks: str | None = None
    layouts: LayoutsSpec | None = None  # None: the one region of the file

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], base_dir: str | Path = ".", *, limits: Limits = LIMITS
    ) -> Scenario:
        """Validate a scenario mapping (as read from YAML), within ``limits``."""
        _check_tree(data, "scenario", limits)
        top = _Section(data, "")
        name = top.get("name", "scenario")
        if not isinstance(name, str):
            raise ScenarioError(f"name must be a string, got {_preview(name)}")
        region = _region(top.section("region"), limits)
        robot = top.build("robot", RobotSpec)
        camera = _camera(top.section("camera"), limits)
        recognizers = _recognizers(top.items("recognizers", most=limits.looks))
        target = _target(top.section("target"))
        agents = _agents(top.section("agents"), limits)
        budget = top.number("budget", lo=0.0, lo_open=True)
        communication = top.build("communication", CommunicationSpec, {})
        layouts = top.get("layouts", None)
        if layouts is not None:
            layouts = _layouts(_Section(layouts, "layouts"), region, agents, target, limits)
        repeat_looks = top.get("repeat_looks", None)
        if repeat_looks is not None and repeat_looks not in REPEAT_LOOKS:
            raise ScenarioError(
                f"repeat_looks must be one of {list(REPEAT_LOOKS)}, got {_preview(repeat_looks)}"
            )
        top.done()
        kinds = {k for k, _ in target.surface_weights}
        for i, f in enumerate(region.furniture):
            if f.kind not in kinds:
                raise ScenarioError(
                    f"region.furniture[{i}].kind {_preview(f.kind)} has no weight in "
                    f"target.surface_weights {_preview(sorted(kinds))}"
                )
        if robot.camera_height >= region.size[2]:
            raise ScenarioError(
                f"robot.camera_height {_preview(robot.camera_height)} must be below the region "
                f"height {_preview(region.size[2])}"
            )
        for i, xy in enumerate(agents.starts or ()):
            if not all(0.0 <= v <= side for v, side in zip(xy, region.size, strict=False)):
                raise ScenarioError(
                    f"agents.starts[{i}] {list(xy)} lies outside region.size {list(region.size)}"
                )
        _check_sizes(region, robot, camera, recognizers, agents, budget, limits)
        return cls(
            name,
            region,
            robot,
            camera,
            recognizers,
            target,
            agents,
            budget,
            str(base_dir),
            communication,
            repeat_looks,
            layouts,
        )

    def table_path(self, rec: RecognizerSpec) -> Path:
        """The .npz lookup table of a table recognizer, relative to the scenario file."""
        return Path(self.base_dir, rec.table) if rec.table else Path()


def _region(s: Section, limits: Limits) -> RegionSpec:
    size = s.vector("size", 3, lo=0.0, lo_open=True)
    cell = s.number("cell_size", lo=0.0, lo_open=True)
    for i, axis in enumerate("xyz"):
        if size[i] < cell:
            raise ScenarioError(f"region.size[{i}] ({axis}) {size[i]!r} is below cell_size {cell}")
    cells = math.prod(x / cell for x in size)  # a float: 1e300 / 0.25 stays representable
    if cells > limits.cells:
        raise ScenarioError(
            f"region.size {list(size)} at cell_size {cell} gives {cells:.3g} cells; "
            f"at most {limits.cells:,} are allowed"
        )
    walls = []
    for i, raw in enumerate(s.items("walls", [], most=limits.items)):
        w = _Section(raw, s.key(f"walls[{i}]"))
        start = w.vector("start", 2)
        end = w.vector("end", 2)
        if start[0] != end[0] and start[1] != end[1]:
            raise ScenarioError(
                f"{w.path} must be axis-aligned, got start={list(start)} end={list(end)}"
            )
        length = abs(end[0] - start[0]) + abs(end[1] - start[1])
        doors = []
        for j, d in enumerate(w.items("doors", [], most=limits.doors)):
            a, b = _vector(d, w.key(f"doors[{j}]"), 2, lo=0.0, hi=length)
            if b <= a:
                raise ScenarioError(f"{w.key(f'doors[{j}]')} must have a < b, got {_preview(d)}")
            doors.append((a, b))
        thickness = w.number("thickness", cell, lo=0.0, lo_open=True)
        for k in (0, 1):  # a wall that no cell of the region holds would vanish silently
            first, last = sorted((start[k], end[k]))
            if last + thickness / 2 <= 0.0 or first - thickness / 2 >= size[k]:
                raise ScenarioError(
                    f"{w.path} lies wholly outside the region (size {list(size)}), got "
                    f"start={list(start)} end={list(end)}"
                )
        walls.append(
            WallSpec(
                start,
                end,
                thickness,
                tuple(doors),
                w.number("door_height", 2.0, lo=0.0, lo_open=True),
            )
        )
        w.done()
    furniture = []
    for i, raw in enumerate(s.items("furniture", [], most=limits.items)):
        f = _Section(raw, s.key(f"furniture[{i}]"))
        kind = f.get("kind")
        if not isinstance(kind, str):
            raise ScenarioError(f"{f.key('kind')} must be a string, got {_preview(kind)}")
        lo = f.vector("min", 3, lo=0.0)
        hi = f.vector("max", 3, lo=0.0)
        if any(b <= a for a, b in zip(lo, hi, strict=True)):
            raise ScenarioError(f"{f.path} needs min < max on every axis, got {lo} {hi}")
        if any(a >= extent for a, extent in zip(lo, size, strict=True)):
            raise ScenarioError(
                f"{f.path} lies wholly outside the region (size {list(size)}), got min {list(lo)}"
            )
        furniture.append(FurnitureSpec(kind, lo, hi))
        f.done()
    s.done()
    return RegionSpec(size, cell, tuple(walls), tuple(furniture))


def _camera(s: Section, limits: Limits) -> CameraSpec:
    def angles(name: str, lo: float, hi: float) -> tuple[float, ...]:
        values = s.items(name, most=limits.looks)
        if not values:
            raise ScenarioError(f"{s.key(name)} must not be empty")
        return tuple(
            _angle_deg(v, f"{s.key(name)}[{i}]", lo=lo, hi=hi) for i, v in enumerate(values)
        )

    def zoom(value: Any, key: str) -> tuple[float, float]:
        if not isinstance(value, list | tuple) or len(value) != 2:
            raise ScenarioError(f"{key} must be [width_deg, height_deg], got {_preview(value)}")
        w, h = (_angle_deg(v, f"{key}[{i}]", lo=0.0, hi=180.0) for i, v in enumerate(value))
        return w, h

    pans_value = s.get("pans_deg")
    if isinstance(pans_value, int) and not isinstance(pans_value, bool):
        if not 1 <= pans_value <= limits.looks:
            raise ScenarioError(
                f"{s.key('pans_deg')} must lie in [1, {limits.looks}] when a count, "
                f"got {_preview(pans_value)}"
            )
        pans = tuple(2 * math.pi * i / pans_value for i in range(pans_value))
    else:
        pans = angles("pans_deg", -360.0, 360.0)
    zooms = tuple(
        zoom(v, f"{s.key('zooms_deg')}[{i}]")
        for i, v in enumerate(s.items("zooms_deg", most=limits.looks))
    )
    if not zooms:
        raise ScenarioError(f"{s.key('zooms_deg')} must not be empty")
    spec = CameraSpec(
        pans=pans,
        tilts=angles("tilts_deg", -90.0, 90.0),
        zooms=zooms,
        reference_zoom=zoom(s.get("reference_zoom_deg"), s.key("reference_zoom_deg")),
        pan_rate=math.radians(s.number("pan_rate_deg", lo=0.0, lo_open=True)),
        tilt_rate=math.radians(s.number("tilt_rate_deg", lo=0.0, lo_open=True)),
        zoom_time=s.number("zoom_time", lo=0.0),
        picture_time=s.number("picture_time", lo=0.0),
        update_time=s.number("update_time", lo=0.0),
    )
    s.done()
    return spec


def _recognizers(items: list[Any]) -> tuple[RecognizerSpec, ...]:
    if not items:
        raise ScenarioError("recognizers must list at least one recognizer")
    out = []
    for i, raw in enumerate(items):
        s = _Section(raw, f"recognizers[{i}]")
        name = s.get("name")
        if not isinstance(name, str):
            raise ScenarioError(f"{s.key('name')} must be a string, got {_preview(name)}")
        time = s.number("time", lo=0.0)
        frac = s.number("effective_fraction", 0.5, lo=0.0, hi=1.0, lo_open=True)
        d = s.section("detection")
        kind = d.get("kind", "analytic")
        if kind == "analytic":
            near = d.number("near", lo=0.0)
            far = d.number("far", lo=0.0, lo_open=True)
            if far <= near:
                raise ScenarioError(
                    f"{d.key('far')} {_preview(far)} must exceed near {_preview(near)}"
                )
            rec = RecognizerSpec(
                name,
                time,
                frac,
                kind,
                peak=d.number("peak", lo=0.0, hi=1.0, lo_open=True),
                near=near,
                far=far,
                border_falloff=d.number("border_falloff", 0.3, lo=0.0, hi=1.0, hi_open=True),
            )
        elif kind == "table":
            table = d.get("file")
            if not isinstance(table, str):
                raise ScenarioError(f"{d.key('file')} must be a path string, got {_preview(table)}")
            rec = RecognizerSpec(name, time, frac, kind, table=table)
        else:
            raise ScenarioError(
                f"{d.key('kind')} must be 'analytic' or 'table', got {_preview(kind)}"
            )
        d.done()
        s.done()
        out.append(rec)
    names = [r.name for r in out]
    if len(set(names)) != len(names):
        raise ScenarioError(f"recognizers names must be unique, got {_preview(names)}")
    return tuple(out)


def _target(s: Section) -> TargetSpec:
    p_out = s.number("p_out", lo=0.0, hi=1.0, hi_open=True)
    weights = s.section("surface_weights")
    pairs = tuple((k, weights.number(k, lo=0.0)) for k in list(weights.data))
    weights.done()
    if "floor" not in dict(pairs):
        raise ScenarioError(f"{weights.path} must give a weight for 'floor'")
    if sum(v for _, v in pairs) <= 0:
        raise ScenarioError(
            f"{weights.path} must have a positive weight somewhere, got {_preview(pairs)}"
        )
    s.done()
    return TargetSpec(p_out, pairs)


def _layouts(
    s: Section, region: RegionSpec, agents: AgentsSpec, target: TargetSpec, limits: Limits
) -> LayoutsSpec:
    split = s.get("split", "train")
    if split not in SPLITS:
        raise ScenarioError(f"layouts.split must be one of {list(SPLITS)}, got {_preview(split)}")
    spec = LayoutsSpec(
        split,
        s.integer("count", 64, lo=1, hi=limits.layouts),
        s.integer("seed", 0, lo=0, hi=2**32 - 1),
        s.integer("rooms", 3, lo=1, hi=16),
        s.integer("tables_per_room", 2, lo=0, hi=16),
        s.integer("shelves_per_room", 1, lo=0, hi=16),
    )
    s.done()
    if region.walls or region.furniture:
        raise ScenarioError(
            "region.walls and region.furniture must be empty with layouts (each layout draws "
            "its own)"
        )
    if agents.starts is not None:
        raise ScenarioError(
            "agents.starts must be 'random' with layouts (a fixed start may "
            "lie inside a layout's furniture)"
        )
    weighted = {k for k, _ in target.surface_weights}
    missing = [k for k in LAYOUT_KINDS if k not in weighted]
    if missing:
        raise ScenarioError(
            f"target.surface_weights needs a weight for {missing[0]!r}: the layouts place "
            f"{list(LAYOUT_KINDS)}"
        )
    return spec


def _agents(s: Section, limits: Limits) -> AgentsSpec:
    count = s.integer("count", lo=1, hi=limits.agents)
    raw = s.get("priors", {"reliability": 1.0, "p_out": 0.5})
    items = raw if isinstance(raw, list) else [raw] * count
    if len(items) != count:
        raise ScenarioError(f"{s.key('priors')} must list {count} priors, got {len(items)}")
    priors = []
    for i, item in enumerate(items):
        where = s.key(f"priors[{i}]")
        priors.append(build(PriorSpec, item, (where + ".{}").format, error=ScenarioError))
    starts_raw = s.get("starts", "random")
    if starts_raw == "random":
        starts = None
    else:
        if not isinstance(starts_raw, list) or len(starts_raw) != count:
            raise ScenarioError(
                f"{s.key('starts')} must be 'random' or {count} [x, y] positions, "
                f"got {_preview(starts_raw)}"
            )
        starts = tuple(_vector(v, s.key(f"starts[{i}]"), 2) for i, v in enumerate(starts_raw))
    speeds_raw = s.get("speeds", None)
    speeds = None
    if speeds_raw is not None:
        if not isinstance(speeds_raw, list) or len(speeds_raw) != count:
            raise ScenarioError(
                f"{s.key('speeds')} must be null (robot.speed for all) or {count} speeds in "
                f"m/s, got {_preview(speeds_raw)}"
            )
        speeds = tuple(
            _number(v, s.key(f"speeds[{i}]"), lo=0.0, lo_open=True)
            for i, v in enumerate(speeds_raw)
        )
    s.done()
    return AgentsSpec(count, tuple(priors), starts, speeds)


def grid_shape(size: tuple[float, float, float], cell_size: float) -> tuple[int, int, int]:
    """(nx, ny, nz): the cells along each axis of a region's grid."""
    nx, ny, nz = (max(1, round(s / cell_size)) for s in size)
    return nx, ny, nz


def _check_sizes(
    region: RegionSpec,
    robot: RobotSpec,
    camera: CameraSpec,
    recognizers: tuple[RecognizerSpec, ...],
    agents: AgentsSpec,
    budget: float,
    limits: Limits,
) -> None:
    """The sizes the model will allocate, from the spec alone (nothing is built yet)."""
    nx, ny, nz = grid_shape(region.size, region.cell_size)
    n = nx * ny * nz
    step = max(1, round(robot.viewpoint_spacing / region.cell_size))
    viewpoints = math.ceil(nx / step) * math.ceil(ny / step)  # lattice points on the grid
    looks = len(camera.pans) * len(camera.tilts) * len(camera.zooms) * len(recognizers)
    shortest = camera.picture_time + camera.update_time + min(r.time for r in recognizers)
    walls, furniture = len(region.walls), len(region.furniture)
    grid = "region.size / region.cell_size"
    checks = (
        (agents.count * n, "agent_cells", f"agents.count {agents.count} x {n:,} cells ({grid})"),
        (viewpoints, "viewpoints", f"viewpoints ({grid} / robot.viewpoint_spacing)"),
        (
            viewpoints * nx * ny,
            "viewpoint_floor",
            f"viewpoints x floor cells ({grid}, robot.viewpoint_spacing)",
        ),
        (looks, "looks", "looks (camera.pans_deg x tilts_deg x zooms_deg x recognizers)"),
        (
            looks * n,
            "look_cells",
            f"looks x cells (camera.pans_deg x tilts_deg x zooms_deg x recognizers; {grid})",
        ),
        (walls + furniture, "items", "region.walls + region.furniture"),
        (
            (walls + furniture) * n,
            "item_cells",
            f"(region.walls + region.furniture) x cells ({grid})",
        ),
    )
    for value, field, what in checks:
        most = getattr(limits, field)
        if value > most:
            raise ScenarioError(
                f"the scenario asks for {value:,} {what}; at most {most:,} (Limits.{field})"
            )
    if shortest <= 0.0:
        raise ScenarioError(
            "camera.picture_time + camera.update_time + the fastest recognizers[].time must "
            "be > 0: an operation that takes no time never ends an episode"
        )
    if budget / shortest > limits.operations:
        raise ScenarioError(
            f"budget {budget!r} allows {budget / shortest:.3g} operations per agent (shortest: "
            f"camera.picture_time + update_time + recognizers[].time = {shortest:.3g} s); at "
            f"most {limits.operations:,} (Limits.operations)"
        )


def _check_tree(data: object, where: str, limits: Limits) -> None:
    """Nesting depth and node count of a parsed mapping, counting each alias expansion
    (YAML anchors share one object; a validator or message would walk every copy).
    Depth-first with one iterator per level: O(depth) memory, O(yaml_nodes) time."""
    nodes = 0
    stack: list[tuple[Any, object]] = [(iter([("", data)]), "")]
    while stack:
        try:
            key, value = next(stack[-1][0])
        except StopIteration:
            stack.pop()
            continue
        nodes += 1
        if nodes > limits.yaml_nodes or len(stack) > limits.yaml_depth:
            path = "".join(
                f"[{k}]" if isinstance(k, int) else f".{_key_text(k)}"
                for k in [*(k for _, k in stack[1:]), key]
            ).lstrip(".")
            if nodes > limits.yaml_nodes:
                raise ScenarioError(
                    f"{where}: {path or 'the top level'} makes it hold more than "
                    f"{limits.yaml_nodes:,} values (aliases expanded)"
                )
            raise ScenarioError(f"{where}: {path} nests deeper than {limits.yaml_depth} levels")
        if isinstance(value, Mapping):
            nodes += len(value)  # the keys
            stack.append((iter(value.items()), key))
        elif isinstance(value, list | tuple):
            stack.append((iter(enumerate(value)), key))


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that refuses deep nesting while composing (it recurses per level)."""

    max_depth = LIMITS.yaml_depth

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        self._depth = getattr(self, "_depth", 0) + 1
        try:
            if self._depth > self.max_depth:
                mark = self.peek_event().start_mark  # type: ignore[no-untyped-call]
                raise ScenarioError(
                    f"line {mark.line + 1}: nests deeper than {self.max_depth} levels"
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        try:
            return super().construct_yaml_int(node)
        except ValueError:  # more digits than Python converts
            raise ScenarioError(
                f"line {node.start_mark.line + 1}: an integer of {len(node.value):,} digits"
            ) from None


_BoundedLoader.add_constructor("tag:yaml.org,2002:int", _BoundedLoader.construct_yaml_int)


def read_yaml(
    path: Path,
    what: str = "scenario file",
    limits: Limits = LIMITS,
    error: type[ConfigError] = ScenarioError,
) -> Any:
    """The parsed content of a YAML file within ``limits.yaml_bytes`` and
    ``limits.yaml_depth`` (checked while reading); every failure is one ``error`` naming
    ``what`` and the file. The alias-expanded size is the validator's to check
    (:meth:`Scenario.from_dict` does)."""
    try:
        # non-blocking: opening a FIFO for reading would wait for a writer forever
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror}") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise error(f"cannot read {what} {path}: Is a directory")
        if not stat.S_ISREG(mode):
            raise error(f"{what} {path} is not a regular file")
        with os.fdopen(os.dup(fd), "rb") as f:
            raw = f.read(limits.yaml_bytes + 1)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror}") from None
    finally:
        os.close(fd)
    if len(raw) > limits.yaml_bytes:
        raise error(f"{what} {path} is larger than {limits.yaml_bytes:,} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            f"{what} {path} is not UTF-8 text (byte {exc.start} is "
            f"{raw[exc.start : exc.start + 1]!r})"
        ) from None
    try:
        return _load_bounded(text, limits)
    except ScenarioError as exc:
        raise error(f"{what} {path}: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        problem = getattr(exc, "problem", None) or str(exc)
        raise ScenarioError(f"YAML error in {where}: {problem}") from None


def _load_bounded(text: str, limits: Limits) -> Any:
    """YAML ``text`` parsed within ``limits.yaml_depth`` (huge ints refused too); raises
    ScenarioError or yaml.YAMLError for the caller to name its source."""
    loader = _BoundedLoader(text)
    loader.max_depth = limits.yaml_depth
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def parse_overrides(text: str, what: str = "override", limits: Limits = LIMITS) -> dict[str, Any]:
    """Scenario overrides written as YAML text (evaluate.py's ``--override``,
    ``TrainConfig.override``): a mapping, parsed within ``limits`` as scenario files are;
    an empty text is no override. Every failure is one ScenarioError naming ``what``."""
    if not text:
        return {}
    if len(text.encode()) > limits.yaml_bytes:
        raise ScenarioError(f"{what} is larger than {limits.yaml_bytes:,} bytes")
    try:
        data = _load_bounded(text, limits)
    except ScenarioError as exc:
        raise ScenarioError(f"{what}: {exc}") from None
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc)
        raise ScenarioError(f"{what} is not YAML: {' '.join(str(problem).split())}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{what} must be a YAML mapping, got {_preview(text)}")
    return data


def _read_yaml(path: Path, limits: Limits = LIMITS) -> dict[str, Any]:
    data = read_yaml(path, "scenario file", limits)
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario file {path} must hold a mapping, got {type(data).__name__}")
    return data


def configs_dir() -> Path:
    """The folder of the configs shipped in the package (cosearch/configs/: scenarios/,
    train/, pretrained/, suite.yaml, heuristics.yaml)."""
    return Path(str(resources.files("cosearch.configs")))


def _configs_dir() -> Path:
    """The shipped scenarios (configs/scenarios/)."""
    return configs_dir() / "scenarios"


def scenario_names() -> list[str]:
    """Names of the scenarios shipped in configs/scenarios/."""
    return sorted(p.stem for p in _configs_dir().glob("*.yaml"))


def merge_mappings(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``overrides`` merged in: nested mappings merge key by key (a copy)."""
    out = copy.deepcopy(dict(base))
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_mappings(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_scenario(
    scenario: str | Path = "office", *, limits: Limits = LIMITS, **overrides: Any
) -> Scenario:
    """Load a shipped scenario by name, or a YAML file by path, then apply ``overrides``.

    Overrides are merged into the file's mapping (nested mappings merge key by key) and
    validated with it, so an unknown override key is an error naming it. ``limits`` bounds
    the file and the model it describes (:class:`Limits`).
    """
    path = Path(scenario)
    if path.suffix not in (".yaml", ".yml"):
        path = _configs_dir() / f"{scenario}.yaml"
        if not path.is_file():
            raise ScenarioError(
                f"unknown scenario {_preview(str(scenario))}: not a shipped name "
                f"{scenario_names()} and not a .yaml path"
            )
    _check_tree(overrides, "scenario overrides", limits)
    data = merge_mappings(_read_yaml(path, limits), overrides)
    return Scenario.from_dict(data, base_dir=path.parent, limits=limits)
