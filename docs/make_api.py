"""docs/api.md, the API reference: every public module's names (its ``__all__``) with their
signatures and the first line of their docstrings, read from the code itself.

    python docs/make_api.py          # write docs/api.md
    python docs/make_api.py check    # exit 1 if docs/api.md is not what the code gives
"""

from __future__ import annotations

import importlib
import inspect
import re
import sys
import warnings
from pathlib import Path

OUT = Path(__file__).with_name("api.md")
PACKAGES = {
    "cosearch": "the domain model (numpy and scipy only)",
    "cosearch.envs": "the PettingZoo environments and their adapters",
    "cosearch.agents": "policies, evaluation, training",
    "cosearch.integrations": "other RL libraries (their extras installed)",
}


def _modules() -> list[str]:
    names = []
    for package in PACKAGES:
        mod = importlib.import_module(package)
        names.append(package)
        for path in sorted(Path(mod.__file__).parent.glob("*.py")):
            if not path.stem.startswith("_"):
                names.append(f"{package}.{path.stem}")
    return names


def _first_line(obj: object) -> str:
    doc = inspect.getdoc(obj) or ""
    return " ".join(doc.split("\n\n")[0].split())


def _signature(obj: object) -> str:
    try:
        sig = str(inspect.signature(obj))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return ""
    # reprs with addresses change per process: keep such a parameter's name only
    sig = re.sub(r"=<[^>]*at 0x[0-9a-f]+>", "=...", sig)
    # annotations as written, not as strings or ForwardRefs
    sig = re.sub(r"ForwardRef\('([^']*)'\)", r"\1", sig)
    return re.sub(r"(: |-> )'([^']*)'", r"\1\2", sig)


def render() -> str:
    lines = [
        "# API reference",
        "",
        "Generated from the code by `python docs/make_api.py` (tests/test_readme.py checks it is",
        "current): each public module, the names of its `__all__` with their signatures and the",
        "first line of their docstrings. The docstrings hold the rest.",
        "",
    ]
    for name in _modules():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mod = importlib.import_module(name)
        public = getattr(mod, "__all__", None)
        if not public:
            continue
        package = PACKAGES.get(name)
        lines += [f"## `{name}`" + (f": {package}" if package else ""), ""]
        summary = _first_line(mod)
        if summary:
            lines += [summary, ""]
        for attr in public:
            obj = getattr(mod, attr)
            if inspect.isclass(obj) or inspect.isfunction(obj):
                kind = "class " if inspect.isclass(obj) else ""
                text = _first_line(obj)
                lines.append(f"- {kind}`{attr}{_signature(obj)}`" + (f": {text}" if text else ""))
            else:
                lines.append(f"- `{attr}`: a constant ({type(obj).__name__})")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    text = render()
    if argv[1:] == ["check"]:
        if not OUT.is_file() or OUT.read_text() != text:
            print(f"{OUT} is out of date: run python docs/make_api.py", file=sys.stderr)
            return 1
        return 0
    if argv[1:]:
        print(f"usage: python docs/make_api.py [check], got {argv[1:]}", file=sys.stderr)
        return 2
    OUT.write_text(text)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
