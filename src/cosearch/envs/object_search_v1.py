"""``object_search_v1``: the asynchronous collaborative object search environment (PettingZoo).

One step is one decision of the agent due to decide, in simulated-time order; see
:class:`ObjectSearchV1Env` for the spec and :mod:`cosearch.envs.wrappers` for the
``observation_layout`` and ``finished`` arguments. The env is a thin adapter over
:class:`cosearch.events.EventSearch`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo import AECEnv

from cosearch._checks import as_count
from cosearch.envs.adapter import SearchEnv
from cosearch.envs.wrappers import wrap
from cosearch.events import EventSearch, Outcome

__all__ = [
    "REWARDS_V1",
    "ObjectSearchV1AEC",
    "ObjectSearchV1Env",
    "env",
    "parallel_env",
    "raw_env",
    "team_reward",
]

REWARDS_V1 = ("expected", "sparse", "p_detect")
REWARD_CREDITS = ("team", "decision")
MASKED_ACTIONS = ("allow", "raise")


def team_reward(
    mode: str,
    expected: float | np.ndarray,
    delta_p: float | np.ndarray,
    found_time: float | None,
    budget: float,
) -> float | np.ndarray:
    """The team reward of one decision in reward mode ``mode`` (the one switch of the
    single and the vector env; the terms may be arrays, one per copy): ``expected``, the
    sum of q (1 - t / K) over the operations it completed; ``p_detect``, the team P[F]
    they added; ``sparse``, 1 - T / K at the detection (``found_time`` T, None: no
    detection), else 0."""
    if mode == "expected":
        return expected
    if mode == "p_detect":
        return delta_p
    return 0.0 if found_time is None else 1.0 - found_time / budget


class ObjectSearchV1Env(SearchEnv[EventSearch]):
    """Multi-robot collaborative object search (Ye & Tsotsos), asynchronous, as a PettingZoo
    ParallelEnv whose steps are decision events.

    ## Summary

    | | |
    | --- | --- |
    | Agents | ``searcher_0 ... searcher_{m-1}`` (m from the scenario; 4 on ``office``) |
    | Action space | ``Discrete(moves * pans * tilts * zooms * recognizers)`` or ``MultiDiscrete`` |
    | Observation space | ``Dict(belief, examined, occupancy, vector[, action_mask])`` |
    | State space | ``Box(-1, 1, (n + 2 + 7 m,))`` |
    | Import | ``from cosearch.envs import object_search_v1`` |

    The paper's team search process (its Figure 8): agents select and execute operations in
    parallel, each in sequence, in simulated time. An agent decides only when its previous
    operation has finished, at its own clock; the next decision belongs to the agent with the
    earliest clock (ties by index). **One env step is one decision**: the agent due to decide
    (``vector[-1] == 1``, see ``deciding``) acts; every other agent is busy, its action is
    ignored (it may be omitted). Its observation says so: it is the observation of its last
    decision with ``vector[-1] == 0`` and an action mask that allows action 0 only.

    Messages (see *Communication*): as soon as an agent selects an operation f it broadcasts
    EV(f) and its pose; when f fails it broadcasts the failure with the same. A teammate
    adds EV(f) to its examination map from the first of the two it receives and takes the
    sender's position from the newest. A detection ends the search at the completion time of
    the detecting operation; nothing that completes later counts.

    ## Action space

    As in object_search_v0: an operation f = (move, pan, tilt, zoom, recognizer), one
    ``Discrete`` index (``encode_action`` / ``decode_action``) or ``MultiDiscrete``. An
    operation the agent knows the team already selected (its own, or a teammate's it heard
    of) is masked in ``action_mask`` (``"discrete"`` only) while repeats carry no
    information (``repeat_looks: none``, the default): the paper avoids repeated actions.
    Once every reachable operation is a known repeat, the mask allows every look of the
    valid moves again (the agent must act; a repeat only spends its time).
    An invalid move taken anyway is not an error: the agent stays and still looks.

    ## Observation space

    As in object_search_v0 (``belief``, ``examined``, ``occupancy``, ``action_mask``,
    optional ``action_features``), built from what the agent knows when it decides: its own
    belief, the broadcasts delivered to it, its clock. ``vector``: (9 + 2 (m - 1),) float32 in
    [-1, 1]: x / X, y / Y, cos pan, sin pan, tilt / 90 deg, zoom level / (Z - 1), remaining
    budget fraction, own p(a_i, c_out), each teammate's x / X, y / Y from the newest message
    delivered to the agent (start positions are common knowledge), then ``due`` (1 if the
    agent decides in this step, 0 if it is busy or waits its turn).

    ## Rewards

    Shared by the team: every live agent gets the reward of the step. Operations complete in
    time order; for the k-th, q_k = Pr(f_k detects | f_1 ... f_(k-1) failed) under the
    scenario's *true* distribution, t_k its completion time, K the budget. The objective is
    J = E[1 - min(T, K) / K], T the detection time (T = inf if never found).

    - ``"expected"`` (default): sum over the step's completions of q_k (1 - t_k / K). By the
      tower property its expected return is exactly J, with much less variance than sparse.
    - ``"sparse"``: 1 - T / K in the step of the detection, else 0. Its expected return is J
      too (the return of one episode is 1 - min(T, K) / K).
    - ``"p_detect"``: the step's increase of the team P[F] (formula (4), common prior);
      the return is P[F] at the end: not time-weighted and under the prior, so not J.

    The reward earned between an agent's decisions reaches it step by step (AEC: it
    accumulates in ``_cumulative_rewards``); ``infos[agent]["elapsed"]`` is the simulated time
    since its previous decision, for learners that discount by gamma ** elapsed.

    ## Communication

    The scenario's ``communication`` section (or the override ``communication={...}``):
    ``delay`` (seconds from send to delivery), ``range`` (metres between sender and receiver
    at send time, null = unlimited) and ``loss`` (probability that one receiver misses one
    message, drawn from the env's RNG). Defaults are the paper's: instant, unlimited,
    lossless. An agent's position is the viewpoint of its latest selected operation.

    ## Repeats

    The paper: "Repeated actions are avoided"; two identical operations are not independent
    trials. With ``repeat_looks: none`` (default) an operation identical to one the team
    already executed (same viewpoint, pan, tilt, zoom, recognizer) cannot detect and changes
    no belief and no P[F] (a teammate's unheard operation can still be repeated by mistake).
    ``repeat_looks: independent`` makes every operation a fresh trial, as in v0.

    ## Starting state

    As in object_search_v0; every agent is idle at time 0 and ``searcher_0`` decides first.

    ## Episode end

    - Termination: an operation detects the target (probability b(c*, f), drawn at its
      completion); every live agent terminates. ``infos[agent]["found_by"]`` is the finder's
      index and ``["found_time"]`` its completion time, both -1 until found (not None, which
      tensor libraries cannot stack, nor NaN, which PettingZoo's seed tests cannot compare).
    - Truncation: an agent whose selected operation does not fit in its remaining budget is
      truncated (the operation is not executed), with ``max_decisions`` an agent that falls
      due after its last decision, and with ``max_cycles`` every live agent in the last
      step; the episode ends when no agent is left. (What finished
      agents see until then is the ``finished`` argument of ``parallel_env`` / ``env``:
      ``"wait"`` by default, see :mod:`cosearch.envs.wrappers`.)
    - Actions of agents that already finished are ignored.

    ## Infos

    Per agent, numbers and bools only: ``time`` (its clock), ``elapsed``, ``due``,
    ``p_detect`` (team P[F]), ``found_by``, ``found_time``, ``executed`` / ``invalid_move`` /
    ``ev_cells`` / ``redundant_cells`` (its operation selected in this step; False / 0
    otherwise), ``masked_action`` (the decider's action was one its ``action_mask``
    excluded: a learner that ignores the mask; ``"discrete"`` only), ``completed`` (team
    operations completed in this step), ``messages_sent``,
    ``messages_delivered``, ``messages_dropped`` (per receiver, team totals so far), and
    with ``"multidiscrete"`` the ``action_mask`` tuple plus ``action_mask_flat``.

    ## Arguments

    - ``scenario``: a shipped config name (``tiny``, ``office``, ``warehouse``,
      ``office_procgen``), a YAML path, a built :class:`cosearch.SearchModel` (envs sharing
      one model share its detection cache) or a :class:`cosearch.layouts.LayoutSet`. With a
      layout family (a scenario with ``layouts``) every ``reset(seed)`` draws one of its
      layouts from the seed (``options={"layout": k}`` fixes it; ``env.layout`` is its
      index); the spaces are the same for all of them.
    - ``render_mode``: None, ``"human"`` (pygame window) or ``"rgb_array"`` (HWC uint8).
    - ``action_encoding``: ``"discrete"`` (default) or ``"multidiscrete"``.
    - ``map_view``: ``"3d"`` (default) maps of shape (nz, ny, nx), or ``"2d"``, (ny, nx).
    - ``reward``: ``"expected"`` (default), ``"sparse"`` or ``"p_detect"``.
    - ``fusion_weights``: m non-negative weights summing to 1 for the common prior, None
      (uniform), or ``"own"``: no fusion, each agent starts from its own prior (a control).
    - ``render_agent``: index of the agent whose belief is drawn, or None for the team's.
    - ``action_features``: add the ``action_features`` observation (default False).
    - ``reward_credit``: ``"team"`` (default: every live agent receives the team reward of
      the step) or ``"decision"``: each completed operation's reward goes to the agent whose
      operation it was (0 to the others), so the rewards summed over agents and steps are
      the episode's team return (J in expectation), as libraries that sum over agents
      report it; rewards ``"expected"`` and ``"sparse"`` (the finder's).
    - ``masked_actions``: ``"allow"`` (default: an action the mask excludes is executed and
      flagged in ``infos["masked_action"]``) or ``"raise"`` (a ValueError naming it).
    - ``max_cycles``: None (default) or the parallel steps per episode: every live agent is
      truncated in step ``max_cycles`` (PettingZoo's parallel convention: a parallel step is
      a cycle; here it is one decision of the team). The AEC env :func:`env` takes
      ``max_cycles`` in PettingZoo's AEC convention instead, as each agent's turns, which is
      ``max_decisions``; PettingZoo's max_cycles_test passes on both halves.
    - ``max_decisions``: None (default) or each agent's decisions per episode: an agent that
      falls due after its last one is truncated in that step without being asked (its last
      operation ran to its end); the episode ends when no agent is left. The compiled
      vector engine covers neither limit (the Python one steps them).
    - ``**overrides``: scenario keys, validated like the file (e.g. ``budget=30.0``,
      ``communication={"loss": 0.3}``, ``repeat_looks="independent"``).

    ## Version history

    - v1: the paper's asynchronous team (one decision per step, in simulated-time order),
      broadcasts at selection and after failure through a communication model, repeats
      without information, the ``"expected"`` reward whose expectation is J, numeric infos.
    - v0: lockstep (every live agent acts in every step), instant broadcasts after failure,
      repeats as independent trials, the ``"anytime"`` reward; kept unchanged.
    """

    metadata: dict[str, Any] = {
        "name": "object_search_v1",
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 4,
    }
    reward_modes = REWARDS_V1
    agents: list[str]

    def __init__(
        self,
        scenario: Any = "office",
        render_mode: str | None = None,
        action_encoding: str = "discrete",
        map_view: str = "3d",
        reward: str = "expected",
        fusion_weights: Any = None,
        render_agent: int | None = None,
        action_features: bool = False,
        reward_credit: str = "team",
        masked_actions: str = "allow",
        max_cycles: int | None = None,
        max_decisions: int | None = None,
        **overrides: Any,
    ) -> None:
        self.max_decisions = (
            None
            if max_decisions is None
            else as_count(max_decisions, "max_decisions", "an integer >= 1 or None")
        )
        if reward_credit not in REWARD_CREDITS:
            raise ValueError(
                f"reward_credit must be one of {list(REWARD_CREDITS)}, got {reward_credit!r}"
            )
        if reward_credit == "decision" and reward == "p_detect":
            raise ValueError(
                "reward_credit 'decision' needs reward 'expected' or 'sparse' (a p_detect "
                "gain is the team's, not one operation's)"
            )
        if masked_actions not in MASKED_ACTIONS:
            raise ValueError(
                f"masked_actions must be one of {list(MASKED_ACTIONS)}, got {masked_actions!r}"
            )
        self.reward_credit = reward_credit
        self.masked_actions = masked_actions
        super().__init__(
            scenario,
            render_mode,
            action_encoding,
            map_view,
            reward,
            fusion_weights,
            render_agent,
            action_features,
            max_cycles,
            **overrides,
        )
        self._busy_mask = np.zeros(self.n_actions, np.int8)
        self._busy_mask[0] = 1
        self._busy_mask.flags.writeable = False
        self._obs: list[dict[str, np.ndarray]] = []
        self._mate_list = [m.tolist() for m in self._mates]

    def _make_search(self, fusion_weights: Any) -> EventSearch:
        search = EventSearch(self.model, fusion_weights)
        search.max_decisions = self.max_decisions
        return search

    has_due = True

    @property
    def repeat_looks(self) -> str:
        """ "none": a repeat of an operation the team executed carries no information;
        "independent": every operation is a fresh trial (as in v0)."""
        return self.search.repeat_looks

    @property
    def deciding(self) -> list[str]:
        """The agents due to act in the next step (one, or none once the episode is over)."""
        due = self.search.due
        return [] if due is None or not self.agents else [self.possible_agents[due]]

    # -- API -------------------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.reset_search(seed, options)
        due = self.search.due
        assert due is not None  # after a reset an agent is due
        first = self._observe(due)
        self._obs = [
            first if i == due else self._idle_at_reset(i, first) for i in range(self.model.m)
        ]
        observations = dict(zip(self.agents, self._obs, strict=True))
        return observations, self._infos(self.agents, -1, None, 0)

    def step(self, actions: dict):
        if not self.agents:
            self._check_started("step")
            return {}, {}, {}, {}, {}
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict of agent -> action, got {actions!r}")
        if not actions.keys() <= self._index.keys():  # one set test, not a loop per step
            agent = next(a for a in actions if a not in self._index)
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        s = self.search
        i = s.due
        assert i is not None  # while an agent is live, one is due
        name = self.possible_agents[i]
        if name not in actions:
            raise ValueError(f"missing action for {name}, the agent due to decide")
        move, look = self.parse_action(name, actions[name])
        shown = self._obs[i].get("action_mask")  # the mask the decider was shown
        masked = shown is not None and not shown[move * self.model.detection.n_looks + look]
        if masked and self.masked_actions == "raise":
            raise ValueError(
                f"action {actions[name]!r} of {name} is excluded by its action_mask "
                "(masked_actions='raise')"
            )
        out = s.decide(move, look, self.np_random)
        reward = self.decision_reward(out)
        found = s.found_by is not None
        agents = self.agents
        obs = self._obs
        obs[i] = self.idle_observation(obs[i])
        due = s.due
        if due is not None:
            obs[due] = self._observe(due)
        if len(agents) == len(obs):
            observations = dict(zip(agents, obs, strict=True))
        else:
            index = self._index
            observations = {a: obs[index[a]] for a in agents}
        if self.reward_credit == "team":
            rewards = dict.fromkeys(agents, float(reward))
        else:
            rewards = self._credited(agents, out)
        terminations = dict.fromkeys(agents, found)
        truncations = dict.fromkeys(agents, False)
        infos = self._infos(agents, i, out.decision, len(out.completions))
        if name in infos:
            infos[name]["masked_action"] = masked
        self._cycles += 1
        if found:
            self.agents = []
        elif self.max_cycles is not None and self._cycles >= self.max_cycles:
            truncations = dict.fromkeys(agents, True)  # the last parallel step (max_cycles)
            self.agents = []
        elif not out.decision.executed or self.max_decisions is not None:
            # done in this step: the decider whose operation does not fit its budget, and
            # (max_decisions) agents that fell due after their last decision; no other step
            # changes who is live
            live, index = s.live, self._index
            gone = [a for a in agents if not live[index[a]]]
            if gone:
                truncations.update(dict.fromkeys(gone, True))
                self.agents = [a for a in agents if live[index[a]]]
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _credited(self, agents: list[str], out: Outcome) -> dict[str, float]:
        """``reward_credit="decision"``: each completion's reward to its own agent."""
        rewards = dict.fromkeys(agents, 0.0)
        budget = self.search.budget
        for c in out.completions:
            if self.reward_mode == "expected":
                r = c.q * (1.0 - c.end / budget)
            else:  # sparse: the detecting completion's
                r = 1.0 - c.end / budget if c.detected else 0.0
            # a completing agent is live: it decides next, or the detection ends everyone
            rewards[self.possible_agents[c.agent]] += r
        return rewards

    def decision_reward(self, out: Outcome) -> float:
        """The team reward of one decision's outcome, in the env's reward mode."""
        detected = out.found_time is not None and any(c.detected for c in out.completions)
        found = out.found_time if detected else None
        budget = self.search.budget
        return float(team_reward(self.reward_mode, out.expected, out.delta_p, found, budget))

    def idle_observation(self, last: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The observation of an agent that does not decide now: its ``last`` one with
        ``due`` = 0 and a mask that allows action 0 only."""
        obs = last.copy()
        vector = obs["vector"] = obs["vector"].copy()
        vector[-1] = 0.0
        if "action_mask" in obs:
            obs["action_mask"] = self._busy_mask
        return obs

    def _idle_at_reset(self, i: int, first: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """:meth:`idle_observation` of a fresh observation of agent i, given the due
        agent's: at reset every agent holds the common prior and has heard nothing, so the
        maps are copies."""
        obs = self.idle_observation(first)
        obs["belief"] = first["belief"].copy()
        obs["examined"] = first["examined"].copy()
        obs["vector"][:-1] = self._vector(i)[:-1]
        if "action_features" in obs:
            obs["action_features"] = self._action_features(i)
        return obs

    def _action_mask(self, i: int) -> np.ndarray:
        """Valid moves, less the operations the agent knows the team already selected (all
        looks of the valid moves again once every one of those is a known repeat)."""
        return self.search.allowed_actions(i).ravel()

    def _vector(self, i: int) -> np.ndarray:
        s = self.search
        xy = self._vp_xy_list
        v, pan, tilt, zoom = s.states[i]
        values = [
            *xy[v],
            *self._pan_cs_list[pan],
            self._tilt_list[tilt],
            self._zoom_list[zoom],
            1.0 - s.clocks[i] / s.budget,
            s.beliefs[i].outside_probability(),
        ]
        known = s.known_viewpoints(i)
        for j in self._mate_list[i]:
            values += xy[known[j]]
        values.append(1.0)  # due
        return np.array(values, np.float32)

    _INFO_TEMPLATE: dict[str, Any] = {  # every info's keys in order, with their defaults
        "time": 0.0,
        "elapsed": 0.0,
        "due": False,
        "p_detect": 0.0,
        "found_by": -1,
        "found_time": -1.0,
        "completed": 0,
        "messages_sent": 0,
        "messages_delivered": 0,
        "messages_dropped": 0,
        "executed": False,
        "invalid_move": False,
        "ev_cells": 0,
        "redundant_cells": 0,
        "masked_action": False,
    }

    def _infos(self, agents: list[str], decided: int, decision, completed: int) -> dict:
        """Per-agent infos: one dict of the team's figures copied per agent, then the
        clock of each, the due agent's and the decider's own entries."""
        s = self.search
        # a copy of the template and a few stores: cheaper than a 15-key literal
        team = self._INFO_TEMPLATE.copy()
        team["p_detect"] = s.team_detection_probability
        if s.found_by is not None:
            team["found_by"], team["found_time"] = s.found_by, s.found_time
        team["completed"] = completed
        team["messages_sent"] = s.messages_sent
        team["messages_delivered"] = s.messages_delivered
        team["messages_dropped"] = s.messages_dropped
        clocks = s.clocks.tolist()
        index = self._index
        infos = {}
        for a in agents:
            info = infos[a] = team.copy()
            info["time"] = clocks[index[a]]
        names = self.possible_agents
        due = s.due
        if due is not None and names[due] in infos:
            info = infos[names[due]]
            info["elapsed"] = float(s.now - s.last_decision[due])
            info["due"] = True
        if decision is not None and names[decided] in infos:
            info = infos[names[decided]]
            info["executed"] = decision.executed
            info["invalid_move"] = decision.invalid_move
            info["ev_cells"] = decision.ev_cells
            info["redundant_cells"] = decision.redundant_cells
        if self.action_encoding == "multidiscrete":
            for a in agents:
                i = index[a]
                moves = self._move_masks[s.states[i].viewpoint].copy()
                if due != i:
                    moves[1:] = 0
                parts = (moves, *(np.ones(k, np.int8) for k in self.action_nvec[1:]))
                infos[a]["action_mask"] = parts
                infos[a]["action_mask_flat"] = np.concatenate(parts)
        return infos


class ObjectSearchV1AEC(AECEnv):
    """object_search_v1 as a native AEC env: ``agent_selection`` is the agent due to decide.

    Each ``step`` is one decision of the parallel env; the team reward earned until the
    next decision goes to every agent and accumulates in ``_cumulative_rewards`` until that
    agent acts again. Finished agents are stepped with None, as PettingZoo requires.
    ``max_cycles`` is PettingZoo's AEC one: each agent's turns (the parallel env's
    ``max_decisions``); the other arguments are the parallel env's.
    """

    metadata = ObjectSearchV1Env.metadata

    def __init__(
        self,
        scenario: Any = "office",
        render_mode: str | None = None,
        observation_layout: str = "dict",
        finished: str = "wait",
        max_cycles: int | None = None,
        **kwargs,
    ) -> None:
        super().__init__()
        if max_cycles is not None:
            if "max_decisions" in kwargs:
                raise ValueError(
                    "give max_cycles or max_decisions, not both: the AEC env's max_cycles "
                    "is each agent's turns, which is max_decisions"
                )
            kwargs["max_decisions"] = max_cycles
        self.par = wrap(
            ObjectSearchV1Env(scenario, render_mode, **kwargs), observation_layout, finished
        )
        self.possible_agents = list(self.par.possible_agents)
        self.render_mode = render_mode
        self.observation_spaces = {a: self.par.observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: self.par.action_space(a) for a in self.possible_agents}
        self.state_space = self.par.state_space
        self.agents: list[str] = []

    def observation_space(self, agent: str):
        return self.observation_spaces[agent]

    def action_space(self, agent: str):
        return self.action_spaces[agent]

    @property
    def model(self):
        return self.par.model

    @property
    def search(self) -> EventSearch:
        return self.par.search

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        obs, infos = self.par.reset(seed=seed, options=options)
        self.agents = list(self.par.agents)
        self._observations = dict(obs)
        self.rewards = dict.fromkeys(self.agents, 0.0)
        self._cumulative_rewards = dict.fromkeys(self.agents, 0.0)
        self.terminations = dict.fromkeys(self.agents, False)
        self.truncations = dict.fromkeys(self.agents, False)
        self.infos = infos
        self.agent_selection = self.par.deciding[0]

    def observe(self, agent: str):
        return self._observations[agent]

    def state(self) -> np.ndarray:
        return self.par.state()

    def step(self, action) -> None:
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        self._cumulative_rewards[agent] = 0.0
        obs, rewards, terms, truncs, infos = self.par.step({agent: action})
        self._observations.update(obs)
        self.rewards = {a: rewards.get(a, 0.0) for a in self.agents}
        self.terminations.update(terms)
        self.truncations.update(truncs)
        self.infos.update(infos)
        self._accumulate_rewards()
        deciding = self.par.deciding
        self.agent_selection = deciding[0] if deciding else agent
        self._deads_step_first()
        if self.render_mode == "human":
            self.render()

    def render(self):
        return self.par.render()

    def close(self) -> None:
        self.par.close()


def parallel_env(
    scenario="office",
    render_mode=None,
    observation_layout: str = "dict",
    finished: str = "wait",
    **kwargs,
):
    """The ParallelEnv (one decision per step); see :class:`ObjectSearchV1Env`. Finished
    agents wait for the team by default (``finished="wait"``; ``"leave"``: the plain env);
    see :mod:`cosearch.envs.wrappers`."""
    env = ObjectSearchV1Env(scenario=scenario, render_mode=render_mode, **kwargs)
    return wrap(env, observation_layout, finished)


def raw_env(scenario="office", render_mode=None, **kwargs) -> ObjectSearchV1AEC:
    """The native AEC env, without PettingZoo's order enforcing."""
    return ObjectSearchV1AEC(scenario, render_mode, **kwargs)


def env(scenario="office", render_mode=None, **kwargs):
    """The native AEC env (``agent_selection`` = the agent due), order-enforcing."""
    from pettingzoo.utils import wrappers

    return wrappers.OrderEnforcingWrapper(raw_env(scenario, render_mode, **kwargs))
