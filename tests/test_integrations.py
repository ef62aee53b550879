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


def _make_torchrl_env():
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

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


@pytest.mark.parametrize("workers", [1, 2])
def test_torchrl_pettingzoo_wrapper_and_collector_with_masks(workers):
    """TorchRL's PettingZooWrapper, a masked categorical actor and a collector; with
    ``workers=2`` the env copies run in TorchRL's ``ParallelEnv`` (two processes)."""
    pytest.importorskip("torchrl")
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector
    from torchrl.envs import ParallelEnv
    from torchrl.modules import MaskedCategorical, ProbabilisticActor

    env = _make_torchrl_env()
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
    if workers == 1:
        make = _make_torchrl_env
    else:

        def make():
            return ParallelEnv(workers, _make_torchrl_env, mp_start_method="fork")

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


@pytest.mark.parametrize("masking", [True, False])
def test_rllib_ppo_with_a_remote_env_runner_never_picks_a_masked_action(masking):
    """cosearch.integrations.rllib: PPO, RLlib's action-masking module, one shared policy,
    1 remote env runner, 2 iterations on tiny: no action the mask excluded. Without the
    masking module (RLlib's default one over the flattened Dict) masked actions do occur,
    so the count is real."""
    pytest.importorskip("ray.rllib")
    import ray
    from ray.rllib.connectors.env_to_module import FlattenObservations

    from cosearch.integrations import rllib

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        config = rllib.ppo_config(
            "tiny",
            num_env_runners=1,
            hidden=(32,),
            train_batch_size_per_learner=256,
            minibatch_size=64,
            num_epochs=1,
        ).debugging(seed=0)
        if not masking:
            config = config.rl_module(
                rl_module_spec=None, model_config={"fcnet_hiddens": [32]}
            ).env_runners(
                env_to_module_connector=lambda env, spaces, device: FlattenObservations(
                    multi_agent=True
                )
            )
        algo = config.build_algo()
        masked = 0
        for _ in range(2):
            runners = algo.train()["env_runners"]
            assert "masked_actions" in runners  # the callback ran on the remote runner
            masked += runners["masked_actions"]
        assert runners["num_env_steps_sampled_lifetime"] >= 512
        assert runners["num_episodes"] > 0 and np.isfinite(runners["episode_return_mean"])
        algo.stop()
    finally:
        ray.shutdown()
    if masking:
        assert masked == 0
    else:
        assert masked > 0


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


@pytest.mark.parametrize("finished", ["wait", "leave"])
def test_tianshou_dqn_collects_and_updates_with_masks(finished):
    """Tianshou's own PettingZoo path (its PettingZooEnv over the AEC env, one DQN shared by
    both agents) with the ``observation`` layout. Tianshou ends an episode at the first
    agent that is done, so only ``finished="wait"`` gives it the team's episodes."""
    pytest.importorskip("tianshou")
    from tianshou.algorithm import DQN, MultiAgentOffPolicyAlgorithm
    from tianshou.algorithm.modelfree.dqn import DiscreteQLearningPolicy
    from tianshou.algorithm.optim import AdamOptimizerFactory
    from tianshou.data import Collector, VectorReplayBuffer
    from tianshou.env import DummyVectorEnv, PettingZooEnv
    from tianshou.utils.net.common import Net
    from tianshou.utils.torch_utils import policy_within_training_step

    ends = []  # per episode Tianshou ended: was the team's episode over?

    class Checked(PettingZooEnv):
        def reset(self, *args, **kwargs):
            if getattr(self, "stepped", False):
                ends.append(not self.env.unwrapped.par.agents)
            self.stepped = False
            return super().reset(*args, **kwargs)

        def step(self, action):
            self.stepped = True
            return super().step(action)

    def make():
        # budget 20 s: agents often run out of budget one at a time
        aec = object_search_v1.env(
            "tiny", budget=20.0, observation_layout="observation", finished=finished
        )
        return Checked(aec)

    torch.manual_seed(0)
    env = make()
    obs_space = env.observation_space["observation"]
    net = Net(state_shape=obs_space.shape, action_shape=env.action_space.n, hidden_sizes=[32])
    policy = DiscreteQLearningPolicy(
        model=net, action_space=env.action_space, observation_space=obs_space, eps_training=0.3
    )
    dqn = DQN(policy=policy, optim=AdamOptimizerFactory(lr=1e-3), target_update_freq=50)
    algo = MultiAgentOffPolicyAlgorithm(algorithms=[dqn] * len(env.agents), env=env)
    envs = DummyVectorEnv([make, make])
    envs.seed(0)
    buffer = VectorReplayBuffer(2000, len(envs))
    collector = Collector(algo, envs, buffer, exploration_noise=True)
    collector.reset()
    stats = collector.collect(n_step=400)
    batch = buffer.sample(0)[0]
    assert batch.obs.mask[np.arange(len(batch.act)), batch.act].all()  # never a masked action
    with policy_within_training_step(algo.policy):
        algo.update(buffer=buffer, sample_size=64)
    assert stats.n_collected_episodes >= 20 and len(ends) >= 20
    if finished == "wait":
        assert all(ends)
    else:  # the failure "wait" exists for: most episodes cut at the first finished agent
        assert sum(ends) < len(ends) / 2


def test_rllib_command_line_refuses_bad_counts(capsys):
    pytest.importorskip("ray.rllib")
    from cosearch.integrations import rllib

    for flag, value, floor in (("--iterations", "0", 1), ("--env_runners", "-1", 0)):
        with pytest.raises(SystemExit):
            rllib.main([flag, value])
        assert f"{flag} must be >= {floor}" in capsys.readouterr().err


def test_torchrl_takes_multidiscrete_on_the_flat_layout():
    """v1's multidiscrete infos hold the mask tuple of unequal lengths PettingZoo's sampling
    wants, which TorchRL cannot stack; the flat layout keeps only the concatenated int8
    ``action_mask_flat``."""
    pytest.importorskip("torchrl")
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    def make(layout):
        env = object_search_v1.parallel_env(
            "tiny", action_encoding="multidiscrete", observation_layout=layout
        )
        return PettingZooWrapper(env, use_mask=True, done_on_any=False, return_state=False, seed=0)

    with pytest.raises(ValueError, match="expected sequence of length"):
        make("dict")
    td = make("flat").rollout(100)
    flat_mask = td["searcher", "info", "action_mask_flat"]
    assert flat_mask.shape[-1] == 9 + 4 + 2 + 2 + 1  # moves, pans, tilts, zooms, recognizers
    assert set(flat_mask.unique().tolist()) == {0.0, 1.0}
    assert td.batch_size[0] >= 2


def test_torchrl_batched_env_is_the_batched_engine_step_for_step():
    """cosearch.integrations.torchrl: TorchRL's own spec check, then step_and_maybe_reset
    with masked random actions shows what the batched engine (itself a single env per
    copy, bit for bit) shows: the last observation at a done step, the next episode's first
    after TorchRL's partial reset."""
    pytest.importorskip("torchrl")
    from torchrl.envs.utils import check_env_specs

    from cosearch.envs.vector import ObjectSearchVectorEnv
    from cosearch.integrations.torchrl import ObjectSearchBatchedEnv

    env = ObjectSearchBatchedEnv(3, "tiny")
    check_env_specs(env)
    env.set_seed(4)
    vec = ObjectSearchVectorEnv(3, "tiny")
    expected, _ = vec.reset(seed=4)
    td = env.reset()
    rng = np.random.default_rng(0)
    dones = 0
    for _ in range(120):
        for key, value in expected.items():
            assert np.array_equal(td[key].numpy(), value.astype(td[key].numpy().dtype)), key
        mask = td["action_mask"].numpy()
        actions = (rng.random(mask.shape) * mask).argmax(axis=1)
        td["action"] = torch.as_tensor(actions)
        out, td = env.step_and_maybe_reset(td)
        expected, rewards, done, _, infos = vec.step(actions)
        assert np.allclose(out["next", "reward"].numpy().ravel(), rewards.astype(np.float32))
        assert np.array_equal(out["next", "done"].numpy().ravel(), done)
        for k in np.flatnonzero(done):
            dones += 1
            for key, value in infos["final_observation"][k].items():
                got = out["next", key][k].numpy()
                assert np.array_equal(got, value.astype(got.dtype)), key
    assert dones >= 5


def test_torchrl_batched_env_with_a_collector_never_takes_a_masked_action():
    pytest.importorskip("torchrl")
    from tensordict.nn import TensorDictModule
    from torchrl.collectors import Collector
    from torchrl.modules import MaskedCategorical, ProbabilisticActor

    from cosearch.integrations.torchrl import ObjectSearchBatchedEnv

    def make():
        env = ObjectSearchBatchedEnv(4, "tiny")
        env.set_seed(0)
        return env

    env = make()
    n_vec, n_actions = env.observation_spec["vector"].shape[-1], env.action_spec.space.n
    net = TensorDictModule(
        torch.nn.Sequential(
            torch.nn.Linear(n_vec, 32), torch.nn.Tanh(), torch.nn.Linear(32, n_actions)
        ),
        in_keys=["vector"],
        out_keys=["logits"],
    )
    actor = ProbabilisticActor(
        net,
        in_keys={"logits": "logits", "mask": "action_mask"},
        out_keys=["action"],
        distribution_class=MaskedCategorical,
        return_log_prob=True,
        spec=env.action_spec,
    )
    collector = Collector(make, actor, frames_per_batch=200, total_frames=600)
    episodes = 0
    for batch in collector:
        chosen = batch["action_mask"].gather(-1, batch["action"].unsqueeze(-1))
        assert bool(chosen.all())
        episodes += int(batch["next", "done"].sum())
    collector.shutdown()
    assert episodes >= 10


@pytest.mark.parametrize("algo", ["ippo", "mappo"])
def test_skrl_ippo_and_mappo_train_on_the_defaults(algo, tmp_path):
    """skrl's own PettingZoo wrapper, memories, trainer and IPPO / MAPPO on object_search_v1
    with zero env arguments (it reads ``observation_spaces`` from ``env.unwrapped`` and every
    agent's entry in every step: v1's default ``finished="wait"``). skrl has no action
    masks: the policy reads the mask from its flattened observation (skrl's own unflatten)
    and masks its logits, so no decision is one the mask excludes."""
    pytest.importorskip("skrl")
    from skrl.envs.wrappers.torch import wrap_env
    from skrl.memories.torch import RandomMemory
    from skrl.models.torch import CategoricalMixin, DeterministicMixin, Model
    from skrl.multi_agents.torch.ippo import IPPO, IPPO_CFG
    from skrl.multi_agents.torch.mappo import MAPPO, MAPPO_CFG
    from skrl.trainers.torch import SequentialTrainer
    from skrl.utils.spaces.torch import unflatten_tensorized_space

    class Policy(CategoricalMixin, Model):
        def __init__(self, observation_space, action_space, device):
            Model.__init__(
                self, observation_space=observation_space, action_space=action_space, device=device
            )
            CategoricalMixin.__init__(self)
            self.space = observation_space
            vector = observation_space["vector"].shape[0]
            self.net = torch.nn.Sequential(
                torch.nn.Linear(vector, 32), torch.nn.Tanh(), torch.nn.Linear(32, action_space.n)
            )

        def compute(self, inputs, role=""):
            obs = unflatten_tensorized_space(self.space, inputs["observations"])
            logits = self.net(obs["vector"])
            return logits.masked_fill(obs["action_mask"] < 0.5, -1e9), {}

    class Value(DeterministicMixin, Model):
        def __init__(self, space, action_space, device, key):
            kwargs = {key: space, "action_space": action_space, "device": device}
            Model.__init__(self, **kwargs)
            DeterministicMixin.__init__(self)
            self.key = key
            size = space["vector"].shape[0] if key == "observation_space" else space.shape[0]
            self.space = space
            self.net = torch.nn.Sequential(torch.nn.Linear(size, 32), torch.nn.Tanh(),
                                           torch.nn.Linear(32, 1))  # fmt: skip

        def compute(self, inputs, role=""):
            if self.key == "observation_space":
                x = unflatten_tensorized_space(self.space, inputs["observations"])["vector"]
            else:
                x = inputs["states"]
            return self.net(x), {}

    torch.manual_seed(0)
    plain = object_search_v1.parallel_env("tiny")
    step = plain.step
    excluded = decisions = 0

    def counting_step(actions):  # what the env says of each decision skrl makes
        nonlocal excluded, decisions
        out = step(actions)
        for info in out[4].values():
            if info["executed"] or info["masked_action"]:
                decisions += 1
                excluded += int(info["masked_action"])
        return out

    plain.step = counting_step
    env = wrap_env(plain, wrapper="pettingzoo")
    agents = env.possible_agents
    obs_space, act_space = env.observation_spaces, env.action_spaces
    critic_space, key = (
        (env.observation_spaces, "observation_space")
        if algo == "ippo"
        else (env.state_spaces, "state_space")
    )
    models = {
        a: {
            "policy": Policy(obs_space[a], act_space[a], env.device),
            "value": Value(critic_space[a], act_space[a], env.device, key),
        }
        for a in agents
    }
    memories = {a: RandomMemory(memory_size=32, device=env.device) for a in agents}
    from skrl.agents.torch.base import ExperimentCfg

    # skrl writes its experiment (TensorBoard, checkpoints) under ./runs by default
    experiment = ExperimentCfg(directory=str(tmp_path), write_interval=0, checkpoint_interval=0)
    common = {"rollouts": 32, "learning_epochs": 2, "mini_batches": 2, "experiment": experiment}
    # skrl 2.1.1's config expansion refuses its own empty-dict defaults (a {} is "keys that
    # do not match the agents"): they are given per agent
    kwargs = ("learning_rate_scheduler", "observation_preprocessor", "state_preprocessor",
              "value_preprocessor")  # fmt: skip
    common.update({f"{k}_kwargs": {a: {} for a in agents} for k in kwargs})
    if algo == "ippo":
        agent = IPPO(possible_agents=agents, models=models, memories=memories,
                     observation_spaces=obs_space, action_spaces=act_space,
                     state_spaces=env.state_spaces, device=env.device,
                     cfg=IPPO_CFG(**common))  # fmt: skip
    else:
        agent = MAPPO(possible_agents=agents, models=models, memories=memories,
                      observation_spaces=obs_space, action_spaces=act_space,
                      state_spaces=env.state_spaces, device=env.device,
                      cfg=MAPPO_CFG(**common))  # fmt: skip
    before = [p.detach().clone() for p in models[agents[0]]["policy"].parameters()]
    trainer = SequentialTrainer(
        env=env,
        agents=agent,
        cfg={
            "timesteps": 160,
            "headless": True,
            "disable_progressbar": True,
            "close_environment_at_exit": False,
        },
    )
    trainer.train()
    after = list(models[agents[0]]["policy"].parameters())
    assert any(not torch.equal(b, a) for b, a in zip(before, after, strict=True))  # it learned
    assert decisions >= 100 and excluded == 0, (decisions, excluded)
