"""The Python examples of the README and of docs/ run as written."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_python_blocks_run(path):
    blocks = re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)
    for code in blocks:
        exec(compile(code, str(path.relative_to(ROOT)), "exec"), {})


def test_the_readme_and_the_docs_hold_examples():
    counts = {p.name: len(re.findall(r"```python\n", p.read_text())) for p in DOCS}
    assert counts["README.md"] >= 1 and counts["integrations.md"] >= 1 and counts["usage.md"] >= 1


def test_the_readme_is_a_front_door_with_working_links():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    for link in re.findall(r"\]\(([^)#]+)\)", text):
        if not link.startswith("http"):
            assert (ROOT / link).exists(), link


def test_the_api_reference_is_what_the_code_gives():
    """docs/api.md is docs/make_api.py's rendering of the code as it is now."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, str(ROOT / "docs" / "make_api.py"), "check"],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr[-2000:]
