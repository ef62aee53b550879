"""SearchModel: one scenario's region, sensing, costs and distributions, built once."""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import numpy as np

from cosearch.cost import CostModel
from cosearch.detection import CACHE_BYTES, DetectionModel, Recognizer
from cosearch.distributions import (
    misleading_picks,
    misleading_rows,
    prior_rows,
    surface_cells,
    true_distribution,
)
from cosearch.region import Region, build_region
from cosearch.scenario import (
    AgentsSpec,
    CommunicationSpec,
    PriorSpec,
    RecognizerSpec,
    Scenario,
    ScenarioError,
)
from cosearch.sensing import AnalyticDetection, StandardDetection, TableDetection

__all__ = ["Episode", "SearchModel", "require_same_tables", "team_free"]


@dataclass(frozen=True)
class Episode:
    """What one seeded search draws: each agent's prior, start viewpoint and the target cell
    (index n = outside the region)."""

    priors: np.ndarray  # (m, n + 1)
    starts: np.ndarray  # (m,) viewpoint indices
    target: int


class SearchModel:
    """The domain model of a scenario: everything the env and the policies share."""

    def __init__(self, scenario: Scenario, cache_bytes: int = CACHE_BYTES) -> None:
        if scenario.layouts is not None:
            raise ValueError(
                f"scenario {scenario.name!r} is a layout family: build it with "
                "cosearch.layouts.LayoutSet (or search_models), one model per layout"
            )
        self.region: Region = build_region(scenario.region, scenario.robot)
        cam = scenario.camera
        recognizers = tuple(self._recognizer(scenario, r) for r in scenario.recognizers)
        self.surface_weights = dict(scenario.target.surface_weights)
        self.surface = surface_cells(self.region, self.surface_weights)
        if not self.surface.any():
            raise ScenarioError(
                f"target.surface_weights {self.surface_weights} leave no cell where the target "
                "can rest (the weighted floor or furniture tops are all covered or weighted 0)"
            )
        # every distribution the model draws (truth, priors) lives on the resting cells, so
        # Bayes updates need only those cells of each detection row
        self.support = self.surface > 0
        self.detection = DetectionModel(
            self.region,
            cam.pans,
            cam.tilts,
            cam.zooms,
            cam.reference_zoom,
            recognizers,
            cache_bytes=cache_bytes,
            support=self.support,
        )
        self.truth = true_distribution(self.region, self.surface_weights, scenario.target.p_out)
        # Priors and truth live on the surface cells (plus c_out): sample on that support.
        self._support = np.append(np.flatnonzero(self.surface), self.n)
        self._support_centres = self.region.cell_centres()[self._support[:-1]]
        self._support_xyz = np.ascontiguousarray(self._support_centres.T)
        self._truth_support = self.truth[self._support]
        t = self._truth_support[:-1]
        self._truth_cells = t / max(t.sum(), 1e-300)  # make_prior's normalised truth
        self._truth_cdf = np.cumsum(self._truth_support)
        self._set_team(scenario)

    def _set_team(self, scenario: Scenario) -> None:
        """What depends on the team, its speeds and the budget (see :meth:`variant`)."""
        self.scenario = scenario
        cam = scenario.camera
        # t(f) at robot.speed; ``costs[i]`` is agent i's (a heterogeneous team's speeds)
        self.cost = CostModel(self.detection, cam, scenario.robot.speed)
        by_speed = {scenario.robot.speed: self.cost}
        speeds = scenario.agents.speeds or (scenario.robot.speed,) * scenario.agents.count
        for s in speeds:
            if s not in by_speed:
                by_speed[s] = CostModel(self.detection, cam, s)
        self.costs = tuple(by_speed[s] for s in speeds)
        starts = scenario.agents.starts
        self.fixed_starts = None
        if starts is not None:
            self.fixed_starts = np.array([self._start(i, xy) for i, xy in enumerate(starts)])

    def variant(self, scenario: Scenario) -> SearchModel:
        """The model of ``scenario``, which may differ from this model's only in what
        :func:`team_free` clears (the team, the robots' speed, the budget, the channel, the
        repeat rule, the name): it shares this model's region, look tables and
        distributions, so a family of such variants costs one model's memory."""
        require_same_tables(scenario, self.scenario, "SearchModel")
        out = copy.copy(self)
        out._set_team(scenario)
        return out

    @staticmethod
    def _recognizer(scenario: Scenario, spec: RecognizerSpec) -> Recognizer:
        w0, h0 = scenario.camera.reference_zoom
        b0: StandardDetection
        if spec.kind == "analytic":
            b0 = AnalyticDetection(spec.peak, spec.near, spec.far, w0, h0, spec.border_falloff)
        else:
            try:
                b0 = TableDetection.load(scenario.table_path(spec))
            except ValueError as exc:
                raise ScenarioError(f"recognizers {spec.name!r}: {exc}") from None
        return Recognizer(spec.name, spec.time, b0, spec.effective_fraction)

    def _start(self, i: int, xy: tuple[float, float]) -> int:
        cs = self.region.cell_size
        iy, ix = int(xy[1] // cs), int(xy[0] // cs)
        ny, nx = self.region.navigable.shape
        if not (0 <= iy < ny and 0 <= ix < nx and self.region.navigable[iy, ix]):
            raise ScenarioError(
                f"agents.starts[{i}] {list(xy)} is not on free floor (inside a wall, furniture "
                "or outside the region)"
            )
        return self.region.nearest_viewpoint(*xy)

    @property
    def m(self) -> int:
        """Team size m."""
        return self.scenario.agents.count

    @property
    def n(self) -> int:
        """Number of cells n."""
        return self.region.n

    def sample_episode(self, rng: np.random.Generator) -> Episode:
        """Priors of the stated reliabilities, start viewpoints and the hidden target."""
        specs = self.scenario.agents.priors
        # every agent's draw first, in agent order (the draws misleading_weights makes),
        # then all the priors in one pass: the same values as one make_prior per agent
        picks = np.stack([misleading_picks(self._support_centres, rng) for _ in specs])
        wrong = misleading_rows(self._support_xyz, picks)
        priors = np.zeros((self.m, self.n + 1))
        priors[:, self._support] = prior_rows(
            self._truth_cells, wrong, [p.reliability for p in specs], [p.p_out for p in specs]
        )
        if self.fixed_starts is not None:
            starts = self.fixed_starts.copy()
        else:
            n_vp = len(self.region.viewpoints)
            starts = rng.choice(n_vp, size=self.m, replace=n_vp < self.m)
        # inverse-CDF draw: rng.choice(p=...) re-validates p, ~20x slower
        k = int(self._truth_cdf.searchsorted(rng.random() * self._truth_cdf[-1], side="right"))
        target = int(self._support[min(k, self._support.size - 1)])
        return Episode(priors, starts, target)


def team_free(scenario: Scenario) -> Scenario:
    """``scenario`` with the parts :meth:`SearchModel.variant` may change set to fixed
    values: two scenarios equal under it share every table."""
    return dataclasses.replace(
        scenario,
        name="",
        agents=AgentsSpec(1, (PriorSpec(1.0, 0.0),), None),
        budget=1.0,
        robot=dataclasses.replace(scenario.robot, speed=1.0),
        communication=CommunicationSpec(),
        repeat_looks=None,
    )


def require_same_tables(scenario: Scenario, base: Scenario, what: str) -> None:
    """A ValueError unless ``scenario`` and ``base`` are equal under :func:`team_free`
    (``what``: the kind of object to build instead, named in the message)."""
    if team_free(scenario) != team_free(base):
        raise ValueError(
            f"scenario {scenario.name!r} differs from {base.name!r} in more than agents, "
            f"robot.speed, budget, communication and repeat_looks: build its own {what}"
        )
