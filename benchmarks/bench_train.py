"""Where PPO training time goes, and what this session's update changes bought, in one run.

1. The update: milliseconds per 512-sample minibatch of the shipped action-scoring network
   (``model.train()`` over one 2,048-decision rollout of office: 4 epochs x 4 minibatches),
   for the network as it was (``plain``: the action rows through autograd, ``amax`` over the
   action axis, maps in torch's default layout, context and rows in one tensor), as shipped
   with the logits in torch's ops (``torch head``: rows detached and apart from the context,
   ``max(dim).values``, channels-last maps) and as shipped (``shipped``: the logits of an
   update through :mod:`cosearch.agents.fused_scoring`), each with glibc's default malloc
   behaviour (``default``: blocks over the dynamic mmap threshold, at most 32 MiB, mapped
   fresh) and with :func:`cosearch.agents.ppo.keep_freed_memory` (``kept``); interleaved
   rounds, the best of each, at one and two torch threads. The networks compute the same outputs and
   gradients to float32 rounding (tests/test_train.py checks it).
2. A short run of ``train()`` with the shipped defaults, which prints decisions per second
   and its split: env copies (simulation, observations, action features), the policy's
   forward pass and the buffer, and the updates.

Prints figures (not a timed test). Run: ``python benchmarks/bench_train.py [--rounds 3]
[--decisions 16384]``.
"""

from __future__ import annotations

import argparse
import ctypes
import tempfile
import time
from types import MethodType

import torch

from cosearch.agents.ppo import TrainConfig, build_model, env_kwargs, keep_freed_memory, train
from cosearch.agents.sb3_env import BatchedDecisionVecEnv
from cosearch.envs.vector import ObjectSearchVectorEnv
from cosearch.layouts import search_models


def default_malloc() -> None:
    """glibc's malloc as a long-running process has it by default: mmap for blocks over
    the dynamic threshold (which grows to its 32 MiB cap as large blocks are freed), trim
    at twice it."""
    mallopt = ctypes.CDLL(None).mallopt
    m_trim_threshold, m_mmap_threshold, m_mmap_max = -1, -3, -4
    mallopt(m_mmap_max, 65536)
    mallopt(m_mmap_threshold, 32 << 20)
    mallopt(m_trim_threshold, 64 << 20)


def plain_network(policy) -> None:
    """Give ``policy`` the network's forward passes as written before the shortcuts."""
    extractor, head = policy.features_extractor, policy.mlp_extractor

    def features(self, obs):
        belief, vec = obs["belief"], obs["vector"]
        peak = belief.amax(dim=self._map_dims, keepdim=True).clamp_min(1e-12)
        own = self._positions(vec[:, None, self._own_xy], belief)
        mates = self._positions(vec[:, self._mates].reshape(vec.shape[0], -1, 2), belief)
        maps = torch.stack([belief / peak, obs["examined"], obs["occupancy"], own, mates], 1)
        context = self.head(torch.cat([self.cnn(maps), self.vector(vec)], dim=1))
        return torch.cat([context, obs["action_features"].flatten(1)], dim=1)

    def split(self, x):
        return x[:, : self.context_dim], x[:, self.context_dim :].view(-1, *self.action_shape)

    def actor(self, x):
        context, rows = split(self, x)
        return torch.einsum("bah,bh->ba", self.embed(rows), self.weights(context))

    def critic(self, x):
        context, rows = split(self, x)
        return self.critic(torch.cat([context, rows.amax(dim=1), rows.mean(dim=1)], dim=1))

    extractor.forward = MethodType(features, extractor)
    head.forward_actor = MethodType(actor, head)
    head.forward_critic = MethodType(critic, head)
    head.forward = MethodType(lambda self, x: (actor(self, x), critic(self, x)), head)


def update_times(rounds: int, threads: int) -> dict[str, float]:
    """Best milliseconds per minibatch of each (network, malloc) variant."""
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    config = TrainConfig(threads=threads)
    data = search_models(config.load_scenario())
    kwargs = env_kwargs(config)
    venv = BatchedDecisionVecEnv(
        lambda b: ObjectSearchVectorEnv(b, data, **kwargs), config.n_copies, 0
    )
    models = {}
    for name in ("plain", "torch head", "shipped"):
        model = build_model(config, venv, data.m - 1)
        if name == "plain":
            plain_network(model.policy)
        model.policy.mlp_extractor.fused = name == "shipped"
        models[name] = model
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.utils import configure_logger

    rollout = models["shipped"]
    rollout._setup_learn(config.n_steps * config.n_copies, None)
    callback = CallbackList([])
    callback.init_callback(rollout)
    rollout.collect_rollouts(rollout.env, callback, rollout.rollout_buffer, config.n_steps)
    minibatches = config.n_epochs * config.n_steps * config.n_copies // config.batch_size
    best: dict[str, float] = {}
    for model in models.values():
        model.rollout_buffer = rollout.rollout_buffer  # the same samples for every variant
        model.set_logger(configure_logger(0, None, "", False))
        model.train()  # warm-up: oneDNN primitives, allocator
    for _ in range(rounds):
        for malloc in ("default", "kept"):
            default_malloc() if malloc == "default" else keep_freed_memory()
            for name, model in models.items():
                t = time.perf_counter()
                model.train()
                ms = 1e3 * (time.perf_counter() - t) / minibatches
                key = f"{name}, {malloc}"
                best[key] = min(best.get(key, float("inf")), ms)
    venv.close()
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--decisions", type=int, default=16384)
    args = parser.parse_args()
    print("1. PPO update, office, ms per 512-sample minibatch (best of interleaved rounds)")
    for threads in (1, 2):
        best = update_times(args.rounds, threads)
        ref = best["plain, default"]
        for key, ms in best.items():
            print(f"  {threads} thread(s)  {key:20s} {ms:7.1f} ms  {ref / ms:4.2f}x")
    print(f"2. train() with the shipped defaults, {args.decisions} decisions")
    with tempfile.TemporaryDirectory() as tmp:
        train(TrainConfig(total_timesteps=args.decisions, run_dir=tmp), log=print)


if __name__ == "__main__":
    main()
