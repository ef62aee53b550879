"""The generated tables of docs/results.md are the rendering of the committed data of their commands
(benchmarks/results.py; `make results` reruns the commands)."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("results", ROOT / "benchmarks" / "results.py")
results = importlib.util.module_from_spec(spec)
sys.modules["results"] = results  # dataclasses look their module up there
spec.loader.exec_module(results)


def test_the_tables_are_the_rendering_of_their_data():
    text = results.PAGE.read_text()
    names = [m.group(2) for m in results.BLOCK.finditer(text)]
    assert sorted(names) == sorted(t.name for t in results.TABLES)  # every table, once
    assert results.rendered_page(text) == text, "run: python benchmarks/results.py render"


def test_a_table_edited_by_hand_is_caught():
    text = results.PAGE.read_text()
    edited = text.replace("| greedy_tuned | 0.", "| greedy_tuned | 9.", 1)
    assert edited != text and results.rendered_page(edited) != edited


@pytest.mark.parametrize("run", [r for t in results.TABLES for r in t.runs], ids=lambda r: r.name)
def test_the_data_came_from_the_stated_command(run):
    path = results.DATA / run.name
    meta = json.loads((path / "command.json").read_text())
    assert meta["command"] == results.command_text(run) and meta["seconds"] > 0
    if run.sweep:
        assert (path / "sweep.csv").exists() and (path / "sweep.png").exists()
        return
    args = json.loads((path / "results.json").read_text())["meta"]
    flags = dict(zip(run.argv[::2], run.argv[1::2], strict=True))
    assert args["scenario"] == flags["--scenario"] and args["policies"] == flags["--policies"]
    assert args["episodes"] == int(flags["--episodes"]) and args["seed"] == int(flags["--seed"])
    assert args["baseline"] == flags.get("--baseline")
    assert args.get("override") == flags.get("--override")


@pytest.mark.parametrize(
    "script", [t.script for t in results.TABLES if t.script], ids=lambda s: s.name
)
def test_a_scripts_data_came_from_the_stated_command(script):
    path = results.DATA / script.name
    meta = json.loads((path / "command.json").read_text())
    assert meta["command"] == script.command() and meta["seconds"] > 0
    assert json.loads((path / script.data).read_text())  # the data it wrote


def _record():
    spec = importlib.util.spec_from_file_location("record", ROOT / "benchmarks" / "record.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_record_keeps_a_scripts_output_headed_by_its_command(tmp_path):
    script = tmp_path / "figures.py"
    script.write_text("print('1.5 steps/s')\n")
    assert _record().main([str(script), "--x"], out=tmp_path / "bench") == 0
    text = (tmp_path / "bench" / "figures.txt").read_text()
    assert text.startswith(f"$ python {script.as_posix()} --x   # ") and text.endswith(
        "1.5 steps/s\n"
    )
    script.write_text("raise SystemExit(3)\n")
    assert _record().main([str(script)], out=tmp_path / "bench") == 3
    assert (tmp_path / "bench" / "figures.txt").read_text() == text  # a failed run keeps it


def test_the_bench_outputs_are_those_make_bench_records():
    import re

    scripts = re.findall(
        r"benchmarks/record\.py (benchmarks/\w+\.py)", (ROOT / "Makefile").read_text()
    )
    assert len(scripts) >= 5
    for s in scripts:
        text = (ROOT / "docs" / "bench" / f"{Path(s).stem}.txt").read_text()
        assert text.startswith(f"$ python {s}   # "), s


def test_a_tables_data_records_the_package_versions():
    """command.json holds the versions the data was made with (only torch is pinned)."""
    versions = results.environment()
    assert set(versions) == {"python", *results.PACKAGES}
    assert versions["numpy"] == np.__version__ and versions["torch"] != "not installed"
