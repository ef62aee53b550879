"""Benchmark policies against each other on paired, seeded episodes of object_search_v1.

Example:
    python evaluate.py --scenario office --policies random,sweep,greedy,independent,paper,central \
        --episodes 200 --seed 0 --out results/office --baseline paper
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import yaml


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="office", help="shipped scenario name or YAML path")
    p.add_argument(
        "--env",
        default="v1",
        choices=["v1", "v0"],
        help="object_search_v1 (the paper's asynchronous team) or v0 (lockstep legacy)",
    )
    p.add_argument(
        "--policies",
        default="random,sweep,greedy,independent,paper,central",
        help="comma-separated policy names",
    )
    p.add_argument("--episodes", type=int, default=200, help="paired episodes per policy")
    p.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    p.add_argument("--out", default=None, help="directory for results.csv/json and the PNG")
    p.add_argument(
        "--baseline", default=None, help="comma-separated policies for paired differences"
    )
    p.add_argument(
        "--fusion", default=None, help="JSON of learned fusion weights (train.py fusion)"
    )
    p.add_argument(
        "--no-exact",
        dest="exact",
        action="store_false",
        help="skip each episode's failure path (no exact J; half the time)",
    )
    p.add_argument(
        "--override",
        default=None,
        help="scenario keys as a YAML mapping, e.g. '{communication: {loss: 0.5}}'",
    )
    return p.parse_args(argv)


def show(title: str, header: list[str], rows: list[list[str]]) -> None:
    """A Rich table on the terminal when rich is installed, else aligned text."""
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:
        from cosearch.agents.evaluation import _grid

        print(f"\n{title}\n{_grid(header, rows)}")
        return
    table = Table(title=title, title_justify="left")
    for i, h in enumerate(header):
        table.add_column(h, style="bold" if i == 0 else None, no_wrap=True)
    for r in rows:
        table.add_row(*r)
    Console(width=max(200, sum(len(h) for h in header) * 3)).print(table)


def progress_bar(done: int, total: int, started: float) -> None:
    if done != total and done % max(1, total // 50):
        return
    width = 30
    filled = int(width * done / total)
    rate = done / max(time.perf_counter() - started, 1e-9)
    eta = (total - done) / rate if rate > 0 else 0.0
    bar = "#" * filled + "-" * (width - filled)
    print(f"\r[{bar}] {done}/{total} episodes, {eta:5.0f} s left", end="", file=sys.stderr)
    if done == total:
        print(file=sys.stderr)


def ppo_spec(path: str, make_env, common: dict):
    """(factory, env kwargs) of a trained model; checks the file before any episode runs."""
    from cosearch.agents.ppo import PPOPolicy, load_model, run_env_kwargs

    load_model(path)  # a missing or corrupt file fails here, with a one-line message
    kwargs = run_env_kwargs(path) | common
    PPOPolicy(make_env(**kwargs), path)  # env version and spaces must match
    return (lambda env: PPOPolicy(env, path)), kwargs


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    from cosearch.agents.evaluation import (
        evaluate,
        paired_differences,
        summarize,
        table_rows,
        write_results,
    )
    from cosearch.agents.heuristics import POLICIES
    from cosearch.envs import env_module

    names = [n.strip() for n in args.policies.split(",") if n.strip()]
    unknown = [n for n in names if n not in POLICIES and not n.startswith("ppo:")]
    if unknown:
        print(
            f"error: unknown policy {unknown[0]!r}; known: {sorted(POLICIES)} or ppo:PATH",
            file=sys.stderr,
        )
        return 2
    if args.episodes <= 0:
        print(f"error: --episodes must be > 0, got {args.episodes}", file=sys.stderr)
        return 2
    baselines = [b.strip() for b in (args.baseline or "").split(",") if b.strip()]
    for b in baselines:
        if b not in names:
            print(f"error: --baseline {b!r} is not in --policies {names}", file=sys.stderr)
            return 2
    try:
        from cosearch import SearchModel, load_scenario

        override = yaml.safe_load(args.override) if args.override else {}
        if not isinstance(override, dict):
            raise ValueError(f"--override must be a YAML mapping, got {args.override!r}")
        model = SearchModel(load_scenario(args.scenario, **override))
        make = env_module(args.env).parallel_env

        def make_env(**kw):
            return make(model, **kw)

        make_env().close()  # the scenario must suit the env version (v0: no channel)
        common = {}
        if args.fusion:
            from cosearch.agents.fusion import load_fusion_weights

            common["fusion_weights"] = load_fusion_weights(args.fusion)
        specs = {}
        for n in names:
            if n.startswith("ppo:"):
                specs[n] = ppo_spec(n[4:], make_env, common)
            else:
                specs[n] = (POLICIES[n], common)
    except (ValueError, yaml.YAMLError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    started = time.perf_counter()
    records, curves = evaluate(
        make_env,
        specs,
        args.episodes,
        args.seed,
        progress=lambda d, t: progress_bar(d, t, started),
        exact=args.exact,
    )
    summary = summarize(records)
    diffs = {b: paired_differences(records, b) for b in baselines}
    show(
        f"{args.scenario} ({args.env}): {args.episodes} paired episodes per policy, seeds "
        f"{args.seed}..{args.seed + args.episodes - 1}, K = {model.scenario.budget} s "
        "(time censored at K); J (exact) from each episode's failure path; mean [95 % CI]",
        *table_rows(summary),
    )
    for b, d in diffs.items():
        show(f"paired differences, policy - {b} (mean [95 % CI]):", *table_rows(d, True))
    if args.out:
        meta = vars(args) | {"budget": model.scenario.budget}
        write_results(Path(args.out), records, curves, summary, diffs, model.scenario.budget, meta)
        print(f"\nwrote {args.out}/results.csv, results.json, detection_curves.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
