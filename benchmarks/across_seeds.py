"""One method trained with several seeds: per-seed mean J and the mean across seeds with a
95 % t-interval over the seeds (the seeds are the unit of replication), also for the paired
difference to each baseline. Reads the results.csv that evaluate.py writes.

python benchmarks/across_seeds.py results/X/results.csv \
    --policies ppo:runs/s0/model.zip,ppo:runs/s1/model.zip,ppo:runs/s2/model.zip \
    --baselines greedy_tuned,paper_tuned
"""

from __future__ import annotations

import argparse
import csv
import math
from collections import defaultdict

import numpy as np
from scipy import stats


def t_interval(values: list[float]) -> tuple[float, float, float]:
    """Mean and 95 % t-interval (n - 1 degrees of freedom) of per-seed values."""
    x = np.asarray(values, dtype=np.float64)
    if x.size < 2:
        return float(x.mean()), math.nan, math.nan
    half = stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return float(x.mean()), float(x.mean() - half), float(x.mean() + half)


def read_episodes(path, metric: str = "j") -> dict[str, dict[int, float]]:
    """policy -> episode -> ``metric`` from the results.csv that evaluate.py writes."""
    by: dict[str, dict[int, float]] = defaultdict(dict)
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            by[row["policy"]][int(row["episode"])] = float(row[metric])
    return by


def seed_means(
    by: dict[str, dict[int, float]], seeds: list[str], baseline: str | None = None
) -> list[float]:
    """Each seed's mean over the paired episodes (those of the first seed), or its mean
    paired difference to ``baseline``."""
    episodes = sorted(by[seeds[0]])
    base = np.array([by[baseline][e] for e in episodes]) if baseline else 0.0
    return [float(np.mean(np.array([by[s][e] for e in episodes]) - base)) for s in seeds]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("csv")
    parser.add_argument("--policies", required=True, help="the seeds of one method")
    parser.add_argument("--baselines", default="", help="policies to difference against")
    parser.add_argument("--metric", default="j")
    args = parser.parse_args()
    by = read_episodes(args.csv, args.metric)
    seeds = [p.strip() for p in args.policies.split(",") if p.strip()]
    baselines = [b.strip() for b in args.baselines.split(",") if b.strip()]
    for name in seeds + baselines:
        if name not in by:
            raise SystemExit(f"error: {name!r} is not in {args.csv} (has {sorted(by)})")
    episodes = sorted(by[seeds[0]])
    print(f"{args.metric} over {len(episodes)} paired episodes, {len(seeds)} training seeds")
    means = seed_means(by, seeds)
    for s, mean in zip(seeds, means, strict=True):
        print(f"  {s}: {mean:.3f}")
    m, lo, hi = t_interval(means)
    print(f"  mean across seeds: {m:.3f} [{lo:.3f}, {hi:.3f}] (95 % t over seeds)")
    for b in baselines:
        base = np.array([by[b][e] for e in episodes])
        diffs = seed_means(by, seeds, b)
        m, lo, hi = t_interval(diffs)
        per = ", ".join(f"{d:+.3f}" for d in diffs)
        print(
            f"  - {b} ({base.mean():.3f}): per seed {per}; across seeds {m:+.3f} "
            f"[{lo:+.3f}, {hi:+.3f}]; relative {m / base.mean():+.1%}"
        )


if __name__ == "__main__":
    main()
