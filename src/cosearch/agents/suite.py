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

from .evaluation import failure_path_j, mean_ci

__all__ = ["SIMPLE_RULES", "run_scenario", "run_suite_table", "summarize_suite", "write_suite"]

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
PLANNER = "planner"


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
) -> tuple[dict[str, dict[str, list[float]]], dict[str, Any]]:
    """Run :func:`run_scenario` for each (name, (model, make_env, specs)) of ``runs_in``
    (evaluate.py's build), with the bound that keeps the episode's starts; returns the
    episodes' J by scenario and :func:`summarize_suite` of them."""
    from cosearch.limits import j_upper_bound

    seeds = range(seed, seed + episodes)
    total = episodes * sum(len(specs) for _, (_, _, specs) in runs_in)
    done = [0]

    def tick() -> None:
        done[0] += 1
        if progress:
            progress(done[0], total)

    def episode_bound(env: Any) -> float:
        return j_upper_bound(env.model, starts=env.search.episode.starts)

    runs = {}
    for name, (_, make_env, specs) in runs_in:
        runs[name] = run_scenario(make_env, specs, seeds, episode_bound if bound else None, tick)
    return runs, summarize_suite(runs, baseline)


def _diff(a: np.ndarray, b: np.ndarray) -> list[float]:
    return list(mean_ci(a - b))


def summarize_suite(runs: dict[str, dict[str, list[float]]], baseline: str) -> dict[str, Any]:
    """Per scenario: each policy's mean J [95 % CI] and its paired difference to
    ``baseline``; the best simple rule; the headroom planner - best rule and bound - planner
    (paired CIs). Over the suite: each policy's mean of the scenario means, with the paired
    difference to the baseline (its CI from the scenarios' standard errors)."""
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
        if rules:
            best = max(rules, key=lambda k: float(x[k].mean()))
            row["best_rule"] = best
            if PLANNER in x:
                row["planner_minus_best_rule"] = _diff(x[PLANNER], x[best])
        if PLANNER in x and "bound" in x:
            row["bound_minus_planner"] = _diff(x["bound"], x[PLANNER])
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
