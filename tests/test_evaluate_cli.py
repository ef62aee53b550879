"""evaluate.py: one-line errors for bad arguments, and the files it writes."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(*args):
    return subprocess.run(
        [sys.executable, str(ROOT / "evaluate.py"), *args], capture_output=True, text=True
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policies", "greedy,bogus"], "error: unknown policy 'bogus'"),
        (["--episodes", "0"], "error: --episodes must be > 0, got 0"),
        (["--scenario", "nowhere"], "error: unknown scenario 'nowhere'"),
        (["--policies", "greedy", "--baseline", "paper"], "error: --baseline 'paper' is not in"),
        (["--override", "[1, 2]"], "error: --override must be a YAML mapping"),
        (["--override", "{communication: {loss: 2}}"], "error: communication.loss must be <= 1"),
        (["--override", "{a: [}"], "error: --override is not YAML"),
        # parsed as scenario files are: bounded depth, not a RecursionError
        (["--override", "{a: " * 5000 + "1" + "}" * 5000], "error: --override: line 1: nests"),
        (["--env", "v0", "--override", "{communication: {loss: 0.5}}"], "error: object_search_v0"),
    ],
)
def test_bad_arguments_exit_with_one_line(args, message):
    out = run(*args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), out.stderr


def test_writes_csv_json_png(tmp_path):
    out = run(
        "--scenario", "tiny", "--policies", "random,greedy", "--episodes", "4",
        "--out", str(tmp_path), "--baseline", "random",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "paired differences" in out.stdout and "greedy" in out.stdout
    data = json.loads((tmp_path / "results.json").read_text())
    assert set(data["summary"]) == {"random", "greedy"}
    assert "greedy" in data["paired_differences"]["random"]
    rows = (tmp_path / "results.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 8
    assert (tmp_path / "detection_curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sweep_writes_csv_and_png_and_refuses_bad_values(tmp_path):
    out = run(
        "sweep", "--param", "loss", "--values", "0,1", "--scenario", "tiny",
        "--policies", "greedy,independent", "--episodes", "3", "--out", str(tmp_path),
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    rows = (tmp_path / "sweep.csv").read_text().strip().splitlines()
    assert rows[0] == "loss,policy,metric,mean,ci_low,ci_high"
    assert len(rows) == 1 + 2 * 2 * 4  # values x policies x (j, success, time, expected)
    by = {tuple(r.split(",")[:3]): float(r.split(",")[3]) for r in rows[1:]}
    # with every message lost greedy is independent, with none it is not
    assert by[("1", "greedy", "j")] == by[("1", "independent", "j")]
    assert (tmp_path / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for args, message in (
        (["--values", "0,x"], "error: --values must be non-negative numbers"),
        (["--values", "0,2"], "error: communication.loss must be <= 1"),
        (["--values", "1.5", "--param", "agents"], "error: --values of agents must be integers"),
    ):
        bad = run("sweep", "--scenario", "tiny", "--out", str(tmp_path), "--param", "loss", *args)
        assert bad.returncode == 2 and bad.stderr.strip().startswith(message), bad.stderr
    agents = run(
        "sweep", "--param", "agents", "--values", "1,3", "--scenario", "tiny",
        "--policies", "paper", "--episodes", "2", "--out", str(tmp_path / "m"),
    )  # fmt: skip
    assert agents.returncode == 0, agents.stderr


def test_the_default_table_fits_a_terminal(capsys, monkeypatch):
    """Issue 32: the default evaluation table was about 180 columns; J, success and time fit
    in 120, and --wide shows every metric."""
    import evaluate as evaluate_cli

    monkeypatch.setenv("COLUMNS", "300")  # let rich draw at its natural width
    argv = ["--scenario", "tiny", "--episodes", "2", "--policies", "random,greedy"]
    argv += ["--baseline", "random"]
    assert evaluate_cli.main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    assert max(len(line) for line in lines) <= 120, max(len(line) for line in lines)
    assert evaluate_cli.main([*argv, "--wide"]) == 0
    wide = capsys.readouterr().out
    assert "redundant" in wide and "messages" in wide and max(map(len, wide.splitlines())) > 120
