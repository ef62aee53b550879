"""The paper's training of the fusion weights w_k of the common initial distribution.

Each training set draws a scenario episode and runs m team searches, case k using agent k's
prior alone as the common initial distribution (no weighted sum); the same seed gives every
case the same priors, starts and target. Agent k wins the set when its case finds the target
soonest (a tie splits the win). After Q sets, w_k = wins_k / Q. A set in which no case finds
the target has no winner and is replaced by a fresh draw (up to 10 Q draws).

``score="j"`` judges each case by its exact J instead (the normalised area under P[F](t)
of the true distribution on the failure path, object_search_v1's objective): the case with
the highest J wins, every set has a winner, and no draw of the target enters the count.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosearch import BELIEF_TOL, load_scenario
from cosearch.config import build
from cosearch.layouts import search_models

from .evaluation import failure_path_j, run_episode
from .heuristics import ENV_OPTIONS, POLICIES


def train_fusion_weights(
    scenario: str,
    sets: int,
    policy: str = "paper",
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    env_version: str = "v1",
    score: str = "time",
) -> dict:
    """Learn w_k by the win count (module docstring); ``score``: "time" (the paper's: the
    soonest detection wins) or "j" (the highest exact J wins)."""
    if score not in ("time", "j"):
        raise ValueError(f"score must be 'time' or 'j', got {score!r}")
    if sets <= 0:
        raise ValueError(f"sets must be > 0, got {sets}")
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; known: {sorted(POLICIES)}")
    from cosearch.envs import native_env

    make = native_env(env_version)
    model = search_models(load_scenario(scenario))
    m = model.m
    options = ENV_OPTIONS.get(policy, {})
    envs = [make(model, fusion_weights=np.eye(m)[k], **options) for k in range(m)]
    policies = [POLICIES[policy](env) for env in envs]
    wins = np.zeros(m)
    decided = draws = 0
    while decided < sets and draws < 10 * sets:
        costs = []  # lower is better
        for k in range(m):
            if score == "j":
                costs.append(-failure_path_j(envs[k], policies[k], seed + draws))
                continue
            record, _ = run_episode(envs[k], policies[k], seed + draws, draws, exact=False)
            costs.append(record.time_to_detection if record.success else np.inf)
        draws += 1
        best = min(costs)
        if not np.isfinite(best):
            continue
        winners = [k for k in range(m) if costs[k] == best]
        wins[winners] += 1.0 / len(winners)
        decided += 1
        if progress:
            progress(decided, sets)
    if decided == 0:
        raise ValueError(f"no case found the target in {draws} draws; no weights learned")
    return {
        "scenario": scenario,
        "policy": policy,
        "score": score,
        "sets": decided,
        "draws": draws,
        "seed": seed,
        "env_version": env_version,
        "wins": wins.tolist(),
        "weights": (wins / decided).tolist(),
    }


def save_fusion_weights(result: dict, path: str | Path) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(result, indent=2))


@dataclass(frozen=True)
class FusionFile:
    """A fusion-weight JSON file (``train.py fusion`` writes it; only ``weights`` is
    required)."""

    weights: tuple[Any, ...]  # numbers: checked together below, one message for all
    scenario: str = ""
    policy: str = ""
    score: str = "time"
    sets: int = 0
    draws: int = 0
    seed: int = 0
    env_version: str = ""
    wins: tuple[float, ...] = ()


def load_fusion_weights(path: str | Path) -> list[float]:
    """The weights of a fusion JSON; a missing, corrupt or invalid file raises ValueError."""
    path = Path(path)
    try:
        data = build(FusionFile, json.loads(path.read_bytes()), lambda k: f"{k} in {path}")
        w = np.asarray(data.weights, dtype=np.float64)
    except FileNotFoundError:
        raise ValueError(f"fusion weights file {path} does not exist") from None
    except OSError as exc:
        raise ValueError(f"cannot read fusion weights file {path}: {exc.strerror}") from None
    except (json.JSONDecodeError, TypeError, ValueError) as exc:  # ConfigError included
        raise ValueError(f"fusion weights file {path} is malformed: {exc}") from None
    if (
        w.ndim != 1
        or not w.size
        or not np.all(np.isfinite(w))
        or np.any(w < 0)
        or abs(w.sum() - 1.0) > BELIEF_TOL
    ):
        raise ValueError(
            f"fusion weights in {path} must be finite, >= 0 and sum to 1, got {w.tolist()[:16]}"
        )
    return w.tolist()
