"""AgileRL's IPPO on object_search_v1 (run by tests/test_agilerl.py in a venv of its own:
AgileRL pins pettingzoo 1.26.1 and tensordict 0.13, which the main venv's torchrl cannot use).

The recipe of AgileRL's IPPO tutorial, unchanged but for the env: its vectorised PettingZoo
env, ``get_action(obs, infos)``, ``learn`` on the rollout. ``observation_layout="flat"``
puts the mask into the infos, where AgileRL reads it; ``finished="wait"`` keeps the team's
agents in every step until the team is done (AgileRL resets a copy when every agent in a
step is done).

AgileRL 2.58's IPPO cannot take those masks: ``extract_action_masks`` tests
``None in group_masks`` on a list of arrays, which raises "The truth value of an array with
more than one element is ambiguous" for any mask longer than one action. The recipe checks
that this still happens (``masks_fail``) and then acts without masks: object_search accepts
every action (an invalid move stays put and still looks; a known repeat only spends time),
and ``infos["masked_action"]`` counts the decisions the mask would have excluded.
Prints one JSON line of figures.
"""

import json
import sys

import numpy as np
import pettingzoo
from agilerl.algorithms import IPPO
from agilerl.vector.pz_async_vec_env import AsyncPettingZooVecEnv

from cosearch.envs import object_search_v1


def make():
    return object_search_v1.parallel_env("tiny", observation_layout="flat", finished="wait")


def main(steps: int = 64, copies: int = 2) -> dict:
    env = AsyncPettingZooVecEnv([make for _ in range(copies)])
    agents = env.possible_agents
    agent = IPPO(
        observation_spaces=[env.single_observation_space(a) for a in agents],
        action_spaces=[env.single_action_space(a) for a in agents],
        agent_ids=agents,
        net_config={"encoder_config": {"hidden_size": [32]}},
        batch_size=32,
        learn_step=steps,
    )
    obs, info = env.reset(seed=0)
    try:
        agent.get_action(obs=obs, infos=info)
        masks_fail = False
    except ValueError as exc:
        masks_fail = "truth value of an array" in str(exc)
    fields = ("states", "actions", "log_probs", "rewards", "dones", "values")
    rollout = {k: [] for k in fields}
    done = {a: np.zeros(copies) for a in agents}
    masked = episodes = 0
    for _ in range(steps):
        action, log_prob, _, value = agent.get_action(obs=obs, infos=None if masks_fail else info)
        next_obs, reward, term, trunc, info = env.step(action)
        for a in agents:
            masked += int(np.sum(info[a]["masked_action"]))
        for key, value_ in zip(fields, (obs, action, log_prob, reward, done, value), strict=True):
            rollout[key].append(value_)
        done = {a: np.logical_or(term[a], trunc[a]).astype(float) for a in agents}
        episodes += int(np.sum(done[agents[0]]))
        obs = next_obs
    stacked = [{a: np.stack([step[a] for step in rollout[k]]) for a in agents} for k in fields]
    losses = agent.learn((*stacked, obs, done))
    env.close()
    return {
        "pettingzoo": pettingzoo.__version__,
        "masks_fail": masks_fail,
        "masked": masked,
        "episodes": episodes,
        "loss_finite": bool(np.all(np.isfinite(list(losses.values())))),
    }


if __name__ == "__main__":
    print(json.dumps(main(*(int(v) for v in sys.argv[1:]))))
