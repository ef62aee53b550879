"""BenchMARL's MAPPO on object_search_v1 as a custom task (run by tests/test_install.py in a
venv of its own: BenchMARL 1.5.2 pins torchrl < 0.12, which the main venv's 0.15 replaces).

A BenchMARL task is a ``TaskClass``: how to build the TorchRL env and which of its specs
are observations, masks and infos. The env is TorchRL's ``PettingZooWrapper`` over the
v1 defaults but for ``observation_layout="observation"`` (one flat Box beside the mask, what
BenchMARL's MLP takes); ``done_on_any=False`` ends the team's episode with its last agent.
TorchRL 0.11's wrapper indexes every agent in every step, so it needs v1's default
``finished="wait"`` (with ``"leave"``: KeyError in ``_update_action_mask``).
Prints one JSON line of figures.
"""

import json
import sys
import tempfile

import torch
from benchmarl.algorithms import MappoConfig
from benchmarl.environments.common import TaskClass
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

from cosearch.envs import object_search_v1


def _keep(spec, group_map, key):
    spec = spec.clone()
    for group in group_map:
        for k in list(spec[group].keys()):
            if k != key:
                del spec[group][k]
    return spec


class ObjectSearchTask(TaskClass):
    def get_env_fun(self, num_envs, continuous_actions, seed, device):
        def make():
            scenario = self.config["scenario"]
            env = object_search_v1.parallel_env(scenario, observation_layout="observation")
            return PettingZooWrapper(env, use_mask=True, categorical_actions=True,
                                     done_on_any=False, return_state=False, seed=seed,
                                     device=device)  # fmt: skip

        return make

    def supports_continuous_actions(self):
        return False

    def supports_discrete_actions(self):
        return True

    def max_steps(self, env):
        return 1_000

    def has_render(self, env):
        return False

    def group_map(self, env):
        return env.group_map

    def observation_spec(self, env):
        return _keep(env.observation_spec, self.group_map(env), "observation")

    def info_spec(self, env):
        return None

    def state_spec(self, env):
        return None

    def action_spec(self, env):
        return env.full_action_spec

    def action_mask_spec(self, env):
        return _keep(env.observation_spec, self.group_map(env), "action_mask")

    @staticmethod
    def env_name():
        return "object_search"


def main(iterations: int = 2, frames: int = 200) -> dict:
    torch.manual_seed(0)
    config = ExperimentConfig.get_from_yaml()
    config.max_n_iters = iterations
    config.max_n_frames = None
    config.on_policy_collected_frames_per_batch = frames
    config.on_policy_n_envs_per_worker = 2
    config.on_policy_n_minibatch_iters = 2
    config.on_policy_minibatch_size = 100
    config.evaluation = False
    config.render = False
    config.loggers = []
    config.create_json = False
    config.checkpoint_at_end = False
    excluded = decisions = 0
    with tempfile.TemporaryDirectory() as folder:
        config.save_folder = folder
        experiment = Experiment(
            task=ObjectSearchTask("tiny", {"scenario": "tiny"}),
            algorithm_config=MappoConfig.get_from_yaml(),
            model_config=MlpConfig.get_from_yaml(),
            critic_model_config=MlpConfig.get_from_yaml(),
            seed=0,
            config=config,
        )
        before = [p.detach().clone() for p in experiment.policy.parameters()]
        batches = []
        collector_iter = experiment.collector.iterator

        def recording():  # every batch BenchMARL trains on, seen as it passes
            for batch in collector_iter():
                batches.append(batch)
                yield batch

        experiment.collector.iterator = recording
        experiment.run()
        after = list(experiment.policy.parameters())
    for batch in batches:
        action = batch["searcher", "action"]
        mask = batch["searcher", "action_mask"]
        chosen = mask.gather(-1, action.unsqueeze(-1)).squeeze(-1)
        excluded += int((~chosen).sum())
        decisions += int(batch["searcher", "info", "due"].sum())
    return {
        "torchrl": __import__("torchrl").__version__,
        "torch": torch.__version__,
        "batches": len(batches),
        "decisions": decisions,
        "excluded": excluded,
        "learned": any(not torch.equal(b, a) for b, a in zip(before, after, strict=True)),
    }


if __name__ == "__main__":
    print(json.dumps(main(*(int(v) for v in sys.argv[1:]))))
