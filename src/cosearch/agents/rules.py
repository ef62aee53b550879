"""The strongest simple rules built from PPO's own inputs, and a rollout planner over the
failure path that uses them as its base policy.

A *feature rule* scores every action by a linear function of its ``action_features`` row
(:data:`cosearch.envs.features.ACTION_FEATURES`, the rows PPO reads) and takes the best
allowed action that fits the budget: ``rate`` is the one-hot weight on the ``rate`` feature,
P(f) on the cells no teammate examined / t(f), with no parameters; ``linear_tuned`` has its
weights tuned on the train layouts (configs/heuristics.yaml).

The planner is Bertsekas' rollout on the deterministic failure path (DESIGN.md section 9):
before the detection every look fails, so the plan that follows from an action is known
exactly and is scored exactly, with no sampling of the target.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cosearch.config import between, check_fields
from cosearch.envs.features import ACTION_FEATURES, action_feature_rows
from cosearch.events import EventSearch

from .base import Policy

__all__ = [
    "APPROACH",
    "FeatureRulePolicy",
    "LinearParams",
    "RolloutPlanner",
    "rule_action",
    "rule_weights",
]

FITS = ACTION_FEATURES.index("fits")
RATE = ACTION_FEATURES.index("rate")
# the features a linear rule weighs: ``fits`` is the same (1) on every action it may take,
# and the weight of ``rate`` is fixed at 1 (the score's scale is free)
TUNED_FEATURES = tuple(f for f in ACTION_FEATURES if f not in ("fits", "rate"))


@dataclass(frozen=True)
class LinearParams:
    """Weights of the linear feature rule, per feature of :data:`TUNED_FEATURES` (the
    ``rate`` feature weighs 1); all zero is the ``rate`` rule."""

    p_own: float = field(default=0.0, metadata=between(-10.0, 10.0))
    p_new: float = field(default=0.0, metadata=between(-10.0, 10.0))
    log_p_new: float = field(default=0.0, metadata=between(-10.0, 10.0))
    time: float = field(default=0.0, metadata=between(-10.0, 10.0))
    sensible: float = field(default=0.0, metadata=between(-10.0, 10.0))
    closer: float = field(default=0.0, metadata=between(-10.0, 10.0))

    def __post_init__(self) -> None:
        check_fields(self)


def rule_weights(params: LinearParams | None = None) -> np.ndarray:
    """(len(ACTION_FEATURES),) weights of a linear rule: 1 on ``rate``, ``params`` on the
    others (None: the ``rate`` rule)."""
    w = np.zeros(len(ACTION_FEATURES))
    w[RATE] = 1.0
    if params is not None:
        for name in TUNED_FEATURES:
            w[ACTION_FEATURES.index(name)] = getattr(params, name)
    return w


# a base rule that commits to a distant room: ``rate`` plus a strong pull towards the
# viewpoint with the most sensible unexamined probability (``closer``). Alone it is no good
# rule; as a planner's second base it completes a candidate by going there, which ``rate``'s
# one-step P / t never does when quick nearby looks are worth a little. The weight 3 was
# chosen on seeds 1000+ (not the suite's): 1, 3 and 10 on 6 episodes of a prototype (a 16 m
# building with a likely room at each end, two robots) were within 0.001 J of each other,
# and adding 1 x ``sensible`` on 8 episodes of far_room changed J by -0.001.
APPROACH = LinearParams(closer=3.0)

# the single-feature rules: the argmax of one column (argmin of ``time``), to measure what
# a learner adds over each of its inputs alone
SINGLE_FEATURES = ("p_own", "p_new", "sensible", "closer", "time")
# their policy names (evaluate.py --policies)
SINGLE_FEATURE_RULES = {("argmin_" if f == "time" else "argmax_") + f: f for f in SINGLE_FEATURES}


def single_feature_weights(name: str) -> np.ndarray:
    """One-hot weights of the rule that picks the best action by feature ``name`` alone
    (``time``: the quickest)."""
    if name not in SINGLE_FEATURES:
        raise ValueError(f"single-feature rules are {list(SINGLE_FEATURES)}, got {name!r}")
    w = np.zeros(len(ACTION_FEATURES))
    w[ACTION_FEATURES.index(name)] = -1.0 if name == "time" else 1.0
    return w


def _allowed_fitting(rows: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    return (rows[:, FITS] > 0) & (allowed > 0)


def rule_action(rows: np.ndarray, allowed: np.ndarray, weights: np.ndarray) -> int:
    """The flat action index of the best ``rows @ weights`` among the allowed actions that fit
    the budget (the first on ties); where none fits, the first allowed action (the env then
    ends the agent: nothing it could do fits)."""
    ok = _allowed_fitting(rows, allowed)
    if not ok.any():
        first = np.flatnonzero(allowed)
        return int(first[0]) if first.size else 0
    return int(np.argmax(np.where(ok, rows @ weights, -np.inf)))


def _ranked(rows: np.ndarray, allowed: np.ndarray, weights: np.ndarray, k: int) -> list[int]:
    """The ``k`` best actions by the rule, best first (the rule's own action first)."""
    ok = _allowed_fitting(rows, allowed)
    if not ok.any():
        return [rule_action(rows, allowed, weights)]
    score = np.where(ok, rows @ weights, -np.inf)
    k = min(k, int(ok.sum()))
    top = np.argpartition(-score, k - 1)[:k] if k < score.size else np.arange(score.size)
    # stable: equal scores keep index order, so the first is rule_action's choice
    return [int(a) for a in top[np.lexsort((top, -score[top]))]]


def _discrete(env) -> None:
    if getattr(env, "action_encoding", "discrete") != "discrete":
        raise ValueError(
            f"feature rules and the planner take Discrete actions; got "
            f"action_encoding={env.action_encoding!r}"
        )


class FeatureRulePolicy(Policy):
    """A linear rule over each action's ``action_features`` row (see the module docstring);
    reads only the agent's own observation: ``action_features`` and ``action_mask``."""

    name = "rate"
    # what the env must give (evaluate.py creates the env with these)
    env_options: dict[str, Any] = {"action_features": True}

    def __init__(
        self, env, params: LinearParams | None = None, weights: np.ndarray | None = None
    ) -> None:
        super().__init__(env)
        _discrete(env)
        if params is not None and weights is not None:
            raise ValueError("give params (a linear rule) or weights, not both")
        self.weights = rule_weights(params) if weights is None else np.asarray(weights, float)
        if self.weights.shape != (len(ACTION_FEATURES),):
            raise ValueError(
                f"weights must be {len(ACTION_FEATURES)} numbers (one per action feature), "
                f"got shape {self.weights.shape}"
            )

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        actions = {}
        for agent, obs in observation.items():
            if "action_features" not in obs:
                raise ValueError(
                    f"{self.name} reads observation['action_features']: make the env with "
                    "action_features=True"
                )
            actions[agent] = rule_action(obs["action_features"], obs["action_mask"], self.weights)
        return actions, state


@dataclass(frozen=True)
class PlannerParams:
    """width: candidate actions tried per decision (the base rule's best ``width``; 1 is the
    base rule itself). score: what a plan is scored on, ``"team"`` (the area under P[F](t)
    on the team's fused prior and every executed look: the pooled knowledge) or ``"truth"``
    (under the scenario's true distribution: an oracle of the distribution, not of the
    target). knowledge: what the due agent plans on, ``"central"`` (the search itself) or
    ``"own"`` (``EventSearch.view_of``: only what the agent knows, decentralised; the same
    as central on the perfect channel)."""

    width: int = field(default=4, metadata=between(lo=1, hi=10_000))
    score: str = "team"
    knowledge: str = "central"

    def __post_init__(self) -> None:
        if isinstance(self.width, bool) or not isinstance(self.width, int):
            raise ValueError(f"width must be an integer >= 1, got {self.width!r}")
        check_fields(self)
        if self.score not in ("team", "truth"):
            raise ValueError(f"score must be 'team' or 'truth', got {self.score!r}")
        if self.knowledge not in ("central", "own"):
            raise ValueError(f"knowledge must be 'central' or 'own', got {self.knowledge!r}")
        if self.knowledge == "own" and self.score == "truth":
            raise ValueError("a decentralised planner (knowledge 'own') scores on its team belief")


class RolloutPlanner(Policy):
    """Rollout over the failure path, a centralised reference (reads ``env.search``).

    At each decision the due agent's ``width`` best actions by each base rule (``rate``, or
    linear rules) are each tried on a copy of the search with the target placed outside; the
    copy then runs to the budget with a base rule deciding for every agent, once per base,
    and its plan is scored exactly (:class:`PlannerParams`), a candidate by its best base.
    The best candidate is taken, the first base's own action on ties, so on its own score
    the planner is never worse than any of its bases (rollout's cost improvement on a
    deterministic problem, with several bases a superheuristic). Every agent plans this way, so
    on the perfect channel, where every agent can rebuild the team's pooled knowledge from
    the broadcasts, it is also what decentralised agents running the same planner would do.

    With ``knowledge="central"`` it reads the true search state, so on an imperfect channel
    it knows more than the agents do (on a lossy one its copies even draw the losses the
    search will draw): there it is a centralised reference. With ``knowledge="own"``
    (``planner_own``) each agent plans on ``EventSearch.view_of`` itself: only the
    operations it heard of, its teammates where it last heard of them, no message in flight.

    ``expansions`` counts the simulated decisions, ``planning_seconds`` the time spent (its
    compute, for J-against-compute tables).
    """

    name = "planner"

    def __init__(
        self,
        env,
        params: PlannerParams | None = None,
        bases: Sequence[LinearParams | None] = (None,),
    ) -> None:
        super().__init__(env)
        _discrete(env)
        if not bases:
            raise ValueError("the planner needs at least one base rule")
        self.params = params or PlannerParams()
        # the base rules (None: rate); the first ranks the candidates and breaks ties
        self.bases = [rule_weights(b) for b in bases]
        self.weights = self.bases[0]
        self.expansions = 0
        self.decisions = 0
        self.planning_seconds = 0.0
        # the copies never draw it (their target is outside), but decide() takes one
        self._rng = np.random.default_rng(0)

    def _rows(self, search: EventSearch, agent: int) -> tuple[np.ndarray, np.ndarray]:
        model = search.model
        dests = model.region.neighbours[search.states[agent].viewpoint]
        rows = action_feature_rows(search.action_values(agent), dests, model.region.max_step)
        return rows, search.allowed_actions(agent).ravel()

    def _score(self, search: EventSearch) -> float:
        if self.params.score == "team":
            return float(search.area)
        return float(search.true_detection()[1])

    def _finish(self, search: EventSearch, weights: np.ndarray) -> float:
        """Run ``search`` (target outside) to its end with a base rule; its plan's score."""
        n_looks = search.model.detection.n_looks
        while search.due is not None:
            rows, allowed = self._rows(search, search.due)
            move, look = divmod(rule_action(rows, allowed, weights), n_looks)
            search.decide(move, look, self._rng)
            self.expansions += 1
        return self._score(search)

    def plan(self, search: EventSearch) -> int:
        """The flat action of the due agent of ``search``."""
        agent = search.due
        if agent is None:
            raise ValueError("the search is over: no agent is due")
        if self.params.knowledge == "own":
            search = search.view_of(agent)
        rows, allowed = self._rows(search, agent)
        candidates: list[int] = []
        for w in self.bases:  # each base's best actions, the first base's first
            candidates += [a for a in _ranked(rows, allowed, w, self.params.width)
                           if a not in candidates]  # fmt: skip
        if len(candidates) == 1 and len(self.bases) == 1:
            return candidates[0]
        n_looks = search.model.detection.n_looks
        best, best_score = candidates[0], -np.inf
        for a in candidates:
            after = search.copy(target=search.model.n)
            move, look = divmod(a, n_looks)
            after.decide(move, look, self._rng)
            self.expansions += 1
            # completed by every base: the best of them (a superheuristic)
            score = max(
                self._finish(after.copy() if k < len(self.bases) - 1 else after, w)
                for k, w in enumerate(self.bases)
            )
            if score > best_score:  # strict: ties keep the earlier (the base rule's first)
                best, best_score = a, score
        return best

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        search = getattr(self.env, "search", None)
        if not isinstance(search, EventSearch):
            raise ValueError("the planner runs on object_search_v1 (an EventSearch)")
        started = time.perf_counter()
        actions = {}
        for agent in observation:
            i = self.env.possible_agents.index(agent)
            if i != search.due:
                raise ValueError(f"{agent} is not the agent due to decide ({search.due})")
            actions[agent] = self.plan(search)
            self.decisions += 1
        self.planning_seconds += time.perf_counter() - started
        return actions, state
