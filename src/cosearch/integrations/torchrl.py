"""object_search_v1 as a batched TorchRL env over the batched engine (``torchrl`` from the
``rl`` extra): :class:`ObjectSearchBatchedEnv`."""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import torch
from gymnasium import spaces
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from cosearch.envs.vector import ObjectSearchVectorEnv

__all__ = ["ObjectSearchBatchedEnv"]

MASK_KEY = "action_mask"


class ObjectSearchBatchedEnv(EnvBase):
    """B copies of object_search_v1 as one TorchRL env of ``batch_size = [B]``, one slot per
    copy (its agent due to decide), over :class:`cosearch.envs.vector.ObjectSearchVectorEnv`.

    Observation keys are the single env's fields (``belief``, ``examined``, ``occupancy``,
    ``vector``, optional ``action_features``) and ``action_mask`` as bool, where TorchRL's
    ``MaskedCategorical`` (``in_keys={"logits": ..., "mask": "action_mask"}``) and the
    ``ActionMask`` transform read it; ``action`` is one Discrete index per copy; ``reward``
    the team reward of the decision; ``terminated`` when the copy's team search ends
    (found, or every budget spent: terminal, as in the SB3 adapter), ``truncated`` never.
    TorchRL resets the finished copies itself (``_reset`` with a ``"_reset"`` mask), so a
    done step's ``next`` observation is the copy's last one and the reset brings the first
    of its next episode, which the engine drew in that step from the copy's own RNG: the
    episodes are those of a single env seeded ``seed + k`` (``set_seed``), step for step.
    Random actions from ``action_spec.rand()`` ignore the mask; the env takes them (an
    invalid move stays and still looks).
    """

    def __init__(
        self, num_envs: int, scenario: Any = "office", device: Any = "cpu", **kwargs: Any
    ) -> None:
        self.vec = ObjectSearchVectorEnv(num_envs, scenario, copy=True, **kwargs)
        b = self.vec.num_envs
        super().__init__(device=device, batch_size=torch.Size([b]))
        space = self.vec.single_observation_space
        fields: dict[str, Any] = {}
        for key, field in space.spaces.items():
            box = cast(spaces.Box, field)  # every field of the observation is a Box
            if key == MASK_KEY:
                fields[key] = Binary(n=box.shape[0], shape=(b, *box.shape), dtype=torch.bool)
            else:
                low, high = float(np.min(box.low)), float(np.max(box.high))
                fields[key] = Bounded(low, high, shape=(b, *box.shape), dtype=torch.float32)
        self.observation_spec = Composite(**fields, shape=(b,))
        n_actions = int(cast(spaces.Discrete, self.vec.single_action_space).n)
        self.action_spec = Categorical(n=n_actions, shape=(b,), dtype=torch.int64)
        self.reward_spec = Unbounded(shape=(b, 1), dtype=torch.float32)
        flag = Categorical(n=2, shape=(b, 1), dtype=torch.bool)
        self.done_spec = Composite(
            done=flag.clone(), terminated=flag.clone(), truncated=flag.clone(), shape=(b,)
        )
        self._seed: int | None = None
        self._pending = np.zeros(b, dtype=bool)  # finished copies the engine already reset
        self._started = False

    def _tensors(self, obs: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        out = {key: torch.from_numpy(np.array(value)) for key, value in obs.items()}
        out[MASK_KEY] = out[MASK_KEY].bool()
        return out

    def _flags(self, done: np.ndarray) -> dict[str, torch.Tensor]:
        flags = torch.from_numpy(done.copy()).reshape(-1, 1)
        return {"done": flags, "terminated": flags.clone(), "truncated": torch.zeros_like(flags)}

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(-1).cpu().numpy()
        if mask is None or not self._started:
            obs, _ = self.vec.reset(seed=self._seed)
            self._seed = None  # seeded once; later resets continue each copy's RNG
            self._pending[:] = False
            self._started = True
        else:
            # copies the engine reset when they finished already hold their next episode
            fresh = np.flatnonzero(mask & ~self._pending)
            obs = self.vec.reset_copies(fresh) if fresh.size else self.vec.observations()
            self._pending[mask] = False
        zeros = np.zeros(self.vec.num_envs, dtype=bool)
        return TensorDict({**self._tensors(obs), **self._flags(zeros)}, batch_size=self.batch_size)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict.get("action").reshape(-1).cpu().numpy().astype(np.int64)
        if self._pending.any():
            first = int(np.flatnonzero(self._pending)[0])
            raise RuntimeError(f"copy {first} finished its episode: reset it before stepping")
        obs, rewards, done, _, infos = self.vec.step(actions)
        tensors = self._tensors(obs)
        for k in np.flatnonzero(done):  # the done step shows the copy's last observation
            final = self._tensors(infos["final_observation"][k])
            for key, value in final.items():
                tensors[key][k] = value
        self._pending |= done
        reward = torch.from_numpy(rewards.astype(np.float32)).reshape(-1, 1)
        return TensorDict(
            {**tensors, "reward": reward, **self._flags(done)}, batch_size=self.batch_size
        )

    def _set_seed(self, seed: int | None) -> None:
        """Copy k gets ``seed + k`` at the next full reset."""
        self._seed = None if seed is None else int(seed)
