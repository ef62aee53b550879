"""Do the paper's learned distance weights w_ij (eq 9) matter? Learned vs uniform w_ij on a
heterogeneous team (``office_hetero``: two robots at 0.2 m/s, two at 1.0 m/s) and, as the
control, on ``office`` (four equal robots), with paired 95 % CIs; and the controls that tell
an inert learning rule from an inert term: one-hot w_ij (the largest change the weights can
make), w3 = 0 (the distance term D off) and w2 = 0 (the examination-situation terms ES and
E_s off), each against uniform w_ij on the same episodes.

Protocol (object_search_v1, policy ``paper_tuned`` and the paper's own weights ``paper``):
1. Learning: the paper's rule w_ij <- delta w_ij + (1 - delta) l_ij / l_sum (delta from
   src/cosearch/configs/heuristics.yaml) after every successful episode of the learning seeds
   50000 .. 50000 + L - 1 (never used for testing).
2. Test: on seeds 0 .. N - 1, the same policy with the weights frozen (delta = 1) at the
   learned values and at the uniform 1 / (m - 1); per episode the exact J (failure path),
   success and time to detection; the paired difference learned - uniform with its CI.
3. Controls on the same test seeds, each paired against uniform: one-hot w_ij (agent k puts
   all its weight on its (k mod (m - 1))-th teammate, so the agents attend to different
   teammates), w3 = 0, and w2 = 0 (ES off).

Prints the figures and writes ``--out``/distance_weights.json. Run:
``python benchmarks/distance_weights.py [--learn 300] [--episodes 200] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from cosearch import SearchModel, load_scenario
from cosearch.agents.evaluation import mean_ci, run_episode, wilson_ci
from cosearch.agents.heuristics import PaperParams, PaperPolicy, load_params
from cosearch.envs import object_search_v1

LEARN_SEED = 50_000
# the controls that change a weight of the score (uniform w_ij)
CONTROLS = {"w3_0": {"w3": 0.0}, "es_off": {"w2": 0.0}}
ARMS = ("learned", "one_hot", "w3_0", "es_off")  # each paired against uniform w_ij


def frozen(env, params: PaperParams, weights: dict[str, np.ndarray]) -> PaperPolicy:
    """paper with the given w_ij that it no longer updates (delta = 1)."""
    policy = PaperPolicy(env, params=replace(params, delta=1.0))
    policy.weights = {a: w.copy() for a, w in weights.items()}
    return policy


def learn(env, params: PaperParams, episodes: int) -> tuple[dict[str, np.ndarray], int]:
    """The weights after ``episodes`` learning episodes, and how many of them succeeded
    (only a success updates the weights)."""
    policy = PaperPolicy(env, params=params)
    found = 0
    for k in range(episodes):
        record, _ = run_episode(env, policy, LEARN_SEED + k, k, exact=False)
        found += int(record.success)
    return policy.weights, found


def test(env, policy: PaperPolicy, episodes: int) -> dict[str, np.ndarray]:
    rows = [run_episode(env, policy, seed, seed)[0] for seed in range(episodes)]
    return {
        "j": np.array([r.j for r in rows]),
        "success": np.array([r.success for r in rows]),
        "time": np.array([r.time_to_detection for r in rows]),
    }


def compare(scenario: str, section: str, learn_episodes: int, episodes: int) -> dict:
    model = SearchModel(load_scenario(scenario))
    env = object_search_v1.parallel_env(model)
    params = load_params(section, PaperParams)
    t = time.perf_counter()
    learned, found = learn(env, params, learn_episodes)
    mates = model.m - 1
    uniform = {a: np.full(mates, 1.0 / mates) for a in env.possible_agents}
    one_hot = {a: np.eye(mates)[k % mates] for k, a in enumerate(env.possible_agents)}
    arms = {
        name: test(env, frozen(env, p, w), episodes)
        for name, p, w in (
            ("uniform", params, uniform),
            ("learned", params, learned),
            *[(c, replace(params, **CONTROLS[c]), uniform) for c in ("w3_0", "es_off")],
            ("one_hot", params, one_hot),
        )
    }
    out = {
        "scenario": scenario,
        "params": section,
        "w2": params.w2,
        "w3": params.w3,
        "speeds": [c.speed for c in model.costs],
        "learning_seeds": [LEARN_SEED, LEARN_SEED + learn_episodes - 1],
        "learning_successes": found,
        "test_seeds": [0, episodes - 1],
        "learned_weights": {a: w.round(4).tolist() for a, w in learned.items()},
        "seconds": round(time.perf_counter() - t, 1),
    }
    for metric in ("j", "success", "time"):
        for name, arm in arms.items():
            out[f"{metric}_{name}"] = (wilson_ci if metric == "success" else mean_ci)(arm[metric])
        for name in arms.keys() - {"uniform"}:
            out[f"{metric}_{name}_minus_uniform"] = mean_ci(
                arms[name][metric] - arms["uniform"][metric]
            )
    for name in arms.keys() - {"uniform"}:
        out[f"{name}_episodes_that_differ"] = int(
            np.count_nonzero(arms[name]["j"] != arms["uniform"]["j"])
        )
    return out


def show(r: dict) -> None:
    def ci(v: tuple[float, float, float], d: int = 4) -> str:
        return f"{v[0]:.{d}f} [{v[1]:.{d}f}, {v[2]:.{d}f}]"

    print(
        f"\n{r['scenario']} (speeds {r['speeds']} m/s), {r['params']} (w3 = {r['w3']}), "
        f"{r['seconds']} s"
    )
    print(
        f"  learning seeds {r['learning_seeds'][0]}..{r['learning_seeds'][1]}: "
        f"{r['learning_successes']} successes; learned w_ij:"
    )
    for a, w in r["learned_weights"].items():
        print(f"    {a}: {w}")
    n = r["test_seeds"][1] + 1
    print(f"  test seeds 0..{n - 1} ({n} paired episodes):")
    for metric, d in (("j", 4), ("success", 3), ("time", 2)):
        print(f"    {metric:<8} uniform {ci(r[f'{metric}_uniform'], d)}")
        for name in ARMS:
            print(
                f"      {name:<8} {ci(r[f'{metric}_{name}'], d)}   {name} - uniform "
                f"{ci(r[f'{metric}_{name}_minus_uniform'], d)}"
                + (f"   ({r[f'{name}_episodes_that_differ']} differ)" if metric == "j" else "")
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--learn", type=int, default=300, help="learning episodes")
    parser.add_argument("--episodes", type=int, default=200, help="paired test episodes")
    parser.add_argument("--scenarios", default="office_hetero,office")
    parser.add_argument(
        "--params",
        default="paper_tuned,paper",
        help="sections of src/cosearch/configs/heuristics.yaml",
    )
    parser.add_argument("--out", default=None, help="directory for distance_weights.json")
    args = parser.parse_args()
    results = []
    for name in args.scenarios.split(","):
        for section in args.params.split(","):
            results.append(compare(name, section, args.learn, args.episodes))
            show(results[-1])
    if args.out:
        path = Path(args.out)
        path.mkdir(parents=True, exist_ok=True)
        (path / "distance_weights.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
