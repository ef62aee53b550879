"""The wheel installs into a fresh venv outside the repo and serves shipped scenarios by name."""

import os
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def pip(py: Path | str, *args: str) -> None:
    """``py -m pip args``; a failure fails the test with pip's own last words (its stderr
    without the warnings about this machine's absent local indexes), not a traceback of
    subprocess.run that hides them."""
    out = subprocess.run([str(py), "-m", "pip", *args], capture_output=True, text=True)
    if out.returncode:
        lines = [ln for ln in out.stderr.splitlines() if "is ignored: it is neither" not in ln]
        tail = "\n".join(lines[-25:])
        pytest.fail(f"pip {' '.join(args)} exited {out.returncode}:\n{tail}", pytrace=False)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    dist = tmp_path_factory.mktemp("dist")
    pip(
        sys.executable,
        "wheel",
        "-q",
        "--no-deps",
        "--no-build-isolation",
        "-w",
        str(dist),
        str(ROOT),
    )
    return next(dist.glob("cosearch-*.whl"))


def fresh_venv(path: Path, *requirements: str, over_this_venv: bool = False) -> Path:
    """A new venv with ``requirements``. With ``over_this_venv``, the running venv's
    site-packages come after the new venv's own: pip installs only what they lack or pin
    differently (never touching the running venv), so torch is not unpacked again."""
    venv.create(path, with_pip=True)
    py = path / "bin" / "python"
    if over_this_venv:
        own = subprocess.run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        Path(own, "_running_venv.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    pip(py, "install", "-q", *requirements)
    return py


def run_recipe(py: Path, recipe: str, cwd: Path, *args: str) -> dict:
    """Run tests/recipes/``recipe`` with the venv's python outside the repository; the JSON
    figures it prints last."""
    import json

    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    path = ROOT / "tests" / "recipes" / recipe
    out = subprocess.run(
        [str(py), str(path), *args], cwd=cwd, env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_outside(py: Path, code: str, cwd: Path) -> subprocess.CompletedProcess:
    """Run ``code`` with the venv's python outside the repository (no PYTHONPATH), so only
    the installed package can be imported."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([str(py), "-c", code], cwd=cwd, env=env, capture_output=True, text=True)


@pytest.mark.slow
def test_wheel_installs_and_imports_outside_repo(tmp_path, wheel):
    py = fresh_venv(tmp_path / "venv", str(wheel))
    code = (
        "import cosearch, cosearch.envs, cosearch.agents, pathlib;"
        "s = cosearch.load_scenario('office');"
        "assert 'site-packages' in cosearch.__file__, cosearch.__file__;"
        "print(s.name, cosearch.SearchModel(cosearch.load_scenario('tiny')).n)"
    )
    out = run_outside(py, code, tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["office", "72"]


@pytest.mark.slow
def test_the_pettingzoo_floor_runs_pettingzoos_tests(tmp_path, wheel):
    """pyproject allows pettingzoo>=1.24: its oldest release (no registry yet) must import
    cosearch.envs and pass PettingZoo's own tests. (1.24's AEC api_test reads
    ``observation_space["observation"]`` of any Dict space with an action mask, the
    classic-games layout: it runs on ``observation_layout="observation"``.)"""
    py = fresh_venv(tmp_path / "venv", str(wheel), "pettingzoo==1.24.3")
    code = (
        "import warnings; warnings.simplefilter('ignore');"
        "import pettingzoo; from pettingzoo import test as t;"
        "from cosearch.envs import object_search_v0 as v0, object_search_v1 as v1;"
        "t.parallel_api_test(v1.parallel_env('tiny'), num_cycles=100);"
        "t.parallel_api_test(v0.parallel_env('tiny'), num_cycles=100);"
        "t.parallel_seed_test(lambda: v1.parallel_env('tiny'), num_cycles=100);"
        "t.seed_test(lambda: v1.env('tiny'), num_cycles=100);"
        "t.api_test(v1.env('tiny', observation_layout='observation'), num_cycles=100);"
        "t.api_test(v0.env('tiny', observation_layout='observation'), num_cycles=100);"
        "print(pettingzoo.__version__)"
    )
    out = run_outside(py, code, tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-1] == "1.24.3"


def test_the_wheel_ships_the_layouts_and_the_pretrained_model(wheel):
    import zipfile

    names = set(zipfile.ZipFile(wheel).namelist())
    for member in (
        "cosearch/configs/scenarios/office_procgen.yaml",
        "cosearch/configs/train/office_procgen_ppo.yaml",
        "cosearch/configs/pretrained/office_procgen_ppo/model.zip",
        "cosearch/configs/pretrained/office_procgen_ppo/config.yaml",
        "cosearch/configs/pretrained/office_procgen_imitation/model.zip",
        "cosearch/configs/pretrained/office_procgen_imitation/config.yaml",
        "cosearch/layouts.py",
    ):
        assert member in names, member
    info = zipfile.ZipFile(wheel).getinfo(
        "cosearch/configs/pretrained/office_procgen_ppo/model.zip"
    )
    assert info.file_size <= 2 * 2**20  # issue 11: a shipped model of at most 2 MB


@pytest.mark.slow
def test_agilerl_ippo_recipe_in_its_own_venv(tmp_path, wheel):
    """AgileRL pins pettingzoo 1.26.1 and tensordict 0.13 (the main venv's torchrl needs
    0.15), so its recipe (tests/recipes/agilerl_ippo.py) runs in a venv of its own. AgileRL
    2.58 imports peft without depending on it, hence peft here. The venv lies over this
    one (torch 2.13.0 from here); its own pettingzoo and tensordict come first."""
    py = fresh_venv(
        tmp_path / "venv", "agilerl==2.58.0", "peft==0.21.0", str(wheel), over_this_venv=True
    )
    figures = run_recipe(py, "agilerl_ippo.py", tmp_path, "64", "2")
    assert figures["pettingzoo"] == "1.26.1"  # AgileRL's pin, not this venv's
    assert figures["loss_finite"] and figures["episodes"] >= 3
    # AgileRL's own mask handling still fails; once it works, the recipe should use masks
    assert figures["masks_fail"]
    assert figures["masked"] > 0  # unmasked, it does pick excluded actions


def test_import_of_the_envs_loads_no_heavy_module():
    """``import cosearch.envs`` stays cheap: numba and the scipy modules used only to build
    a model or by the limits load where they are used (cold start, issue 14)."""
    heavy = ("numba", "scipy.optimize", "scipy.interpolate", "scipy.ndimage", "torch")
    code = f"import sys, cosearch.envs; print([m for m in {heavy!r} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_mypy_checks_every_core_module_strictly():
    """pyproject's strict mypy section lists exactly the modules of src/cosearch, so a new
    core module cannot slip out of the strict check."""
    import tomllib

    root = Path(__file__).resolve().parents[1]
    config = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["mypy"]
    (strict,) = [o for o in config["overrides"] if o.get("disallow_untyped_defs")]
    core = {"cosearch"} | {
        f"cosearch.{p.stem}"
        for p in (root / "src" / "cosearch").glob("*.py")
        if p.stem != "__init__"
    }
    assert set(strict["module"]) == core
    assert strict["disallow_any_generics"] and strict["disallow_untyped_calls"]


@pytest.mark.slow
def test_benchmarl_mappo_recipe_in_its_own_venv(tmp_path, wheel):
    """BenchMARL 1.5.2 pins torchrl < 0.12 (the main venv's torchrl is 0.15), so its recipe
    (tests/recipes/benchmarl_mappo.py, a custom task) runs in a venv of its own, over this
    one. BenchMARL also requires torchvision, whose PyPI build does not import beside the
    CPU torch and whose matching torch is a CUDA build of several GB: it is installed with
    ``--no-deps`` (it imports neither torchvision nor av), then torchrl 0.11 and hydra-core,
    so torch stays the CPU wheel."""
    py = fresh_venv(tmp_path / "venv", "--no-deps", "benchmarl==1.5.2", over_this_venv=True)
    pip(py, "install", "-q", "torchrl>=0.10,<0.12", "hydra-core", str(wheel))
    figures = run_recipe(py, "benchmarl_mappo.py", tmp_path, "2", "200")
    assert figures["torchrl"].startswith("0.11") and figures["torch"].endswith("+cpu")
    assert figures["batches"] == 2 and figures["decisions"] == 400
    assert figures["excluded"] == 0 and figures["learned"]  # masked, and it trained
