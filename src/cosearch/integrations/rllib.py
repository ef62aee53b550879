"""object_search in RLlib: env registration, PPO with RLlib's action-masking RLModule and
one policy shared by all agents, and a command line that trains with N env runners, on one
machine or a Ray cluster (``pip install "cosearch[rllib]"``).

The env is RLlib's ``PettingZooEnv`` over the AEC env (its ``agent_selection`` is the agent
due to decide, so busy agents never act) with ``observation_layout="observations"``:
``{"observations": flat Box, "action_mask": (N,) int8}``, what RLlib's
``ActionMaskingTorchRLModule`` reads. ``MaskedActions`` counts actions the env's mask
excluded (``infos["masked_action"]``) into the metric ``masked_actions``.

    python -m cosearch.integrations.rllib --scenario tiny --env_runners 1 --iterations 2
    python -m cosearch.integrations.rllib --address auto --env_runners 8   # a Ray cluster
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.callbacks.callbacks import RLlibCallback
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import PettingZooEnv
from ray.rllib.examples.rl_modules.classes.action_masking_rlm import (
    ActionMaskingTorchRLModule,
)
from ray.tune.registry import register_env

ENV_NAME = "cosearch"
POLICY = "shared"


def make_env(config: dict | None = None) -> PettingZooEnv:
    """RLlib's PettingZooEnv over ``object_search_<version>.env(scenario, ...)``:
    ``config`` holds ``version`` (v1), ``scenario`` (office) and env arguments."""
    from cosearch.envs import env_module

    kwargs = dict(config or {})
    version = kwargs.pop("version", "v1")
    scenario = kwargs.pop("scenario", "office")
    kwargs.setdefault("observation_layout", "observations")
    return PettingZooEnv(env_module(version).env(scenario, **kwargs))


def register(name: str = ENV_NAME) -> str:
    """Register :func:`make_env` with Ray Tune's registry under ``name``."""
    register_env(name, make_env)
    return name


class MaskedActions(RLlibCallback):
    """Sums ``infos["masked_action"]`` (an action the env's mask excluded) per step."""

    def on_episode_step(self, *, episode, metrics_logger=None, **kwargs) -> None:
        infos = episode.get_infos(-1)
        masked = sum(bool(info.get("masked_action", False)) for info in infos.values())
        if metrics_logger is not None:
            metrics_logger.log_value("masked_actions", masked, reduce="sum")


def ppo_config(
    scenario: str = "office",
    num_env_runners: int = 1,
    env_config: dict[str, Any] | None = None,
    hidden: tuple[int, ...] = (64, 64),
    **training: Any,
) -> PPOConfig:
    """PPO on ``scenario`` with the masking module, one shared policy for every agent,
    ``num_env_runners`` remote env runners (0: sample in the driver) and RLlib's
    ``training(**training)`` arguments."""
    name = register()
    return (
        PPOConfig()
        .environment(name, env_config={"scenario": scenario, **(env_config or {})})
        .env_runners(num_env_runners=num_env_runners)
        .multi_agent(policies={POLICY}, policy_mapping_fn=lambda aid, *a, **k: POLICY)
        .rl_module(
            rl_module_spec=RLModuleSpec(
                module_class=ActionMaskingTorchRLModule,
                model_config={"fcnet_hiddens": list(hidden), "head_fcnet_hiddens": []},
            )
        )
        .callbacks(MaskedActions)
        .training(**training)
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="PPO on object_search with RLlib")
    parser.add_argument("--scenario", default="office")
    parser.add_argument("--env_runners", type=int, default=1, help="remote env runners")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--batch", type=int, default=2048, help="train batch per learner")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--address", default=None, help="Ray cluster to join (auto, or host:port); none: local"
    )
    args = parser.parse_args(argv)
    for flag, floor in (("env_runners", 0), ("iterations", 1), ("batch", 1)):
        if getattr(args, flag) < floor:
            parser.error(f"--{flag} must be >= {floor}")
    import ray

    ray.init(address=args.address, include_dashboard=False)
    try:
        config = ppo_config(
            args.scenario,
            args.env_runners,
            train_batch_size_per_learner=args.batch,
            minibatch_size=min(256, args.batch),
            num_epochs=4,
        ).debugging(seed=args.seed)
        algo = config.build_algo()
        for it in range(1, args.iterations + 1):
            runners = algo.train()["env_runners"]
            print(
                f"iteration {it}: return {runners.get('episode_return_mean', float('nan')):.4f}"
                f"  episodes {runners.get('num_episodes', 0)}"
                f"  masked actions {runners.get('masked_actions', 0)}"
            )
        algo.stop()
    finally:
        ray.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
