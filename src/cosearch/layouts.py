"""Procedural layouts: a scenario family whose episodes draw their region from seeded random
offices, with disjoint train and test sets (the scenario key ``layouts``).

Layout i of a split is ``random_office_layout`` drawn from the stream (seed, split, i), so a
layout is named by its index for good and no test layout is a train layout. Each layout is
a :class:`SearchModel` of its own (built on first use); their look tables go to the disk
cache like any model's (``COSEARCH_CACHE``), and :meth:`LayoutSet.build_tables` builds them
all ahead, in several processes.
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context

import numpy as np

from cosearch._checks import as_index
from cosearch.model import SearchModel, require_same_tables
from cosearch.region import random_office_layout
from cosearch.scenario import SPLITS, Scenario, ScenarioError

__all__ = ["LayoutSet", "layout_scenario", "search_models"]


def layout_scenario(scenario: Scenario, index: int) -> Scenario:
    """The concrete scenario of layout ``index`` of a layout family (its own region)."""
    spec = scenario.layouts
    if spec is None:
        raise ValueError(f"scenario {scenario.name!r} has no layouts")
    if not 0 <= index < spec.count:
        raise ValueError(f"layout index must lie in [0, {spec.count}), got {index!r}")
    rng = np.random.default_rng([spec.seed, SPLITS.index(spec.split), index])
    region = random_office_layout(
        rng,
        scenario.region.size,
        scenario.region.cell_size,
        spec.rooms,
        spec.tables_per_room,
        spec.shelves_per_room,
    )
    return dataclasses.replace(
        scenario, name=f"{scenario.name}/{spec.split}_{index}", region=region, layouts=None
    )


class LayoutSet:
    """The models of a layout family, built on first use and shared by the envs given it.

    All layouts share the scenario's grid, camera and team, so every env space is the same
    across them; only the walls, furniture, viewpoints and look tables differ.
    """

    def __init__(self, scenario: Scenario) -> None:
        if scenario.layouts is None:
            raise ValueError(f"scenario {scenario.name!r} has no layouts")
        self.scenario = scenario
        self._models: list[SearchModel | None] = [None] * scenario.layouts.count
        self._parent: LayoutSet | None = None

    def variant(self, scenario: Scenario) -> LayoutSet:
        """The layout set of ``scenario``, which may differ from this set's only where
        :meth:`SearchModel.variant` allows: its layouts share this set's regions and look
        tables (built on first use, here or in the variant)."""
        require_same_tables(scenario, self.scenario, "LayoutSet")
        out = LayoutSet(scenario)
        out._parent = self._parent or self
        return out

    def __len__(self) -> int:
        return len(self._models)

    @property
    def m(self) -> int:
        """Team size (the same for every layout)."""
        return self.scenario.agents.count

    def model(self, index: int) -> SearchModel:
        """The model of layout ``index`` (built now if it was not)."""
        model = self._models[as_index(index, len(self._models), "layout index")]
        if model is None and self._parent is not None:
            base = self._parent.model(index)
            own = dataclasses.replace(
                self.scenario, name=base.scenario.name, region=base.scenario.region, layouts=None
            )
            model = self._models[index] = base.variant(own)
        if model is None:
            try:
                model = SearchModel(layout_scenario(self.scenario, index))
            except ScenarioError as exc:  # a draw the generator cannot serve, named
                raise ScenarioError(f"layout {index} of {self.scenario.name}: {exc}") from None
            self._models[index] = model
        return model

    def build_tables(self, workers: int | None = None) -> float:
        """Build every look table of every layout into the disk cache (``workers``
        processes, default up to 2); later models read them from there. With a warm cache
        this only reads them (64 office layouts: ~5 s). Returns the wall time (s)."""
        t0 = time.perf_counter()
        workers = min(2, os.cpu_count() or 1) if workers is None else workers
        indices = range(len(self))
        if workers <= 1:
            for k in indices:
                _build_tables(self.scenario, k)
            return time.perf_counter() - t0
        try:  # spawn, not fork: the caller may hold torch's or numba's threads
            with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
                list(pool.map(_build_tables, [self.scenario] * len(self), indices))
        except BrokenProcessPool:
            # a spawned worker re-imports __main__, which fails for code read from stdin or
            # a script without an ``if __name__ == "__main__"`` guard: build here instead
            warnings.warn(
                "worker processes failed to start; building the tables in this process",
                RuntimeWarning,
                stacklevel=2,
            )
            for k in indices:
                _build_tables(self.scenario, k)
        return time.perf_counter() - t0


def _build_tables(scenario: Scenario, index: int) -> None:
    SearchModel(layout_scenario(scenario, index)).detection.sensed_matrix  # noqa: B018


def search_models(scenario: Scenario) -> SearchModel | LayoutSet:
    """What an env is built on: the scenario's model, or its layout set."""
    return SearchModel(scenario) if scenario.layouts is None else LayoutSet(scenario)
