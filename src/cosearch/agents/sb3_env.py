"""Stable-Baselines3 VecEnvs with parameters shared across agents: `DecisionVecEnv` over
object_search_v1 (one slot per env copy) and `SharedParameterVecEnv` over object_search_v0
(one slot per agent).

``SharedParameterVecEnv(make_env, n_copies)`` runs ``n_copies`` independent ParallelEnvs of
m agents each; slot ``k * m + j`` is agent j of copy k. It replaces SuperSuit's
``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` + ``black_death_v3`` and avoids
their known faults (supersuit 3.11.0 with SB3 2.9.2):

- the done flag of a slot comes at the agent's own last step (not one step late), and Dict
  observation spaces are supported;
- a truncation (budget used up) sets ``info["TimeLimit.truncated"] = True`` with the
  ``terminal_observation``, so SB3 bootstraps the value instead of treating it as terminal;
- every copy is its own env with its own RNG, seeded ``seed + k`` (no shared state);
- single process, so reset infos are plain per-slot dicts (``reset_infos``);
- ``seed``, ``env_method``, ``get_attr``, ``set_attr`` work, and ``action_masks`` serves
  sb3-contrib's MaskablePPO.

An agent that finishes before its teammates waits: until the copy's episode ends its slot
returns a zero observation with reward 0 and a mask that allows action 0 only (so
MaskablePPO's policy loss gets nothing from it); when the copy resets, the slot takes the
new episode's first observation without a done. A slot has one done per episode, so SB3's
``VecMonitor`` and ``evaluate_policy`` count each agent's episode once, and no real
transition crosses from one episode into the next (only the waiting stretch, whose
observations are zeros, is followed by the next episode).
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

MASK_KEY = "action_mask"


def _slot_space(full: spaces.Dict) -> spaces.Dict:
    """An agent's observation space less the action mask (``action_masks`` serves it)."""
    return spaces.Dict({k: v for k, v in full.spaces.items() if k != MASK_KEY})


def _end_episode(
    info: dict, last: dict, truncated: bool, success: bool, ret: float, length: int
) -> None:
    """What SB3 reads at a slot's done: the last observation (it bootstraps a truncation
    from it), the truncation flag, success, and the episode's return and length."""
    info["terminal_observation"] = last
    info["TimeLimit.truncated"] = truncated
    info["is_success"] = success
    info["episode"] = {"r": float(ret), "l": int(length)}


class _CopiesVecEnv(VecEnv):
    """What both adapters share: env copies behind slots, SB3's attribute and method
    plumbing, and the masks sb3-contrib's MaskablePPO asks for. ``slot_copy(i)`` is the env
    copy of slot i."""

    envs: list
    _masks: list[np.ndarray]
    _actions: np.ndarray  # of the step under way (step_async)

    slots_per_copy = 1

    def slot_copy(self, slot: int) -> int:
        return slot // self.slots_per_copy

    def _make_copies(self, make_env: Callable[[], Any], n_copies: int):
        """Build the env copies; returns the first and its (observation, action) spaces of
        one slot: the agent's, less the action mask (served by ``action_masks``)."""
        if n_copies < 1:
            raise ValueError(f"n_copies must be >= 1, got {n_copies}")
        self.envs = [make_env() for _ in range(n_copies)]
        first = self.envs[0]
        self.agent_names = list(first.possible_agents)
        obs_space = _slot_space(first.observation_space(self.agent_names[0]))
        return first, obs_space, first.action_space(self.agent_names[0])

    @staticmethod
    def _slot_info(info: dict) -> dict:
        """An agent's info for SB3: the masks left out (``action_masks`` serves them)."""
        return {key: v for key, v in info.items() if not key.startswith(MASK_KEY)}

    def _reset_copy(self, k: int, seed: int | None = None, options=None) -> list[dict]:
        """Reset copy k; returns the reset infos of its slots."""
        raise NotImplementedError

    def reset(self):
        self.reset_infos = []
        for k in range(len(self.envs)):
            first = k * self.slots_per_copy
            seed = self._seeds[first] if self._seeds else None
            options = self._options[first] if self._options else None
            self.reset_infos.extend(self._reset_copy(k, seed, options or None))
        self._reset_seeds()
        self._reset_options()
        return self._stack()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def action_masks(self) -> np.ndarray:
        return np.stack(self._masks)

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _slots(self, indices) -> list[int]:
        return list(self._get_indices(indices))

    def has_attr(self, attr_name: str) -> bool:
        return attr_name == "action_masks" or hasattr(self.envs[0], attr_name)

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.envs[self.slot_copy(i)], attr_name) for i in self._slots(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for k in sorted({self.slot_copy(i) for i in self._slots(indices)}):
            setattr(self.envs[k], attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        if method_name == "action_masks":
            return [self._masks[i] for i in self._slots(indices)]
        return [
            getattr(self.envs[self.slot_copy(i)], method_name)(*args, **kwargs)
            for i in self._slots(indices)
        ]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._slots(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [env.render() for env in self.envs]


class SharedParameterVecEnv(_CopiesVecEnv):
    def __init__(self, make_env: Callable[[], Any], n_copies: int, seed: int | None = None):
        _, obs_space, act_space = self._make_copies(make_env, n_copies)
        self.m = self.slots_per_copy = len(self.agent_names)
        super().__init__(n_copies * self.m, obs_space, act_space)
        self._zero = {k: np.zeros(s.shape, s.dtype) for k, s in obs_space.spaces.items()}
        if isinstance(act_space, spaces.Discrete):
            n = int(act_space.n)
            self._all_valid = np.ones(n, dtype=bool)
            self._wait_mask = np.eye(1, n, dtype=bool).ravel()
        else:
            self._all_valid = np.ones(int(np.sum(act_space.nvec)), dtype=bool)
            self._wait_mask = np.zeros(int(np.sum(act_space.nvec)), dtype=bool)
            self._wait_mask[np.cumsum([0, *act_space.nvec[:-1]])] = True  # option 0 each
        self._obs = [dict(self._zero) for _ in range(self.num_envs)]
        self._masks = [self._all_valid for _ in range(self.num_envs)]
        self._waiting = np.zeros(self.num_envs, dtype=bool)
        self._returns = np.zeros(self.num_envs)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._actions = np.zeros(0, np.int64)
        if seed is not None:
            self.seed(seed)

    # -- helpers ---------------------------------------------------------------------------

    def _slot_obs(self, obs: dict) -> dict:
        return {k: v for k, v in obs.items() if k != MASK_KEY}

    def _slot_mask(self, obs: dict, info: dict) -> np.ndarray:
        if MASK_KEY in obs:
            return obs[MASK_KEY].astype(bool)
        if MASK_KEY in info:
            return np.concatenate(info[MASK_KEY]).astype(bool)
        return self._all_valid

    def _stack(self) -> dict[str, np.ndarray]:
        return {k: np.stack([o[k] for o in self._obs]) for k in self._zero}

    def _reset_copy(self, k: int, seed: int | None = None, options=None) -> list[dict]:
        obs, infos = self.envs[k].reset(seed=seed, options=options)
        out = []
        for j, a in enumerate(self.agent_names):
            slot = k * self.m + j
            self._obs[slot] = self._slot_obs(obs[a])
            self._masks[slot] = self._slot_mask(obs[a], infos[a])
            self._waiting[slot] = False
            self._returns[slot] = 0.0
            self._lengths[slot] = 0
            out.append(self._slot_info(infos[a]))
        return out

    # -- VecEnv API ------------------------------------------------------------------------

    def step_wait(self) -> tuple[Any, np.ndarray, np.ndarray, list[dict]]:
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        for k, env in enumerate(self.envs):
            base = k * self.m
            live = set(env.agents)
            acts = {}
            for j, a in enumerate(self.agent_names):
                if a in live:
                    act = self._actions[base + j]
                    acts[a] = int(act) if np.ndim(act) == 0 else np.asarray(act, dtype=np.int64)
            obs, rew, term, trunc, inf = env.step(acts)
            for j, a in enumerate(self.agent_names):
                slot = base + j
                if a not in obs:
                    continue  # waiting since an earlier step
                r = float(rew[a])
                rewards[slot] = r
                self._returns[slot] += r
                self._lengths[slot] += 1
                info = self._slot_info(inf[a])
                if term[a] or trunc[a]:
                    dones[slot] = True
                    _end_episode(
                        info,
                        self._slot_obs(obs[a]),
                        bool(trunc[a] and not term[a]),
                        info.get("found_by") is not None,
                        self._returns[slot],
                        self._lengths[slot],
                    )
                    self._obs[slot] = dict(self._zero)
                    self._masks[slot] = self._wait_mask
                    self._waiting[slot] = True
                else:
                    self._obs[slot] = self._slot_obs(obs[a])
                    self._masks[slot] = self._slot_mask(obs[a], inf[a])
                infos[slot] = info
            if not env.agents:
                self._reset_copy(k)  # waiting slots go on into the next episode, no done
        return self._stack(), rewards, dones, infos


class DecisionVecEnv(_CopiesVecEnv):
    """An SB3 VecEnv over object_search_v1 with one slot per env copy (shared parameters).

    object_search_v1 steps one decision at a time, so each copy needs one slot: its
    observation is that of the agent due to decide, its action that agent's, its reward the
    team reward until the next decision. A slot's trajectory is the team's sequence of
    decisions; its return is the episode's team return (with ``reward="expected"`` an
    unbiased estimate of J). Busy agents never produce transitions, so nothing is trained
    on actions the env ignores. An episode ends for the slot when the team's ends: by
    detection or when every agent's budget is spent; both are terminal (the remaining budget
    is in the observation, nothing can be earned after it), so ``TimeLimit.truncated`` is
    False. Every copy is its own env seeded ``seed + k``; ``action_masks`` serves
    sb3-contrib's MaskablePPO; ``info["episode"]`` and ``is_success`` come once per episode.
    """

    def __init__(self, make_env: Callable[[], Any], n_copies: int, seed: int | None = None):
        first, obs_space, act_space = self._make_copies(make_env, n_copies)
        if not hasattr(first, "deciding"):
            raise ValueError(
                f"DecisionVecEnv needs an env that steps one decision at a time "
                f"(object_search_v1), got {first.metadata.get('name')!r}"
            )
        super().__init__(n_copies, obs_space, act_space)
        self._keys = list(obs_space.spaces)
        self._obs: list[dict] = [{} for _ in range(n_copies)]
        self._masks: list[np.ndarray] = [np.zeros(0, bool) for _ in range(n_copies)]
        self._returns = np.zeros(n_copies)
        self._lengths = np.zeros(n_copies, dtype=np.int64)
        self._actions = np.zeros(0, np.int64)
        if seed is not None:
            self.seed(seed)

    def _take(self, k: int, obs: dict, infos: dict) -> None:
        """Hold the observation and mask of copy k's agent due to decide."""
        agent = self.envs[k].deciding[0]
        o = obs[agent]
        self._obs[k] = {key: o[key] for key in self._keys}
        if MASK_KEY in o:
            self._masks[k] = o[MASK_KEY].astype(bool)
        else:
            self._masks[k] = infos[agent]["action_mask_flat"].astype(bool)

    def _reset_copy(self, k: int, seed: int | None = None, options=None) -> list[dict]:
        obs, infos = self.envs[k].reset(seed=seed, options=options)
        self._returns[k] = 0.0
        self._lengths[k] = 0
        self._take(k, obs, infos)
        agent = self.envs[k].deciding[0]
        return [self._slot_info(infos[agent])]

    def _stack(self) -> dict[str, np.ndarray]:
        return {key: np.stack([o[key] for o in self._obs]) for key in self._keys}

    def step_wait(self) -> tuple[Any, np.ndarray, np.ndarray, list[dict]]:
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = []
        for k, env in enumerate(self.envs):
            agent = env.deciding[0]
            act = self._actions[k]
            act = int(act) if np.ndim(act) == 0 else np.asarray(act, dtype=np.int64)
            obs, rew, _, _, inf = env.step({agent: act})
            r = float(rew[agent])
            rewards[k] = r
            self._returns[k] += r
            self._lengths[k] += 1
            info = self._slot_info(inf[agent])
            if not env.agents:
                dones[k] = True
                last = self._obs[k] if agent not in obs else obs[agent]
                last_obs = {key: last[key] for key in self._keys}
                success = info["found_by"] >= 0
                _end_episode(info, last_obs, False, success, self._returns[k], self._lengths[k])
                self._reset_copy(k)
            else:
                self._take(k, obs, inf)
            infos.append(info)
        return self._stack(), rewards, dones, infos


def _copies_worker(remote, parent_remote, factory) -> None:
    """One process of :class:`ProcessVecEnv`: serves commands on its own adapter."""
    import signal

    # Ctrl-C reaches the whole process group: the training process handles it (it saves
    # the model and closes the workers), so a worker must not die of it first
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent_remote.close()
    venv = factory.var()
    while True:
        try:
            cmd, data = remote.recv()
        except (EOFError, KeyboardInterrupt):
            break
        if cmd == "step":
            venv.step_async(data)
            remote.send((*venv.step_wait(), venv.action_masks()))
        elif cmd == "reset":
            venv._seeds, venv._options = data
            obs = venv.reset()
            remote.send((obs, venv.reset_infos, venv.action_masks()))
        elif cmd == "get_attr":
            remote.send(venv.get_attr(*data))
        elif cmd == "set_attr":
            remote.send(venv.set_attr(*data))
        elif cmd == "env_method":
            name, args, kwargs, indices = data
            remote.send(venv.env_method(name, *args, indices=indices, **kwargs))
        elif cmd == "has_attr":
            remote.send(venv.has_attr(data))
        elif cmd == "close":
            venv.close()
            remote.close()
            break


class ProcessVecEnv(VecEnv):
    """One of the adapters above (``DecisionVecEnv`` or ``SharedParameterVecEnv``) with its
    env copies split over ``n_workers`` processes, so training uses several cores.

    ``ProcessVecEnv(DecisionVecEnv, make_env, n_copies=8, n_workers=2, seed=0)`` behaves
    exactly like ``DecisionVecEnv(make_env, 8, seed=0)``: worker w runs copies
    [a_w, b_w) seeded as they would be in one process, and every step returns the same
    observations, rewards, dones, infos and masks (tests/test_sb3_env.py checks it bit for
    bit). ``make_env`` is sent to the workers with cloudpickle (``forkserver`` start).
    """

    def __init__(
        self,
        adapter: Callable[..., _CopiesVecEnv],
        make_env: Callable[[], Any],
        n_copies: int,
        n_workers: int,
        seed: int | None = None,
        start_method: str | None = None,
    ) -> None:
        import multiprocessing as mp

        from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper

        if not 1 <= n_workers <= n_copies:
            raise ValueError(f"n_workers must lie in [1, n_copies={n_copies}], got {n_workers}")
        probe = adapter(make_env, 1)  # the slot spaces, and the adapter's own checks
        self.slots_per_copy = probe.num_envs
        probe.close()
        bounds = np.linspace(0, n_copies, n_workers + 1).round().astype(int)
        self._counts = [int(b - a) * self.slots_per_copy for a, b in itertools.pairwise(bounds)]
        self._starts = [int(a) * self.slots_per_copy for a in bounds[:-1]]
        method = start_method or (
            "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        )
        ctx: Any = mp.get_context(method)  # typeshed's BaseContext lacks Process
        self.remotes, self.processes = [], []
        for count in self._counts:
            n = count // self.slots_per_copy
            factory = CloudpickleWrapper(functools.partial(adapter, make_env, n))
            remote, work = ctx.Pipe()
            proc = ctx.Process(target=_copies_worker, args=(work, remote, factory), daemon=True)
            proc.start()
            work.close()
            self.remotes.append(remote)
            self.processes.append(proc)
        super().__init__(
            n_copies * self.slots_per_copy, probe.observation_space, probe.action_space
        )
        self._masks = np.zeros((self.num_envs, 0), bool)
        self._closed = False
        if seed is not None:
            self.seed(seed)

    def _split(self, values: list) -> list[list]:
        return [values[s : s + c] for s, c in zip(self._starts, self._counts, strict=True)]

    def _join_obs(self, parts: list[dict]) -> dict[str, np.ndarray]:
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def reset(self):
        # each worker's adapter seeds its copies from its first slot's seed, as in one process
        for remote, seeds, options in zip(
            self.remotes, self._split(self._seeds), self._split(self._options), strict=True
        ):
            remote.send(("reset", (seeds, options)))
        results = [remote.recv() for remote in self.remotes]
        self.reset_infos = [i for _, infos, _ in results for i in infos]
        self._masks = np.concatenate([masks for _, _, masks in results])
        self._reset_seeds()
        self._reset_options()
        return self._join_obs([obs for obs, _, _ in results])

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        for remote, start, count in zip(self.remotes, self._starts, self._counts, strict=True):
            remote.send(("step", actions[start : start + count]))

    def step_wait(self) -> tuple[Any, np.ndarray, np.ndarray, list[dict]]:
        results = [remote.recv() for remote in self.remotes]
        obs = self._join_obs([r[0] for r in results])
        rewards = np.concatenate([r[1] for r in results])
        dones = np.concatenate([r[2] for r in results])
        infos = [i for r in results for i in r[3]]
        self._masks = np.concatenate([r[4] for r in results])
        return obs, rewards, dones, infos

    def action_masks(self) -> np.ndarray:
        return self._masks

    def _route(self, indices) -> dict[int, list[int]]:
        """worker -> its local slot indices, for the global ``indices``."""
        out: dict[int, list[int]] = {}
        for i in self._get_indices(indices):
            w = int(np.searchsorted(self._starts, i, side="right")) - 1
            out.setdefault(w, []).append(i - self._starts[w])
        return out

    def _ask(self, cmd: str, make_data, indices) -> list:
        routes = self._route(indices)
        for w, local in routes.items():
            self.remotes[w].send((cmd, make_data(local)))
        return [x for w in routes for x in self.remotes[w].recv()]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return self._ask("get_attr", lambda local: (attr_name, local), indices)

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        for w, local in self._route(indices).items():
            self.remotes[w].send(("set_attr", (attr_name, value, local)))
            self.remotes[w].recv()

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        if method_name == "action_masks":
            return [self._masks[i] for i in self._get_indices(indices)]
        return self._ask("env_method", lambda local: (method_name, args, kwargs, local), indices)

    def has_attr(self, attr_name: str) -> bool:
        self.remotes[0].send(("has_attr", attr_name))
        return self.remotes[0].recv()

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        raise NotImplementedError("render the env in one process (n_workers=1)")

    def close(self) -> None:
        if self._closed:
            return
        for remote in self.remotes:
            remote.send(("close", None))
        for proc in self.processes:
            proc.join()
        self._closed = True


class BatchedDecisionVecEnv(_CopiesVecEnv):
    """:class:`DecisionVecEnv` over the batched engine
    (:class:`cosearch.envs.vector.ObjectSearchVectorEnv`): the same slots, observations,
    rewards, dones, masks, terminal observations and episode infos (tested step for step),
    without the ParallelEnv's per-agent dicts. ``make_vector(n_copies)`` builds the engine,
    e.g. ``lambda b: ObjectSearchVectorEnv(b, "office", action_features=True)``. The per-step
    infos carry ``elapsed``, ``executed``, ``masked_action``, ``found_by`` and
    ``found_time`` (the single env's other per-agent entries are not batched)."""

    def __init__(self, make_vector: Callable[[int], Any], n_copies: int, seed: int | None = None):
        if n_copies < 1:
            raise ValueError(f"n_copies must be >= 1, got {n_copies}")
        self.vec = make_vector(n_copies)
        if not self.vec.copy:
            raise ValueError("BatchedDecisionVecEnv needs the engine's copy=True (SB3 keeps obs)")
        # SB3's get_attr / env_method reach copy k's env; the compiled engine keeps the
        # copies' state itself, so there every copy answers with its one shared env
        self.envs = self.vec.envs or [self.vec.env] * n_copies
        self.agent_names = list(self.vec.agent_names)
        obs_space = _slot_space(self.vec.single_observation_space)
        super().__init__(n_copies, obs_space, self.vec.single_action_space)
        self._keys = list(obs_space.spaces)
        self._actions = np.zeros(0, np.int64)
        if seed is not None:
            self.seed(seed)

    def reset(self):
        options = [o for o in self._options if o] if self._options else []
        if (
            options
            and any(o != options[0] for o in options)
            or len(options) not in (0, self.num_envs)
        ):
            raise ValueError("BatchedDecisionVecEnv resets every copy with the same options")
        seeds = list(self._seeds) if self._seeds else None
        obs, infos = self.vec.reset(seed=seeds, options=options[0] if options else None)
        self.reset_infos = [{"due": int(d)} for d in infos["due"]]
        self._reset_seeds()
        self._reset_options()
        return {key: obs[key] for key in self._keys}

    def action_masks(self) -> np.ndarray:
        return self.vec.action_masks()

    def close(self) -> None:
        self.vec.close()

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        if method_name == "action_masks":  # sb3-contrib asks through env_method
            masks = self.vec.action_masks()
            return [masks[i] for i in self._slots(indices)]
        return super().env_method(method_name, *args, indices=indices, **kwargs)

    def step_wait(self) -> tuple[Any, np.ndarray, np.ndarray, list[dict]]:
        obs, rewards, dones, _, inf = self.vec.step(self._actions)
        infos: list[dict] = []
        for k in range(self.num_envs):
            info = {
                key: inf[key][k].item()
                for key in ("elapsed", "executed", "masked_action", "found_by", "found_time")
            }
            if dones[k]:
                final = inf["final_observation"][k]
                last_obs = {key: final[key] for key in self._keys}
                ret, length = inf["episode_return"][k], inf["episode_length"][k]
                _end_episode(info, last_obs, False, info["found_by"] >= 0, ret, length)
            infos.append(info)
        slots = {key: obs[key] for key in self._keys}
        return slots, rewards.astype(np.float32), dones, infos
