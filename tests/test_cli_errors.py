"""train.py and evaluate.py: every mistake is one line naming the flag or file, exit 2,
found before any long work (episodes, rollouts) starts."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

from cosearch.agents.fusion import load_fusion_weights
from cosearch.agents.heuristics import GreedyParams, PaperParams, load_params
from cosearch.agents.ppo import TrainConfig
from cosearch.config import ConfigError
from cosearch.scenario import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import evaluate as evaluate_cli  # noqa: E402
import train as train_cli  # noqa: E402


@pytest.fixture
def files(tmp_path):
    """Bad inputs of every kind, by name."""
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    (tmp_path / "nan.json").write_text('{"weights": [NaN, 1.0]}')
    (tmp_path / "three.json").write_text('{"weights": [0.2, 0.3, 0.5]}')
    (tmp_path / "binary").write_bytes(b"\xff\xfe\x00")
    (tmp_path / "inf.yaml").write_text("learning_rate: .inf\n")
    (tmp_path / "boolint.yaml").write_text("n_copies: true\n")
    (tmp_path / "list.yaml").write_text("- 1\n")
    for name, text in (
        ("run_bool", "n_copies: true\n"),
        ("run_list", "- 1\n"),
        ("run_huge", "env_version: v1\nfeatures_dim: 3000000000\n"),
    ):
        (tmp_path / name).mkdir()
        (tmp_path / name / "config.yaml").write_text(text)
        (tmp_path / name / "model.zip").write_bytes(b"PK")
    bad_out = f"scenario: tiny\nrun_dir: {tmp_path / 'afile' / 'runs'}\nn_copies: 1\n"
    (tmp_path / "bad_out.yaml").write_text(bad_out)
    os.mkfifo(tmp_path / "fifo.yaml")  # opening it for reading would wait for a writer
    return tmp_path


def _one_line(capsys, rc: int, start: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, err
    assert len(err) == 1 and err[0].startswith("error: ") and start in err[0], err
    return err[0]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--seed", "-1"], "--seed must be >= 0, got -1"),
        (["--fusion", "{d}/nan.json"], "nan.json must be finite, >= 0 and sum to 1"),
        (["--fusion", "{d}/three.json"], "fusion_weights must have one weight per agent (2)"),
        (["--fusion", "{d}/adir"], "cannot read fusion weights file {d}/adir"),
        (["--fusion", "{d}/binary"], "fusion weights file {d}/binary is malformed"),
        (["--fusion", "{d}/missing.json"], "fusion weights file {d}/missing.json does not exist"),
        (["--out", "{d}/afile/sub"], "--out {d}/afile/sub is not a writable directory"),
        (["--policies", "ppo:{d}/run_bool/model.zip"], "n_copies in {d}/run_bool/config.yaml"),
        (["--policies", "ppo:{d}/run_list/model.zip"], "{d}/run_list/config.yaml must hold a"),
        (["--policies", "ppo:{d}/run_huge/model.zip"], "features_dim=3000000000: expected in"),
        (["--policies", ""], "unknown policy ''"),
        (["--policies", ","], "unknown policy ''"),
        (["--policies", "random,greedy,random"], "--policies names 'random' more than once"),
        (["--scenario", "{d}/fifo.yaml"], "scenario file {d}/fifo.yaml is not a regular file"),
    ],
)
def test_evaluate_errors(files, capsys, args, message):
    args = [a.format(d=files) for a in args]
    argv = ["--scenario", "tiny", "--episodes", "1", "--policies", "random", *args]
    _one_line(capsys, evaluate_cli.main(argv), message.format(d=files))
    assert not (files / "afile" / "sub").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--config", "{d}/inf.yaml"], "learning_rate=inf"),
        (["--learning_rate", "inf"], "learning_rate=inf"),
        (["--gamma", "nan"], "gamma=nan"),
        (
            ["--config", "{d}/boolint.yaml"],
            "n_copies in {d}/boolint.yaml must be an integer, got True",
        ),
        (["--config", "{d}/list.yaml"], "training config {d}/list.yaml must hold a mapping"),
        (["--config", "{d}/binary"], "training config {d}/binary is not UTF-8 text"),
        (["--config", "{d}/adir"], "cannot read training config {d}/adir"),
        (["--seed", "-1"], "seed=-1"),
        (["--n_copies", "two"], "--n_copies expects int, got 'two'"),
        (["--n_copies", "100000000"], "n_copies=100000000: expected in [1, 1024]"),
        (["--features_dim", "3000000000"], "features_dim=3000000000: expected in [1, 4096]"),
        (["--fusion", "{d}/adir"], "cannot read fusion weights file {d}/adir"),
        (["--config", "{d}/bad_out.yaml"], "cannot create the run directory {d}/afile/runs/"),
    ],
)
def test_train_errors(files, capsys, args, message):
    argv = ["--scenario", "tiny", *[a.format(d=files) for a in args]]
    _one_line(capsys, train_cli.main(argv), message.format(d=files))


def test_config_values_are_finite_and_typed():
    # a training or heuristics config is not a scenario: its errors are ConfigErrors only
    with pytest.raises(ConfigError) as info:
        TrainConfig(gamma=2.0)
    assert not isinstance(info.value, ScenarioError)
    with pytest.raises(ConfigError, match="learning_rate=inf"):
        TrainConfig(learning_rate=float("inf"))
    with pytest.raises(ConfigError, match="n_epochs in config must be an integer, got True"):
        TrainConfig.from_mapping({"n_epochs": True})
    with pytest.raises(ConfigError, match="ent_coef in config must be a number, got False"):
        TrainConfig.from_mapping({"ent_coef": False})
    for bad, why in ((float("nan"), "finite"), (float("inf"), "finite"), (-1.0, ">= 0.0"),
                     (True, "a number")):  # fmt: skip
        with pytest.raises(ValueError, match=f"w2 must be {why}, got"):
            PaperParams(w2=bad)
        with pytest.raises(ValueError, match=f"move_fraction must be {why}, got"):
            GreedyParams(move_fraction=bad)


def test_heuristic_config_files_are_checked(tmp_path):
    path = tmp_path / "h.yaml"
    for text, match in (
        ("paper: {w2: .nan}\n", r"paper\.w2 must be finite, got nan"),
        ("paper: {w1: .inf}\n", r"paper\.w1 must be finite, got inf"),
        ("paper: {delta: 1.5}\n", r"paper\.delta must be <= 1\.0, got 1\.5"),
        ("paper: [1]\n", r"paper in heuristics config .* must be a mapping"),
        ("paper: {w9: 1}\n", r"unknown key paper\.w9"),
        ("greedy: {}\n", r"has no section 'paper'"),
    ):
        path.write_text(text)
        with pytest.raises(ConfigError, match=match):
            load_params("paper", PaperParams, path)
    path.write_bytes(b"\xff")
    with pytest.raises(ConfigError, match="cannot read heuristics config"):
        load_params("paper", PaperParams, path)


def test_fusion_files_accept_only_finite_weights(tmp_path):
    path = tmp_path / "w.json"
    for weights in ([float("inf"), 0.0], [], [[0.5, 0.5]], [-0.5, 1.5]):
        path.write_text(json.dumps({"weights": weights}))
        with pytest.raises(ValueError, match="must be finite, >= 0 and sum to 1"):
            load_fusion_weights(path)
    path.write_text(json.dumps({"weights": [0.25, 0.75]}))
    assert load_fusion_weights(path) == [0.25, 0.75]


def test_cli_details(capsys):
    """Issue 31 #18: a sweep value in exponent notation is a number; --compare is checked."""
    rc = evaluate_cli.main(
        ["sweep", "--scenario", "tiny", "--param", "budget", "--values", "1e12"]
        + ["--policies", "random", "--episodes", "1", "--out", "unused"]
    )
    _one_line(capsys, rc, "budget 1000000000000.0 allows")  # the model's limit, not the parse
    _one_line(capsys, train_cli.main(["fusion", "--compare", "-1"]), "--compare must be >= 0")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--seed", "-1"], "seed must be >= 0 (episodes seed, seed + 1, ...), got -1"),
        (["--study_seed", "-3"], "study_seed must be in [0, 2**32), got -3"),
        (["--out", "{d}/adir"], "--out {d}/adir must be a file path in a writable directory"),
        (["--out", "{d}/afile/t.json"], "--out {d}/afile/t.json must be a file path in"),
    ],
)
def test_tune_errors_come_before_any_trial(files, capsys, args, message):
    """Issue 31 #10: found before the layouts' tables are built or a trial runs (the
    default scenario, office_procgen, would build every layout's tables first)."""
    argv = ["tune", "--policy", "greedy", "--trials", "1", *[a.format(d=files) for a in args]]
    _one_line(capsys, train_cli.main(argv), message.format(d=files))
