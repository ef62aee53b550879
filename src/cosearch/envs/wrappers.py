"""Observation layouts other RL libraries want, and a mode in which finished agents wait.

``object_search_v0/v1.parallel_env(..., observation_layout=..., finished=...)`` (and
``env(...)``) apply :class:`LayoutWrapper`, except for ``"dict"`` with ``"leave"``, which is
the plain env. The defaults: ``"dict"`` in both versions; ``finished="wait"`` in v1 (what
skrl, BenchMARL, Tianshou and AgileRL need), ``"leave"`` in v0 (unchanged). Layouts, each
tested with the library that wants it (tests/test_integrations.py):

- ``"dict"``: the env's own ``Dict(belief, examined, occupancy, vector[, action_mask]...)``.
- ``"observation"``: ``{"observation": flat Box, "action_mask": (N,) int8}``: PettingZoo
  classic's convention, read by Tianshou (and PettingZoo 1.24's AEC api_test).
- ``"observations"``: ``{"observations": flat Box, "action_mask": (N,) int8}``: RLlib's
  action-masking RLModule.
- ``"flat"``: the flat Box alone, for libraries without Dict support; the mask moves to
  ``infos[agent]["action_mask"]`` (where AgileRL reads it, and PettingZoo's tests). With
  ``"multidiscrete"`` the infos hold only ``action_mask_flat`` (the components' masks
  concatenated), not the tuple of unequal lengths that tensor libraries cannot stack.

The flat Box is :class:`ObservationCodec`'s: every field but the mask, raveled in the order
of the Dict space (``codec.slices`` says where each one lies; ``codec.decode`` inverts it).
The masked layouts need ``action_encoding="discrete"`` (the masks these libraries read
index one Discrete action); with ``"multidiscrete"`` the masks stay in the infos.

``finished``: ``"leave"`` (the PettingZoo convention: an agent leaves ``agents`` at its last
step) or ``"wait"``: an agent that finishes before the team stays in ``agents`` with a zero
observation (mask: action 0 only), reward 0 and its actions ignored; every agent is done in
the step the team's episode ends, with its own status (an agent whose budget ran out is
truncated); while it waits its infos are those of its last step with the figures of its
own step (``executed``, ``ev_cells``, ``due``, ...) at zero. For libraries that end
the team's episode at its first finished agent (Tianshou, AgileRL, TorchRL's
``done_on_any``).

In every mode (as in the plain envs) actions of agents that already finished are ignored,
as PettingZoo's conversions and SuperSuit expect.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

MASK_KEY = "action_mask"
FLAT_MASK_KEY = "action_mask_flat"
# infos about the agent's own step, zero while it waits (the team's figures stay as they were)
_STEP_INFOS = {
    "executed": False,
    "invalid_move": False,
    "ev_cells": 0,
    "redundant_cells": 0,
    "masked_action": False,
    "due": False,
    "elapsed": 0.0,
    "completed": 0,
}
OBSERVATION_LAYOUTS = ("dict", "observation", "observations", "flat")
FINISHED_MODES = ("leave", "wait")


class ObservationCodec:
    """The flat float32 vector of a Dict observation: every field but the action mask,
    raveled in the order of the Dict; ``slices[key]`` is where each one lies."""

    def __init__(self, space: spaces.Dict) -> None:
        if not isinstance(space, spaces.Dict):
            raise ValueError(f"ObservationCodec needs a Dict space, got {space!r}")
        self.keys = [k for k in space.spaces if k != MASK_KEY]
        boxes: dict[str, spaces.Box] = {}
        for k in self.keys:
            box = space[k]
            if not isinstance(box, spaces.Box):
                raise ValueError(f"ObservationCodec needs Box fields, {k!r} is {box!r}")
            boxes[k] = box
        self.shapes = {k: tuple(box.shape) for k, box in boxes.items()}
        self.slices: dict[str, slice] = {}
        start = 0
        for k in self.keys:
            size = int(np.prod(self.shapes[k]))
            self.slices[k] = slice(start, start + size)
            start += size
        self.size = start
        low = np.concatenate([np.ravel(b.low) for b in boxes.values()]).astype(np.float32)
        high = np.concatenate([np.ravel(b.high) for b in boxes.values()]).astype(np.float32)
        self.space = spaces.Box(low, high, (self.size,), np.float32)

    def encode(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The flat vector of one Dict observation."""
        out = np.empty(self.size, np.float32)
        for k in self.keys:
            out[self.slices[k]] = np.ravel(obs[k])
        return out

    def decode(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        """The fields of a flat vector (views into it), shaped as in the Dict."""
        flat = np.asarray(flat)
        if flat.shape[-1:] != (self.size,):
            raise ValueError(f"flat observation must end in ({self.size},), got {flat.shape}")
        lead = flat.shape[:-1]
        return {k: flat[..., self.slices[k]].reshape(*lead, *self.shapes[k]) for k in self.keys}


class LayoutWrapper(ParallelEnv):
    """An object_search ParallelEnv with another observation layout and/or finished agents
    that wait for the team (see the module docstring); every other attribute is the env's."""

    def __init__(self, env: ParallelEnv, layout: str = "dict", finished: str = "leave") -> None:
        if layout not in OBSERVATION_LAYOUTS:
            raise ValueError(
                f"observation_layout must be one of {list(OBSERVATION_LAYOUTS)}, got {layout!r}"
            )
        if finished not in FINISHED_MODES:
            raise ValueError(f"finished must be one of {list(FINISHED_MODES)}, got {finished!r}")
        self.env = env
        # not ``layout``: that is a layout family's index, read through to the env
        self.observation_layout, self.finished = layout, finished
        self.metadata = env.metadata
        self.possible_agents = list(env.possible_agents)
        self.render_mode = env.render_mode
        self.state_space = env.state_space
        inner = env.observation_space(self.possible_agents[0])
        self.codec = ObservationCodec(inner)
        action_space = env.action_space(self.possible_agents[0])
        discrete = isinstance(action_space, spaces.Discrete)
        if layout in ("observation", "observations") and not discrete:
            raise ValueError(
                f"observation_layout {layout!r} needs action_encoding='discrete' (its mask "
                f"indexes one Discrete action), got action space {action_space}"
            )
        n_mask = int(action_space.n) if discrete else int(np.sum(action_space.nvec))
        mask_space = spaces.Box(0, 1, (n_mask,), np.int8)
        if layout == "dict":
            self._space = inner
        elif layout == "flat":
            self._space = self.codec.space
        else:
            self._space = spaces.Dict({layout: self.codec.space, MASK_KEY: mask_space})
        # a waiting agent's observation: zeros, a mask allowing action 0 only
        waiting_mask = np.zeros(n_mask, np.int8)
        waiting_mask[0] = 1
        self._waiting_parts = None
        if not discrete:  # option 0 of each component, in the infos
            waiting_mask[np.cumsum([0, *action_space.nvec[:-1]])] = 1
            self._waiting_parts = tuple(
                np.eye(1, k, dtype=np.int8).ravel() for k in action_space.nvec
            )
        zero: Any  # the layout's observation of a waiting agent
        if layout == "dict":
            zero = {k: np.zeros(s.shape, s.dtype) for k, s in inner.spaces.items()}
            if MASK_KEY in zero:
                zero[MASK_KEY] = waiting_mask
        elif layout == "flat":
            zero = np.zeros(self.codec.size, np.float32)
        else:
            zero = {layout: np.zeros(self.codec.size, np.float32), MASK_KEY: waiting_mask}
        self._waiting_obs = zero
        self._waiting_mask = waiting_mask
        # a finished agent that waits -> (terminated, truncated, its last info)
        self._status: dict[str, tuple[bool, bool, dict]] = {}
        self.agents: list[str] = []

    @property
    def deciding(self) -> list[str]:
        """v1's agents due to act (read at every step: not through ``__getattr__``)."""
        return self.env.deciding

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)

    @property
    def unwrapped(self) -> ParallelEnv:
        return self.env.unwrapped

    def observation_space(self, agent: str) -> spaces.Space:
        self.env.observation_space(agent)  # checks the name
        return self._space

    def action_space(self, agent: str) -> spaces.Space:
        return self.env.action_space(agent)

    def state(self) -> np.ndarray:
        return self.env.state()

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    # -- layout ----------------------------------------------------------------------------

    def _encode(self, obs: dict, info: dict):
        if self.observation_layout == "dict":
            return obs
        flat = self.codec.encode(obs)
        if self.observation_layout == "flat":
            if MASK_KEY in obs:  # discrete: the mask goes to the infos
                info[MASK_KEY] = obs[MASK_KEY]
            elif MASK_KEY in info:  # multidiscrete: one flat vector instead of the tuple
                parts = info.pop(MASK_KEY)
                info.setdefault(FLAT_MASK_KEY, np.concatenate(parts).astype(np.int8))
            return flat
        return {self.observation_layout: flat, MASK_KEY: obs[MASK_KEY]}

    def _waiting_info(self, last: dict) -> dict:
        """A waiting agent's info: that of its last step, its own step's figures at zero,
        masks allowing action 0 only."""
        info = dict(last)
        info.update((k, v) for k, v in _STEP_INFOS.items() if k in info)
        if FLAT_MASK_KEY in info:
            info[FLAT_MASK_KEY] = self._waiting_mask
        if MASK_KEY in info:
            tuple_mask = isinstance(info[MASK_KEY], tuple)
            info[MASK_KEY] = self._waiting_parts if tuple_mask else self._waiting_mask
        return info

    def _waiting(self):
        obs = self._waiting_obs
        return obs.copy() if isinstance(obs, np.ndarray) else dict(obs)

    # -- API -------------------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self._status = {}
        self.agents = list(self.env.agents)
        return {a: self._encode(obs[a], infos[a]) for a in obs}, infos

    def step(self, actions: dict):
        if not self.env.agents:
            out = self.env.step(actions)  # raises before reset, else an empty step
            self.agents = []
            return out
        obs, rewards, terms, truncs, infos = self.env.step(actions)  # ignores finished agents
        if self.observation_layout == "dict":
            out_obs = obs  # a new dict at every step of the env: ours to change
        else:
            out_obs = {a: self._encode(obs[a], infos[a]) for a in obs}
        if self.finished == "leave":
            self.agents = list(self.env.agents)
            return out_obs, rewards, terms, truncs, infos
        team_done = not self.env.agents
        if not self._status and (team_done or len(self.env.agents) == len(self.possible_agents)):
            # nobody waits (every agent still searches, or all end together): the env's step
            self.agents = [] if team_done else list(self.possible_agents)
            return out_obs, rewards, terms, truncs, infos
        for a in list(obs):
            if (terms[a] or truncs[a]) and not team_done:
                self._status[a] = (bool(terms[a]), bool(truncs[a]), infos[a])
                out_obs[a] = self._waiting()
                infos[a] = self._waiting_info(infos[a])
                terms[a] = truncs[a] = False
        for a, (term, trunc, info) in self._status.items():
            if a in obs:
                continue  # finished in this step
            out_obs[a] = self._waiting()
            rewards[a] = 0.0
            terms[a], truncs[a] = (term, trunc) if team_done else (False, False)
            infos[a] = self._waiting_info(info)
        self.agents = [] if team_done else list(self.possible_agents)
        order = [a for a in self.possible_agents if a in out_obs]
        return tuple({a: d[a] for a in order} for d in (out_obs, rewards, terms, truncs, infos))


def wrap(env: ParallelEnv, observation_layout: str = "dict", finished: str = "leave"):
    """``env`` itself for the defaults, else its :class:`LayoutWrapper`."""
    if observation_layout == "dict" and finished == "leave":
        return env
    return LayoutWrapper(env, observation_layout, finished)
