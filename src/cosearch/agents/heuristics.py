"""The paper's heuristics, baselines and references, all behind :class:`Policy`.

Scoring every candidate look at a viewpoint is one sparse product of the cached detection
matrix (looks x cells) with the belief.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from cosearch import BELIEF_TOL
from cosearch.belief import bayes_update
from cosearch.config import ConfigError, between, build, check_fields
from cosearch.model import SearchModel
from cosearch.scenario import configs_dir, read_yaml
from cosearch.terms import update_distance_weights

from .base import AgentView, ModelTools, Observation, Policy
from .rules import (
    APPROACH,
    SINGLE_FEATURE_RULES,
    FeatureRulePolicy,
    LinearParams,
    PlannerParams,
    RolloutPlanner,
    single_feature_weights,
)

P = TypeVar("P")


@dataclass(frozen=True)
class GreedyParams:
    """move_fraction: move when the best look here is worth less than this fraction of the
    best sensible probability S_prob elsewhere."""

    move_fraction: float = field(default=0.25, metadata=between(lo=0.0))

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class PaperParams:
    """w1, w2: eq (5) and (8); w3: eq (8); delta: the distance-weight learning rate."""

    w1: float = field(default=1.0, metadata=between(lo=0.0))
    w2: float = field(default=0.002, metadata=between(lo=0.0))
    w3: float = field(default=0.01, metadata=between(lo=0.0))
    move_fraction: float = field(default=0.25, metadata=between(lo=0.0))
    delta: float = field(default=0.8, metadata=between(0.0, 1.0))

    def __post_init__(self) -> None:
        check_fields(self)


def load_params(section: str, cls: type[P], path: str | Path | None = None) -> P:
    """Read one section of the heuristics config (configs/heuristics.yaml by default);
    unknown keys and bad values are ConfigErrors naming section, key and file."""
    path = Path(path) if path else _default_config()
    try:
        data = read_yaml(path, "file", error=ConfigError) or {}
    except ConfigError as exc:
        raise ConfigError(f"cannot read heuristics config {path}: {exc}") from None
    if not isinstance(data, dict) or section not in data:
        raise ConfigError(f"heuristics config {path} has no section {section!r}")
    raw = data[section]
    if not isinstance(raw, dict):
        raise ConfigError(f"{section} in heuristics config {path} must be a mapping")
    try:
        return build(cls, raw, lambda k: f"{section}.{k}")
    except ConfigError as exc:
        raise ConfigError(f"{exc} (in {path})") from None


def _default_config() -> Path:
    return configs_dir() / "heuristics.yaml"


def found_in(info: dict) -> bool:
    """Whether an info says the target was found (v0: an agent name; v1: an index, -1 not)."""
    found_by = info.get("found_by")
    return found_by is not None and found_by != -1


class _ModelPolicy(Policy):
    """A policy that decodes observations with the sensing model."""

    def __init__(self, env) -> None:
        super().__init__(env)
        self.tools = ModelTools(env)
        self.rng = np.random.default_rng()

    @property
    def model(self) -> SearchModel:
        """The env's current model (a layout family changes it between episodes)."""
        return self.tools.model

    def seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    @staticmethod
    def feasible(view: AgentView, viewpoint: int) -> tuple[np.ndarray, np.ndarray]:
        """Time t(f) of every look at ``viewpoint`` from the agent's state, and whether it
        fits in the remaining budget."""
        times = view.knowledge.look_times(viewpoint)
        return times, view.knowledge.fits(times)

    def choose_look(self, view, viewpoint, value, rate=False, allowed=None) -> int | None:
        """The best look at ``viewpoint`` by ``value`` (or value / t(f)) among those that fit
        the budget and that the mask ``allowed`` (if any) permits."""
        times, ok = self.feasible(view, viewpoint)
        if allowed is not None:
            ok = ok & allowed
        if not ok.any():
            return None
        score = value / times if rate else value
        return int(np.argmax(np.where(ok, score, -np.inf)))

    @staticmethod
    def best_here(view: AgentView, values: np.ndarray) -> float:
        """The best of ``values`` over the looks the mask allows without moving."""
        if view.allowed is None:
            return float(values.max())
        ok = view.allowed[0]
        return float(values[ok].max()) if ok.any() else 0.0

    def step_towards(self, view: AgentView, goal: int | None) -> int:
        v = view.state.viewpoint
        if goal is None or goal == v or not np.isfinite(self.tools.distance[v, goal]):
            return 0
        return int(self.tools.next_move[v, goal])

    def act(self, view: AgentView, move: int, value_fn, rate=False) -> Any:
        """(move, best look at the destination by ``value_fn``); stays if the move leaves no
        look within the budget."""
        region = self.model.region
        for m in (move, 0) if move else (0,):
            dest = int(region.neighbours[view.state.viewpoint, m])
            allowed = None if view.allowed is None else view.allowed[m]
            look = self.choose_look(view, dest, value_fn(dest), rate, allowed)
            if look is not None:
                return self.tools.action(m, look)
        return self.tools.action(0, 0)  # nothing fits: the env truncates this agent


class RandomPolicy(_ModelPolicy):
    """Uniform over valid actions (valid moves x all looks)."""

    name = "random"

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        nb = self.model.region.neighbours
        actions = {}
        for agent, obs in observation.items():
            v = self.env.observed_viewpoint(obs)
            moves = np.flatnonzero(nb[v] >= 0)
            move = int(self.rng.choice(moves))
            actions[agent] = self.tools.action(move, int(self.rng.integers(self.tools.n_looks)))
        return actions, state


class SweepPolicy(_ModelPolicy):
    """Systematic coverage without beliefs: at each viewpoint of a boustrophedon tour of the
    lattice, one look per (tilt, pan) with the widest zoom and the first recognizer, then on
    to the next viewpoint of the tour along shortest free paths."""

    name = "sweep"

    def __init__(self, env) -> None:
        super().__init__(env)
        det = self.model.detection
        self.looks = [
            det.look_index(p, t, 0, 0) for t in range(len(det.tilts)) for p in range(len(det.pans))
        ]
        self._progress: dict[str, list[int]] = {}

    @property
    def tour(self) -> np.ndarray:
        """The boustrophedon order of the current layout's lattice."""

        def build() -> np.ndarray:
            lat = self.model.region.lattice
            key = lambda k: (lat[k][0], lat[k][1] * (-1) ** lat[k][0])  # noqa: E731
            return np.array(sorted(range(len(lat)), key=key))

        return self.tools.per_model("tour", build)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if episode_start:
            self._progress = {}
        actions = {}
        for agent, obs in observation.items():
            view = self.tools.view(obs, agent)
            v = view.state.viewpoint
            if agent not in self._progress:
                self._progress[agent] = [int(np.flatnonzero(self.tour == v)[0]), 0]
            prog = self._progress[agent]
            goal = int(self.tour[prog[0]])
            if v == goal and prog[1] >= len(self.looks):
                prog[0], prog[1] = (prog[0] + 1) % len(self.tour), 0
                goal = int(self.tour[prog[0]])
            if v != goal:
                move = self.step_towards(view, goal)
                actions[agent] = self.tools.action(move, self.looks[0])
                continue
            actions[agent] = self.tools.action(0, self.looks[prog[1]])
            prog[1] += 1
        return actions, state


class GreedyPolicy(_ModelPolicy):
    """Where to look next by max P(f) on the agent's own belief (``rate=True``: P(f) / t(f),
    Ye & Tsotsos' single-agent strategy). It moves when the best look here is worth less than
    ``move_fraction`` x the best sensible probability S_prob elsewhere, to that position along
    a shortest free path. With ``use_broadcasts`` the sensible probability leaves out cells a
    teammate has examined; without (``independent``), teammates' broadcasts are ignored, the
    action mask's record of their operations included."""

    name = "greedy"

    def __init__(
        self,
        env,
        rate: bool = False,
        use_broadcasts: bool = True,
        params: GreedyParams | None = None,
    ) -> None:
        super().__init__(env)
        self.rate = rate
        self.use_broadcasts = use_broadcasts
        self.params = params or load_params("greedy", GreedyParams)
        self._goals: dict[str, int] = {}
        self._own: dict[str, set[tuple[int, int]]] = {}  # independent: its own operations

    def destination_scores(self, view: AgentView, agent: str) -> np.ndarray:
        """Score of every viewpoint as the next position (here: S_prob)."""
        return view.knowledge.sensible_probabilities(unexamined=self.use_broadcasts)

    def goal(self, agent: str, view: AgentView, best_here: float) -> int | None:
        v = view.state.viewpoint
        goal = self._goals.get(agent)
        if goal is not None and goal != v:
            return goal
        scores = self.destination_scores(view, agent)
        scores[v] = -np.inf
        g = int(np.argmax(scores))
        if best_here < self.params.move_fraction * scores[g]:
            self._goals[agent] = g
            return g
        self._goals.pop(agent, None)
        return None

    def look_value(self, view: AgentView, viewpoint: int) -> np.ndarray:
        return view.knowledge.detection_probabilities(viewpoint)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if episode_start:
            self._goals = {}
            self._own = {}
        actions = {}
        for agent, obs in observation.items():
            view = self.tools.view(obs, agent)
            if not self.use_broadcasts:
                # the mask also leaves out teammates' operations it heard of: use only what
                # the agent did itself (where repeats are worth nothing)
                view = replace(view, allowed=self._own_mask(agent, view))
            here = self.best_here(view, self.look_value(view, view.state.viewpoint))
            move = self.step_towards(view, self.goal(agent, view, here))
            actions[agent] = self.act(
                view, move, lambda d, v=view: self.look_value(v, d), self.rate
            )
            if not self.use_broadcasts and self._no_repeats:
                self._own.setdefault(agent, set()).add(self.tools.operation(view, actions[agent]))
        return actions, state

    @property
    def _no_repeats(self) -> bool:
        return getattr(self.env, "repeat_looks", "independent") == "none"

    def _own_mask(self, agent: str, view: AgentView) -> np.ndarray | None:
        """(moves, looks): False where the action repeats one of the agent's own operations
        (None where repeats are independent trials)."""
        if not self._no_repeats:
            return None
        allowed = np.ones((len(self.model.region.neighbours[0]), self.tools.n_looks), bool)
        dests = self.model.region.neighbours[view.state.viewpoint]
        for vp, look in self._own.get(agent, ()):
            allowed[dests == vp, look] = False
        return allowed


@dataclass(frozen=True)
class PaperWeightsFile:
    """The JSON that :meth:`PaperPolicy.save` writes: the learned w_ij of every agent, with
    the parameters they were learned with."""

    weights: dict[str, tuple[float, ...]]
    delta: float = field(default=0.8, metadata=between(0.0, 1.0))
    params: PaperParams | None = None


class PaperPolicy(GreedyPolicy):
    """The paper's team heuristic. Where to look next: max w1 P(f) - w2 ES(f) (eq 5, 6).
    Where to move next: max w1 S_prob(x, y) - w2 E_s(x, y) + w3 D(x, y) (eq 7, 8, 9), with
    the distance weights w_ij learned across episodes by w_ij <- delta w_ij + (1 - delta)
    l_ij / l_sum after each successful search (state saved and loaded as JSON)."""

    name = "paper"
    stateful = True

    def __init__(self, env, params: PaperParams | None = None, normalised_es: bool = False) -> None:
        self.paper = params or load_params("paper", PaperParams)
        # False: the paper's ES(f) and E_s(x, y), counts that grow with m and K; True: the
        # fraction of Omega(f) (of SS(x, y)) that some teammate examined, in [0, 1]
        self.normalised_es = normalised_es
        super().__init__(env, params=GreedyParams(self.paper.move_fraction))
        mates = self.model.m - 1  # w_ij starts uniform: 1 / (m - 1) (no teammates: empty)
        self.weights = {a: np.full(mates, 1.0 / max(mates, 1)) for a in env.possible_agents}

    def look_value(self, view: AgentView, viewpoint: int) -> np.ndarray:
        know = view.knowledge
        es = know.external_stimulus(viewpoint, self.normalised_es)  # eq (6), all looks
        return self.paper.w1 * know.detection_probabilities(viewpoint) - self.paper.w2 * es

    def destination_scores(self, view: AgentView, agent: str) -> np.ndarray:
        know = view.knowledge
        s_prob = know.sensible_probabilities()  # S_prob(x, y) of every viewpoint, eq (7)
        e_s = know.sensed_examination(self.normalised_es)  # eq (7)
        score = self.paper.w1 * s_prob - self.paper.w2 * e_s
        if len(view.mates):
            score = score + self.paper.w3 * know.coordination(self.tools.xy, self.weights[agent])
        return score

    def goal(self, agent: str, view: AgentView, best_here: float) -> int | None:
        """``best_here`` (the best look *value*, w1 P - w2 ES) is not what the trigger
        needs: it compares the best P(f) here with the best S_prob, both probabilities."""
        v = view.state.viewpoint
        goal = self._goals.get(agent)
        if goal is not None and goal != v:
            return goal
        p_here = self.best_here(view, view.knowledge.detection_probabilities(v))
        s_prob = view.knowledge.sensible_probabilities()
        s_prob[v] = -np.inf
        if p_here >= self.paper.move_fraction * s_prob.max():
            self._goals.pop(agent, None)
            return None
        scores = self.destination_scores(view, agent)
        scores[v] = -np.inf
        g = int(np.argmax(scores))
        self._goals[agent] = g
        return g

    def episode_end(self, observation: Observation, infos: dict[str, dict]) -> None:
        found = any(found_in(i) for i in infos.values())
        if not found or self.model.m < 2:
            return
        for agent, obs in observation.items():
            view = self.tools.view(obs, agent)
            here = self.tools.xy[view.state.viewpoint]
            dist = np.linalg.norm(self.tools.xy[view.mates] - here, axis=1)
            self.weights[agent] = update_distance_weights(
                self.weights[agent], dist, self.paper.delta
            )

    def save(self, path: str | Path) -> None:
        data = {
            "delta": self.paper.delta,
            "params": asdict(self.paper),
            "weights": {a: w.tolist() for a, w in self.weights.items()},
        }
        Path(path).write_text(json.dumps(data, indent=2))

    def load(self, path: str | Path) -> None:
        path = Path(path)
        try:
            data = build(PaperWeightsFile, json.loads(path.read_text()), lambda k: k)
            weights = {a: np.asarray(w, dtype=np.float64) for a, w in data.weights.items()}
        except FileNotFoundError:
            raise ValueError(f"distance-weight file {path} does not exist") from None
        except (json.JSONDecodeError, TypeError, ValueError) as exc:  # ConfigError included
            raise ValueError(f"distance-weight file {path} is malformed: {exc}") from None
        if set(weights) != set(self.weights):
            raise ValueError(
                f"{path} has weights for {sorted(weights)}, expected {sorted(self.weights)}"
            )
        for a, w in weights.items():
            if w.shape != self.weights[a].shape or np.any(w < 0) or abs(w.sum() - 1) > BELIEF_TOL:
                raise ValueError(
                    f"{path}: weights of {a} must be {self.model.m - 1} non-negative numbers "
                    f"summing to 1, got {w.tolist()}"
                )
        self.weights = weights


class CentralPolicy(GreedyPolicy):
    """The perfect-communication reference: one shared team-consistent belief (read from
    ``env.state()``, the paper's global view), joint actions by sequential greedy over the
    agents, each choosing on the belief updated by the looks chosen before it. On
    object_search_v1 the belief also takes the operations selected and still running (the
    paper's global view updates at selection)."""

    name = "central"

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if episode_start:
            self._goals = {}
        n = self.model.n
        team = self.env.state()[: n + 1].astype(np.float64)
        pending = getattr(self.env.search, "pending_operations", list)
        for vp, look in pending():
            idx, val = self.model.detection.table(vp).row(look)
            team[idx] *= 1.0 - val
        team /= team.sum()
        actions = {}
        for agent in sorted(observation):
            view = self.tools.view(observation[agent], agent)
            # the planner's knowledge: the team belief, nothing left out as examined
            know = self.tools.knowledge(
                view.agent, view.state, team, np.zeros(n), view.budget_left, view.mates
            )
            view = replace(view, belief=team, examined=np.zeros(n), knowledge=know)
            here = self.best_here(view, know.detection_probabilities(view.state.viewpoint))
            move = self.step_towards(view, self.goal(agent, view, here))
            action = self.act(view, move, know.detection_probabilities)
            actions[agent] = action
            move, look = self.env.parse_action(agent, action)
            dest = int(self.model.region.neighbours[view.state.viewpoint, move])
            dest = view.state.viewpoint if dest < 0 else dest
            team = bayes_update(team, self.model.detection.dense(dest, look))
        return actions, state

    def destination_scores(self, view: AgentView, agent: str) -> np.ndarray:
        return view.knowledge.sensible_probabilities()


class OraclePolicy(_ModelPolicy):
    """Knows the hidden target cell (a reference, never a baseline): each agent heads for the
    viewpoint and look with the best b(c*, f) / t(f) and repeats it. Its time to detection is
    a practical lower bound."""

    name = "oracle"

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        target = self.env.search.target
        det, n = self.model.detection, self.model.n
        actions = {}
        for agent, obs in observation.items():
            view = self.tools.view(obs, agent)
            v = view.state.viewpoint
            if target >= n:
                actions[agent] = self.tools.action(0, 0)
                continue
            best, goal = -1.0, v
            for u in range(len(self.model.region.viewpoints)):
                if not np.isfinite(self.tools.distance[v, u]):
                    continue
                col = det.table(u).b[:, target].toarray().ravel()
                times, _ = self.feasible(view, u)
                rate = float((col / times).max())
                if rate > best:
                    best, goal = rate, u
            move = self.step_towards(view, goal)
            actions[agent] = self.act(
                view, move, lambda d: det.table(d).b[:, target].toarray().ravel()
            )
        return actions, state


POLICIES: dict[str, Callable[[Any], Policy]] = {
    "random": RandomPolicy,
    "sweep": SweepPolicy,
    "greedy": GreedyPolicy,
    "greedy_rate": lambda env: GreedyPolicy(env, rate=True),
    "independent": lambda env: GreedyPolicy(env, use_broadcasts=False),
    "paper": PaperPolicy,
    # the same policies with the values tuned on office_procgen's train layouts
    "greedy_tuned": lambda env: GreedyPolicy(env, params=load_params("greedy_tuned", GreedyParams)),
    "paper_tuned": lambda env: PaperPolicy(env, params=load_params("paper_tuned", PaperParams)),
    # ES(f), E_s(x, y) as the examined fraction of the cells, with its own tuned weights
    "paper_norm_tuned": lambda env: PaperPolicy(
        env, params=load_params("paper_norm_tuned", PaperParams), normalised_es=True
    ),
    "central": CentralPolicy,
    "oracle": OraclePolicy,
    # the strongest simple rules from PPO's own inputs (agents/rules.py): argmax of the
    # ``rate`` action feature, and a linear score over the feature rows tuned like the others
    "rate": FeatureRulePolicy,
    "linear_tuned": lambda env: FeatureRulePolicy(
        env, params=load_params("linear_tuned", LinearParams)
    ),
    # the argmax of one feature alone (argmin of time): what each input gives by itself
    **{
        name: (lambda env, f=f: FeatureRulePolicy(env, weights=single_feature_weights(f)))
        for name, f in SINGLE_FEATURE_RULES.items()
    },
    # rollout over the failure path with ``rate`` as the base (a centralised reference)
    "planner": RolloutPlanner,
    "planner_truth": lambda env: RolloutPlanner(env, PlannerParams(score="truth")),
    "planner_own": lambda env: RolloutPlanner(env, PlannerParams(knowledge="own")),
    # with two bases, rate and linear_tuned: each candidate completed by both
    "planner2": lambda env: RolloutPlanner(
        env, bases=(None, load_params("linear_tuned", LinearParams))
    ),
    # with two bases, rate and APPROACH (rate pulled towards the best viewpoint): candidates
    # completed by going to a distant room as well as by P / t; the suite's planner
    "planner_approach": lambda env: RolloutPlanner(env, bases=(None, APPROACH)),
}

# env options a policy needs (evaluate.py makes its env with them)
ENV_OPTIONS: dict[str, dict[str, Any]] = {
    name: FeatureRulePolicy.env_options for name in ("rate", "linear_tuned", *SINGLE_FEATURE_RULES)
}


def make_policy(name: str, env) -> Policy:
    """A policy by name (see ``POLICIES``)."""
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; known: {sorted(POLICIES)}")
    policy = POLICIES[name](env)
    policy.name = name
    return policy
