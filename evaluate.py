"""Benchmark policies against each other on paired, seeded episodes of object_search_v1.

Example:
    python evaluate.py --scenario office --policies random,sweep,greedy,independent,paper,central \
        --episodes 200 --seed 0 --out results/office --baseline paper
    python evaluate.py sweep --param loss --values 0,0.25,0.5,0.75,1 \
        --policies greedy,paper,independent,central --episodes 100 --out results/sweep_loss
    python evaluate.py suite --list
    python evaluate.py suite --policies rate,linear_tuned,paper_tuned,planner --episodes 20 \
        --out results/suite
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import yaml

# a sweep parameter -> the scenario override of one value (a team of another size starts
# at random viewpoints: a scenario's fixed starts are for its own team)
SWEEPS = {
    "agents": lambda v: {"agents": {"count": v, "starts": "random"}},
    "budget": lambda v: {"budget": v},
    "loss": lambda v: {"communication": {"loss": v}},
    "delay": lambda v: {"communication": {"delay": v}},
    "range": lambda v: {"communication": {"range": v}},
}


def parse_args(argv: list[str], sweep: bool = False) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    if sweep:
        p.add_argument("--param", required=True, choices=sorted(SWEEPS), help="what to vary")
        p.add_argument("--values", required=True, help="comma-separated values of --param")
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
    p.add_argument(
        "--wide",
        action="store_true",
        help="every metric on the terminal (default: J, success and time; all in --out)",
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
    from cosearch.agents.ppo_policy import PPOPolicy, resolve_model, run_env_kwargs

    path = resolve_model(path)  # ppo:pretrained/<name>: a model shipped with the package
    kwargs = run_env_kwargs(path) | common
    # loads the model (a missing or corrupt file is a one-line error here); the env version
    # and spaces must match
    PPOPolicy(make_env(**kwargs), path)
    return (lambda env: PPOPolicy(env, path)), kwargs


def build(args: argparse.Namespace, names: list[str], extra: dict | None = None):
    """(model, make_env, policy specs) of the command line, with the scenario override
    ``extra`` merged over ``--override``; every mistake is a one-line ValueError."""
    from cosearch import load_scenario
    from cosearch.agents.heuristics import ENV_OPTIONS, POLICIES
    from cosearch.envs import native_env
    from cosearch.layouts import LayoutSet, search_models
    from cosearch.scenario import merge_mappings, parse_overrides

    override = parse_overrides(args.override or "", "--override")
    model = search_models(load_scenario(args.scenario, **merge_mappings(override, extra or {})))
    make = native_env(args.env)

    def make_env(**kw):
        return make(model, **kw)

    make_env().close()  # the scenario must suit the env version (v0: no channel)
    common = {}
    if args.fusion:
        from cosearch.agents.fusion import load_fusion_weights

        common["fusion_weights"] = load_fusion_weights(args.fusion)
        make_env(**common).close()  # one weight per agent of this scenario
    specs = {}
    for n in names:
        if n.startswith("ppo:"):
            specs[n] = ppo_spec(n[4:], make_env, common)
        else:
            specs[n] = (POLICIES[n], ENV_OPTIONS.get(n, {}) | common)
    if isinstance(model, LayoutSet):  # every check passed: the tables now, in parallel
        print(
            f"look tables of {len(model)} layouts ready in {model.build_tables():.0f} s",
            file=sys.stderr,
        )
    return model, make_env, specs


def _number(text: str) -> int | float | None:
    """An int or float written in ``text`` (1e12 too, which YAML 1.1 reads as a string)."""
    for parse in (int, float):
        try:
            return parse(text.strip())
        except ValueError:
            pass
    return None


def check_common(args: argparse.Namespace) -> list[str]:
    """The policy names; a ValueError for unknown policies or a bad episode count."""
    from cosearch.agents.heuristics import POLICIES

    names = [n.strip() for n in args.policies.split(",") if n.strip()]
    unknown = [n for n in names if n not in POLICIES and not n.startswith("ppo:")]
    if unknown or not names:
        raise ValueError(
            f"unknown policy {(unknown or [''])[0]!r}; known: {sorted(POLICIES)} or ppo:PATH"
        )
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:  # the results are keyed by name: the second run would replace the first
        raise ValueError(f"--policies names {twice[0]!r} more than once")
    if args.episodes <= 0:
        raise ValueError(f"--episodes must be > 0, got {args.episodes}")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if args.out:  # found now, not after every episode ran
        out = Path(args.out)
        try:
            out.mkdir(parents=True, exist_ok=True)
            probe = out / ".write_test"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:
            msg = f"--out {args.out} is not a writable directory: {exc.strerror}"
            raise ValueError(msg) from None
    return names


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "sweep":
        return sweep_main(argv[1:])
    if argv and argv[0] == "suite":
        return suite_main(argv[1:])
    args = parse_args(argv)
    from cosearch.agents.evaluation import (
        evaluate,
        paired_differences,
        summarize,
        table_rows,
        write_results,
    )

    try:
        names = check_common(args)
        baselines = [b.strip() for b in (args.baseline or "").split(",") if b.strip()]
        for b in baselines:
            if b not in names:
                raise ValueError(f"--baseline {b!r} is not in --policies {names}")
        model, make_env, specs = build(args, names)
    except (ValueError, OSError, yaml.YAMLError) as exc:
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
        *table_rows(summary, wide=args.wide),
    )
    for b, d in diffs.items():
        show(f"paired differences, policy - {b} (mean [95 % CI]):", *table_rows(d, True, args.wide))
    if args.out:
        meta = vars(args) | {"budget": model.scenario.budget}
        write_results(Path(args.out), records, curves, summary, diffs, model.scenario.budget, meta)
        print(f"\nwrote {args.out}/results.csv, results.json, detection_curves.png")
    return 0


def sweep_main(argv: list[str]) -> int:
    """One evaluation per value of --param (same seeds for every value and policy); writes
    sweep.csv (mean and 95 % CI of J, success and time per value and policy) and sweep.png."""
    args = parse_args(argv, sweep=True)
    from cosearch.agents.evaluation import evaluate, plot_sweep, summarize, write_sweep

    try:
        names = check_common(args)
        values = [_number(v) for v in args.values.split(",")]
        if not values or any(v is None or not math.isfinite(v) or v < 0 for v in values):
            raise ValueError(f"--values must be non-negative numbers, got {args.values!r}")
        if args.param == "agents" and not all(isinstance(v, int) and v >= 1 for v in values):
            raise ValueError(f"--values of agents must be integers >= 1, got {args.values!r}")
        if not args.out:
            raise ValueError("sweep needs --out, the directory for sweep.csv and sweep.png")
        runs = [build(args, names, SWEEPS[args.param](v)) for v in values]  # all checked first
    except (ValueError, OSError, yaml.YAMLError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    rows = []
    started = time.perf_counter()
    total = len(values) * len(names) * args.episodes
    for k, (value, (_, make_env, specs)) in enumerate(zip(values, runs, strict=True)):
        done = k * len(names) * args.episodes
        records, _ = evaluate(
            make_env,
            specs,
            args.episodes,
            args.seed,
            progress=lambda d, t, done=done: progress_bar(done + d, total, started),
            exact=args.exact,
        )
        for policy, stats in summarize(records).items():
            rows.append({"value": value, "policy": policy, **stats})
    out = Path(args.out)
    write_sweep(out / "sweep.csv", args.param, rows)
    plot_sweep(out / "sweep.png", args.param, rows, f"{args.scenario} ({args.env})")
    # the summary: J (exact) per policy (rows) and value (columns), mean [95 % CI]
    cell = {(r["value"], r["policy"]): r["j"] for r in rows}
    show(
        f"{args.scenario} ({args.env}): J (exact) by {args.param}, {args.episodes} paired "
        f"episodes per point, seeds {args.seed}..{args.seed + args.episodes - 1}",
        ["policy", *(f"{args.param} {v:g}" for v in values)],
        [
            [name, *(f"{cell[v, name][0]:.3f} [{cell[v, name][1]:.3f}, {cell[v, name][2]:.3f}]"
                     for v in values)]
            for name in names
        ],
    )  # fmt: skip
    print(f"wrote {out}/sweep.csv and sweep.png ({args.episodes} paired episodes per point)")
    return 0


def suite_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="evaluate.py suite",
        description="every policy on every scenario of a suite (by default the "
        "out-of-distribution suite, src/cosearch/configs/suite.yaml), exact J on paired "
        "seeds, beside the upper bound",
    )
    p.add_argument(
        "--suite",
        default="ood",
        help="a shipped suite (ood: the out-of-distribution suite; traps: scenarios built "
        "against the one-step rules) or a suite file",
    )
    p.add_argument("--list", action="store_true", help="list the suite's scenarios and exit")
    p.add_argument("--policies", default="rate,linear_tuned,greedy_tuned,paper_tuned,central")
    p.add_argument("--scenarios", default=None, help="comma-separated entries (default: all)")
    p.add_argument("--episodes", type=int, default=20, help="paired episodes per scenario")
    p.add_argument("--seed", type=int, default=0, help="episode i uses seed + i")
    p.add_argument("--baseline", default="rate", help="the policy of the paired differences")
    p.add_argument("--no-bound", dest="bound", action="store_false", help="skip the bound")
    p.add_argument("--out", default=None, help="directory for suite.csv/json/png")
    p.add_argument(
        "--workers", type=int, default=1, help="scenarios run at a time (processes; same result)"
    )
    return p.parse_args(argv)


def suite_main(argv: list[str]) -> int:
    """The suite's table: J per scenario and policy, the best simple rule, the planner's
    headroom over it and the bound's over the planner; then each policy's suite mean."""
    args = suite_args(argv)
    from cosearch._checks import as_count
    from cosearch.agents.suite import run_suite_table, write_suite
    from cosearch.suite import load_suite

    try:
        entries = load_suite(args.suite)
        if args.list:
            width = max(map(len, entries))
            for name, e in entries.items():
                print(f"{name:<{width}}  {e.scenario:<15} {e.about}")
            return 0
        wanted = [s.strip() for s in (args.scenarios or ",".join(entries)).split(",") if s.strip()]
        unknown = [s for s in wanted if s not in entries]
        if unknown or not wanted:
            raise ValueError(f"unknown suite scenario {unknown[:1]}; known: {list(entries)}")
        args.override, args.env, args.fusion = None, "v1", None
        names = check_common(args)
        if args.baseline not in names:
            raise ValueError(f"--baseline {args.baseline!r} is not in --policies {names}")
        as_count(args.workers, "--workers")  # before any scenario is built
        runs_in = []
        for s in wanted:  # every scenario and policy checked before any episode runs
            args.scenario = entries[s].scenario
            runs_in.append((s, build(args, names, entries[s].override)))
    except (ValueError, OSError, yaml.YAMLError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    started = time.perf_counter()
    runs, summary = run_suite_table(
        runs_in, args.episodes, args.seed, args.baseline, args.bound,
        progress=lambda d, t: progress_bar(d, t, started), workers=args.workers,
    )  # fmt: skip
    show(*suite_table(summary, names, args))
    if args.out:
        meta = vars(args) | {"scenarios": wanted, "seconds": time.perf_counter() - started}
        write_suite(Path(args.out), runs, summary, meta)
        print(f"\nwrote {args.out}/suite.csv, suite.json, suite.png")
    return 0


def suite_table(summary: dict, names: list[str], args: argparse.Namespace):
    """(title, header, rows) of the suite's table."""
    base = summary["baseline"]
    extra = ["bound"] if args.bound else []
    header = ["scenario", *names, *extra, "best rule", "planner − best"]
    header += ["bound − planner"] if args.bound else []

    def ci(v) -> str:
        return f"{v[0]:+.3f} [{v[1]:+.3f}, {v[2]:+.3f}]" if v else "—"

    rows = []
    for scen, row in summary["scenarios"].items():
        cells = [scen, *(f"{row['j'][k][0]:.3f}" for k in [*names, *extra])]
        cells += [row.get("best_rule", "—"), ci(row.get("planner_minus_best_rule"))]
        if args.bound:
            cells.append(ci(row.get("bound_minus_planner")))
        rows.append(cells)
    suite = summary["suite"]
    mean = ["suite mean", *(f"{suite[k]['j']:.3f}" for k in [*names, *extra]), ""]
    head = suite.get("planner_minus_best_rule")
    mean.append(f"{head['j']:+.3f}" if head else "—")
    rows.append(mean + [""] * (len(header) - len(mean)))
    last = [f"− {base} (suite)", *(ci(suite[n]["minus_baseline"]) for n in names)]
    rows.append(last + [""] * (len(header) - len(last)))
    title = (
        f"suite: exact J, {args.episodes} paired episodes per scenario (seeds {args.seed}.."
        f"{args.seed + args.episodes - 1}); bound: the episode's upper bound; headroom as "
        f"paired mean [95 % CI]; last row: each policy's suite mean minus {base}'s"
    )
    return title, header, rows


if __name__ == "__main__":
    sys.exit(main())
