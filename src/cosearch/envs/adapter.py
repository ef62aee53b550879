"""What object_search_v0 and v1 share: the scenario, the spaces, the action encodings, the
observation writers and the layouts; each version's module holds its own dynamics
(:class:`cosearch.search.TeamSearch` for v0, :class:`cosearch.events.EventSearch` for v1)."""

from __future__ import annotations

import functools
import math
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Generic, NamedTuple, TypeVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from cosearch._checks import BOOLS, INTEGERS, as_count, as_index
from cosearch.camera import CameraState
from cosearch.envs.encoding import ExaminedEncoding
from cosearch.envs.features import ACTION_FEATURES as ACTION_FEATURES  # the names, public
from cosearch.envs.features import N_ACTION_FEATURES, action_feature_rows
from cosearch.layouts import LayoutSet, search_models
from cosearch.model import SearchModel
from cosearch.region import MOVES
from cosearch.scenario import load_scenario
from cosearch.search import SearchBase

ACTION_ENCODINGS = ("discrete", "multidiscrete")
MAP_VIEWS = ("3d", "2d")
# The ``vector`` observation, by name: the agent's own fields first, then x, y of each
# teammate (``mates``), then (object_search_v1 only) ``due``.
VECTOR_FIELDS = ("x", "y", "cos_pan", "sin_pan", "tilt", "zoom", "budget_left", "p_out")


def top_view(
    belief: np.ndarray,
    examined: np.ndarray,
    belief_out: np.ndarray | None = None,
    examined_out: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The 2-D map view of 3-D maps (..., nz, ny, nx), any leading batch axes: the belief
    summed over z, the examined map's maximum over z (the one writer of both engines)."""
    return belief.sum(axis=-3, out=belief_out), examined.max(axis=-3, out=examined_out)


def vector_slices(m: int, due: bool) -> dict[str, slice]:
    """Where each field of the ``vector`` observation lies for a team of ``m`` agents
    (``due``: object_search_v1's flag at the end)."""
    out = {name: slice(k, k + 1) for k, name in enumerate(VECTOR_FIELDS)}
    own = len(VECTOR_FIELDS)
    out["mates"] = slice(own, own + 2 * (m - 1))
    if due:
        out["due"] = slice(own + 2 * (m - 1), own + 2 * (m - 1) + 1)
    return out


def scenario_source(scenario: Any, overrides: Mapping[str, Any]) -> SearchModel | LayoutSet:
    """The model (or layout family) an env's ``scenario`` argument names: a shipped name or
    YAML path with ``overrides`` merged in, or a built model or family as it is."""
    if not isinstance(scenario, str | os.PathLike | SearchModel | LayoutSet):
        raise ValueError(
            "scenario must be a shipped scenario name, a YAML path, a SearchModel or a "
            f"LayoutSet, got {scenario!r} of type {type(scenario).__name__}"
        )
    if isinstance(scenario, SearchModel | LayoutSet):
        if overrides:
            raise ValueError(
                f"overrides {sorted(overrides)} need a scenario name or path, not a model"
            )
        return scenario
    path = scenario if isinstance(scenario, str) else Path(scenario)  # a PathLike is a path
    return search_models(load_scenario(path, **overrides))


RESET_OPTIONS = ("target", "layout")


class DecodedObservation(NamedTuple):
    """One agent's observation in the model's terms (:meth:`SearchEnv.decode_observation`)."""

    state: CameraState  # viewpoint, pan, tilt, zoom indices
    belief: np.ndarray  # (n + 1,) float64, normalised, c_out last
    examined: np.ndarray  # (n,) E(c) = sum_{j != i} E(a_j, c), the counts
    budget_left: float  # seconds
    mates: np.ndarray  # the teammates' viewpoints as the agent knows them (index order)
    allowed: np.ndarray | None  # (moves, looks) bool from the action mask, if there is one


class _RegionArrays(NamedTuple):
    occupancy: np.ndarray  # the static occupancy map every observation shares
    vp_xy: np.ndarray  # (V, 2) viewpoint x / X, y / Y
    vp_xy_list: list
    move_masks: np.ndarray  # (V, len(MOVES)) int8
    flat_masks: np.ndarray  # (V, N) int8, the Discrete mask of each viewpoint
    max_step: float  # the longest lattice step (m)
    xy_index: dict[tuple[np.float32, np.float32], int]  # vp_xy -> viewpoint


# the search a version's env steps (v0: lockstep, v1: events)
S = TypeVar("S", bound=SearchBase)


class SearchEnv(ParallelEnv, Generic[S]):
    """The PettingZoo ParallelEnv both versions share; a version supplies ``metadata``,
    ``reward_modes``, ``_make_search``, ``reset`` and ``step`` (the spec is each version's
    class docstring: :class:`cosearch.envs.object_search_v0.ObjectSearchEnv`,
    :class:`cosearch.envs.object_search_v1.ObjectSearchV1Env`)."""

    metadata: dict[str, Any]
    reward_modes: tuple[str, ...]
    agents: list[str]
    search: S

    def __init__(
        self,
        scenario: str | SearchModel = "office",
        render_mode: str | None = None,
        action_encoding: str = "discrete",
        map_view: str = "3d",
        reward: str = "anytime",
        fusion_weights: Any = None,
        render_agent: int | None = None,
        action_features: bool = False,
        max_cycles: int | None = None,
        **overrides: Any,
    ) -> None:
        self.max_cycles = (
            None
            if max_cycles is None
            else as_count(max_cycles, "max_cycles", "an integer >= 1 or None")
        )
        for name, value, allowed in (
            ("render_mode", render_mode, (None, *self.metadata["render_modes"])),
            ("action_encoding", action_encoding, ACTION_ENCODINGS),
            ("map_view", map_view, MAP_VIEWS),
            ("reward", reward, self.reward_modes),
        ):
            if value not in allowed:
                raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")
        if not isinstance(action_features, bool):
            raise ValueError(f"action_features must be True or False, got {action_features!r}")
        self.action_features = action_features
        self.render_mode = render_mode
        self.action_encoding = action_encoding
        self.map_view = map_view
        self.reward_mode = reward
        source = scenario_source(scenario, overrides)
        # a layout family: every reset draws one of its layouts (``layout`` says which)
        self.layouts: LayoutSet | None = source if isinstance(source, LayoutSet) else None
        self.layout = 0 if self.layouts is not None else None
        self.model: SearchModel = source.model(0) if isinstance(source, LayoutSet) else source
        self._fusion_weights = fusion_weights
        self.search = self._make_search(fusion_weights)
        self._examined = ExaminedEncoding(self.model.m, self.model.n)  # float32 E / (1 + E)
        # a layout family's layouts share the team, so the vector's layout is fixed
        self._vector_layout = vector_slices(self.model.m, self.has_due)
        self._vector_size = max(sl.stop for sl in self._vector_layout.values())
        m = self.model.m
        if render_agent is not None:
            render_agent = as_index(render_agent, m, "render_agent")
        self.render_agent = render_agent
        self.possible_agents = [f"searcher_{i}" for i in range(m)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        det = self.model.detection
        self.action_nvec = (len(MOVES), *det.shape)
        self.n_actions = int(np.prod(self.action_nvec))
        nz, ny, nx = self.model.region.shape
        self.map_shape = (nz, ny, nx) if map_view == "3d" else (ny, nx)
        self._extent = np.array([nx, ny]) * self.model.region.cell_size
        self._pan_cs = np.array([[math.cos(p), math.sin(p)] for p in det.pans], np.float32)
        self._tilt_norm = np.array(det.tilts, np.float32) / np.float32(math.pi / 2)
        z = len(det.zooms)
        self._zoom_frac = np.arange(z, dtype=np.float32) / max(1, z - 1)
        # python lists for the scalar lookups of every observation
        self._pan_cs_list = self._pan_cs.tolist()
        self._tilt_list = self._tilt_norm.tolist()
        self._zoom_list = self._zoom_frac.tolist()
        self._mates = [np.array([j for j in range(m) if j != i], np.int64) for i in range(m)]
        self._layouts_seen: dict[int | None, tuple] = {}
        self._set_region(self._region_arrays())
        self._observation_space = self._make_observation_space()
        self._action_space: spaces.Space
        if action_encoding == "discrete":
            self._action_space = spaces.Discrete(self.n_actions)
        else:
            self._action_space = spaces.MultiDiscrete(np.array(self.action_nvec))
        self.state_space = spaces.Box(-1.0, 1.0, (self.model.n + 2 + 7 * m,), np.float32)
        # the dicts some libraries read instead of the methods (skrl's PettingZoo wrapper)
        self.observation_spaces = dict.fromkeys(self.possible_agents, self._observation_space)
        self.action_spaces = dict.fromkeys(self.possible_agents, self._action_space)
        self.np_random = np.random.default_rng()
        self._renderer = None
        self._started = False  # reset() was called

    def _region_arrays(self) -> _RegionArrays:
        """What the observations and masks read from the current model's region (its
        occupancy, viewpoints and moves): one set per layout."""
        region, det = self.model.region, self.model.detection
        solid = region.solid.astype(np.float32)
        occupancy = solid if self.map_view == "3d" else solid.max(axis=0)
        occupancy.flags.writeable = False  # static: every observation shares it
        vp_xy = (region.viewpoint_xy() / self._extent).astype(np.float32)
        moves_ok = (region.neighbours >= 0).astype(np.int8)  # (V, len(MOVES))
        flat = np.repeat(moves_ok, det.n_looks, axis=1)  # (V, N), per viewpoint
        index = {(np.float32(x), np.float32(y)): k for k, (x, y) in enumerate(vp_xy)}
        return _RegionArrays(
            occupancy, vp_xy, vp_xy.tolist(), moves_ok, flat, region.max_step, index
        )

    def _set_region(self, r: _RegionArrays) -> None:
        self._region = r
        self._occupancy, self._vp_xy, self._vp_xy_list = r.occupancy, r.vp_xy, r.vp_xy_list
        self._move_masks, self._flat_masks, self._max_step = r.move_masks, r.flat_masks, r.max_step

    def _use_layout(self, index: int) -> None:
        """Make layout ``index`` the current one: its model, its search, its arrays (each
        layout's search is built once and kept)."""
        if index == self.layout:
            return
        self._layouts_seen[self.layout] = (self.model, self.search, self._region)
        if index in self._layouts_seen:
            self.model, self.search, arrays = self._layouts_seen[index]
        else:
            assert self.layouts is not None  # only a layout family switches layouts
            self.model = self.layouts.model(index)
            self.search = self._make_search(self._fusion_weights)
            arrays = self._region_arrays()
        self._set_region(arrays)
        self.layout = index

    @property
    def occupancy(self) -> np.ndarray:
        """The current layout's static occupancy map in the map view (read-only)."""
        return self._occupancy

    @property
    def pose_encoding(self) -> dict[str, np.ndarray]:
        """The tables ``vector`` encodes a pose with: ``vp_xy`` (V, 2) x / X, y / Y of each
        viewpoint, ``pan_cs`` (pans, 2) cos and sin, ``tilt`` / 90 deg and ``zoom`` level /
        (Z - 1), float32 (the compiled engine writes the same)."""
        return {
            "vp_xy": self._vp_xy,
            "pan_cs": self._pan_cs,
            "tilt": self._tilt_norm,
            "zoom": self._zoom_frac,
        }

    def write_observation(
        self, agent: int, out: dict[str, np.ndarray], k: int, clean: bool = False
    ) -> None:
        """Agent ``agent``'s observation into row ``k`` of the batch arrays ``out`` (one
        per observation key; occupancy aside, which changes only with the layout).
        ``clean``: row k of ``out["belief"]`` last held a belief of this episode (3-D
        view: only the support is written)."""
        self._maps(agent, out["belief"][k], out["examined"][k], clean=clean)
        out["vector"][k] = self._vector(agent)
        out["action_mask"][k] = self._action_mask(agent)
        if "action_features" in out:
            out["action_features"][k] = self._action_features(agent)

    def _make_search(self, fusion_weights: Any) -> S:
        """The version's search over ``self.model``."""
        raise NotImplementedError

    def _vector(self, i: int) -> np.ndarray:
        """Agent i's ``vector`` observation, in the version's layout (:func:`vector_slices`)."""
        raise NotImplementedError

    has_due = False  # object_search_v1 ends ``vector`` with the ``due`` flag

    @property
    def vector_layout(self) -> dict[str, slice]:
        """Where each named field lies in ``vector`` (:func:`vector_slices`; a copy)."""
        return dict(self._vector_layout)

    @property
    def vector_size(self) -> int:
        """Length of the ``vector`` observation: the own pose, budget and c_out (8), then
        x, y of each of the m - 1 teammates (and v1's ``due``)."""
        return self._vector_size

    # the encodings ``vector`` uses, for decoding it (the heuristics do)
    @property
    def viewpoint_xy(self) -> np.ndarray:
        """(V, 2) float32: each viewpoint's x / X, y / Y, as ``vector`` writes them."""
        return self._vp_xy

    @property
    def pan_codes(self) -> np.ndarray:
        """(P, 2) float32: cos and sin of each pan."""
        return self._pan_cs

    @property
    def tilt_codes(self) -> np.ndarray:
        """(T,) float32: each tilt / 90 deg."""
        return self._tilt_norm

    @property
    def zoom_codes(self) -> np.ndarray:
        """(Z,) float32: each zoom level / (Z - 1)."""
        return self._zoom_frac

    def viewpoint_at(self, xy: Any) -> int:
        """The viewpoint whose (x / X, y / Y) ``vector`` writes as ``xy``."""
        key = (np.float32(xy[0]), np.float32(xy[1]))
        index = self._region.xy_index
        if key not in index:
            raise ValueError(f"observation position {tuple(map(float, xy))} is not a viewpoint")
        return index[key]

    def observed_viewpoint(self, obs: dict[str, np.ndarray]) -> int:
        """The viewpoint of the agent whose observation this is (its ``vector``'s x, y),
        without decoding the rest."""
        layout = self._vector_layout
        vec = obs["vector"]
        return self.viewpoint_at((vec[layout["x"]][0], vec[layout["y"]][0]))

    def decode_observation(self, obs: dict[str, np.ndarray]) -> DecodedObservation:
        """One agent's observation back in the model's terms (the inverse of the encodings
        above; the ``"3d"`` map view only: ``"2d"`` sums the belief over z)."""
        if self.map_view != "3d":
            raise ValueError(f"decoding needs map_view='3d', this env has {self.map_view!r}")
        self._check_observation(obs)
        vec = np.asarray(obs["vector"], dtype=np.float64)
        f = {name: vec[s] for name, s in self._vector_layout.items()}
        pan_cs = np.concatenate([f["cos_pan"], f["sin_pan"]])
        belief = np.append(np.asarray(obs["belief"], dtype=np.float64).ravel(), f["p_out"])
        mask = obs.get("action_mask")
        return DecodedObservation(
            state=CameraState(
                self.observed_viewpoint(obs),
                int(np.argmin(np.abs(self._pan_cs - pan_cs).sum(axis=1))),
                int(np.argmin(np.abs(self._tilt_norm - f["tilt"][0]))),
                int(np.argmin(np.abs(self._zoom_frac - f["zoom"][0]))),
            ),
            belief=belief / belief.sum(),
            examined=ExaminedEncoding.decode(np.asarray(obs["examined"]).ravel()),
            budget_left=float(f["budget_left"][0]) * self.model.scenario.budget,
            mates=np.array(
                [self.viewpoint_at(p) for p in f["mates"].reshape(-1, 2)], dtype=np.int64
            ),
            allowed=None if mask is None else mask.reshape(len(MOVES), -1).astype(bool),
        )

    def _check_observation(self, obs: Any) -> None:
        """A ValueError naming the first field of ``obs`` that this env could not have
        written: missing, of another shape, not finite, or outside its space's bounds."""
        if not isinstance(obs, Mapping):
            raise ValueError(f"an observation must be a dict of arrays, got {type(obs).__name__}")
        space = self.observation_space(self.possible_agents[0])
        for key, sub in space.spaces.items():
            assert isinstance(sub, spaces.Box)  # every field of the Dict is a Box
            if key not in obs:
                if key in ("action_mask", "action_features", "occupancy"):
                    continue  # the decoder does not read them
                raise ValueError(f"the observation has no {key!r} (expected {list(space.spaces)})")
            try:
                a = np.asarray(obs[key])
            except (TypeError, ValueError):
                a = np.asarray(None)
            if a.dtype.kind not in "biuf":
                raise ValueError(f"observation {key!r} must be real numbers, got {a.dtype}")
            a = a.astype(np.float64)
            if a.shape != sub.shape:
                raise ValueError(f"observation {key!r} must have shape {sub.shape}, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"observation {key!r} holds non-finite values")
            if np.any(a < sub.low) or np.any(a > sub.high):
                raise ValueError(
                    f"observation {key!r} must lie in [{sub.low.min():g}, {sub.high.max():g}], "
                    f"got values in [{a.min():g}, {a.max():g}]"
                )
        p_out = np.asarray(obs["vector"])[self._vector_layout["p_out"]]
        if np.asarray(obs["belief"]).sum() + p_out.sum() <= 0:
            raise ValueError("observation 'belief' (with p_out) holds no probability mass")

    # -- spaces ----------------------------------------------------------------------------

    def _make_observation_space(self) -> spaces.Dict:
        box = functools.partial(spaces.Box, shape=self.map_shape, dtype=np.float32)
        fields: dict[str, spaces.Space] = {
            "belief": box(0.0, 1.0),
            "examined": box(0.0, 1.0),
            "occupancy": box(0.0, 1.0),
            "vector": spaces.Box(-1.0, 1.0, (self.vector_size,), np.float32),
        }
        if self.action_encoding == "discrete":
            fields["action_mask"] = spaces.Box(0, 1, (self.n_actions,), np.int8)
        if self.action_features:
            shape = (self.n_actions, N_ACTION_FEATURES)
            fields["action_features"] = spaces.Box(-1.0, 1.0, shape, np.float32)
        return spaces.Dict(fields)

    def observation_space(self, agent: str) -> spaces.Dict:
        self._agent_index(agent)
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Space:
        self._agent_index(agent)
        return self._action_space

    def _agent_index(self, agent: str) -> int:
        try:
            return self._index[agent]
        except (KeyError, TypeError):
            raise ValueError(
                f"unknown agent {agent!r}; agents are {self.possible_agents}"
            ) from None

    # -- action encoding -------------------------------------------------------------------

    def encode_action(self, move: int, pan: int, tilt: int, zoom: int, recognizer: int) -> int:
        """The Discrete index of (move, pan, tilt, zoom, recognizer)."""
        parts = (move, pan, tilt, zoom, recognizer)
        names = ("move", "pan", "tilt", "zoom", "recognizer")
        for name, v, k in zip(names, parts, self.action_nvec, strict=True):
            if not 0 <= int(v) < k:
                raise ValueError(f"{name} must lie in [0, {k}), got {v!r}")
        return int(np.ravel_multi_index(parts, self.action_nvec))

    def decode_action(self, action: int) -> tuple[int, int, int, int, int]:
        """(move, pan, tilt, zoom, recognizer) of a Discrete index."""
        if not 0 <= int(action) < self.n_actions:
            raise ValueError(f"action must lie in [0, {self.n_actions}), got {action!r}")
        parts = np.unravel_index(int(action), self.action_nvec)
        move, pan, tilt, zoom, rec = (int(v) for v in parts)
        return move, pan, tilt, zoom, rec

    def parse_action(self, agent: str, action: Any) -> tuple[int, int]:
        """(move, look index) of a raw action, or a ValueError naming agent and value."""
        if self.action_encoding == "discrete":
            if type(action) is int and 0 <= action < self.n_actions:  # the common case
                return divmod(action, self.model.detection.n_looks)
            if isinstance(action, np.ndarray) and action.shape == ():
                action = action[()]
            if isinstance(action, BOOLS) or not isinstance(action, INTEGERS):
                raise ValueError(
                    f"action for {agent} must be an integer index, got {action!r} "
                    f"of type {type(action).__name__}"
                )
            if not 0 <= action < self.n_actions:
                raise ValueError(
                    f"action for {agent} must lie in [0, {self.n_actions}), got {action!r}"
                )
            move, look = divmod(int(action), self.model.detection.n_looks)
            return move, look
        arr = np.asarray(action)
        if arr.shape != (5,) or not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(
                f"action for {agent} must be 5 integers [move, pan, tilt, zoom, recognizer], "
                f"got {action!r}"
            )
        if np.any(arr < 0) or np.any(arr >= np.array(self.action_nvec)):
            raise ValueError(
                f"action for {agent} must lie below {list(self.action_nvec)}, got {arr.tolist()}"
            )
        move = int(arr[0])
        return move, self.model.detection.look_index(*(int(v) for v in arr[1:]))

    # -- API -------------------------------------------------------------------------------

    def reset_search(self, seed: int | None, options: dict | None, core: bool = True) -> int | None:
        """Check reset's arguments, seed the env and reset the search, but write no
        observation (a batch adapter writes its own: :meth:`write_observation`; ``core``
        False: all but the search's own reset, for an engine that draws the episode from
        ``np_random`` itself). Returns the target option (None: drawn)."""
        if seed is not None:
            if isinstance(seed, BOOLS) or not isinstance(seed, INTEGERS):
                raise ValueError(f"seed must be None or an integer, got {seed!r}")
            if seed < 0:
                raise ValueError(f"seed must be >= 0, got {seed!r}")
        if options is None:
            options = {}
        if not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict or None, got {options!r}")
        unknown = sorted(str(k) for k in options if k not in RESET_OPTIONS)
        if unknown:
            # a warning, not an error: PettingZoo's own API tests reset with an unknown option
            warnings.warn(
                f"reset option {unknown[0]!r} ignored; known: {list(RESET_OPTIONS)}", stacklevel=3
            )
        target = options.get("target")
        if target is not None:  # cell n is outside the region
            target = as_index(target, self.model.n + 1, "options['target']")
        layout = options.get("layout")
        if layout is not None:
            if self.layouts is None:
                raise ValueError("options['layout'] needs a scenario with layouts")
            layout = as_index(layout, len(self.layouts), "options['layout']")
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        if self.layouts is not None:  # drawn after seeding: the seed fixes the layout too
            if layout is None:
                layout = int(self.np_random.integers(len(self.layouts)))
            self._use_layout(layout)
        if core:
            self.search.reset(self.np_random, target=target)
        self._started = True
        self._cycles = 0  # steps of this episode (max_cycles)
        self.agents = list(self.possible_agents)
        return target

    def _check_started(self, call: str) -> None:
        if not self._started:
            raise RuntimeError(f"{self.metadata['name']}: call reset() before {call}()")

    def _observe(self, i: int) -> dict[str, np.ndarray]:
        belief, examined = self._maps(i)
        obs = {
            "belief": belief,
            "examined": examined,
            "occupancy": self._occupancy,
            "vector": self._vector(i),
        }
        if self.action_encoding == "discrete":
            obs["action_mask"] = self._action_mask(i)
        if self.action_features:
            obs["action_features"] = self._action_features(i)
        return obs

    def _maps(
        self,
        i: int,
        belief: np.ndarray | None = None,
        examined: np.ndarray | None = None,
        clean: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Agent i's belief and examined maps in the map view: new arrays, or written into
        ``belief`` and ``examined`` (both given, of shape ``map_shape``: e.g. batch rows).
        ``clean`` (3-D view): ``belief`` last held a belief of this episode, so it is 0
        off the support and only the support is written."""
        s = self.search
        shape = self.model.region.shape
        if self.map_view == "3d":
            belief = s.beliefs[i].cell_probabilities(np.float32, out=belief, clean=clean)
            examined = self._examined.read(s.exam, i, out=examined)
            return belief.reshape(shape), examined.reshape(shape)
        b3 = s.beliefs[i].cell_probabilities(np.float32).reshape(shape)
        e3 = self._examined.read(s.exam, i).reshape(shape)
        return top_view(b3, e3, belief, examined)

    def _action_mask(self, i: int) -> np.ndarray:
        """The flat int8 mask of valid moves (every look) at the agent's viewpoint."""
        return self._flat_masks[self.search.states[i].viewpoint].copy()

    def _action_features(self, i: int) -> np.ndarray:
        """(N, 8) float32 rows of ACTION_FEATURES, in the order of the Discrete index."""
        dests = self.model.region.neighbours[self.search.states[i].viewpoint]
        return action_feature_rows(self.search.action_values(i), dests, self._max_step)

    def _pose(self, out: np.ndarray, i: int) -> None:
        """x / X, y / Y, cos pan, sin pan, tilt / 90 deg, zoom level / (Z - 1) into out[:6]."""
        v, pan, tilt, zoom = self.search.states[i]
        out[:6] = (
            *self._vp_xy_list[v],
            *self._pan_cs_list[pan],
            self._tilt_list[tilt],
            self._zoom_list[zoom],
        )

    def state(self) -> np.ndarray:
        """Team-consistent belief (n + 1), team P[F], then per agent x, y, cos pan, sin pan,
        tilt, zoom (as in ``vector``) and clock / K."""
        self._check_started("state")
        s, n, m = self.search, self.model.n, self.model.m
        out = np.empty(n + 2 + 7 * m, np.float32)
        np.multiply(s.team.probabilities(), 1.0, out=out[: n + 1], casting="same_kind")
        out[n + 1] = s.team_detection_probability
        agents = out[n + 2 :].reshape(m, 7)
        for i in range(m):
            self._pose(agents[i], i)
            agents[i, 6] = s.clocks[i] / s.budget
        return out

    # -- rendering -------------------------------------------------------------------------

    def render(self):
        if self.render_mode is None:
            return None
        self._check_started("render")
        from cosearch.envs.rendering import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self, self.render_mode)
        return self._renderer.draw()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
