"""The soak of ``make soak`` on short runs: no NaN, no invariant violation (it found P[F] at
-2e-16 before any look, from a prior that sums to 1 up to rounding)."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import soak  # noqa: E402

from tests.test_env_v1 import _certain_detection_scenario  # noqa: E402


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_short_soaks_find_nothing(version, tmp_path):
    for scenario, steps in (("tiny", 3000), (str(_certain_detection_scenario(tmp_path)), 2000)):
        result = soak.soak(scenario, version, steps, seed=1)
        assert result["agent_steps"] >= steps and result["episodes"] > 10
        assert result["nan"] == 0 and result["violations"] == {}, (scenario, result)
