"""object_search_v1 as one ``gymnasium.Env`` at the decision level (shared parameters).

Each step is the decision of the agent due, whoever it is: the observation is that agent's,
the action its action, the reward the team reward until the next decision (with
``reward="expected"`` the return is an unbiased estimate of J). The episode terminates at a
detection or when every agent's budget is spent (both are terminal: the remaining budget is
in the observation), so ``truncated`` is False. ``action_masks()`` is the due agent's mask
(sb3-contrib's MaskablePPO reads it); it is also the observation's ``action_mask``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from cosearch.envs.object_search_v1 import ObjectSearchV1Env


class DecisionEnv(gymnasium.Env):
    """object_search_v1's team as a single-agent gymnasium env (module docstring); the
    arguments are :class:`ObjectSearchV1Env`'s."""

    metadata = {"render_modes": [], "name": "object_search_v1_decisions"}

    def __init__(self, scenario: Any = "office", **kwargs: Any) -> None:
        self.par = ObjectSearchV1Env(scenario, **kwargs)
        if self.par.action_encoding != "discrete":
            raise ValueError("DecisionEnv takes one Discrete action: action_encoding 'discrete'")
        agent = self.par.possible_agents[0]
        self.observation_space = self.par.observation_space(agent)
        self.action_space = self.par.action_space(agent)
        self._obs: dict[str, np.ndarray] = {}

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        if seed is None:  # gymnasium's convention: the env's own generator goes on
            seed = int(self.np_random.integers(2**31))
        obs, infos = self.par.reset(seed=seed, options=options)
        return self._due(obs, infos)

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        if not self.par.agents:
            raise RuntimeError("the episode is over: call reset()")
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        agent = self.par.deciding[0]
        obs, rewards, _, _, infos = self.par.step({agent: action})
        # the team's reward of the decision (every live agent's, or their sum when credited
        # per decision)
        # (rewards holds every agent live at the step: never empty)
        values = list(rewards.values())
        reward = float(sum(values) if self.par.reward_credit == "decision" else values[0])
        if not self.par.agents:  # the team's episode is over
            last = {k: v.copy() for k, v in self._obs.items()}
            found = self.par.search.found_by
            return last, reward, True, False, {"found_by": -1 if found is None else found}
        nxt, info = self._due(obs, infos)
        return nxt, reward, False, False, info

    def _due(self, obs: dict, infos: dict) -> tuple[dict[str, np.ndarray], dict]:
        agent = self.par.deciding[0]
        self._obs = obs[agent]
        info = dict(infos[agent])
        info["agent"] = agent
        return self._obs, info

    def action_masks(self) -> np.ndarray:
        """The due agent's action mask (bool), for MaskablePPO."""
        return self._obs["action_mask"].astype(bool)

    def close(self) -> None:
        self.par.close()
