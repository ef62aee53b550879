"""The one policy interface, and what a heuristic may read from an agent's observation."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import sparse

from cosearch.camera import CameraState
from cosearch.knowledge import Knowledge
from cosearch.model import SearchModel

Observation = dict[str, dict[str, np.ndarray]]
Actions = dict[str, Any]


class Policy:
    """Every policy of cosearch: heuristics, references and PPO alike.

    ``predict`` follows Stable-Baselines3 (``PolicyPredictor``) over the ParallelEnv's dicts:
    it maps ``{agent: observation}`` to ``({agent: action}, state)``. ``episode_start`` is
    True on the first call of an episode. ``episode_end`` receives the last observations
    and infos of every episode; a policy that learns across episodes (``stateful = True``)
    uses it, the others ignore it. Heuristics read only their own agent's observation and
    the sensing model (an agent knows its own detection ability), never the hidden target or
    the team belief, except references whose names say so.
    """

    name = "policy"
    stateful = False

    def __init__(self, env) -> None:
        self.env = env

    def predict(
        self,
        observation: Observation,
        state: Any = None,
        episode_start: bool | None = None,
        deterministic: bool = True,
    ) -> tuple[Actions, Any]:
        raise NotImplementedError

    def episode_end(self, observation: Observation, infos: dict[str, dict]) -> None:
        """Called once after every episode; no-op unless the policy learns across episodes."""

    def seed(self, seed: int | None) -> None:
        """Seed the policy's own random choices (if any)."""


@dataclass(frozen=True)
class AgentView:
    """What one agent's observation says, decoded with the sensing model."""

    state: CameraState
    belief: np.ndarray  # (n + 1,) float64: own belief over the cells and c_out
    examined: np.ndarray  # (n,) sum over teammates of E(a_j, c), decoded from E / (1 + E)
    budget_left: float  # seconds
    mates: np.ndarray  # teammates' last broadcast viewpoints (index order of the others)
    agent: int  # its index: a heterogeneous team's agents move at their own speeds
    knowledge: Knowledge  # the paper's quantities of what the observation says
    allowed: np.ndarray | None = None  # (moves, looks) bool from the action mask, if given


class ModelTools:
    """Model-derived lookups the heuristics share: decoding observations into an AgentView,
    the lattice's next-hop table along shortest free paths, and the sensed spheres SS(x, y)
    of all viewpoints as one sparse (V, n) indicator matrix."""

    def __init__(self, env) -> None:
        self.env = env
        if env.map_view != "3d":
            raise ValueError(f"heuristic policies read the 3d maps; got map_view={env.map_view!r}")
        # region-derived lookups, one set per model: a layout family switches models
        self._caches: dict[SearchModel, dict[str, Any]] = {}

    @property
    def model(self) -> SearchModel:
        """The env's current model (a layout family changes it between episodes)."""
        return self.env.model

    def per_model(self, key: str, build: Callable[[], Any]) -> Any:
        """``build()`` for the current model, computed once per model and kept."""
        cache = self._caches.setdefault(self.env.model, {})
        if key not in cache:
            cache[key] = build()
        return cache[key]

    @property
    def n_looks(self) -> int:
        return self.model.detection.n_looks

    @property
    def xy(self) -> np.ndarray:
        """(V, 2) viewpoint positions in metres."""
        return self.per_model("xy", self.model.region.viewpoint_xy)

    @property
    def next_move(self) -> np.ndarray:
        """(V, V) move index of the first step from v towards g along shortest free paths."""
        return self.model.region.lattice_routes[0]

    @property
    def distance(self) -> np.ndarray:
        """(V, V) lattice path length in metres (inf: unreachable)."""
        return self.model.region.lattice_routes[1]

    @property
    def sensed(self) -> sparse.csr_matrix:
        """(V, n) 0/1 matrix: row v is SS(x_v, y_v), the cells some look at v can sense."""
        return self.model.detection.sensed_matrix

    def view(self, obs: dict[str, np.ndarray], agent: str) -> AgentView:
        """The observation of ``agent`` (a name of the env's) decoded."""
        d = self.env.decode_observation(obs)
        index = self.env.possible_agents.index(agent)
        know = self.knowledge(index, d.state, d.belief, d.examined, d.budget_left, d.mates)
        return AgentView(
            d.state, d.belief, d.examined, d.budget_left, d.mates, index, know, d.allowed
        )

    def knowledge(
        self,
        agent: int,
        state: CameraState,
        belief: np.ndarray,
        examined: np.ndarray,
        budget_left: float,
        mates: np.ndarray,
    ) -> Knowledge:
        """The :class:`Knowledge` of these decoded (or, for a planner, chosen) inputs."""
        return Knowledge(
            self.model, agent, state, budget_left, mates, belief=belief, examined=examined
        )

    def operation(self, view: AgentView, action: Any) -> tuple[int, int]:
        """(destination viewpoint, look) of an env action taken from ``view``'s state."""
        if self.env.action_encoding == "discrete":
            move, look = divmod(int(action), self.n_looks)
        else:
            move, look = int(action[0]), self.model.detection.look_index(*map(int, action[1:]))
        dest = int(self.model.region.neighbours[view.state.viewpoint, move])
        return (view.state.viewpoint if dest < 0 else dest), look

    def action(self, move: int, look: int) -> Any:
        """The env action of (move, look) in its encoding."""
        if self.env.action_encoding == "discrete":
            return move * self.n_looks + look
        return np.array([move, *self.model.detection.look_components(look)], dtype=np.int64)
