"""``object_search_v0``: the collaborative object search environment (PettingZoo), the
lockstep legacy version, frozen (v1 is the default): its class is the base of nothing."""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo.utils import parallel_to_aec
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from cosearch.envs.adapter import SearchEnv
from cosearch.envs.wrappers import wrap
from cosearch.scenario import CommunicationSpec
from cosearch.search import TeamSearch

__all__ = ["REWARDS", "ObjectSearchEnv", "env", "parallel_env", "raw_env"]

REWARDS = ("anytime", "p_detect", "sparse")


class ObjectSearchEnv(SearchEnv[TeamSearch]):
    """Multi-robot collaborative object search (Ye & Tsotsos) as a PettingZoo ParallelEnv.

    ## Summary

    | | |
    | --- | --- |
    | Agents | ``searcher_0 ... searcher_{m-1}`` (m from the scenario; 4 on ``office``) |
    | Action space | ``Discrete(moves * pans * tilts * zooms * recognizers)`` or ``MultiDiscrete`` |
    | Observation space | ``Dict(belief, examined, occupancy, vector[, action_mask])`` |
    | State space | ``Box(-1, 1, (n + 2 + 7 m,))`` |
    | Import | ``from cosearch.envs import object_search_v0`` |

    A team of mobile robots with pan/tilt/zoom cameras searches a 3D region of n cubic cells
    for one target within a time budget K. Each robot keeps its own belief (Bayes update after
    its own failed looks) and learns from its teammates' broadcasts which cells they examined.

    ## Action space

    An operation f = (move, pan, tilt, zoom, recognizer). ``move`` 0 stays; 1..8 step to the
    neighbouring viewpoint of the lattice at +x, +x+y, +y, -x+y, -x, -x-y, -y, +x-y.
    With ``action_encoding="discrete"`` (default) the action is one index
    ``a = encode_action(move, pan, tilt, zoom, recognizer)``
    ``= (((move * P + pan) * T + tilt) * Z + zoom) * R + recognizer``; ``decode_action``
    inverts it. With ``"multidiscrete"`` it is ``[move, pan, tilt, zoom, recognizer]`` in
    ``MultiDiscrete([9, P, T, Z, R])``.

    Invalid moves (into walls, off the lattice) are masked: with ``"discrete"``, by the flat
    int8 vector ``observation["action_mask"]`` of length N; with ``"multidiscrete"``, by the
    tuple of int8 arrays ``infos[agent]["action_mask"]`` (one per component). An invalid move
    taken anyway is not an error: the agent stays where it is, still takes the look, and
    ``infos[agent]["invalid_move"]`` is True.

    ## Observation space

    - ``belief``: (nz, ny, nx) float32 in [0, 1], the agent's own belief p(a_i, c)
      (``map_view="2d"``: (ny, nx), summed over z).
    - ``examined``: same shape, float32 in [0, 1): E / (1 + E) with E = sum over teammates
      j of E(a_j, c) (``2d``: max over z).
    - ``occupancy``: same shape, float32 {0, 1}: solid cells (``2d``: max over z); static,
      one read-only array shared by all observations.
    - ``vector``: (8 + 2 (m - 1),) float32 in [-1, 1], by name (``env.vector_layout``
      gives the slices; ``decode_observation`` turns a whole observation back into
      the model's terms, with the tables ``viewpoint_xy``, ``pan_codes``, ``tilt_codes``,
      ``zoom_codes``):

      | index | name | value |
      | --- | --- | --- |
      | 0, 1 | ``x``, ``y`` | the agent's viewpoint x / X, y / Y, in [0, 1] |
      | 2, 3 | ``cos_pan``, ``sin_pan`` | cos and sin of the pan, in [-1, 1] |
      | 4 | ``tilt`` | tilt / 90 deg, in [-1, 1] |
      | 5 | ``zoom`` | zoom level / (Z - 1), in [0, 1] |
      | 6 | ``budget_left`` | remaining budget / K, in [0, 1] |
      | 7 | ``p_out`` | own p(a_i, c_out), in [0, 1] |
      | 8 ... 7 + 2 (m - 1) | ``mates`` | x / X, y / Y of each teammate (index order) |
      | (v1) last | ``due`` | 1 if the agent decides in this step, else 0 |
    - ``action_mask``: (N,) int8, ``"discrete"`` only, see above.
    - ``action_features`` (only with ``action_features=True``): (N, 8) float32 in [-1, 1],
      one row per action in the order of the Discrete index, computed from what the agent
      knows (its belief, its teammates' broadcasts, its clock) with the sensing model:
      P(f) on its belief, P(f) on cells no teammate examined, that on a log scale, t(f),
      whether the action is valid and fits the budget, P / t, the destination's
      unexamined sensible probability S_prob, and the metres the move gains towards the
      viewpoint of highest S_prob (``cosearch.envs.features.ACTION_FEATURES`` names them;
      relative values are divided by the best action's). For policies that score actions
      rather than read maps; the values come from :class:`cosearch.knowledge.Knowledge`,
      which the heuristics read too.

    An agent never sees another agent's belief or the team-consistent belief.

    ## Rewards

    Shared by the team (every live agent gets the same value). P[F] is the team's detection
    probability (formula (4)) of all executed operations under the common prior.

    - ``"anytime"`` (default): sum over operations f committed in the step of
      ΔP_f (1 - t_f / K), t_f the completion time of f. Operations are committed in order of
      completion time, so an episode's return is exactly the normalised area under the curve,
      (1 / K) ∫_0^K P[F(t)] dt, with F(t) the operations done by time t (the curve stays flat
      after the episode ends).
    - ``"p_detect"``: the plain increase of P[F] produced by the step; the return is P[F] at
      the end.
    - ``"sparse"``: +1 in the step the sampled target is detected, else 0.

    ## Starting state

    ``reset(seed)`` draws each agent's prior (of the scenario's reliabilities), the start
    viewpoints (unless fixed) and the hidden target from the true distribution (possibly
    outside the region). Every agent starts from the fused common prior
    sum_k w_k p(a_k, c) (``fusion_weights``, uniform by default), camera at pan 0, tilt 0,
    zoom 0. ``options={"target": c}`` fixes the target cell (n = outside).

    ## Episode end

    - Termination: an operation detects the target (probability b(c*, f), drawn from the env's
      RNG); every agent terminates. ``infos[agent]["found_by"]`` and ``["found_time"]`` say who
      and when (the earliest completion if several detect in one step).
    - Truncation: an agent whose operation does not fit in its remaining budget K is not
      executed and that agent is truncated; the episode ends when no agent is left.
    - Actions of agents that already finished are ignored.

    ## Infos

    Per agent: ``time`` (its clock), ``p_detect`` (team P[F]), ``found_by`` / ``found_time``
    (None until found), ``executed`` (False when the operation did not fit the budget),
    ``invalid_move``, ``ev_cells`` (|EV(f)| broadcast), ``redundant_cells`` (of those, cells a
    teammate had already examined), ``messages`` (broadcasts sent by the team so far), and
    with ``"multidiscrete"`` the ``action_mask`` tuple.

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
    - ``reward``: ``"anytime"`` (default), ``"p_detect"`` or ``"sparse"``.
    - ``fusion_weights``: m non-negative weights summing to 1 for the common prior, None
      (uniform), or ``"own"``: no fusion, each agent starts from its own prior (a control).
    - ``render_agent``: index of the agent whose belief is drawn, or None for the team's.
    - ``action_features``: add the ``action_features`` observation (default False).
    - ``max_cycles``: None (default) or the steps per episode: every live agent is truncated
      in step ``max_cycles`` (PettingZoo's convention; its max_cycles_test passes).
    - ``**overrides``: scenario keys, validated like the file (e.g. ``budget=30.0``).

    ## Version history

    - v0: initial release; ``action_features`` added as an option (default off, so the
      default spaces are unchanged).
    """

    metadata: dict[str, Any] = {
        "name": "object_search_v0",
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 4,
    }
    reward_modes = REWARDS
    agents: list[str]

    def _make_search(self, fusion_weights: Any) -> TeamSearch:
        scenario = self.model.scenario
        if scenario.communication != CommunicationSpec() or scenario.repeat_looks == "none":
            raise ValueError(
                "object_search_v0 is the lockstep version: broadcasts are instant and "
                "lossless and repeated looks independent trials; the scenario's "
                f"communication {scenario.communication} / repeat_looks "
                f"{scenario.repeat_looks!r} need object_search_v1"
            )
        return TeamSearch(self.model, fusion_weights)

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.reset_search(seed, options)
        observations = {a: self._observe(i) for i, a in enumerate(self.agents)}
        infos = {a: self._info(i, None) for i, a in enumerate(self.agents)}
        return observations, infos

    def step(self, actions: dict):
        if not self.agents:
            self._check_started("step")
            return {}, {}, {}, {}, {}
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict of agent -> action, got {actions!r}")
        for agent in actions:
            if agent not in self._index:
                raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"missing action for live agent {missing[0]} (live: {self.agents})")
        # actions of agents that already finished are ignored, as PettingZoo's conversions
        # and SuperSuit expect
        ops = {self._index[a]: self.parse_action(a, actions[a]) for a in self.agents}
        result = self.search.step(ops, self.np_random)
        if self.reward_mode == "anytime":
            reward = result.delta_area
        elif self.reward_mode == "p_detect":
            reward = result.delta_p
        else:
            reward = 1.0 if result.found_by is not None else 0.0
        agents = self.agents
        found = result.found_by is not None
        by_agent = {op.agent: op for op in result.operations}
        observations = {a: self._observe(self._index[a]) for a in agents}
        rewards = dict.fromkeys(agents, float(reward))
        terminations = dict.fromkeys(agents, found)
        self._cycles += 1
        cut = self.max_cycles is not None and self._cycles >= self.max_cycles
        live = self.search.live
        truncations = {a: not found and (cut or not live[self._index[a]]) for a in agents}
        infos = {a: self._info(self._index[a], by_agent.get(self._index[a])) for a in agents}
        self.agents = [a for a in agents if not (terminations[a] or truncations[a])]
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _vector(self, i: int) -> np.ndarray:
        s = self.search
        out = np.empty(self.vector_size, np.float32)
        self._pose(out, i)
        out[6] = 1.0 - s.clocks[i] / s.budget
        out[7] = s.beliefs[i].outside_probability()
        out[8:] = self._vp_xy[s.broadcast_viewpoints.take(self._mates[i])].ravel()
        return out

    def _info(self, i: int, op) -> dict[str, Any]:
        s = self.search
        info: dict[str, Any] = {
            "time": float(s.clocks[i]),
            "p_detect": float(s.team_detection_probability),
            "found_by": None if s.found_by is None else self.possible_agents[s.found_by],
            "found_time": s.found_time,
            "executed": bool(op.executed) if op is not None else False,
            "invalid_move": bool(op.invalid_move) if op is not None else False,
            "ev_cells": op.ev_cells if op is not None else 0,
            "redundant_cells": op.redundant_cells if op is not None else 0,
            "messages": s.messages,
        }
        if self.action_encoding == "multidiscrete":
            moves = self._move_masks[s.states[i].viewpoint].copy()
            info["action_mask"] = (moves, *(np.ones(k, np.int8) for k in self.action_nvec[1:]))
        return info


def parallel_env(
    scenario="office",
    render_mode=None,
    observation_layout: str = "dict",
    finished: str = "leave",
    **kwargs,
):
    """The native ParallelEnv; see :class:`ObjectSearchEnv` for the arguments and
    :mod:`cosearch.envs.wrappers` for ``observation_layout`` and ``finished``."""
    env = ObjectSearchEnv(scenario=scenario, render_mode=render_mode, **kwargs)
    return wrap(env, observation_layout, finished)


def raw_env(scenario="office", render_mode=None, **kwargs):
    """The AEC env derived from the ParallelEnv, without PettingZoo's order enforcing."""
    return parallel_to_aec_wrapper(parallel_env(scenario, render_mode, **kwargs))


def env(scenario="office", render_mode=None, **kwargs):
    """The AEC env (``parallel_to_aec``, order-enforcing)."""
    return parallel_to_aec(parallel_env(scenario, render_mode, **kwargs))
