"""object_search_v1 in other RL libraries, with each library's own wrapper and no glue.

The convention (see ObjectSearchV1Env): a parallel step is one decision; busy agents stay
in ``env.agents`` with an observation that says so (``vector[-1] == 0``, a mask allowing
action 0 only) and their actions are ignored; the AEC env's ``agent_selection`` is the agent
due to decide. SB3 is covered in test_sb3_env.py (DecisionVecEnv).
"""

import numpy as np
import pytest

from cosearch.envs import object_search_v1

torch = pytest.importorskip("torch")


def test_torchrl_pettingzoo_wrapper_and_collector_with_masks():
    pytest.importorskip("torchrl")
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.modules import MaskedCategorical, ProbabilisticActor

    def make():
        # done_on_any=False: the team's episode ends when its last agent is done, not its
        # first (an agent whose budget is spent is done while its teammates search on)
        return PettingZooWrapper(
            object_search_v1.parallel_env("tiny"),
            use_mask=True,
            categorical_actions=True,
            done_on_any=False,
            return_state=False,
            seed=0,
        )

    env = make()
    n_actions = env.full_action_spec["searcher", "action"].space.n
    n_vec = env.observation_spec["searcher", "observation", "vector"].shape[-1]
    net = TensorDictModule(
        torch.nn.Sequential(
            torch.nn.Linear(n_vec, 32), torch.nn.Tanh(), torch.nn.Linear(32, n_actions)
        ),
        in_keys=[("searcher", "observation", "vector")],
        out_keys=[("searcher", "logits")],
    )
    actor = ProbabilisticActor(
        net,
        in_keys={"logits": ("searcher", "logits"), "mask": ("searcher", "action_mask")},
        out_keys=[("searcher", "action")],
        distribution_class=MaskedCategorical,
        return_log_prob=True,
        spec=env.full_action_spec,
    )
    collector = Collector(make, actor, frames_per_batch=100, total_frames=300)
    episodes = 0
    for batch in collector:
        action = batch["searcher", "action"]
        chosen = batch["searcher", "action_mask"].gather(-1, action.unsqueeze(-1)).squeeze(-1)
        assert bool(chosen.all())  # no masked action, for the due agent or a busy one
        due = batch["searcher", "info", "due"].bool()
        assert bool((due.sum(-1) <= 1).all())  # one decision per step
        vector = batch["searcher", "observation", "vector"]
        assert bool(((vector[..., -1] == 1.0) == due).all())
        episodes += int(batch["next", "done"].sum())
    collector.shutdown()
    assert episodes >= 10


def test_rllib_ppo_trains_on_the_aec_env_with_a_remote_env_runner():
    pytest.importorskip("ray.rllib")
    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.connectors.env_to_module import FlattenObservations
    from ray.rllib.env.wrappers.pettingzoo_env import PettingZooEnv
    from ray.tune.registry import register_env

    # RLlib's PettingZooEnv asks only the agent whose turn it is: the AEC env's
    # agent_selection is the agent due to decide, so busy agents never act
    register_env("cosearch_tiny", lambda cfg: PettingZooEnv(object_search_v1.env("tiny")))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        config = (
            PPOConfig()
            .environment("cosearch_tiny")
            .env_runners(
                num_env_runners=1,
                env_to_module_connector=lambda env, spaces, device: FlattenObservations(
                    multi_agent=True
                ),
            )
            .multi_agent(policies={"shared"}, policy_mapping_fn=lambda aid, *a, **k: "shared")
            .training(train_batch_size_per_learner=256, minibatch_size=64, num_epochs=1)
            .rl_module(model_config={"fcnet_hiddens": [32]})
        )
        algo = config.build_algo()
        for _ in range(2):
            result = algo.train()
        runners = result["env_runners"]
        assert runners["num_env_steps_sampled_lifetime"] >= 512
        assert runners["num_episodes"] > 0 and np.isfinite(runners["episode_return_mean"])
        algo.stop()
    finally:
        ray.shutdown()


def test_rllib_wrapper_steps_only_the_due_agent():
    pytest.importorskip("ray.rllib")
    from ray.rllib.env.wrappers.pettingzoo_env import PettingZooEnv

    env = PettingZooEnv(object_search_v1.env("tiny"))
    obs, _ = env.reset(seed=0)
    search = env.env.unwrapped.search
    rng = np.random.default_rng(0)
    done = dict.fromkeys(obs, False)
    for _ in range(500):
        # the agent due to decide comes last; any before it just finished (stepped with None)
        *finished, agent = obs
        assert all(done[a] for a in finished)
        assert agent == f"searcher_{search.due}" and obs[agent]["vector"][-1] == 1.0
        mask = obs[agent]["action_mask"]
        obs, rewards, terms, truncs, _ = env.step({agent: int(rng.choice(np.flatnonzero(mask)))})
        if not env.env.agents:
            assert all(terms[a] or truncs[a] for a in obs)
            break
        done = {a: terms[a] or truncs[a] for a in obs}
    else:
        pytest.fail("episode did not end")
