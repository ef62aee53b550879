"""The out-of-distribution suite run: every policy on every scenario of the suite on the same
seeded episodes, scored by exact J (each episode's failure path), beside the upper bound.

Every policy's J here is its failure path's (agents/evaluation.py): exact for deterministic
policies and an unbiased draw for the random one, whose choices do not depend on the target.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from cosearch._checks import as_count

from .evaluation import failure_path_j, mean_ci

__all__ = [
    "PLANNERS",
    "SIMPLE_RULES",
    "run_scenario",
    "run_suite_table",
    "summarize_suite",
    "write_suite",
]

# rules built from an agent's own inputs (the planner, central and PPO are not); the best of
# those present on a scenario is its "best simple rule"
SIMPLE_RULES = (
    "rate",
    "linear_tuned",
    "greedy_rate",
    "greedy",
    "greedy_tuned",
    "paper",
    "paper_tuned",
    "paper_norm_tuned",
    "independent",
    "sweep",
)
# the planners (agents/rules.py): the best of those present on a scenario is its planner,
# the achievable reference of the headroom
PLANNERS = ("planner", "planner_approach", "planner2")


def run_scenario(
    make_env: Callable[..., Any],
    specs: dict[str, tuple[Callable, dict]],
    seeds: range,
    bound: Callable[[Any], float] | None = None,
    progress: Callable[[], None] | None = None,
) -> dict[str, list[float]]:
    """Exact J of every policy of ``specs`` (name -> (factory, env kwargs)) on ``seeds``,
    and with ``bound(env)`` (called after each reset) the upper bound of each episode."""
    out: dict[str, list[float]] = {}
    for name, (factory, kwargs) in specs.items():
        env = make_env(**kwargs)
        policy = factory(env)
        policy.name = name
        out[name] = []
        for s in seeds:
            out[name].append(failure_path_j(env, policy, s))
            if progress:
                progress()
        env.close()
    if bound is not None:
        env = make_env()
        out["bound"] = []
        for s in seeds:
            env.reset(seed=s)
            out["bound"].append(bound(env))
        env.close()
    return out


def run_suite_table(
    runs_in: list[tuple[str, tuple[Any, Callable[..., Any], dict]]],
    episodes: int,
    seed: int,
    baseline: str,
    bound: bool = True,
    progress: Callable[[int, int], None] | None = None,
    workers: int = 1,
) -> tuple[dict[str, dict[str, list[float]]], dict[str, Any]]:
    """Run :func:`run_scenario` for each (name, (model, make_env, specs)) of ``runs_in``
    (evaluate.py's build), with each episode's tightest bound that keeps its starts (the
    per-cell :func:`~cosearch.limits.j_upper_bound` or the coverage bound
    :func:`~cosearch.limits.j_coverage_bound`, whichever is less); returns the
    episodes' J by scenario and :func:`summarize_suite` of them. ``workers`` > 1 runs that
    many scenarios at a time in forked processes (each scenario's episodes depend only on
    their seeds, so the result is the same; progress then moves a scenario at a time)."""
    from cosearch.limits import j_coverage_bound, j_upper_bound

    as_count(workers, "workers")
    seeds = range(seed, seed + episodes)
    total = episodes * sum(len(specs) for _, (_, _, specs) in runs_in)
    done = [0]

    def tick(n: int = 1) -> None:
        done[0] += n
        if progress:
            progress(done[0], total)

    def episode_bound(env: Any) -> float:
        starts = env.search.episode.starts
        per_cell = j_upper_bound(env.model, starts=starts)
        return min(per_cell, j_coverage_bound(env.model, starts=starts)[0])

    def one(k: int, report: Callable[[], None] | None) -> dict[str, list[float]]:
        _, (_, make_env, specs) = runs_in[k]
        return run_scenario(make_env, specs, seeds, episode_bound if bound else None, report)

    if workers == 1 or len(runs_in) < 2:
        runs = {name: one(k, tick) for k, (name, _) in enumerate(runs_in)}
    else:
        names = [name for name, _ in runs_in]
        by_index = _forked(one, names, workers, lambda k: tick(episodes * len(runs_in[k][1][2])))
        runs = {name: by_index[k] for k, (name, _) in enumerate(runs_in)}
    return runs, summarize_suite(runs, baseline)


def _forked(
    job: Callable[[int, Any], dict[str, list[float]]],
    names: list[str],
    workers: int,
    finished: Callable[[int], None],
) -> dict[int, dict[str, list[float]]]:
    """``job(k, None)`` for every k of ``names`` in forked processes, ``workers`` at a time;
    a child that raises or dies is a RuntimeError naming its scenario. Fork, because the jobs
    are closures over models already built (nothing is pickled but the results)."""
    import multiprocessing as mp
    import queue
    import traceback

    ctx = mp.get_context("fork")
    results = ctx.Queue()

    def child(k: int) -> None:
        try:
            results.put((k, job(k, None), None))
        except BaseException:  # reported to the parent, which raises
            results.put((k, None, traceback.format_exc()))

    pending = list(range(len(names)))
    running: dict[int, Any] = {}  # job -> its process
    out: dict[int, dict[str, list[float]]] = {}
    while pending or running:
        while pending and len(running) < workers:
            k = pending.pop(0)
            running[k] = ctx.Process(target=child, args=(k,), daemon=True)
            running[k].start()
        try:
            k, result, error = results.get(timeout=1.0)
        except queue.Empty:  # has a child died without a word?
            dead = [k for k, p in running.items() if not p.is_alive() and p.exitcode != 0]
            if dead:
                for p in running.values():
                    p.terminate()
                raise RuntimeError(
                    f"suite scenario {names[dead[0]]} died (exit code {running[dead[0]].exitcode})"
                ) from None
            continue
        running.pop(k).join()
        if error is not None:
            for p in running.values():
                p.terminate()
            raise RuntimeError(f"suite scenario {names[k]} failed:\n{error}")
        out[k] = result
        finished(k)
    return out


def _diff(a: np.ndarray, b: np.ndarray) -> list[float]:
    return list(mean_ci(a - b))


def summarize_suite(runs: dict[str, dict[str, list[float]]], baseline: str) -> dict[str, Any]:
    """Per scenario: each policy's mean J [95 % CI] and its paired difference to
    ``baseline``; the best simple rule and the best planner (:data:`PLANNERS`); the headroom
    planner - best rule and bound - planner (paired CIs). Over the suite: each policy's mean
    of the scenario means, with the paired difference to the baseline (its CI from the
    scenarios' standard errors)."""
    scenarios: dict[str, Any] = {}
    per_policy: dict[str, list[tuple[float, float, float]]] = {}  # (mean, diff, se of diff)
    for scen, j in runs.items():
        x = {k: np.asarray(v, dtype=np.float64) for k, v in j.items()}
        base = x[baseline]
        row: dict[str, Any] = {"j": {}, "minus_baseline": {}}
        for k, v in x.items():
            row["j"][k] = list(mean_ci(v))
            if k != "bound":
                d = v - base
                row["minus_baseline"][k] = list(mean_ci(d))
                se = float(d.std(ddof=1)) / math.sqrt(d.size) if d.size > 1 else 0.0
                per_policy.setdefault(k, []).append((float(v.mean()), float(d.mean()), se))
        rules = [k for k in SIMPLE_RULES if k in x]
        planners = [k for k in PLANNERS if k in x]
        planner = max(planners, key=lambda k: float(x[k].mean())) if planners else None
        if planner is not None:
            row["best_planner"] = planner
        if rules:
            best = max(rules, key=lambda k: float(x[k].mean()))
            row["best_rule"] = best
            if planner is not None:
                row["planner_minus_best_rule"] = _diff(x[planner], x[best])
        if planner is not None and "bound" in x:
            row["bound_minus_planner"] = _diff(x["bound"], x[planner])
        scenarios[scen] = row
    suite: dict[str, dict[str, Any]] = {}
    for k, rows in per_policy.items():
        if len(rows) != len(runs):
            continue
        means, diffs, ses = (np.array(c) for c in zip(*rows, strict=True))
        half = 1.96 * math.sqrt(float((ses**2).sum())) / len(rows)
        mean_d = float(diffs.mean())
        suite[k] = {
            "j": float(means.mean()),
            "minus_baseline": [mean_d, mean_d - half, mean_d + half],
        }
    if all("bound" in j for j in runs.values()):
        suite["bound"] = {"j": float(np.mean([np.mean(j["bound"]) for j in runs.values()]))}
    key = "planner_minus_best_rule"
    heads = [r[key][0] for r in scenarios.values() if key in r]
    if heads and len(heads) == len(runs):
        suite[key] = {"j": float(np.mean(heads))}
    return {"baseline": baseline, "scenarios": scenarios, "suite": suite}


def write_suite(
    out: Path, runs: dict[str, dict[str, list[float]]], summary: dict, meta: dict
) -> None:
    """suite.csv (one row per scenario and policy), suite.json (summary, every episode's J,
    the command's arguments) and suite.png (mean J per scenario and policy)."""
    out.mkdir(parents=True, exist_ok=True)
    with (out / "suite.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scenario", "policy", "j", "j_lo", "j_hi", "minus_baseline", "lo", "hi"])
        for scen, row in summary["scenarios"].items():
            for k, (m, lo, hi) in row["j"].items():
                d = row["minus_baseline"].get(k, [math.nan] * 3)
                w.writerow([scen, k, *(f"{v:.6g}" for v in (m, lo, hi, *d))])
    data = {"meta": meta, "summary": summary, "episodes": runs}
    (out / "suite.json").write_text(json.dumps(data, indent=1))
    _plot(out / "suite.png", summary)


def _plot(path: Path, summary: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scen = list(summary["scenarios"])
    policies = [k for k in summary["scenarios"][scen[0]]["j"] if k != "bound"]
    fig, ax = plt.subplots(figsize=(max(8, 0.9 * len(scen)), 4.5))
    width = 0.8 / max(1, len(policies))
    for i, k in enumerate(policies):
        means = [summary["scenarios"][s]["j"].get(k, [np.nan])[0] for s in scen]
        ax.bar(np.arange(len(scen)) + i * width, means, width, label=k)
    if all("bound" in summary["scenarios"][s]["j"] for s in scen):
        b = [summary["scenarios"][s]["j"]["bound"][0] for s in scen]
        ax.plot(np.arange(len(scen)) + 0.4 - width / 2, b, "k_", ms=20, label="upper bound")
    ax.set_xticks(np.arange(len(scen)) + 0.4 - width / 2, scen, rotation=30, ha="right")
    ax.set_ylabel("exact J")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
