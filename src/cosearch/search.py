"""One team search episode: the dynamics the environment exposes, in plain numpy.

Each step every live agent executes one operation f = (move, look): it moves one lattice step
(if asked and allowed), points the camera, takes a picture and runs the recognizer; its clock
advances by t(f). An operation that does not fit in the remaining budget K is not executed and
the agent is out of time. The target is detected with probability b(c*, f). A failed operation
Bayes-updates the agent's own belief and broadcasts EV(f) and the pose to the others, who add
EV(f) to their examination maps. The team-consistent belief p0 * prod(1 - b) of the paper's
global view takes every executed operation; it is never shown to an agent.
"""

from __future__ import annotations

import heapq
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from cosearch._checks import BELIEF_TOL, as_finite, as_index
from cosearch.belief import Belief, CertainDetection
from cosearch.camera import CameraState
from cosearch.fusion import fuse_unchecked
from cosearch.knowledge import ActionValues, Knowledge, fits_budget
from cosearch.model import Episode, SearchModel
from cosearch.team import DeliveredExamination, ExaminationMaps

__all__ = ["ActionValues", "Operation", "SearchBase", "StepResult", "TeamSearch"]


class Operation(NamedTuple):
    """What one agent did in a step."""

    agent: int
    viewpoint: int
    look: int
    start: float
    end: float
    executed: bool  # False: it did not fit in the remaining budget
    invalid_move: bool  # the move was not allowed; the agent stayed and looked anyway
    detected: bool
    ev_cells: int  # |EV(f)| broadcast
    redundant_cells: int  # of those, cells a teammate had already examined


@dataclass
class StepResult:
    """What one lockstep step did: its operations and the changes of P[F] and the area."""

    operations: list[Operation]
    delta_p: float  # increase of team P[F] (all executed operations of the step)
    delta_area: float  # increase of the normalised area under P[F](t), see TeamSearch
    found_by: int | None
    found_time: float | None
    out_of_time: list[int] = field(default_factory=list)


def _probability(p: float) -> float:
    """p clipped to [0, 1]: the mass of a prior that sums to 1 up to rounding can exceed 1 by
    an ulp, which would put P[F] = 1 - mass at -2e-16 before any detection."""
    return min(1.0, max(0.0, p))


# fusion_weights that turns the fusion off: each agent starts from its own prior p(a_k, c)
OWN_PRIORS = "own"


class SearchBase:
    """What every team search holds: the common prior, each agent's belief, camera state and
    clock, and the values of its actions by what it knows. :class:`TeamSearch` (lockstep,
    v0) and :class:`cosearch.events.EventSearch` (the paper's asynchronous team, v1) add the
    dynamics."""

    exam: ExaminationMaps | DeliveredExamination  # what each agent heard; set by subclasses

    def __init__(
        self,
        model: SearchModel,
        fusion_weights: np.ndarray | str | None = None,
    ) -> None:
        self.model = model
        m = model.m
        if isinstance(fusion_weights, str) and fusion_weights != OWN_PRIORS:
            raise ValueError(
                f"fusion_weights must be m weights, None or {OWN_PRIORS!r}, got {fusion_weights!r}"
            )
        # "own": no fusion (the control of the paper's common prior); the team's own belief,
        # which only central and the team-prior J read, stays the uniform fusion
        self.own_priors = isinstance(fusion_weights, str)
        if fusion_weights is None or self.own_priors:
            fusion_weights = np.full(m, 1.0 / m)
        fusion_weights = as_finite(fusion_weights, "fusion_weights")
        if fusion_weights.shape != (m,):
            raise ValueError(
                f"fusion_weights must have one weight per agent ({m}), got {fusion_weights!r}"
            )
        if np.any(fusion_weights < 0) or abs(fusion_weights.sum() - 1.0) > BELIEF_TOL:
            raise ValueError(
                f"fusion_weights must be non-negative and sum to 1, got {fusion_weights!r}"
            )
        self.fusion_weights = fusion_weights
        self.budget = model.scenario.budget
        self._neighbours = model.region.neighbours.tolist()
        self._n_moves, self._n_looks = len(self._neighbours[0]), model.detection.n_looks
        self.episode: Episode | None = None
        # until the first reset: no episode (``_ep`` raises), nobody searching, the beliefs
        # at the true distribution, viewpoint 0
        self._start_episode(model.truth, [0] * m)
        self.live[:] = False

    # -- episode ---------------------------------------------------------------------------

    def reset(self, rng: np.random.Generator, target: int | None = None) -> None:
        """Draw priors, starts and the hidden target (``target`` fixes it: n = outside);
        each search's own dynamics start from there."""
        raise NotImplementedError

    def _reset_episode(self, rng: np.random.Generator, target: int | None) -> None:
        """Draw priors, starts and the hidden target (``target`` fixes it: n = outside)."""
        ep, p0 = self.draw_episode(rng, target)
        self.episode = ep
        self._start_episode(p0, ep.starts, trusted=True)
        if self.own_priors:  # the model's priors live on the support by construction
            cells = self.model.detection.support_cells
            self.beliefs = [Belief._trusted(prior, cells) for prior in ep.priors]

    def draw_episode(
        self, rng: np.random.Generator, target: int | None = None
    ) -> tuple[Episode, np.ndarray]:
        """The episode a reset draws from ``rng`` (``target`` fixes the target: n =
        outside) and its common prior p0 = sum_k w_k p(a_k, c), the fusion of its priors."""
        model = self.model
        ep = model.sample_episode(rng)
        if target is not None:  # cell n: outside the region
            ep = Episode(ep.priors, ep.starts, as_index(target, model.n + 1, "target"))
        # the model's priors are distributions on the support by construction; the weights
        # were checked at construction
        return ep, fuse_unchecked(ep.priors, self.fusion_weights)

    def _start_episode(
        self, p0: np.ndarray, starts: Sequence[int] | np.ndarray, trusted: bool = False
    ) -> None:
        """The state of an episode at time 0 from its common prior and start viewpoints
        (``trusted``: p0 is the fusion of the model's priors, so its checks are skipped)."""
        m = self.model.m
        self.p0 = p0
        cells = self.model.detection.support_cells
        # Belief refuses a prior with mass off the support (the rows skip those cells)
        self.team = Belief._trusted(p0, cells) if trusted else Belief(p0, cells)
        self.beliefs = [self.team.copy() for _ in range(m)]
        self.area = 0.0
        # (t, P[F(t)]) after each committed operation: the detection-probability curve
        self.curve: list[tuple[float, float]] = []
        # (end, cells, b) of every executed operation
        self.log: list[tuple[float, np.ndarray, np.ndarray]] = []
        self.states = [CameraState(int(v), 0, 0, 0) for v in starts]
        self.clocks = np.zeros(m)
        self.live = np.ones(m, dtype=bool)
        self.found_by: int | None = None
        self.found_time: float | None = None
        self.messages = 0

    @property
    def _ep(self) -> Episode:
        """The current episode (a RuntimeError before the first reset)."""
        if self.episode is None:
            raise RuntimeError(f"{type(self).__name__}: call reset() first")
        return self.episode

    @property
    def target(self) -> int:
        """The hidden target cell (n: outside the region)."""
        return self._ep.target

    @property
    def team_detection_probability(self) -> float:
        """Team P[F] of all executed operations, formula (4) (the probability that the
        team found the target, on its common prior; P(f) of one action is
        :meth:`Belief.detection_probability`)."""
        return _probability(1.0 - self.team.mass)

    @property
    def detection_probability(self) -> float:
        """Deprecated name of :attr:`team_detection_probability`."""
        warnings.warn(
            "detection_probability of a search is team_detection_probability (P[F]); "
            "the old name will go",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.team_detection_probability

    def valid_moves(self, agent: int) -> np.ndarray:
        """Which of the len(MOVES) moves are allowed from the agent's viewpoint (0 always)."""
        return self.model.region.neighbours[self.states[agent].viewpoint] >= 0

    def _timed_operation(self, agent: int, move: int, look: int) -> tuple[int, bool, float, float]:
        """(destination viewpoint, invalid move, start, end) of ``agent`` taking (move, look)
        from its state: an invalid move stays where it is and still looks."""
        state = self.states[agent]
        vp = self._neighbours[state.viewpoint][move]
        invalid = vp < 0
        if invalid:
            vp = state.viewpoint
        start = float(self.clocks[agent])
        return vp, invalid, start, start + self.model.costs[agent].action_time(state, vp, look)

    def known_repeats(self, agent: int) -> np.ndarray | None:
        """(len(MOVES), n_looks) bool: actions the agent knows repeat an operation of the
        team, or None where repeats are independent trials."""
        return None

    def mate_viewpoints(self, agent: int) -> np.ndarray:
        """The viewpoints where ``agent`` believes its teammates are (index order)."""
        raise NotImplementedError

    def knowledge(self, agent: int) -> Knowledge:
        """What ``agent`` knows now: its belief, the broadcasts delivered to it, its clock."""
        cells = self.model.detection.support_cells
        exam = self.exam
        examined = exam.others(agent) if cells is None else exam._others_at(agent, cells)
        return Knowledge(
            self.model,
            agent,
            self.states[agent],
            self.budget - float(self.clocks[agent]),
            self.mate_viewpoints(agent),
            examined=lambda: exam.others(agent),
            support_belief=self.beliefs[agent].position_probabilities(),
            support_examined=examined,
        )

    def action_values(self, agent: int) -> ActionValues:
        """P(f), t(f) and feasibility of every action of ``agent`` by what it knows."""
        return self.knowledge(agent).action_values(self.known_repeats(agent))

    def expected_score(self) -> float:
        """sum_k q_k (1 - t_k / K) over the operations that count (completed by the
        detection, in completion order), q_k = Pr(f_k detects | f_1 ... f_(k-1) failed)
        under the scenario's true distribution. Its expectation over episodes is the
        search objective J = E[1 - min(T, K) / K] (T the detection time)."""
        belief = Belief(self.model.truth, self.model.detection.support_cells)
        stop = np.inf if self.found_time is None else self.found_time
        total = 0.0
        for end, idx, val in sorted(self.log, key=lambda op: op[0]):
            if end > stop:
                break
            q = min(1.0, belief.detection_probability(idx, val))
            total += q * (1.0 - end / self.budget)
            if q >= 1.0:  # certain: no later operation is reached
                break
            if end < stop:
                belief.update(idx, val)
        return total

    def true_detection(self) -> tuple[float, float]:
        """(P[F], normalised area under P[F](t)) of the executed operations under the
        scenario's true distribution rather than the team's prior: the measure that compares
        teams with different priors (fusion weights)."""
        belief = Belief(self.model.truth, self.model.detection.support_cells)
        area = 0.0
        for end, idx, val in sorted(self.log, key=lambda op: op[0]):
            mass = belief.mass
            if belief.detection_probability(idx, val) >= 1.0:  # certain: all mass left
                return 1.0, area + mass * (1.0 - end / self.budget)
            area += belief.update(idx, val) * mass * (1.0 - end / self.budget)
        return 1.0 - belief.mass, area


class TeamSearch(SearchBase):
    """The lockstep team search of object_search_v0 and its step function.

    The area under the detection-probability curve, A = (1/K) int_0^K P[F(t)] dt with F(t)
    the operations completed by time t, is accumulated exactly: an operation is committed in
    order of completion time once no live agent can still complete one earlier (its clock
    has passed it), so sum_f dP_f (1 - t_f / K) over committed operations telescopes to A.
    """

    exam: ExaminationMaps  # every broadcast reaches every teammate at once

    def __init__(self, model: SearchModel, fusion_weights: np.ndarray | None = None) -> None:
        self.exam = ExaminationMaps(model.m, model.n)
        super().__init__(model, fusion_weights)
        self._start_lockstep()

    def examined_by_team(self) -> np.ndarray:
        """How often each cell was in a broadcast EV(f) (all agents)."""
        return self.exam.total.copy()

    def reset(self, rng: np.random.Generator, target: int | None = None) -> None:
        """Draw priors, starts and the hidden target (``target`` fixes it: n = outside)."""
        self._reset_episode(rng, target)
        self._start_lockstep()

    def _start_lockstep(self) -> None:
        """The lockstep dynamics' own state at time 0 (after the common one)."""
        self._area_belief = self.team.copy()
        self._certain = False  # a look detected the target with certainty (P[F] = 1)
        # (end, seq, cells, b, 1 - b) of executed operations not yet in the area
        self._pending: list[tuple[float, int, np.ndarray, np.ndarray, np.ndarray]] = []
        self._seq = 0
        self.exam.reset()
        # teammates' last broadcast positions; the starts are announced at reset
        self.broadcast_viewpoints = np.array([s.viewpoint for s in self.states], dtype=np.int64)

    @property
    def team_detection_probability(self) -> float:
        """Team P[F] of all executed operations, formula (4)."""
        return 1.0 if self._certain else _probability(1.0 - self.team.mass)

    def mate_viewpoints(self, agent: int) -> np.ndarray:
        """The viewpoints of the teammates' last broadcasts (index order)."""
        return np.delete(self.broadcast_viewpoints, agent)

    # -- dynamics --------------------------------------------------------------------------

    def step(self, ops: dict[int, tuple[int, int]], rng: np.random.Generator) -> StepResult:
        """Execute ``{agent: (move, look)}`` for live agents; see the module docstring."""
        det, exam, team = self.model.detection, self.exam, self.team
        target, n, budget = self._ep.target, self.model.n, self.budget
        before = team.mass
        done: list[Operation] = []
        out_of_time = []
        found: list[tuple[float, int]] = []
        for i in sorted(ops):
            move, look = ops[i]
            # numpy would wrap a negative index to the last move or look silently
            as_index(i, self.model.m, "agent")
            as_index(move, self._n_moves, f"move of agent {i}")
            as_index(look, self._n_looks, f"look of agent {i}")
            if not self.live[i]:
                raise ValueError(f"agent {i} is no longer searching")
            vp, invalid, start, end = self._timed_operation(i, move, look)
            if not fits_budget(end, budget):
                self.live[i] = False
                out_of_time.append(i)
                done.append(Operation(i, vp, look, start, start, False, invalid, False, 0, 0))
                continue
            self.clocks[i] = end
            pan, tilt, zoom, _ = det.look_components(look)
            self.states[i] = CameraState(vp, pan, tilt, zoom)
            table = det.table(vp)
            hit = False
            if target < n:
                cells, b = table.row(look)  # the full row: a fixed target may be anywhere
                k = int(cells.searchsorted(target))
                if k < cells.size and cells[k] == target:
                    hit = bool(rng.random() < b[k])
            idx, val, miss = table.update_args(look)  # the support: where beliefs have mass
            ev = table.effective_volume(look)
            if not self._certain:
                try:
                    team._update(idx, val, miss)
                except CertainDetection:
                    if not hit:
                        raise
                    # a certain detection: P[F] is 1 and the team belief, which has no
                    # failure left to condition on, keeps its value before this look
                    self._certain = True
            heapq.heappush(self._pending, (end, self._seq, idx, val, miss))
            self.log.append((end, idx, val))
            self._seq += 1
            if hit:
                redundant = int(np.count_nonzero(exam._others_at(i, ev)))
                found.append((end, i))
            else:
                self.beliefs[i]._update(idx, val, miss)
                self.broadcast_viewpoints[i] = vp
                self.messages += 1
                redundant = exam._receive(i, ev)
            done.append(Operation(i, vp, look, start, end, True, invalid, hit, ev.size, redundant))
        if found:
            self.found_time, self.found_by = min(found)
            self.live[:] = False
        delta_area = self._commit(final=not self.live.any())
        after = 0.0 if self._certain else team.mass
        return StepResult(
            done, before - after, delta_area, self.found_by, self.found_time, out_of_time
        )

    def _commit(self, final: bool) -> float:
        """Commit pending operations in completion order up to the earliest live clock."""
        horizon = np.inf if final else float(self.clocks[self.live].min())
        pending, belief, budget = self._pending, self._area_belief, self.budget
        gained = 0.0
        while pending and pending[0][0] <= horizon:
            end, _, idx, val, miss = heapq.heappop(pending)
            mass = belief.mass
            try:
                # the mass removed is P(f) (of the normalised belief) times the mass before
                gained += belief._update(idx, val, miss) * mass * (1.0 - end / budget)
            except CertainDetection:  # the detecting look took all the mass left
                gained += mass * (1.0 - end / budget)
                self.curve.append((end, 1.0))
                pending.clear()  # nothing is left for later operations to remove
                break
            self.curve.append((end, 1.0 - belief.mass))
        self.area += gained
        return gained
