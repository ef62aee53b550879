"""Does the fusion of the agents' priors matter, and does the paper's win count learn good
weights? The controls of the common prior, judged with object_search_v1's exact J.

On a scenario whose agents' priors differ in reliability (``office_mixed`` by default), for
each policy (deterministic, so a failure path gives each episode's exact J):
- ``uniform``: the common prior p0 = sum_k p(a_k, c) / m (the default);
- ``own``: no fusion, each agent starts from its own prior p(a_k, c);
- ``learned (time)``: the paper's win count (the soonest detection wins a set), Q sets on
  the learning seeds 70000 ..;
- ``learned (J)``: the same win count with the highest exact J winning each set.
Every arm runs on the test seeds 0 .. N - 1 (never used for learning) and is paired against
``uniform``. Prints the figures and, with --out DIR, writes DIR/fusion.json.

    python benchmarks/fusion.py --sets 100 --episodes 1000 --out docs/results/fusion
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

LEARN_SEED = 70_000


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="office_mixed")
    p.add_argument("--policies", default="paper_tuned,rate")
    p.add_argument("--sets", type=int, default=100, help="training sets Q of each win count")
    p.add_argument("--episodes", type=int, default=200, help="paired test episodes")
    p.add_argument("--out", default=None, help="directory for fusion.json")
    args = p.parse_args(argv)

    from cosearch import SearchModel, load_scenario
    from cosearch.agents.evaluation import failure_path_j, mean_ci
    from cosearch.agents.fusion import train_fusion_weights
    from cosearch.agents.heuristics import ENV_OPTIONS, make_policy
    from cosearch.envs import object_search_v1

    model = SearchModel(load_scenario(args.scenario))
    seeds = range(args.episodes)
    rows = []
    for name in args.policies.split(","):
        started = time.perf_counter()
        learned = {
            f"learned ({score})": train_fusion_weights(
                args.scenario, args.sets, name, LEARN_SEED, score=score
            )
            for score in ("time", "j")
        }
        arms: dict[str, object] = {"uniform": None, "own": "own"}
        arms |= {k: r["weights"] for k, r in learned.items()}
        j = {}
        for arm, weights in arms.items():
            env = object_search_v1.parallel_env(
                model, fusion_weights=weights, **ENV_OPTIONS.get(name, {})
            )
            policy = make_policy(name, env)
            j[arm] = np.array([failure_path_j(env, policy, s) for s in seeds])
        row = {
            "scenario": args.scenario,
            "policy": name,
            "reliabilities": [a.reliability for a in model.scenario.agents.priors],
            "learning_seed": LEARN_SEED,
            "sets": args.sets,
            "draws": {k: r["draws"] for k, r in learned.items()},
            "test_seeds": [0, args.episodes - 1],
            "weights": {k: [round(w, 4) for w in r["weights"]] for k, r in learned.items()},
            "j": {arm: mean_ci(v) for arm, v in j.items()},
            "minus_uniform": {arm: mean_ci(v - j["uniform"]) for arm, v in j.items()},
            "seconds": round(time.perf_counter() - started, 1),
        }
        rows.append(row)
        print(f"\n{args.scenario}, {name} ({row['seconds']} s, {args.episodes} paired episodes)")
        for arm in arms:
            m, lo, hi = row["j"][arm]
            d = row["minus_uniform"][arm]
            w = row["weights"].get(arm)
            print(
                f"  {arm:<15} J {m:.4f} [{lo:.4f}, {hi:.4f}]"
                + (
                    ""
                    if arm == "uniform"
                    else f"  - uniform {d[0]:+.4f} [{d[1]:+.4f}, {d[2]:+.4f}]"
                )
                + (f"  w {w}" if w else "")
            )
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "fusion.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
