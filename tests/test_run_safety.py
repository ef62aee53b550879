"""Run directories are never damaged: resume checks before writing, run_name stays inside
run_dir, saves are atomic (kill -9 while saving), SIGTERM saves the model and exits."""

import signal
import subprocess
import sys
import time
from contextlib import nullcontext
from pathlib import Path

import pytest

from cosearch.agents.ppo import TrainConfig, load_model, train

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import train as train_cli  # noqa: E402
from tests.test_train import _saved_tiny_model  # noqa: E402

FAST = ["--scenario", "tiny", "--n_steps", "16", "--batch_size", "32", "--n_copies", "2"]


def test_resume_reads_the_runs_own_config(tmp_path):
    run = tmp_path / "run"
    _saved_tiny_model(run)
    before = (run / "config.yaml").read_text()
    cfg = train_cli.parse_train(["--resume", str(run / "model.zip"), "--total_timesteps", "64"])
    assert cfg.scenario == "tiny" and cfg.n_steps == 8 and cfg.total_timesteps == 64
    assert (run / "config.yaml").read_text() == before  # parsing writes nothing


def test_bad_resume_or_run_name_writes_nothing(tmp_path, capsys):
    missing = tmp_path / "gone" / "checkpoints" / "model_1_steps.zip"
    assert train_cli.main(["--resume", str(missing)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "gone").exists()
    runs = tmp_path / "runs"
    for name in ("../escape", "a/b", "..", "/abs"):
        with pytest.raises(ValueError, match="run_name must be a plain directory name"):
            train(TrainConfig(scenario="tiny", run_dir=str(runs), run_name=name))
    assert not runs.exists() and not (tmp_path / "escape").exists()


def _start(tmp_path: Path, *flags: str) -> tuple[subprocess.Popen, Path]:
    run = tmp_path / "runs" / "r"
    args = [*FAST, "--total_timesteps", "100000000", "--run_dir", str(tmp_path / "runs")]
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "train.py"), *args, "--run_name", "r", *flags],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not (run / "config.yaml").is_file():  # training starts right after
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.1)
    return proc, run


@pytest.mark.slow
def test_sigterm_saves_the_model_and_exits_with_one_line(tmp_path):
    proc, run = _start(tmp_path, "--checkpoint_every", "100000000")
    time.sleep(3.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("stopped: SIGTERM at ") and "model.zip" in last
    model = load_model(run / "model.zip")
    assert model.num_timesteps > 0


class _Killed(BaseException):
    """Stands for the process dying (kill -9) at that point."""


def test_death_while_saving_leaves_the_last_complete_file(tmp_path, monkeypatch):
    """A save that dies half way, or after writing but before the rename, must leave the
    previous model.zip under its name, complete (SB3's model.save(path) leaves it torn)."""
    import os

    from cosearch.agents import ppo

    run = tmp_path / "run"
    model = _saved_tiny_model(run)
    path = run / "model.zip"
    good = path.read_bytes()

    class DiesHalfWay:
        def save(self, f):  # a path (a direct save) or a file object
            with open(f, "wb") if isinstance(f, str | Path) else nullcontext(f) as out:
                out.write(good[: len(good) // 2])
            raise _Killed

    with pytest.raises(_Killed):
        ppo.save_atomic(DiesHalfWay(), path)
    assert path.read_bytes() == good

    def dies(*_):
        raise _Killed

    newer = ppo.build_model(ppo.run_config(path), model.get_env(), 1)
    newer.num_timesteps = 12345
    monkeypatch.setattr(os, "replace", dies)
    with pytest.raises(_Killed):
        ppo.save_atomic(newer, path)
    monkeypatch.undo()
    assert path.read_bytes() == good
    assert load_model(path).num_timesteps == model.num_timesteps
    ppo.save_atomic(newer, path)  # a save that completes replaces it
    assert load_model(path).num_timesteps == 12345


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.7, 2.9])
def test_sigkill_at_any_moment_then_resume_ends_in_an_agreeing_run(tmp_path, delay):
    """Issue 31 #20: kill -9 at a moment the test does not choose with care (mid-rollout,
    mid-update or mid-checkpoint), resume from the newest checkpoint and finish: the run
    directory's model.zip and config.yaml agree, and the dead run's lock is gone."""
    import numpy as np

    from cosearch.agents.ppo import run_config

    proc, run = _start(tmp_path, "--checkpoint_every", "32")
    deadline = time.monotonic() + 120
    while not list((run / "checkpoints").glob("model_*_steps.zip")):
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(delay)
    proc.kill()
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    steps = {int(p.stem.split("_")[1]): p for p in (run / "checkpoints").glob("model_*_steps.zip")}
    newest = steps[max(steps)]
    load_model(newest)  # every checkpoint under its name is complete
    rc = train_cli.main(["--resume", str(newest), "--total_timesteps", "64"])
    assert rc == 0
    model = load_model(run / "model.zip")
    config = run_config(run / "model.zip")
    assert config.scenario == "tiny" and config.n_steps == model.n_steps == 16
    assert config.n_copies == 2 and config.batch_size == model.batch_size == 32
    assert model.num_timesteps >= max(steps) + 64
    assert np.isfinite(sum(float(p.detach().abs().sum()) for p in model.policy.parameters()))
