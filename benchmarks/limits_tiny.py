"""Heuristics against the exact DP optimum of P[F] and the relaxation bound on tiny_dp and
tiny_dp_shared.

Both give each agent one fixed viewpoint and instant slews, so look times are fixed and the
DP over counts of failed actions (cosearch.limits) is the true optimum: on tiny_dp the two
agents search separate rooms, on tiny_dp_shared one room from the same viewpoint (reaching
the optimum takes coordination). Every episode fixes the target outside the region, so each
policy spends its whole budget. Prints, per policy, P[F] at K over the ratio to the optimum,
for 1 agent and for 2 agents. Run: ``python benchmarks/limits_tiny.py [--episodes N]``.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from cosearch.agents.evaluation import play_episode
from cosearch.agents.heuristics import make_policy
from cosearch.envs import object_search_v0
from cosearch.limits import fixed_view_instance, optimal_allocation, relaxation_bound

POLICIES = ("random", "sweep", "greedy", "greedy_rate", "independent", "paper", "central")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    for scenario, agents in itertools.product(("tiny_dp", "tiny_dp_shared"), (1, 2)):
        overrides = {} if agents == 2 else {"agents": {"count": 1, "starts": [[0.75, 0.75]]}}
        env = object_search_v0.parallel_env(scenario, **overrides)
        env.reset(seed=0)
        s = env.search
        Bs, ts = fixed_view_instance(env.model, s.episode.starts)
        dp, counts = optimal_allocation(s.p0, Bs, ts, s.budget)
        bound = relaxation_bound(s.p0, Bs, ts, s.budget)
        print(
            f"{scenario}, {agents} agent(s), K = {s.budget} s: DP optimum P[F] = {dp:.4f}, "
            f"relaxation bound = {bound:.4f} (gap {bound / dp - 1:.2%})"
        )
        for name in POLICIES:
            policy = make_policy(name, env)
            values = []
            for ep in range(args.episodes):
                play_episode(env, policy, ep, {"target": env.model.n})
                values.append(env.search.team_detection_probability)
            v = np.array(values)
            print(
                f"  {name:<12} P[F] {v.mean():.4f}  ratio {v.mean() / dp:.3f} "
                f"(min {v.min() / dp:.3f})"
            )


if __name__ == "__main__":
    main()
