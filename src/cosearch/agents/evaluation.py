"""Paired, seeded evaluation of policies on object_search_v0, with 95 % confidence intervals.

Episode i resets the env with seed ``seed + i`` for every policy, so layout draws, priors,
starts and the hidden target are the same across policies (paired episodes).
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .base import Policy

METRICS = (
    "j",
    "success",
    "time_to_detection",
    "score",
    "expected",
    "p_detect",
    "auc",
    "true_auc",
    "redundant",
    "messages",
    "decisions_per_s",
)
GRID_POINTS = 101


@dataclass
class EpisodeRecord:
    """One episode of one policy.

    ``j`` is the episode's exact J: the normalised area under the true-distribution P[F](t)
    of the plan the policy follows when every look fails (the same seed with the target
    placed outside, run first). For a deterministic policy every observation before the
    detection is a failure, so that plan is the one it follows until it finds the target,
    and the mean of ``j`` over episodes estimates J = E[1 - min(T, K) / K] with no outcome
    noise (NaN when not computed; a stochastic policy's plan can differ between the runs).
    ``time_to_detection`` is censored at K: an episode without detection counts K (so its
    mean is the restricted mean time within the budget). ``score`` is 1 - min(T, K) / K and
    ``expected`` the sum of q_k (1 - t_k / K) over the operations that count (q_k: the
    chance that operation k detects given the earlier failures, true distribution): both
    have expectation J = E[1 - min(T, K) / K], ``expected`` with far less variance.
    ``p_detect`` is the team P[F] at the end (formula (4) on the team-consistent belief),
    ``auc`` the normalised area under P[F](t) over [0, K], ``true_auc`` the same area
    under the scenario's true distribution (comparable across different common priors),
    ``redundant`` the share of broadcast EV cells a teammate had already examined.
    """

    policy: str
    episode: int
    j: float
    success: float
    time_to_detection: float
    score: float
    expected: float
    p_detect: float
    auc: float
    true_auc: float
    redundant: float
    messages: float
    decisions_per_s: float
    steps: int


def acting(env) -> list[str]:
    """The agents that act in the env's next step: the one due (object_search_v1), or every
    live agent (v0's lockstep)."""
    return env.deciding if hasattr(env, "deciding") else env.agents


def play_episode(env, policy: Policy, seed: int, options: dict | None = None) -> int:
    """Play one episode to its end (the outcome is in ``env.search``), no bookkeeping;
    returns its number of env steps."""
    obs, _ = env.reset(seed=seed, options=options)
    policy.seed(seed)
    start, steps = True, 0
    while env.agents:
        actions, _ = policy.predict({a: obs[a] for a in acting(env)}, episode_start=start)
        start = False
        obs, *_ = env.step(actions)
        steps += 1
    return steps


def failure_path_j(env, policy: Policy, seed: int) -> float:
    """The exact J of episode ``seed`` for a deterministic policy: the normalised area under
    the true P[F](t) of its plan with the target placed outside (every look fails)."""
    play_episode(env, policy, seed, {"target": env.model.n})
    return float(env.search.true_detection()[1])


def run_episode(
    env, policy: Policy, seed: int, episode: int, exact: bool = True
) -> tuple[EpisodeRecord, np.ndarray]:
    """Play one episode; returns its record and P[F](t) on a grid of GRID_POINTS over [0, K].

    With ``exact`` the failure path runs first (so a policy that learns across episodes
    plans it with what it knew before the episode) and gives the record's ``j``."""
    j = failure_path_j(env, policy, seed) if exact else float("nan")
    obs, infos = env.reset(seed=seed)
    policy.seed(seed)
    start, steps, decisions, thinking = True, 0, 0, 0.0
    ev = redundant = 0
    last = infos
    while env.agents:
        live = {a: obs[a] for a in acting(env)}
        t = time.perf_counter()
        actions, _ = policy.predict(live, episode_start=start)
        thinking += time.perf_counter() - t
        decisions += len(live)
        start = False
        obs, _, _, _, infos = env.step(actions)
        steps += 1
        for info in infos.values():
            ev += info["ev_cells"]
            redundant += info["redundant_cells"]
        last = infos
    policy.episode_end(obs, last)
    s = env.search
    budget = s.budget
    found = s.found_by is not None
    record = EpisodeRecord(
        policy=policy.name,
        episode=episode,
        j=j,
        success=float(found),
        time_to_detection=float(s.found_time) if found else budget,
        score=1.0 - float(s.found_time) / budget if found else 0.0,
        expected=float(s.expected_score()),
        p_detect=float(s.team_detection_probability),
        auc=float(s.area),
        true_auc=float(s.true_detection()[1]),
        redundant=redundant / ev if ev else 0.0,
        messages=float(s.messages),
        decisions_per_s=decisions / thinking if thinking > 0 else float("inf"),
        steps=steps,
    )
    grid = np.linspace(0.0, budget, GRID_POINTS)
    times = np.array([t for t, _ in s.curve]) if s.curve else np.zeros(0)
    values = np.array([p for _, p in s.curve]) if s.curve else np.zeros(0)
    k = np.searchsorted(times, grid, side="right")
    curve = np.where(k > 0, values[np.maximum(k - 1, 0)] if values.size else 0.0, 0.0)
    return record, curve


def evaluate(
    make_env: Callable[..., Any],
    policies: dict[str, Callable[[object], Policy] | tuple[Callable, dict]],
    episodes: int,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    exact: bool = True,
) -> tuple[dict[str, list[EpisodeRecord]], dict[str, np.ndarray]]:
    """Run every policy on the same ``episodes`` seeded episodes.

    ``policies`` maps a name to a factory ``f(env) -> Policy``, or to ``(factory, kwargs)``
    where ``kwargs`` go to ``make_env`` (a trained model's map view, say); the seeds, and so
    the drawn priors, starts and targets, are the same whatever the env options.
    """
    if episodes <= 0:
        raise ValueError(f"episodes must be > 0, got {episodes}")
    records: dict[str, list[EpisodeRecord]] = {}
    curves: dict[str, np.ndarray] = {}
    total, done = episodes * len(policies), 0
    for name, spec in policies.items():
        factory, kwargs = spec if isinstance(spec, tuple) else (spec, {})
        env = make_env(**kwargs)
        policy = factory(env)
        policy.name = name
        rows, cs = [], []
        for i in range(episodes):
            rec, curve = run_episode(env, policy, seed + i, i, exact)
            rows.append(rec)
            cs.append(curve)
            done += 1
            if progress:
                progress(done, total)
        records[name] = rows
        curves[name] = np.array(cs)
        env.close()
    return records, curves


def mean_ci(x: np.ndarray) -> tuple[float, float, float]:
    """Mean and normal-approximation 95 % interval."""
    x = np.asarray(x, dtype=np.float64)
    m = float(x.mean())
    if x.size < 2:
        return m, m, m
    half = 1.96 * float(x.std(ddof=1)) / math.sqrt(x.size)
    return m, m - half, m + half


def wilson_ci(successes: np.ndarray) -> tuple[float, float, float]:
    """Proportion and its Wilson 95 % interval."""
    n = len(successes)
    p = float(np.mean(successes))
    z = 1.96
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return p, centre - half, centre + half


def summarize(records: dict[str, list[EpisodeRecord]]) -> dict[str, dict[str, list[float]]]:
    out = {}
    for name, rows in records.items():
        stats = {}
        for metric in METRICS:
            values = np.array([getattr(r, metric) for r in rows])
            stats[metric] = list(wilson_ci(values) if metric == "success" else mean_ci(values))
        out[name] = stats
    return out


def paired_differences(
    records: dict[str, list[EpisodeRecord]], baseline: str
) -> dict[str, dict[str, list[float]]]:
    """Per policy and metric: mean of (policy - baseline) over paired episodes, 95 % CI."""
    if baseline not in records:
        raise ValueError(f"baseline {baseline!r} is not among the policies {sorted(records)}")
    base = records[baseline]
    out = {}
    for name, rows in records.items():
        if name == baseline:
            continue
        out[name] = {
            metric: list(
                mean_ci(
                    np.array(
                        [
                            getattr(a, metric) - getattr(b, metric)
                            for a, b in zip(rows, base, strict=True)
                        ]
                    )
                )
            )
            for metric in METRICS
            if metric != "decisions_per_s"
        }
    return out


def write_results(
    out: Path,
    records: dict[str, list[EpisodeRecord]],
    curves: dict[str, np.ndarray],
    summary: dict,
    differences: dict | None,
    budget: float,
    meta: dict,
) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "results.csv", "w", newline="") as f:
        rows = [asdict(r) for rs in records.values() for r in rs]
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    payload = {"meta": meta, "summary": summary, "paired_differences": differences}
    (out / "results.json").write_text(json.dumps(payload, indent=2))
    plot_curves(out / "detection_curves.png", curves, budget)


def plot_curves(path: Path, curves: dict[str, np.ndarray], budget: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = np.linspace(0.0, budget, GRID_POINTS)
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    for name, c in curves.items():
        mean = c.mean(axis=0)
        half = 1.96 * c.std(axis=0, ddof=1) / math.sqrt(len(c)) if len(c) > 1 else 0 * mean
        label = f"ppo:{Path(name[4:]).parent.name}" if name.startswith("ppo:") else name
        ax.plot(grid, mean, label=label)
        ax.fill_between(grid, mean - half, mean + half, alpha=0.2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("team P[F](t)")
    ax.set_xlim(0, budget)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize="small", ncol=2)
    ax.set_title("detection probability over time (mean, 95 % band)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def format_table(summary: dict, differences: bool = False, wide: bool = True) -> str:
    """An aligned text table of ``summarize`` (or ``paired_differences``) output."""
    return _grid(*table_rows(summary, differences, wide))


def table_rows(
    summary: dict, differences: bool = False, wide: bool = True
) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of the results table: 'mean [95 % CI]' per metric (``wide=False``:
    J (exact), success and time only, to fit a terminal). P[F] at K and the AUCs (frozen at
    the detection, so not the objective) stay in the CSV and JSON only."""
    cols = [
        ("j", "J (exact)", "{:.3f}"),
        ("success", "success", "{:.3f}"),
        ("time_to_detection", "time (s)", "{:.1f}"),
        ("expected", "J (sampled)", "{:.3f}"),
        ("redundant", "redundant", "{:.3f}"),
        ("messages", "messages", "{:.1f}"),
        ("decisions_per_s", "decisions/s", "{:.0f}"),
    ]
    if differences:
        cols = cols[:-1]
    if not wide:
        cols = cols[:3]

    def cell(v, fmt):
        m, lo, hi = v
        return f"{fmt.format(m)} [{fmt.format(lo)}, {fmt.format(hi)}]"

    header = ["policy"] + [c[1] for c in cols]
    rows = [[name] + [cell(s[k], f) for k, _, f in cols] for name, s in summary.items()]
    return header, rows


def _grid(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows, strict=True)]
    line = "+".join("-" * (w + 2) for w in widths)
    fmt = lambda r: "|".join(f" {str(x):<{w}} " for x, w in zip(r, widths, strict=True))  # noqa: E731
    return "\n".join([fmt(header), line, *(fmt(r) for r in rows)])


SWEEP_METRICS = ("j", "success", "time_to_detection", "expected")


def write_sweep(path: Path, param: str, rows: list[dict]) -> None:
    """One CSV row per (value, policy, metric): mean and its 95 % CI."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow([param, "policy", "metric", "mean", "ci_low", "ci_high"])
        for row in rows:
            for metric in SWEEP_METRICS:
                writer.writerow([row["value"], row["policy"], metric, *row[metric]])


def plot_sweep(path: Path, param: str, rows: list[dict], title: str) -> None:
    """J (exact) and success against the swept parameter, one line per policy, 95 % CIs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=110)
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    for ax, metric, label in zip(axes, ("j", "success"), ("J (exact)", "success"), strict=True):
        for p in policies:
            pts = [r for r in rows if r["policy"] == p]
            x = [r["value"] for r in pts]
            mean = np.array([r[metric][0] for r in pts])
            lo, hi = (np.array([r[metric][k] for r in pts]) for k in (1, 2))
            err = np.stack([mean - lo, hi - mean])
            label_p = f"ppo:{Path(p[4:]).parent.name}" if p.startswith("ppo:") else p
            ax.errorbar(x, mean, yerr=err, marker="o", capsize=3, label=label_p)
        ax.set_xlabel(param)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.suptitle(f"{title}: mean and 95 % CI")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
