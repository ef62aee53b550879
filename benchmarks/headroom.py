"""Headroom on one scenario: the simple rules, the rollout planner at several widths (its
compute), and the upper bound on J, on the same paired failure paths.

Every policy here is deterministic, so each episode's exact J is its failure path's (the
target placed outside, agents/evaluation.py): no real episode is played. Prints one table
(mean exact J [95 % CI], the paired difference to ``rate``, the planner's milliseconds and
simulated decisions per decision) and, with --out DIR, writes it to DIR/<DIR's name>.json.

    python benchmarks/headroom.py --scenario office --episodes 20 --seed 0
    python benchmarks/headroom.py --scenario office_procgen \
        --override "{layouts: {split: test}}" --episodes 20 --seed 0
    python benchmarks/headroom.py --scenario office --override \
        "{communication: {delay: 5.0, loss: 0.3}}" --own_widths 2,4,8 --truth_widths none
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="office")
    p.add_argument("--override", default=None, help="scenario keys as a YAML mapping")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rules", default="rate,greedy_rate,linear_tuned,greedy_tuned,paper_tuned")
    p.add_argument("--widths", default="2,4,8", help="planner widths (team score)")
    p.add_argument("--truth_widths", default="8", help="planner widths scored on the truth")
    p.add_argument(
        "--own_widths", default="none", help="widths of the decentralised planner (planner_own)"
    )
    p.add_argument("--out", default=None, help="directory for the JSON of every episode")
    args = p.parse_args(argv)

    from cosearch import load_scenario
    from cosearch.agents.evaluation import failure_path_j, mean_ci
    from cosearch.agents.heuristics import ENV_OPTIONS, make_policy
    from cosearch.agents.rules import PlannerParams, RolloutPlanner
    from cosearch.envs import object_search_v1
    from cosearch.layouts import search_models
    from cosearch.limits import j_upper_bound
    from cosearch.scenario import parse_overrides

    model = search_models(load_scenario(args.scenario, **parse_overrides(args.override or "")))
    seeds = range(args.seed, args.seed + args.episodes)
    rules = [r for r in args.rules.split(",") if r]

    def widths(spec: str) -> list[int]:  # "2,4,8", or "none"
        return [int(w) for w in spec.split(",") if w and w != "none"]

    planners = [(w, "team", "central") for w in widths(args.widths)]
    planners += [(w, "truth", "central") for w in widths(args.truth_widths)]
    planners += [(w, "team", "own") for w in widths(args.own_widths)]
    j: dict[str, list[float]] = {}
    cost: dict[str, tuple[float, float]] = {}
    bounds: dict[int, float] = {}
    bound: list[float] = []
    bound_travel: list[float] = []
    started = time.perf_counter()
    for name in rules:
        env = object_search_v1.parallel_env(model, **ENV_OPTIONS.get(name, {}))
        policy = make_policy(name, env)
        j[name] = [failure_path_j(env, policy, s) for s in seeds]
        if name == rules[0]:  # the episode's layout is the env's model now
            for s in seeds:  # the episode's layout and starts
                env.reset(seed=s)
                key = id(env.model)
                if key not in bounds:
                    bounds[key] = j_upper_bound(env.model)
                bound.append(bounds[key])
                starts = env.search.episode.starts
                bound_travel.append(j_upper_bound(env.model, starts=starts))
        print(f"{name}: {time.perf_counter() - started:.0f} s", file=sys.stderr)
    for width, score, knowledge in planners:
        env = object_search_v1.parallel_env(model)
        params = PlannerParams(width=width, score=score, knowledge=knowledge)
        planner = RolloutPlanner(env, params)
        name = ("planner_own" if knowledge == "own" else "planner") + f"_w{width}"
        name += "_truth" if score == "truth" else ""
        j[name] = [failure_path_j(env, planner, s) for s in seeds]
        cost[name] = (
            1e3 * planner.planning_seconds / planner.decisions,
            planner.expansions / planner.decisions,
        )
        print(f"{name}: {time.perf_counter() - started:.0f} s", file=sys.stderr)
    j["bound"] = bound  # any starts: travel dropped
    j["bound_travel"] = bound_travel  # the episode's starts: the nearest agent's travel kept
    base = np.array(j["rate"])
    print(
        f"\n{args.scenario} {args.override or ''}: exact J of {args.episodes} paired failure "
        f"paths, seeds {seeds[0]}..{seeds[-1]}; mean [95 % CI]"
    )
    print(f"{'policy':<20} {'J':>24} {'- rate':>26} {'ms/decision':>12} {'sim/decision':>13}")
    rows = {}
    for name, values in j.items():
        x = np.array(values)
        m, lo, hi = mean_ci(x)
        d, dlo, dhi = mean_ci(x - base)
        ms, sims = cost.get(name, (float("nan"), float("nan")))
        rows[name] = {"j": [m, lo, hi], "minus_rate": [d, dlo, dhi], "ms": ms, "sims": sims}
        print(
            f"{name:<20} {m:8.4f} [{lo:.4f}, {hi:.4f}] {d:+8.4f} [{dlo:+.4f}, {dhi:+.4f}]"
            f" {ms:12.1f} {sims:13.0f}"
        )
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        meta = vars(args) | {"seconds": time.perf_counter() - started}
        data = {"meta": meta, "summary": rows, "episodes": j}
        (out / f"{out.name}.json").write_text(json.dumps(data, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
