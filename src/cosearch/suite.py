"""The shipped suites of named scenarios, each entry a shipped scenario with overrides,
loaded and validated like any scenario: ``ood`` (configs/suite.yaml), the
out-of-distribution suite of the headline, and ``traps`` (configs/suite_traps.yaml),
scenarios built so that the one-step rules fail."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosearch.scenario import Scenario, ScenarioError, configs_dir, load_scenario, read_yaml

__all__ = ["SUITES", "SuiteEntry", "load_suite", "suite_path"]

SUITES = {"ood": "suite.yaml", "traps": "suite_traps.yaml"}  # shipped name -> file


@dataclass(frozen=True)
class SuiteEntry:
    """One scenario of the suite: ``scenario`` (a shipped name) with ``override`` merged in."""

    name: str
    scenario: str
    override: dict[str, Any]
    about: str

    def load(self) -> Scenario:
        """The validated scenario (an error names the entry)."""
        try:
            return load_scenario(self.scenario, **self.override)
        except ScenarioError as exc:
            raise ScenarioError(f"suite entry {self.name!r}: {exc}") from None


def suite_path(name: str = "ood") -> Path:
    """The file of the shipped suite ``name`` (one of :data:`SUITES`)."""
    if name not in SUITES:
        raise ScenarioError(f"unknown suite {name!r}; shipped: {list(SUITES)} (or a file path)")
    return configs_dir() / SUITES[name]


def load_suite(path: str | Path | None = None) -> dict[str, SuiteEntry]:
    """The entries by name, in file order, of a suite: a shipped name (:data:`SUITES`;
    None: ``ood``) or a path to a .yaml file. A malformed entry is a ScenarioError naming
    it and the file (its scenario is checked on :meth:`SuiteEntry.load`)."""
    if path is None or (isinstance(path, str) and Path(path).suffix not in (".yaml", ".yml")):
        path = suite_path(path or "ood")  # a name: one of SUITES, or an error naming them
    path = Path(path)
    data = read_yaml(path, "suite file")
    if not isinstance(data, dict) or not data:
        raise ScenarioError(f"suite file {path} must be a non-empty mapping of entries")
    entries = {}
    for name, raw in data.items():
        if not isinstance(raw, dict) or set(raw) - {"scenario", "override", "about"}:
            extra = (
                sorted(set(raw) - {"scenario", "override", "about"})
                if isinstance(raw, dict)
                else raw
            )
            raise ScenarioError(
                f"suite entry {name!r} in {path} must be a mapping of scenario, override, "
                f"about; got {extra!r}"
            )
        scenario, override = raw.get("scenario"), raw.get("override") or {}
        if not isinstance(scenario, str) or not isinstance(override, dict):
            raise ScenarioError(
                f"suite entry {name!r} in {path} needs a scenario name and an override "
                f"mapping, got scenario={scenario!r}, override={override!r}"
            )
        entries[str(name)] = SuiteEntry(str(name), scenario, override, str(raw.get("about", "")))
    return entries
