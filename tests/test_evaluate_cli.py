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
        (["--override", "{a: [}"], "error: "),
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
