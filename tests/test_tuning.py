"""train.py tune: optuna over the heuristics' parameters, paired episodes per trial."""

import pytest

pytest.importorskip("optuna")

from cosearch.agents.tuning import SPACES, tune  # noqa: E402


def test_tuning_starts_from_the_defaults_and_keeps_the_best():
    result = tune("paper", "tiny", trials=4, episodes=6, seed=100_000, study_seed=3)
    assert result["history"][0]["params"] == result["default"]  # trial 0: the defaults
    assert result["history"][0]["j"] == result["default_j"]
    assert result["best_j"] == max(t["j"] for t in result["history"]) >= result["default_j"]
    assert set(result["best"]) == set(SPACES["paper"])
    for name, (lo, hi, _) in SPACES["paper"].items():
        assert lo <= result["best"][name] <= hi
    again = tune("paper", "tiny", trials=4, episodes=6, seed=100_000, study_seed=3)
    assert again["history"] == result["history"]  # seeded sampler, paired episodes


def test_tuning_refuses_bad_arguments():
    with pytest.raises(ValueError, match="policy must be one of"):
        tune("central", "tiny", trials=1, episodes=1)
    with pytest.raises(ValueError, match="trials must be >= 1"):
        tune("greedy", "tiny", trials=0, episodes=1)
