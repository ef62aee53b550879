"""object_search_v1 over a distribution of scenarios: every episode draws one variant
(team size, budget, robot speed, ...), for training one policy on many of them.

``randomize`` is a nested mapping of scenario keys whose leaves are lists of values, e.g.
``{"agents": {"count": [2, 4, 8]}, "budget": [40.0, 60.0]}``; each ``reset`` draws one value
of every leaf, independently and uniformly, and runs the episode on the scenario with those
values merged in (validated like any override). Variants that differ only in the team, its
speeds, the budget, the channel or the repeat rule share one model's regions and look tables
(:meth:`cosearch.SearchModel.variant`); any other key builds a model of its own.

The spaces are those of the largest team: ``possible_agents`` has ``max(agents.count)``
names, and a team of m < M agents lists only its own in ``agents``. ``vector`` is padded to
M - 1 teammates, an absent teammate's x and y at -1 (no position lies below 0), so a
network that pools over teammates can leave those out. Every other field must have the
same shape in every variant (the same camera and recognizers); a variant that does not is
an error naming it. ``infos[agent]["variant"]`` is the episode's variant index (the
row-major index over the leaves, in their order in ``randomize``) and ``["budget"]`` its K.
"""

from __future__ import annotations

import itertools
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from cosearch._checks import as_count
from cosearch.config import ConfigError
from cosearch.envs.adapter import VECTOR_FIELDS
from cosearch.envs.object_search_v1 import ObjectSearchV1Env
from cosearch.layouts import LayoutSet, search_models
from cosearch.model import SearchModel, team_free
from cosearch.scenario import Scenario, load_scenario, merge_mappings

__all__ = ["ABSENT", "ScenarioMixture", "VariantSet", "randomize_axes"]

ABSENT = -1.0  # x and y of a teammate slot that a smaller team leaves empty


def randomize_axes(randomize: Mapping[str, Any]) -> list[tuple[tuple[str, ...], list[Any]]]:
    """The leaves of a ``randomize`` mapping: (key path, values), in mapping order. A leaf
    must be a non-empty list; anything else is a ConfigError naming its path."""
    if not isinstance(randomize, Mapping) or not randomize:
        raise ConfigError(f"randomize must be a non-empty mapping, got {randomize!r}")
    out: list[tuple[tuple[str, ...], list[Any]]] = []

    def walk(node: Mapping[str, Any], path: tuple[str, ...]) -> None:
        for key, value in node.items():
            here = (*path, str(key))
            if isinstance(value, Mapping):
                if not value:
                    raise ConfigError(f"randomize.{'.'.join(here)} is an empty mapping")
                walk(value, here)
            elif isinstance(value, list | tuple) and len(value) > 0:
                out.append((here, list(value)))
            else:
                raise ConfigError(
                    f"randomize.{'.'.join(here)} must be a non-empty list of values, got {value!r}"
                )

    walk(randomize, ())
    return out


def _nested(path: tuple[str, ...], value: Any) -> dict[str, Any]:
    out: dict[str, Any] = {path[-1]: value}
    for key in reversed(path[:-1]):
        out = {key: out}
    return out


class VariantSet:
    """The scenarios of a ``randomize`` spec and their models, built on first use and
    shared by every :class:`ScenarioMixture` given the set (the env copies of a training
    run share one). Every variant is validated when the set is made."""

    def __init__(
        self,
        scenario: str = "office",
        randomize: Mapping[str, Any] | None = None,
        overrides: Mapping[str, Any] | None = None,
    ) -> None:
        self.axes = randomize_axes(randomize or {})
        self.shape = tuple(len(values) for _, values in self.axes)
        base_overrides = dict(overrides or {})
        self.base = search_models(load_scenario(scenario, **base_overrides))
        self.scenarios = []
        for choice in itertools.product(*(range(n) for n in self.shape)):
            merged = base_overrides
            for (path, values), c in zip(self.axes, choice, strict=True):
                merged = merge_mappings(merged, _nested(path, values[c]))
            try:
                self.scenarios.append(load_scenario(scenario, **merged))
            except ConfigError as exc:
                where = ", ".join(
                    f"{'.'.join(p)}={v[c]!r}" for (p, v), c in zip(self.axes, choice, strict=True)
                )
                raise ConfigError(f"randomize variant ({where}): {exc}") from None
        self._sources: list[SearchModel | LayoutSet | None] = [None] * len(self.scenarios)
        self.max_agents = max(s.agents.count for s in self.scenarios)
        # the variants that share one set of look tables derive from one model: the base,
        # or (tables of their own) the first variant of that set (-1: the base)
        first: dict[Scenario, int] = {team_free(self.base.scenario): -1}
        self._family = [first.setdefault(team_free(s), k) for k, s in enumerate(self.scenarios)]
        self._own_tables = sorted(set(self._family) - {-1})

    def __len__(self) -> int:
        return len(self.scenarios)

    @property
    def scenario(self) -> Scenario:
        """The base scenario (the one ``randomize`` varies)."""
        return self.base.scenario

    @property
    def m(self) -> int:
        """The base scenario's team size."""
        return self.base.m

    def source(self, index: int) -> SearchModel | LayoutSet:
        """Variant ``index``'s model (or layout set), sharing the base's tables where the
        variant allows it."""
        source = self._sources[index]
        if source is None:
            scenario, family = self.scenarios[index], self._family[index]
            if family == index:  # the first of other tables: a model of its own
                source = search_models(scenario)
            else:
                source = (self.base if family < 0 else self.source(family)).variant(scenario)
            self._sources[index] = source
        return source

    def build_tables(self) -> float:
        """Build the look tables of every layout family the variants use (the base's and
        those of variants with other tables, :meth:`LayoutSet.build_tables`) into the disk
        cache ahead of the episodes; returns the wall time (s)."""
        sources = [self.base, *(self.source(k) for k in self._own_tables)]
        return sum(s.build_tables() for s in sources if isinstance(s, LayoutSet))

    def draw(self, rng: np.random.Generator) -> int:
        """One variant index: a uniform value of every leaf, independently."""
        choice = [int(rng.integers(n)) for n in self.shape]
        return int(np.ravel_multi_index(choice, self.shape)) if choice else 0


class ScenarioMixture(ParallelEnv):
    """object_search_v1 whose every episode runs on one variant of a ``randomize`` spec
    (module docstring). ``variants`` is a :class:`VariantSet`, or a scenario name or path
    with ``randomize`` (and scenario ``overrides``) to build one; ``**env_kwargs`` go to
    every variant's :class:`ObjectSearchV1Env` (``map_view``, ``action_features``,
    ``reward``, ...). ``max_envs`` variants' envs are kept between episodes (None: all,
    ~2.5 MB each on office_procgen); another is built when drawn (~17 ms), with the same
    episode either way."""

    metadata = ObjectSearchV1Env.metadata

    def __init__(
        self,
        variants: VariantSet | str = "office",
        randomize: Mapping[str, Any] | None = None,
        overrides: Mapping[str, Any] | None = None,
        max_envs: int | None = 8,
        **env_kwargs: Any,
    ) -> None:
        if max_envs is not None:
            max_envs = as_count(max_envs, "max_envs", "an integer >= 1 or None")
        self.max_envs = max_envs
        if isinstance(variants, VariantSet):
            if randomize is not None or overrides is not None:
                raise ValueError("give randomize and overrides to the VariantSet, not here")
            self.variants = variants
        else:
            self.variants = VariantSet(variants, randomize, overrides)
        if "render_mode" in env_kwargs and env_kwargs["render_mode"] is not None:
            raise ValueError("ScenarioMixture does not render; render one variant's env")
        self._kwargs = env_kwargs
        self.render_mode = None
        # the variants' envs, least recently used first (an episode's draw is the same with
        # or without a cached env: every reset reseeds it)
        self._envs: OrderedDict[int, ObjectSearchV1Env] = OrderedDict()
        self._checked: set[int] = set()
        self._rng = np.random.default_rng()
        m = self.variants.max_agents
        self.possible_agents = [f"searcher_{i}" for i in range(m)]
        self.agents: list[str] = []
        self.variant = -1  # the episode's variant index
        first = self._env(0)
        own = first.observation_space(first.possible_agents[0])
        self._spaces = {k: v for k, v in own.spaces.items() if k != "vector"}
        self._vector_size = len(VECTOR_FIELDS) + 2 * (m - 1) + 1  # v1's vector ends with due
        self._observation_space = spaces.Dict(
            {
                **own.spaces,
                "vector": spaces.Box(-1.0, 1.0, (self._vector_size,), np.float32),
            }
        )
        self._action_space = first.action_space(first.possible_agents[0])
        self.env: ObjectSearchV1Env = first

    def _env(self, index: int) -> ObjectSearchV1Env:
        env = self._envs.get(index)
        if env is not None:
            self._envs.move_to_end(index)
            return env
        env = ObjectSearchV1Env(self.variants.source(index), **self._kwargs)
        if self._checked and index not in self._checked:  # the first variant's spaces
            self._check_spaces(index, env)
        self._checked.add(index)
        self._envs[index] = env
        if self.max_envs is not None and len(self._envs) > self.max_envs:
            self._envs.popitem(last=False)[1].close()
        return env

    def _check_spaces(self, index: int, env: ObjectSearchV1Env) -> None:
        own = env.observation_space(env.possible_agents[0])
        for key, space in self._spaces.items():
            if key not in own.spaces or own.spaces[key].shape != space.shape:
                got = own.spaces[key].shape if key in own.spaces else "no such field"
                raise ValueError(
                    f"randomize variant {index} ({self.variants.scenarios[index].name}) has "
                    f"observation field {key!r} of shape {got}, the first variant "
                    f"{space.shape}: vary only what keeps the camera and recognizers"
                )
        if env.action_space(env.possible_agents[0]) != self._action_space:
            raise ValueError(
                f"randomize variant {index} has action space "
                f"{env.action_space(env.possible_agents[0])}, the first {self._action_space}"
            )

    def observation_space(self, agent: str) -> spaces.Dict:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_space

    @property
    def deciding(self) -> list[str]:
        """The agent due to decide (object_search_v1's ``deciding``)."""
        return self.env.deciding

    def _pad(self, obs: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, np.ndarray]]:
        out = {}
        for agent, o in obs.items():
            vec = o["vector"]
            padded = np.full(self._vector_size, ABSENT, dtype=np.float32)
            padded[: len(vec) - 1] = vec[:-1]
            padded[-1] = vec[-1]  # due
            out[agent] = {**o, "vector": padded}
        return out

    def _tag(self, infos: dict[str, dict]) -> dict[str, dict]:
        budget = self.variants.scenarios[self.variant].budget
        return {a: {**i, "variant": self.variant, "budget": budget} for a, i in infos.items()}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.variant = self.variants.draw(self._rng)
        self.env = self._env(self.variant)
        obs, infos = self.env.reset(seed=int(self._rng.integers(2**63)), options=options)
        self.agents = list(self.env.agents)
        return self._pad(obs), self._tag(infos)

    def step(self, actions: dict):
        obs, rew, term, trunc, infos = self.env.step(actions)
        self.agents = list(self.env.agents)
        return self._pad(obs), rew, term, trunc, self._tag(infos)

    def close(self) -> None:
        for env in self._envs.values():
            env.close()

    @property
    def model(self) -> SearchModel:
        """The episode's model."""
        return self.env.model
