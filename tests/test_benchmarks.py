"""The benchmark scripts still run against the code they measure (a figure in
docs/bench is only as good as the run that printed it): each on a tiny case, in its own
process, since some swap methods for timers or stubs while they run."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(script: str, *args: str) -> str:
    out = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / script), *args],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_bench_vector_runs_every_part_on_a_tiny_case():
    printed = _run(
        "bench_vector.py", "--scenario", "tiny", "--copies", "1", "2", "--decisions", "200"
    )
    for line in (
        "B =   2, compiled engine:",
        "B =   2, python engine:",
        "compiled engine, copy=False",
        "compiled engine, loss 0.5, delay 2 s",
        "python engine, loss 0.5, delay 2 s",
        "compiled engine (us per decision, wrapped timers):",
        "compiled call",
        "python engine, where a decision's time goes",
        "no maps, vector or mask",
    ):
        assert line in printed, printed
    assert "memory per copy" in printed


def test_compiled_floor_runs_beside_the_engine():
    printed = _run("compiled_floor.py", "--copies", "1", "2", "--decisions", "200")
    assert "B =   2:" in printed and "ObjectSearchVectorEnv, B = 2" in printed, printed


def test_a_missing_reference_env_is_an_error_not_a_skip(monkeypatch):
    """bench_env's figures are ratios against MPE's simple_spread: without mpe2 the script
    stops with the install line (it printed a note and went on before)."""
    path = ROOT / "benchmarks" / "bench_env.py"
    spec = importlib.util.spec_from_file_location("bench_env_under_test", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setitem(sys.modules, "mpe2", None)  # import mpe2 -> ImportError
    with pytest.raises(SystemExit, match="the reference env needs mpe2: pip install mpe2"):
        module.simple_spread()


def test_imitation_fits_its_teacher_and_saves_a_loadable_run(tmp_path):
    """benchmarks/imitation.py on office with ``rate`` as the teacher and no rate prior: the
    student's agreement with the teacher on held-out decisions rises by at least 0.2 from
    its untrained start, and the run loads as ``ppo:<run>/model.zip`` and plays office."""
    import re

    printed = _run(
        "imitation.py", "--config", "office_ppo_short", "--override", "{}", "--teacher",
        "rate", "--decisions", "600", "--held_out", "200", "--epochs", "4", "--workers", "1",
        "--rate_prior", "0", "--run_dir", str(tmp_path), "--run_name", "bc",
    )  # fmt: skip
    found = re.search(r"([\d.]+) before fitting, ([\d.]+) after", printed)
    assert found, printed
    before, after = float(found.group(1)), float(found.group(2))
    assert after >= before + 0.2, printed
    from cosearch.agents.ppo import PPOPolicy, run_env_kwargs
    from cosearch.envs import object_search_v1

    path = tmp_path / "bc" / "model.zip"
    env = object_search_v1.parallel_env("office", **run_env_kwargs(path))
    policy = PPOPolicy(env, path)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        actions, _ = policy.predict({a: obs[a] for a in env.deciding})
        ((a, act),) = actions.items()
        assert obs[a]["action_mask"][act]
        obs, *_ = env.step(actions)
