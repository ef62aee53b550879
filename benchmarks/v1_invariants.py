"""object_search_v1's timing invariants on office, counted over greedy episodes: decisions
that hold a message sent after them, and operations counted after the detection (both must
be 0; v0's lockstep had 10.6 % and 12-15 %). Prints figures, not a test (the tests check the
same on fewer episodes). Run: ``python benchmarks/v1_invariants.py [--episodes N]``."""

from __future__ import annotations

import argparse

from cosearch import SearchModel, load_scenario
from cosearch.agents.evaluation import play_episode
from cosearch.agents.heuristics import make_policy
from cosearch.envs import object_search_v1


def count(model: SearchModel, episodes: int) -> tuple[int, int, int, int, int]:
    env = object_search_v1.parallel_env(model)
    policy = make_policy("greedy", env)
    decisions = future = counted = after = found = 0
    for ep in range(episodes):
        decisions += play_episode(env, policy, ep)  # one decision per v1 step
        s = env.search
        future += s.future_decisions
        counted += len(s.log)
        if s.found_time is not None:
            found += 1
            after += sum(end > s.found_time for end, _, _ in s.log)
    return decisions, future, counted, after, found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    for label, overrides in (
        ("paper's channel", {}),
        ("delay 1 s, loss 0.3", {"communication": {"delay": 1.0, "loss": 0.3}}),
    ):
        model = SearchModel(load_scenario("office", **overrides))
        d, fut, c, aft, found = count(model, args.episodes)
        print(
            f"{label}: {d} decisions, {fut} holding future information; {c} operations "
            f"counted, {aft} after the detection; found {found}/{args.episodes}"
        )


if __name__ == "__main__":
    main()
