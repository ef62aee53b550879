"""Tune the heuristics' parameters with optuna (the ``tune`` extra) on tuning seeds.

The objective is the mean exact J (each episode's failure-path J, see
:class:`cosearch.agents.evaluation.EpisodeRecord`) over ``episodes`` paired episodes with
seeds ``seed .. seed + episodes - 1``: every trial sees the same episodes, so trials are
compared on paired draws. Pick tuning seeds and layouts that the test never uses (the
shipped values: the train layouts of ``office_procgen``, seeds from 100,000; tests run on
its test layouts with seeds 0-199).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from cosearch import load_scenario
from cosearch.layouts import LayoutSet, search_models

from .evaluation import evaluate
from .heuristics import GreedyParams, GreedyPolicy, PaperParams, PaperPolicy
from .rules import TUNED_FEATURES, FeatureRulePolicy, LinearParams

__all__ = ["SPACES", "tune"]

# (low, high, log scale) of every tuned parameter; paper's delta is not tuned (it only acts
# across episodes, on the distance weights)
SPACES: dict[str, dict[str, tuple[float, float, bool]]] = {
    "greedy": {"move_fraction": (0.0, 1.0, False)},
    "paper": {
        "w1": (0.1, 10.0, True),
        "w2": (1e-5, 0.1, True),
        "w3": (1e-4, 1.0, True),
        "move_fraction": (0.0, 1.0, False),
    },
    # the examined fraction lies in [0, 1], on the scale of P(f): w2 has another range
    "paper_norm": {
        "w1": (0.1, 10.0, True),
        "w2": (1e-4, 1.0, True),
        "w3": (1e-4, 1.0, True),
        "move_fraction": (0.0, 1.0, False),
    },
    # a weight per action feature beside rate's 1 (the features lie in [-1, 1]); trial 0, all
    # zero, is the rate rule
    "linear": {name: (-1.0, 1.0, False) for name in TUNED_FEATURES},
}
# the parameters' defaults (trial 0) and the env options each policy needs
_DEFAULTS = {"greedy": GreedyParams, "paper": PaperParams, "paper_norm": PaperParams,
             "linear": LinearParams}  # fmt: skip
_ENV_OPTIONS = {"linear": FeatureRulePolicy.env_options}


def _factory(policy: str, values: dict[str, float]):
    if policy == "linear":
        linear = LinearParams(**values)
        return lambda env: FeatureRulePolicy(env, params=linear)
    if policy == "greedy":
        greedy = GreedyParams(**values)
        return lambda env: GreedyPolicy(env, params=greedy)
    paper = PaperParams(**values)
    normalised = policy == "paper_norm"
    return lambda env: PaperPolicy(env, params=paper, normalised_es=normalised)


def tune(
    policy: str,
    scenario: str = "office_procgen",
    trials: int = 40,
    episodes: int = 40,
    seed: int = 100_000,
    study_seed: int = 0,
    env_version: str = "v1",
    progress=None,
) -> dict[str, Any]:
    """Optuna's TPE over :data:`SPACES` [policy]; returns the best values, their J, the
    default values' J on the same episodes, and every trial."""
    import optuna

    from cosearch.envs import native_env

    if policy not in SPACES:
        raise ValueError(f"policy must be one of {sorted(SPACES)}, got {policy!r}")
    for name, value in (("trials", trials), ("episodes", episodes)):
        if value < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
    # before any table is built: episode seeds and optuna's sampler seed
    if not 0 <= seed <= 2**63 - episodes:
        raise ValueError(f"seed must be >= 0 (episodes seed, seed + 1, ...), got {seed}")
    if not 0 <= study_seed < 2**32:
        raise ValueError(f"study_seed must be in [0, 2**32), got {study_seed}")
    models = search_models(load_scenario(scenario))
    if isinstance(models, LayoutSet):
        models.build_tables()
    make = native_env(env_version)

    def mean_j(values: dict[str, float]) -> float:
        records, _ = evaluate(
            lambda **kw: make(models, **kw),
            {policy: (_factory(policy, values), _ENV_OPTIONS.get(policy, {}))},
            episodes,
            seed,
        )
        return float(sum(r.j for r in records[policy]) / episodes)

    def objective(trial) -> float:
        values = {
            name: trial.suggest_float(name, lo, hi, log=log)
            for name, (lo, hi, log) in SPACES[policy].items()
        }
        j = mean_j(values)
        if progress:
            progress(trial.number + 1, trials, j)
        return j

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        direction="maximize", sampler=optuna.samplers.TPESampler(seed=study_seed)
    )
    defaults = _DEFAULTS[policy]()
    default_values = {k: v for k, v in asdict(defaults).items() if k in SPACES[policy]}
    study.enqueue_trial(default_values)  # trial 0: the shipped defaults, as the reference
    study.optimize(objective, n_trials=trials)
    return {
        "policy": policy,
        "scenario": scenario,
        "env_version": env_version,
        "seeds": [seed, seed + episodes - 1],
        "episodes": episodes,
        "trials": trials,
        "study_seed": study_seed,
        "optuna": optuna.__version__,
        "best": study.best_params,
        "best_j": study.best_value,
        "default": default_values,
        "default_j": study.trials[0].value,
        "history": [{"params": t.params, "j": t.value} for t in study.trials],
    }
