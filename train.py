"""Train PPO with shared parameters on object_search_v1, or learn the fusion weights.

python train.py --config office_ppo [--total_timesteps N ...]
python train.py fusion --scenario office_mixed --sets 40 --policy paper --out W.json
python train.py tune --policy paper --trials 40 --episodes 40 --out results/tune_paper.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import fields
from pathlib import Path


def kind_of(default) -> str:
    if isinstance(default, tuple):
        return "comma-separated ints"
    return "true or false" if isinstance(default, bool) else type(default).__name__


def parse_train(argv: list[str]):
    from cosearch.agents.train_config import TrainConfig, field_docs

    docs = field_docs()
    p = argparse.ArgumentParser(description="PPO with parameters shared across agents")
    p.add_argument("--config", help="YAML of TrainConfig fields (flags override it)")
    for f in fields(TrainConfig):
        kind = kind_of(f.default)
        p.add_argument(f"--{f.name}", default=None, help=f"{docs.get(f.name, '')} ({kind})")
    args = p.parse_args(argv)
    if args.config:
        config = TrainConfig.load(args.config)
    elif args.resume:  # the run's own config, so a resumed run keeps its settings
        from cosearch.agents.ppo_policy import run_config

        if not Path(args.resume).is_file():
            raise ValueError(f"--resume {args.resume} does not exist")
        config = run_config(args.resume)
        if config is None:
            raise ValueError(f"--resume {args.resume} has no run config.yaml near it")
    else:
        config = TrainConfig()
    values = {}
    for f in fields(TrainConfig):
        raw = getattr(args, f.name)
        if raw is None:
            continue
        try:
            if isinstance(f.default, tuple):
                values[f.name] = [int(x) for x in raw.split(",")]
            elif isinstance(f.default, bool):
                flag = {
                    "1": True,
                    "true": True,
                    "yes": True,
                    "0": False,
                    "false": False,
                    "no": False,
                }
                if raw.lower() not in flag:
                    raise ValueError
                values[f.name] = flag[raw.lower()]
            else:
                values[f.name] = type(f.default)(raw)
        except ValueError:
            raise ValueError(f"--{f.name} expects {kind_of(f.default)}, got {raw!r}") from None
    merged = {f.name: getattr(config, f.name) for f in fields(TrainConfig)} | values
    return TrainConfig.from_mapping(merged, "command line")


def fusion_main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description="learn the fusion weights w_k by the paper's win count")
    p.add_argument("--scenario", default="office_mixed")
    p.add_argument("--sets", type=int, default=40, help="training sets Q")
    p.add_argument("--policy", default="paper", help="team policy run in every case")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--env", default="v1", choices=["v1", "v0"], help="env version")
    p.add_argument(
        "--score", default="time", choices=["time", "j"],
        help="a set's winner: the soonest detection (the paper's) or the highest exact J",
    )  # fmt: skip
    p.add_argument("--out", default="results/fusion_weights.json")
    p.add_argument(
        "--compare", type=int, default=0,
        help="then evaluate the policy with uniform vs learned weights on N paired episodes",
    )  # fmt: skip
    args = p.parse_args(argv)
    if args.compare < 0:
        raise ValueError(f"--compare must be >= 0 episodes, got {args.compare}")
    from cosearch.agents.fusion import save_fusion_weights, train_fusion_weights

    t0 = time.perf_counter()

    def progress(done: int, total: int) -> None:
        print(f"\rlearning: set {done}/{total}", end="", file=sys.stderr)

    result = train_fusion_weights(
        args.scenario, args.sets, args.policy, args.seed, progress, args.env, args.score
    )
    print(file=sys.stderr)
    save_fusion_weights(result, args.out)
    print(
        f"{result['sets']} sets ({result['draws']} draws) in {time.perf_counter() - t0:.0f} s; "
        f"wins {result['wins']}; weights {[round(w, 3) for w in result['weights']]} -> {args.out}"
    )
    if args.compare > 0:
        from cosearch import SearchModel, load_scenario
        from cosearch.agents.evaluation import evaluate, format_table, paired_differences
        from cosearch.agents.heuristics import ENV_OPTIONS, POLICIES
        from cosearch.envs import native_env

        model = SearchModel(load_scenario(args.scenario))
        factory = POLICIES[args.policy]
        make = native_env(args.env)
        options = ENV_OPTIONS.get(args.policy, {})
        records, _ = evaluate(
            lambda **kw: make(model, **options, **kw),
            {
                "uniform": (factory, {}),
                "learned": (factory, {"fusion_weights": result["weights"]}),
                "own priors (no fusion)": (factory, {"fusion_weights": "own"}),
            },
            args.compare,
            seed=10_000 + args.seed,  # episodes unseen in training
            progress=lambda d, t: print(f"\rcomparing: episode {d}/{t}", end="", file=sys.stderr),
        )
        print(file=sys.stderr)
        print(f"\n{args.policy}, minus uniform weights, {args.compare} paired episodes:")
        print(format_table(paired_differences(records, "uniform"), differences=True, wide=False))
    return 0


def _writable_parent(path: Path) -> bool:
    """Whether ``path``'s directory exists and is writable, or can be created."""
    parent = path.parent
    while not parent.exists():
        if parent == parent.parent:
            return False
        parent = parent.parent
    return parent.is_dir() and os.access(parent, os.W_OK)


def tune_main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description="tune a heuristic's parameters with optuna")
    p.add_argument("--policy", required=True, choices=["greedy", "paper", "paper_norm", "linear"])
    p.add_argument("--scenario", default="office_procgen", help="its train layouts by default")
    p.add_argument("--trials", type=int, default=40, help="optuna trials (trial 0: defaults)")
    p.add_argument("--episodes", type=int, default=40, help="paired episodes per trial")
    p.add_argument("--seed", type=int, default=100_000, help="episode seeds seed, seed+1, ...")
    p.add_argument("--study_seed", type=int, default=0, help="seed of optuna's sampler")
    p.add_argument("--env", default="v1", choices=["v1", "v0"])
    p.add_argument("--out", default=None, help="JSON of the result and every trial")
    args = p.parse_args(argv)
    if args.out:  # found now, not after every trial has run
        out = Path(args.out)
        if out.is_dir() or not _writable_parent(out):
            raise ValueError(f"--out {out} must be a file path in a writable directory")
    from cosearch.agents.tuning import tune

    def progress(done: int, total: int, j: float) -> None:
        print(f"\rtrial {done}/{total}: J {j:.4f}", end="", file=sys.stderr)

    t0 = time.perf_counter()
    result = tune(
        args.policy, args.scenario, args.trials, args.episodes, args.seed, args.study_seed,
        args.env, progress,
    )  # fmt: skip
    print(file=sys.stderr)
    if args.out:
        from cosearch.table_cache import write_atomic

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_atomic(Path(args.out), json.dumps(result, indent=2).encode())
    best = ", ".join(f"{k}: {v:.4g}" for k, v in result["best"].items())
    print(
        f"{args.policy} on {args.scenario}, seeds {result['seeds'][0]}..{result['seeds'][1]}, "
        f"{args.trials} trials in {time.perf_counter() - t0:.0f} s: best J "
        f"{result['best_j']:.4f} ({best}); defaults J {result['default_j']:.4f}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        if argv and argv[0] == "fusion":
            return fusion_main(argv[1:])
        if argv and argv[0] == "tune":
            return tune_main(argv[1:])
        config = parse_train(argv)
        from cosearch.agents.ppo import TrainingInterrupted, train

        try:
            train(config)
        except TrainingInterrupted as exc:
            print(f"\nstopped: {exc}", file=sys.stderr)
            return 128 + exc.signum
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
