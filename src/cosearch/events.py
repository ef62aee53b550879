"""The paper's asynchronous team search, event by event: the core of object_search_v1.

Simulated time moves from event to event (the paper's Figure 8). Each agent selects its next
operation only when its previous one has finished, at its own clock; the next decision
belongs to the agent with the earliest clock (ties by index). At selection the agent
broadcasts EV(f) ("as soon as an agent selected an action"); at completion the detection is
drawn, and on failure the agent updates its own belief and broadcasts the failure with the
operation's state parameters and EV. A detection ends the search at its completion time:
nothing that completes later counts (not in P[F], the curve, any map or the reward).

Messages go through the scenario's communication model (delay, range, loss). A receiver adds
an operation's EV(f) to its examination map from whichever of the operation's two messages
reaches it first, and takes a teammate's position from the newest message it holds. At a
decision an agent knows exactly the messages delivered by then. Teammates' start positions
are common knowledge (the team is deployed together).

Events at one instant run in the order: completions, deliveries, decisions (each by agent
index), so a decision at t sees every message delivered at t.
"""

from __future__ import annotations

import bisect
import copy as _copy
import dataclasses
import heapq
from typing import Any, NamedTuple

import numpy as np

from cosearch import _kernels
from cosearch._checks import INTEGERS, as_index
from cosearch.belief import Belief
from cosearch.camera import CameraState
from cosearch.detection import LookTable
from cosearch.knowledge import fits_budget
from cosearch.model import SearchModel
from cosearch.scenario import REPEAT_LOOKS, CommunicationSpec
from cosearch.search import SearchBase, _probability
from cosearch.team import DeliveredExamination, ExaminationMaps

__all__ = ["Completion", "Decision", "EventSearch", "Outcome"]

# event kinds, in their order at one instant: the one declaration (the compiled engine's
# queue keys use them too)
COMPLETE, DELIVER, DECIDE = 0, 1, 2
# the records of the decision path, built positionally: a NamedTuple's own __new__ parses
# its arguments in Python (~0.3 us a record, three records a decision)
_record = tuple.__new__


class Decision(NamedTuple):
    """What the deciding agent selected."""

    agent: int
    viewpoint: int
    look: int
    start: float
    end: float
    executed: bool  # False: it did not fit in the remaining budget (the agent is out)
    invalid_move: bool  # the move was not allowed; the agent stays and looks anyway
    ev_cells: int  # |EV(f)| broadcast
    redundant_cells: int  # of those, cells a teammate had already selected to examine


class Completion(NamedTuple):
    """An operation that completed (and so counts) while the search ran."""

    agent: int
    viewpoint: int
    look: int
    start: float
    end: float
    detected: bool
    repeat: bool  # an exact repeat of an executed operation: no information
    q: float  # Pr(it detects | every earlier operation failed), true distribution


class Outcome(NamedTuple):
    """What one decision led to, up to the next decision (or the end of the search)."""

    decision: Decision
    completions: list[Completion]
    delta_p: float  # increase of team P[F] (common prior) of those completions
    expected: float  # sum of q (1 - t / K) over them: the "expected" reward
    found_by: int | None
    found_time: float | None


class EventSearch(SearchBase):
    """The asynchronous team search of object_search_v1; see the module docstring.

    ``due`` is the agent to decide next (None when the search is over); ``decide`` takes its
    operation and runs every event up to the next decision.
    """

    def __init__(
        self,
        model: SearchModel,
        fusion_weights: np.ndarray | str | None = None,
        communication: CommunicationSpec | None = None,
        repeat_looks: str | None = None,
        shared: bool | None = None,
    ) -> None:
        """``shared`` (for tests): force (True) or refuse (False) the shared-knowledge
        representation of a perfect channel; None picks it exactly when the channel is."""
        super().__init__(model, fusion_weights)
        self.communication = communication or model.scenario.communication
        self.repeat_looks = repeat_looks or model.scenario.repeat_looks or "none"
        if self.repeat_looks not in REPEAT_LOOKS:
            raise ValueError(
                f"repeat_looks must be one of {list(REPEAT_LOOKS)}, got {self.repeat_looks!r}"
            )
        m, n = model.m, model.n
        comm = self.communication
        # A perfect channel (the paper's: instant, unlimited, lossless) hands every message
        # to every teammate at its send time, so all agents know the same: one shared copy
        # of that knowledge replaces the per-receiver copies (tests check both agree).
        self._shared = comm == CommunicationSpec() if shared is None else shared
        self._delivered: DeliveredExamination | None = None
        self._maps: ExaminationMaps | None = None
        if self._shared:
            self.exam = self._maps = ExaminationMaps(m, n)  # E_i = total - own row
        else:
            self.exam = self._delivered = DeliveredExamination(m, n)
            # the truth of who selected which EV cells, for the redundancy metric
            self._selected = np.zeros((m, n), dtype=np.int32)
            self._selected_total = np.zeros(n, dtype=np.int32)
        self._row = [0] * m if self._shared else list(range(m))  # agent -> knowledge row
        det = model.detection
        self._vp_xy = model.region.viewpoint_xy()
        n_vp = len(self._vp_xy)
        # per knowledge row: 0 for the operations the agent knows the team selected (its own
        # and those it heard of), 1 for the others; an extra all-zero viewpoint row stands
        # for the invalid moves, so one gather gives an action mask
        rows = 1 if self._shared else m
        self._fresh = np.ones((rows, n_vp + 1, det.n_looks), dtype=np.int8)
        self._fresh_rows = list(self._fresh)  # views, read at every decision
        self._executed: set[int] = set()  # vp * n_looks + look of executed operations
        self._parts = [det.look_components(f) for f in range(det.n_looks)]
        self._n = n
        self._det = det
        self._no_repeats = self.repeat_looks == "none"
        nb = model.region.neighbours
        self._dests = np.where(nb >= 0, nb, n_vp)  # (V, moves): invalid -> the zero row
        self._dest_rows = list(self._dests)
        self._valid = (nb >= 0)[:, :, None]
        # (V, moves, looks) int8: every look of the valid moves, the mask without repeats
        self._valid_looks = np.repeat(self._valid.astype(np.int8), det.n_looks, axis=2)
        self._m1 = m - 1
        self._range2 = None if comm.range is None else comm.range**2
        self._others = [[j for j in range(m) if j != i] for i in range(m)]
        self._others_array = [np.array(o, dtype=np.intp) for o in self._others]
        self._truth0 = Belief(model.truth, det.support_cells)  # checked once, copied per reset
        self.due: int | None = None
        # an agent's decisions per episode (None: unlimited); one that falls due after its
        # last is done there, without deciding (the env's ``max_decisions``)
        self.max_decisions: int | None = None
        # until the first reset: a search that is over (nobody due, no events)
        self._channel_rng: np.random.Generator | None = None
        self._start_events()
        self._events.clear()

    # -- copies ----------------------------------------------------------------------------

    # Never written after construction (or only replaced whole at a reset): a copy shares
    # them. Everything else is the search's state, copied. tests/test_headroom.py checks that
    # a copy shares no other mutable member with its original.
    _SHARED = frozenset(
        {
            "model", "fusion_weights", "budget", "_neighbours", "_n_moves", "_n_looks",
            "episode", "p0", "communication", "repeat_looks", "_shared", "_vp_xy", "_parts",
            "_n", "_det", "_no_repeats", "_dests", "_dest_rows", "_valid", "_valid_looks",
            "_m1", "_range2", "_others", "_others_array", "_truth0", "_fresh_rows",
            "max_decisions",
        }
    )  # fmt: skip

    # lists of immutable tuples: a copy needs its own list, not its own tuples
    _SHALLOW = frozenset({"_failed"})

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_fresh_rows"]  # views of _fresh: rebuilt from the copy's own array
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._fresh_rows = list(self._fresh)

    def copy(self, target: int | None = None) -> EventSearch:
        """An independent copy that continues exactly as this search does under the same
        decisions and generator states (a planner's what-if). The model and its look tables
        are shared, never written. ``target`` replaces the copy's hidden target (n: outside,
        so no look of the copy detects and its generator is never drawn: a failure path)."""
        memo: dict[int, Any] = {id(getattr(self, k)): getattr(self, k) for k in self._SHARED}
        cells = self._det.support_cells
        if cells is not None:
            memo[id(cells)] = cells
        for event in self._events:  # a pending operation's EV and table: the model's
            if event[1] == COMPLETE:
                for shared in event[4][3:]:
                    memo[id(shared)] = shared
        other = _copy.copy(self)
        for name, value in vars(self).items():
            if name in self._SHALLOW:
                setattr(other, name, list(value))
            elif name not in self._SHARED:
                setattr(other, name, _copy.deepcopy(value, memo))
        other._fresh_rows = list(other._fresh)
        if target is not None:
            other._target = as_index(target, self._n + 1, "target")
            if other.episode is not None:
                other.episode = dataclasses.replace(other.episode, target=other._target)
        return other

    def view_of(self, agent: int) -> EventSearch:
        """A what-if copy holding only what ``agent`` knows now (target outside): planning
        on it is decentralised. On the perfect channel every agent knows every selected
        operation the moment it is selected, so the view is the search itself. Otherwise:

        - the team's belief (and every teammate's) is the common prior updated with the
          failures ``agent`` knows of: its own and its teammates' heard operations that
          completed; its own belief stays its own;
        - a teammate's pending operation stays pending only if ``agent`` heard of it; a
          teammate busy with an unheard one is idle at its last heard viewpoint, due now;
        - messages in flight are dropped (nobody knows of them yet), and every teammate
          knows what ``agent`` knows (its knowledge rows are ``agent``'s; E counts as
          ``agent``'s plus its own operations), an approximation: ``agent`` cannot know
          what its teammates heard;
        - future message losses draw from a fixed stream, not the search's own."""
        agent = as_index(agent, self.model.m, "agent")
        view = self.copy(target=self._n)
        if self._shared:
            return view
        heard = self._heard
        known = {op for op, mask in heard.items() if mask >> agent & 1}
        events: list[tuple[float, int, int, Any, Any]] = []
        unheard: set[int] = set()
        for event in view._events:
            kind, j, op = event[1], event[2], event[3]
            if kind == DELIVER:
                continue
            if kind == COMPLETE and j != agent and op not in known:
                unheard.add(j)
                continue
            events.append(event)
        where = view._known_viewpoints[agent]
        for j in sorted(unheard):  # as far as agent knows, j is idle where it last was
            view.states[j] = CameraState(int(where[j]), 0, 0, 0)
            view.clocks[j] = view.now
            view.busy[j] = False
            events.append((view.now, DECIDE, j, view._seq, None))
            view._seq += 1
        heapq.heapify(events)
        view._events = events
        pooled = view.beliefs[agent].copy()
        for op, j, vp, look in self._failed:
            if j != agent and op in known:
                pooled._update(*self._det.table(vp).update_args(look))
        view.team = pooled
        view.truth = pooled.copy()  # no view scores on a truth its agent does not know
        assert view._delivered is not None
        counts = view._delivered.counts
        mine = counts[agent] + self._selected[agent]
        for j in range(self.model.m):
            if j == agent:
                continue
            view.beliefs[j] = pooled.copy()
            view._fresh[j] = view._fresh[agent]
            view._known_viewpoints[j] = list(where)
            view._known_viewpoints[j][agent] = view.states[agent].viewpoint
            counts[j] = mine
            view._delivered._stale[j] = None  # every cell may have changed
        if view._channel_rng is not None:
            view._channel_rng = np.random.default_rng(0)
        return view

    # -- episode ---------------------------------------------------------------------------

    def reset(self, rng: np.random.Generator, target: int | None = None) -> None:
        """Draw priors, starts and the hidden target (``target`` fixes it: n = outside)."""
        self._reset_episode(rng, target)
        # message losses draw from their own stream (spawned, so ``rng`` does not advance):
        # the channel never shifts the detection draws, and episodes pair across channels
        self._channel_rng = rng.spawn(1)[0] if self.communication.loss > 0.0 else None
        self._start_events()
        self._next(rng)

    def _start_events(self) -> None:
        """The event dynamics' own state at time 0 (after the common one): nothing heard,
        nothing executed, every agent due to decide at 0."""
        m = self.model.m
        self.truth = self._truth0.copy()
        self.exam.reset()
        if not self._shared:
            self._selected[:] = 0
            self._selected_total[:] = 0
        self._fresh[:] = 1
        self._fresh[:, -1] = 0
        self._executed.clear()
        # plain lists: a few scalar reads and writes per message
        starts = [s.viewpoint for s in self.states]
        # read at every completion (no episode yet: outside, never detected)
        self._target = self.model.n if self.episode is None else self.episode.target
        rows = len(self._fresh)
        # row r: where the agent(s) of knowledge row r think every agent is
        self._known_viewpoints = [list(starts) for _ in range(rows)]
        self._known_since = [[-np.inf] * m for _ in range(m)]  # send time of the position held
        self._heard: dict[int, int] = {}  # operation id -> bit mask of receivers holding it
        self._newest_heard = [-np.inf] * rows  # latest send time of a message each row holds
        # plain lists, as above
        self.last_decision = [0.0] * m
        self.decisions = [0] * m
        self.busy = [False] * m
        self.now = 0.0
        self.expected_return = 0.0  # sum of q (1 - t / K): its expectation is J
        self.operations = self.repeats = 0
        self._messages_delivered = self.messages_dropped = 0
        self.messages_unsent = 0  # in transit when a detection ended the search
        self.future_decisions = 0  # decisions holding a message sent after them (must stay 0)
        self._events: list[tuple[float, int, int, Any, Any]] = [
            (0.0, DECIDE, i, i, None) for i in range(m)
        ]
        self._seq = m
        self._completed: list[Completion] = []
        # (op, agent, viewpoint, look) of every completed failure, for views by agent
        self._failed: list[tuple[int, int, int, int]] = []

    def known_repeats(self, agent: int) -> np.ndarray | None:
        """(moves, looks) bool: operations the agent knows the team selected, while repeats carry no
        information; None where repeats are independent trials."""
        if self.repeat_looks == "independent":
            return None
        v = self.states[agent].viewpoint
        # not fresh although the move is valid: a repeat the agent knows of
        return (self._fresh_from(agent, v) == 0) & self._valid[v]

    def allowed_actions(self, agent: int) -> np.ndarray:
        """(len(MOVES), n_looks) int8: 1 for a valid move with a look that is not a known
        repeat (every look of a valid move where repeats are independent trials, or where
        every reachable operation is a known repeat: the agent must still act, and a
        repeat only spends its time)."""
        v = self.states[agent].viewpoint
        if self._no_repeats:
            fresh = self._fresh_from(agent, v)
            if np.count_nonzero(fresh):  # a third of .any()'s cost
                return fresh
        return self._valid_looks[v].copy()

    def _fresh_from(self, agent: int, v: int) -> np.ndarray:
        # whole rows gathered: a memcpy each, not an element-wise fancy index
        return self._fresh_rows[self._row[agent]].take(self._dest_rows[v], axis=0)

    # -- dynamics --------------------------------------------------------------------------

    def decide(self, move: int, look: int, rng: np.random.Generator) -> Outcome:
        """The due agent selects (move, look); runs the events up to the next decision."""
        agent = self.due
        if agent is None:
            over = "the search is over; reset it" if self.episode else "call reset() first"
            raise ValueError(over)
        if not (0 <= move < self._n_moves and 0 <= look < self._n_looks) or not (
            isinstance(move, INTEGERS) and isinstance(look, INTEGERS)
        ):
            raise ValueError(
                f"(move, look) must be integers in [0, {self._n_moves}) x [0, {self._n_looks}), "
                f"got {(move, look)!r}"
            )
        vp, invalid, start, end = self._timed_operation(agent, move, look)
        self.last_decision[agent] = start
        self.decisions[agent] += 1
        self._completed = []
        self._gain = self._gain_p = 0.0
        if not fits_budget(end, self.budget):
            self.live[agent] = False
            decision = _record(Decision, (agent, vp, look, start, start, False, invalid, 0, 0))
        else:
            pan, tilt, zoom, _ = self._parts[look]
            self.states[agent] = CameraState(vp, pan, tilt, zoom)
            self.clocks[agent] = end
            self.busy[agent] = True
            table = self._det.table(vp)
            ev = table.effective_volume(look)
            op = self._seq
            self._seq += 1
            if self._maps is not None:  # shared: the intention reaches every teammate now
                redundant = self._maps._receive(agent, ev)
                self._fresh[0, vp, look] = 0
                self._known_viewpoints[0][agent] = vp
                self.messages += 1  # delivered to every teammate now
                self._newest_heard[0] = start
            else:
                redundant = _kernels.broadcast(self._selected[agent], self._selected_total, ev)
                self._fresh[agent, vp, look] = 0
                self._send(agent, op, vp, look, ev, start)  # the intention
            event = (end, COMPLETE, agent, op, (vp, look, start, ev, table))
            heapq.heappush(self._events, event)
            decision = _record(
                Decision, (agent, vp, look, start, end, True, invalid, ev.size, redundant)
            )
        self._next(rng)
        return _record(
            Outcome,
            (decision, self._completed, self._gain_p, self._gain, self.found_by, self.found_time),
        )

    def _next(self, rng: np.random.Generator) -> None:
        """Run completions and deliveries until a decision is due or the search ends."""
        events = self._events
        self.due = None
        while events and self.found_by is None:
            t, kind, agent, op, data = heapq.heappop(events)
            self.now = t
            if kind == COMPLETE:
                vp, look, start, ev, table = data
                self._complete(agent, op, vp, look, start, ev, table, t, rng)
            elif kind == DELIVER:
                self._deliver(agent, op, *data)
            elif self.max_decisions is not None and self.decisions[agent] >= self.max_decisions:
                self.live[agent] = False  # its decisions are spent: done, not asked again
            else:
                self.due = agent
                if self._newest_heard[self._row[agent]] > t:
                    self.future_decisions += 1
                return

    def _complete(
        self,
        agent: int,
        op: int,
        vp: int,
        look: int,
        start: float,
        ev: np.ndarray,
        table: LookTable,
        end: float,
        rng: np.random.Generator,
    ) -> None:
        self.busy[agent] = False
        self.operations += 1
        hit = False
        q = 0.0
        key = vp * self._n_looks + look
        repeat = self._no_repeats and key in self._executed
        if repeat:
            self.repeats += 1
        else:
            self._executed.add(key)
            idx, val, miss = table.update_args(look)
            team = self.team
            target = self._target
            if target < self._n:
                cells, b = table.row(look)  # the full row: a fixed target may be anywhere
                k = bisect.bisect_left(cells, target)  # a scalar search: cheaper than numpy's
                if k < cells.size and cells[k] == target:
                    hit = bool(rng.random() < b[k])
            mass = team.mass
            if hit:
                # the search ends here: P[F] takes this look without a Bayes update (a
                # certain detection would leave the belief no mass to renormalise)
                # rounding can put a certain detection a few ulps above 1
                q = min(1.0, self.truth.detection_probability(idx, val))
                p_f = min(1.0, team.detection_probability(idx, val))
                self._found_mass = mass * (1.0 - p_f)  # the team belief is not read again
                self.found_by, self.found_time = agent, end
                self.live[:] = False
                self.busy = [False] * len(self.busy)
                # messages still on their way are never delivered
                self.messages_unsent = sum(len(e[4][0]) for e in self._events if e[1] == DELIVER)
                self._events.clear()
            else:
                # q: P(f) under the truth given the earlier failures
                q, p_f, _ = Belief._update_three(
                    (self.truth, team, self.beliefs[agent]), idx, val, miss
                )
                self._failed.append((op, agent, vp, look))
            late = 1.0 - end / self.budget
            self._gain += q * late
            self.expected_return += q * late
            removed = p_f * mass
            self._gain_p += removed
            self.area += removed * late
            self.curve.append((end, 1.0 - mass + removed))
            self.log.append((end, idx, val))
        self._completed.append(_record(Completion, (agent, vp, look, start, end, hit, repeat, q)))
        if hit:
            return
        if self._shared:  # the failure message: nothing in it is news to anyone
            self.messages += 1
            self._newest_heard[0] = end
        else:
            self._send(agent, op, vp, look, ev, end)
        heapq.heappush(self._events, (end, DECIDE, agent, self._seq, None))
        self._seq += 1

    @property
    def shared_knowledge(self) -> bool:
        """Every agent knows the same (the perfect channel): one knowledge row for all."""
        return self._shared

    @property
    def destinations(self) -> np.ndarray:
        """(V, moves) int: each move's destination viewpoint, V for an invalid move."""
        return self._dests

    @property
    def valid_looks(self) -> np.ndarray:
        """(V, moves, looks) int8: 1 for every look of each valid move (the action mask
        before repeats are taken out)."""
        return self._valid_looks

    @property
    def truth_at_reset(self) -> Belief:
        """The truth's belief at every reset: ``model.truth`` over the support (checked
        once; copy it to change it)."""
        return self._truth0

    @property
    def team_detection_probability(self) -> float:
        """Team P[F] of the operations that completed, formula (4)."""
        return _probability(1.0 - (self.team.mass if self.found_by is None else self._found_mass))

    @property
    def messages_sent(self) -> int:
        """Messages sent, counted per receiver: every message goes to the m - 1 teammates."""
        return self.messages * self._m1

    @property
    def messages_delivered(self) -> int:
        """Messages delivered, per receiver (on the perfect channel, every one sent)."""
        return self.messages * self._m1 if self._shared else self._messages_delivered

    def _send(self, sender: int, op: int, vp: int, look: int, ev: np.ndarray, t: float) -> None:
        """Broadcast an operation (pose, EV) to every teammate through the channel."""
        receivers = self._others[sender]
        self.messages += 1
        if self._range2 is not None:
            xy, states, reach2 = self._vp_xy, self.states, self._range2
            here = xy[states[sender].viewpoint]
            receivers = [
                j for j in receivers if ((xy[states[j].viewpoint] - here) ** 2).sum() <= reach2
            ]
        loss = self.communication.loss
        if loss > 0.0 and receivers and self._channel_rng is not None:
            keep = (self._channel_rng.random(len(receivers)) >= loss).tolist()
            receivers = [j for j, k in zip(receivers, keep, strict=True) if k]
        self.messages_dropped += self._m1 - len(receivers)
        if not receivers:
            return
        delay = self.communication.delay
        if delay == 0.0:
            self._deliver(sender, op, receivers, vp, look, ev, t)
        else:
            data = (receivers, vp, look, ev, t)
            heapq.heappush(self._events, (t + delay, DELIVER, sender, op, data))

    def _deliver(
        self,
        sender: int,
        op: int,
        receivers: list[int],
        vp: int,
        look: int,
        ev: np.ndarray,
        sent: float,
    ) -> None:
        heard = self._heard.get(op, 0)
        if not heard:
            new = receivers
            full = len(receivers) == self._m1  # its index array is precomputed
        else:
            new = [j for j in receivers if not heard >> j & 1]
            full = False
        if new:  # EV counts once per operation, from whichever message arrives first
            fresh = self._fresh
            for j in new:
                heard |= 1 << j
                fresh[j, vp, look] = 0
            self._heard[op] = heard
            assert self._delivered is not None  # deliveries run on per-receiver knowledge only
            self._delivered._deliver(self._others_array[sender] if full else new, ev)
        since, newest, where = self._known_since, self._newest_heard, self._known_viewpoints
        for j in receivers:
            if sent >= since[j][sender]:
                since[j][sender] = sent
                where[j][sender] = vp
            if sent > newest[j]:
                newest[j] = sent
        self._messages_delivered += len(receivers)

    @property
    def newest_heard(self) -> np.ndarray:
        """Per agent, the send time of the newest message it holds (-inf: none)."""
        return np.array([self._newest_heard[r] for r in self._row])

    def mate_viewpoints(self, agent: int) -> np.ndarray:
        """The viewpoints where ``agent`` believes its teammates are: from the newest message of
        each delivered to it (index order)."""
        known = self.known_viewpoints(agent)
        return np.array([known[j] for j in self._others[agent]], dtype=np.int64)

    def known_viewpoints(self, agent: int) -> list[int]:
        """Where ``agent`` believes every agent is (read its teammates' entries only)."""
        return self._known_viewpoints[self._row[agent]]

    def pending_operations(self) -> list[tuple[int, int]]:
        """(viewpoint, look) of the operations selected and not yet completed."""
        return [event[4][:2] for event in self._events if event[1] == COMPLETE]

    def examined_by_team(self) -> np.ndarray:
        """How often each cell was in the EV(f) of a selected operation (all agents)."""
        if self._maps is not None:
            return self._maps.total.copy()
        return self._selected_total.copy()
