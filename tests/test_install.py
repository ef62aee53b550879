"""The wheel installs into a fresh venv outside the repo and serves shipped scenarios by name."""

import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_wheel_installs_and_imports_outside_repo(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(dist),
            str(ROOT),
        ],
        check=True,
    )
    wheel = next(dist.glob("cosearch-*.whl"))
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", str(wheel)], check=True)
    code = (
        "import cosearch, cosearch.envs, cosearch.agents, pathlib;"
        "s = cosearch.load_scenario('office');"
        "assert 'site-packages' in cosearch.__file__, cosearch.__file__;"
        "print(s.name, cosearch.SearchModel(cosearch.load_scenario('tiny')).n)"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [str(py), "-c", code], cwd=tmp_path, env=env, check=True, capture_output=True, text=True
    )
    assert out.stdout.split() == ["office", "72"]
