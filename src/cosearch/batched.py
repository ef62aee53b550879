"""B copies of the asynchronous team search stepped by one compiled call (numba).

:class:`BatchedEventSearch` holds the state of B copies of :class:`cosearch.events.EventSearch`
in arrays with a leading batch axis and runs one decision in every copy, with the events up
to each copy's next decision, in one call. The same call writes the next decider's
observation (belief map, examined map E / (1 + E), pose vector, action mask) into the
caller's arrays. Copy k does exactly what an EventSearch does with the same actions and
the same generator, bit for bit (tests/test_vector.py checks it through the vector env):

- the same additions in the same order (the cost sum, the Bayes updates' running sums,
  NumPy's pairwise sum where a belief is rescaled);
- the same draws: the hit test reads the copy's own NumPy generator through its C
  interface, so the generator advances exactly as ``rng.random()`` advances it (and the
  channel's losses read the copy's spawned channel generator, as EventSearch's do);
- the same order of events: the least (time, kind, agent, sequence number) first, as
  ``heapq`` pops EventSearch's tuples.

Episodes start in Python: :meth:`reset` draws copy k's episode with the EventSearch's own
draws (:meth:`SearchBase.draw_episode`) and writes its start into row k. A detection
leaves its last P(f) to the caller (:meth:`hit_terms`, NumPy's dot product, as EventSearch
computes it). Every channel is covered: on the perfect one (instant, unlimited,
lossless) every agent knows the same, so one knowledge row serves all, as in EventSearch;
otherwise each receiver has its own, and delayed messages wait in the event queue. One
fixed layout is covered; :func:`unsupported` says why a search is not.
"""

from __future__ import annotations

import ctypes
import math
import reprlib
from typing import Any, NamedTuple

import numpy as np

from cosearch import _kernels
from cosearch._checks import as_index
from cosearch.belief import CertainDetection
from cosearch.camera import CameraState
from cosearch.events import DECIDE, EventSearch
from cosearch.knowledge import BUDGET_TOL, Knowledge

__all__ = ["BatchedEventSearch", "EngineTables", "engine_tables", "unsupported"]

_FULL = -1  # npend: every cell of the examined map may have changed (read them all)
_PENDING = 256  # EV rows kept per agent before a full recompute, as ExaminationMaps does
# the uniform draw of a NumPy bit generator's C interface, called with its state address
_NEXT_DOUBLE = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_uint64)
# a copy's error code (``BatchedEventSearch.error``), written by the kernels
NO_ERROR, CERTAIN_DETECTION, TOO_MANY_OPERATIONS, TOO_MANY_EVENTS = 0, 1, 2, 3
_ERRORS = {
    CERTAIN_DETECTION: "action detects the target with certainty; a failure is impossible",
    TOO_MANY_OPERATIONS: "more operations in an episode than the budget allows (a bound "
    "of the engine)",
    TOO_MANY_EVENTS: "more events pending than the budget allows (a bound of the engine)",
}


class EngineState(NamedTuple):
    """The copies' search state, one row (axis 0) per copy; the kernels read it by name."""

    clocks: np.ndarray  # (b, m) each agent's clock
    last: np.ndarray  # (b, m) each agent's latest decision time
    now: np.ndarray  # (b,) the copy's time
    cam: np.ndarray  # (b, m, 4) viewpoint, pan, tilt, zoom
    live: np.ndarray  # (b, m)
    ev_n: np.ndarray  # (b,) events pending
    ev_t: np.ndarray  # (b, E) their times
    ev_key: np.ndarray  # (b, E, 3) kind, agent, seq: heapq's order at one instant
    ev_row: np.ndarray  # (b, E) look row of a completion or delivery
    ev_recv: np.ndarray  # (b, E) a delivery's receivers (bits)
    ev_sent: np.ndarray  # (b, E) a delivery's send time
    seq: np.ndarray  # (b,) the next operation's number
    due: np.ndarray  # (b,) the agent due to decide, -1: the search is over
    w: np.ndarray  # (b, 2 + m, s + 1) weights of the truth, the team and each agent
    tot: np.ndarray  # (b, 2 + m) their sums
    logs: np.ndarray  # (b, 2 + m) their log scales
    counts: np.ndarray  # (b, m, n) EV counts: shared, row j what a_j broadcast; else what i heard
    total: np.ndarray  # (b, n) every broadcast EV count (the perfect channel)
    frac: np.ndarray  # (b, m, n) float32 E / (1 + E), as last written
    pend: np.ndarray  # (b, m, P) look rows whose EV changed since the agent's last view
    npend: np.ndarray  # (b, m) how many (-1: too many, rewrite all)
    fresh: np.ndarray  # (b, rows, V + 1, looks) int8 1: not known to be selected
    executed: np.ndarray  # (b, V * looks) bool: the team executed this look row
    known: np.ndarray  # (b, rows, m) the teammates' viewpoints as each row knows them
    since: np.ndarray  # (b, m, m) send time of the newest message heard per sender
    heard: np.ndarray  # (b, ops) per operation, the receivers that heard of it (bits)
    target: np.ndarray  # (b,) the target's cell, n: outside
    found_by: np.ndarray  # (b,) -1 until found
    found_time: np.ndarray  # (b,)
    error: np.ndarray  # (b,) NO_ERROR or an error code
    hit_row: np.ndarray  # (b,) the detecting look row (hit_terms)


class EngineTables(NamedTuple):
    """The model's tables every copy shares (read-only in the kernels)."""

    neighbours: np.ndarray  # (V, moves) destination viewpoint, -1: invalid
    parts: np.ndarray  # (looks, 4) pan, tilt, zoom, recognizer of each look
    travel: np.ndarray  # (m, V, V) t(f)'s terms per agent: travel,
    pan_time: np.ndarray  # slews,
    tilt_time: np.ndarray
    zoom_time: np.ndarray
    rec_time: np.ndarray  # recognizer,
    fixed_time: np.ndarray  # (m,) and picture + update
    upd_ptr: np.ndarray  # the Bayes update's rows (LookTable.update_args), CSR
    upd_pos: np.ndarray
    upd_val: np.ndarray
    row_ptr: np.ndarray  # b(c, f) rows for the hit test, CSR over sorted cells
    row_cells: np.ndarray
    row_b: np.ndarray
    ev_ptr: np.ndarray  # effective volume cells per look row, CSR
    ev_cells: np.ndarray
    dests: np.ndarray  # (V, moves) destination, V for an invalid move (the zero row)
    valid_looks: np.ndarray  # (V, moves * looks) int8 the mask without repeats
    support: np.ndarray  # the belief's support cells
    vp_xy: np.ndarray  # float32 pose encodings of ``vector``
    pan_cs: np.ndarray
    tilt: np.ndarray
    zoom: np.ndarray
    vp_xy64: np.ndarray  # (V, 2) float64 viewpoint positions, the channel's range test


class EngineParams(NamedTuple):
    """The episode's scalars."""

    budget: float  # K
    tol: float  # BUDGET_TOL
    no_repeats: bool  # repeat_looks "none": a repeat carries nothing
    n: int  # cells (a target index n is outside)
    channel: bool  # per-receiver knowledge (not the perfect channel)
    delay: float  # the channel's
    loss: float
    range2: float  # squared range, -1: unlimited


class Accumulators(NamedTuple):
    """What a step sums per copy over its completions."""

    gain: np.ndarray  # q (1 - t / K)
    gain_p: np.ndarray  # the removed team mass
    executed: np.ndarray  # bool: the decision was executed


class Outputs(NamedTuple):
    """The observation arrays a step writes, one row per copy."""

    belief: np.ndarray
    examined: np.ndarray
    vector: np.ndarray
    action_mask: np.ndarray


def unsupported(search: EventSearch) -> str | None:
    """Why ``search`` cannot run batched (None: it can)."""
    if not _kernels.HAVE_NUMBA:
        return "numba is not installed (or COSEARCH_NUMPY_KERNELS is set)"
    if search.own_priors:
        return "fusion_weights 'own' (every belief starts at the common prior here)"
    if search.repeat_looks not in ("none", "independent"):
        return f"repeat_looks {search.repeat_looks!r}"
    if search.max_decisions is not None:
        return "max_decisions (an agent's decisions are unlimited here)"
    if _shortest_operation(search) <= 0.0:
        return "an operation can take no time (the engine's queue needs a bound)"
    return None


def _shortest_operation(search: EventSearch) -> float:
    """A lower bound of t(f) over every agent and operation: picture, update and the
    fastest recognizer (travel, slew and zoom changes can be 0)."""
    tables = [c.time_tables() for c in search.model.costs]
    return min(fixed + float(rec.min()) for *_, rec, fixed in tables)


def _stack(rows: list[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
    """One CSR of per-viewpoint CSR pieces (indptr, *columns), row v * looks + f for look f
    at viewpoint v: the indptrs shifted and joined, the columns joined."""
    ptrs, offset = [np.zeros(1, np.int64)], 0
    for indptr, *_ in rows:
        ptrs.append(np.asarray(indptr[1:], np.int64) - int(indptr[0]) + offset)
        offset += int(indptr[-1] - indptr[0])
    columns = [
        np.concatenate([r[1 + j][int(r[0][0]) : int(r[0][-1])] for r in rows])
        for j in range(len(rows[0]) - 1)
    ]
    return (np.concatenate(ptrs), *columns)


def engine_tables(search: EventSearch, encoding: dict[str, np.ndarray]) -> EngineTables:
    """The tables of ``search.model`` the kernels read (every look's Bayes update, hit test
    and EV rows in CSR over the viewpoints' looks, t(f)'s terms, the moves and the pose
    encodings of ``vector``); read-only, shared by every engine over that model."""
    model, det = search.model, search.model.detection
    n_vp, looks = len(model.region.viewpoints), det.n_looks
    tables = [det.table(v) for v in range(n_vp)]
    upd = _stack([(t.upd_indptr, t.upd_cells, t.upd_vals) for t in tables])
    row = _stack([(t.b.indptr, t.cells, t.b.data) for t in tables])
    ev = _stack([(t.ev.indptr, t.ev_flat) for t in tables])
    support = det.support_cells
    support = np.arange(model.n) if support is None else support
    times = [c.time_tables() for c in model.costs]  # per agent: travel ... fixed
    timed = [np.stack([t[j] for t in times]) for j in range(5)]
    timed.append(np.array([t[5] for t in times]))
    travel, pan_t, tilt_t, zoom_t, rec_t, fixed_t = timed
    return EngineTables(
        np.asarray(model.region.neighbours, np.int64),
        np.array([det.look_components(f) for f in range(looks)], np.int64),
        travel,
        pan_t,
        tilt_t,
        zoom_t,
        rec_t,
        fixed_t,  # picture + update
        upd[0],
        upd[1].astype(np.int32, copy=False),  # as the look tables hold them
        upd[2],
        row[0],
        row[1].astype(np.int32, copy=False),  # as the look tables hold them
        row[2],
        ev[0],
        ev[1].astype(np.int32, copy=False),  # as the look tables hold them
        search.destinations.astype(np.int64),
        search.valid_looks.reshape(n_vp, -1),
        support.astype(np.int64),
        encoding["vp_xy"].astype(np.float32),
        encoding["pan_cs"].astype(np.float32),
        encoding["tilt"].astype(np.float32),
        encoding["zoom"].astype(np.float32),
        model.region.viewpoint_xy().astype(np.float64),  # the channel's range test
    )


class BatchedEventSearch:
    """The state of ``b`` copies of an EventSearch over ``search.model`` (one shared model
    and its look tables, all built here), and the compiled step over them.

    ``encoding`` holds the observation's tables: ``vp_xy`` (V, 2), ``pan_cs`` (pans, 2),
    ``tilt`` and ``zoom`` (float32, as the env encodes a pose)."""

    def __init__(
        self,
        search: EventSearch,
        b: int,
        encoding: dict[str, np.ndarray],
        tables: EngineTables | None = None,
    ) -> None:
        """``tables``: :func:`engine_tables` of ``search`` and ``encoding``, built once and
        shared by engines over one model (built here when None)."""
        why = unsupported(search)
        if why is not None:
            raise ValueError(f"this search cannot run batched: {why}")
        model = search.model
        comm = search.communication
        self.channel = not search.shared_knowledge  # per-receiver knowledge
        det = model.detection
        self.model, self.b = model, b
        m, n, n_vp, looks = model.m, model.n, len(model.region.viewpoints), det.n_looks
        self.m, self.n, self.n_looks = m, n, looks
        support = det.support_cells
        support = np.arange(n) if support is None else support
        self.s = s = support.size
        if tables is None:
            tables = engine_tables(search, encoding)
        elif (
            not isinstance(tables, EngineTables)
            or tables.neighbours.shape != model.region.neighbours.shape
            or tables.travel.shape[0] != m
            or tables.parts.shape[0] != looks
            or not np.array_equal(tables.support, support)
            or (tables.ev_cells.size and int(tables.ev_cells.max()) >= n)
            or (tables.upd_pos.size and int(tables.upd_pos.max()) > s)
        ):  # the kernels index with them unchecked: another model's would write anywhere
            raise ValueError("tables must be engine_tables() of this search's model")
        self._tables = tables
        reach2 = -1.0 if comm.range is None else comm.range**2
        self._params = EngineParams(
            budget=float(search.budget),
            tol=float(BUDGET_TOL),
            no_repeats=search.repeat_looks == "none",
            n=int(n),
            channel=bool(self.channel),
            delay=float(comm.delay),
            loss=float(comm.loss),
            range2=float(reach2),
        )
        # bounds of an episode: operations (each takes at least t_min) and events pending
        # (one per agent, and the messages of the last ``delay`` seconds' operations: no
        # more than the budget's, so the budget's limits bound the queue whatever the delay)
        t_min = _shortest_operation(search)
        ops = m * (int(search.budget / t_min) + 2)
        in_flight = 2 * m * (int(min(comm.delay, search.budget) / t_min) + 2)
        rows = m if self.channel else 1  # knowledge rows
        self.clocks = np.zeros((b, m))
        self.last = np.zeros((b, m))
        self.now = np.zeros(b)
        self.cam = np.zeros((b, m, 4), np.int64)  # viewpoint, pan, tilt, zoom
        self.live = np.zeros((b, m), np.bool_)
        # the event queue: time, (kind, agent, sequence number or operation), the look row
        # of the operation, a delivery's receivers (bits) and send time
        capacity = m + in_flight + 4
        self.ev_n = np.zeros(b, np.int64)
        self.ev_t = np.zeros((b, capacity))
        self.ev_key = np.zeros((b, capacity, 3), np.int64)
        self.ev_row = np.zeros((b, capacity), np.int64)
        self.ev_recv = np.zeros((b, capacity), np.int64)
        self.ev_sent = np.zeros((b, capacity))
        self.seq = np.zeros(b, np.int64)
        self.due = np.full(b, -1, np.int64)
        # rows 0 truth, 1 team (common prior), 2 + i agent i's belief: weights over the
        # support and c_out, their running totals and log scales (see Belief)
        self.w = np.zeros((b, m + 2, s + 1))
        self.tot = np.ones((b, m + 2))
        self.logs = np.zeros((b, m + 2))
        # perfect channel: row j the cells a_j broadcast, total their sum (E_i = total - own);
        # otherwise row i what agent i received (total stays 0)
        self.counts = np.zeros((b, m, n), np.int32)
        self.total = np.zeros((b, n), np.int32)
        self.frac = np.zeros((b, m, n), np.float32)  # each agent's E / (1 + E) as last read
        self.pend = np.zeros((b, m, _PENDING), np.int64)
        self.npend = np.full((b, m), _FULL, np.int64)
        self.fresh = np.zeros((b, rows, n_vp + 1, looks), np.int8)  # as EventSearch._fresh
        self.executed = np.zeros((b, n_vp * looks), np.bool_)
        self.known = np.zeros((b, rows, m), np.int64)  # where each row knows every agent is
        self.since = np.full((b, m, m), -np.inf)  # send time of the position held
        self.heard = np.zeros((b, 2 * ops + m), np.int64)  # operation -> receivers (bits)
        self.target = np.zeros(b, np.int64)
        self.found_by = np.full(b, -1, np.int64)
        self.found_time = np.full(b, -1.0)
        self.error = np.zeros(b, np.int64)  # NO_ERROR, or an _ERRORS key
        self.hit_row = np.full(b, -1, np.int64)  # the detecting look's row, per copy
        self._states = np.zeros(b, np.uint64)  # each copy's bit generator state address
        self._chan = np.zeros(b, np.uint64)  # and its channel generator's (lossy channels)
        self._rngs: list[Any] = [None] * b  # kept alive while their addresses are in use
        self._chan_rngs: list[Any] = [None] * b
        self._draw: Any = None  # the next_double of the copies' bit generator type
        self._kernels = _compiled()
        self._search = search  # draws the episodes (its own state is not used)
        self._support = support

    def reset(self, k: int, rng: np.random.Generator, target: int | None = None) -> None:
        """A new episode in copy k, drawn from ``rng`` as EventSearch.reset draws it
        (``target`` fixes the target: n = outside); its hit tests draw from ``rng`` too.
        Then, as there: every belief at the common prior but the truth's, all agents due
        at time 0, the first of them deciding, nothing heard or executed."""
        k = self._copy_index(k)
        self._address(rng, k)  # refused before anything changes: the kernels keep addresses
        ep, p0 = self._search.draw_episode(rng, target)
        s = self.s
        truth_w, truth_total, truth_log = self._search.truth_at_reset.weights
        team = self.w[k, 1]  # Belief._trusted(p0, support): the same values, the same sum
        team[:s] = p0[self._support]
        team[s] = p0[-1]
        self.w[k, 0] = truth_w
        self.w[k, 2:] = team
        self.tot[k] = float(team.sum())
        self.tot[k, 0] = truth_total
        self.logs[k] = 0.0
        self.logs[k, 0] = truth_log
        self.clocks[k] = 0.0
        self.last[k] = 0.0
        self.now[k] = 0.0
        self.cam[k] = 0
        self.cam[k, :, 0] = ep.starts
        self.known[k] = ep.starts
        self.since[k] = -np.inf
        self.live[k] = True
        m = self.m  # every agent due at 0; agent 0's decision popped (ties go by index)
        self.ev_n[k] = m - 1
        self.ev_t[k, : m - 1] = 0.0
        self.ev_key[k, : m - 1] = [(DECIDE, i, i) for i in range(1, m)]
        self.seq[k] = m
        self.due[k] = 0
        self.counts[k] = 0
        self.total[k] = 0
        self.npend[k] = _FULL
        self.fresh[k] = 1
        self.fresh[k, :, -1] = 0
        self.executed[k] = False
        self.heard[k] = 0
        self.target[k] = ep.target
        self.found_by[k] = -1
        self.found_time[k] = -1.0
        self.error[k] = NO_ERROR
        self.hit_row[k] = -1
        self.bind_rng(k, rng)
        if self._params.loss > 0.0:  # losses draw from their own stream, as EventSearch's
            self._chan_rngs[k] = chan = rng.spawn(1)[0]
            self._chan[k] = self._address(chan, k)

    # -- copies: the kernels, the draw function and the generators' state addresses are
    # this process's; a copy (pickle, deepcopy, a spawn worker) rebinds its own generators

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        for name in ("_kernels", "_draw", "_draw_address", "_states", "_chan", "_engine_state"):
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._kernels = _compiled()
        self._draw = None
        self._states = np.zeros(self.b, np.uint64)
        self._chan = np.zeros(self.b, np.uint64)
        for k in range(self.b):
            if self._rngs[k] is not None:
                self._states[k] = self._address(self._rngs[k], k)
            if self._chan_rngs[k] is not None:
                self._chan[k] = self._address(self._chan_rngs[k], k)

    def bind_rng(self, k: int, rng: np.random.Generator) -> None:
        """Copy k's hit tests draw from ``rng`` (as ``rng.random()`` would)."""
        k = self._copy_index(k)
        # the address first: a refused generator must leave the old one bound and alive
        address = self._address(rng, k)
        self._rngs[k] = rng
        self._states[k] = address

    def _copy_index(self, k: Any) -> int:
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 0 <= k < self.b:
            raise ValueError(f"copy index must be an integer in [0, {self.b}), got {k!r}")
        return int(k)

    def _address(self, rng: np.random.Generator, k: int) -> int:
        """The state address of ``rng``'s bit generator, whose draw the kernels call."""
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"copy {k}'s generator must be a numpy Generator, got {rng!r}")
        c = rng.bit_generator.ctypes
        address = ctypes.cast(c.next_double, ctypes.c_void_p).value or 0
        if self._draw is None:
            self._draw, self._draw_address = _NEXT_DOUBLE(address), address
        elif address != self._draw_address:
            raise ValueError(
                f"every copy's generator must use one bit generator type; copy {k} has "
                f"{type(rng.bit_generator).__name__}"
            )
        return int(c.state_address)

    def step(
        self, actions: np.ndarray, out: dict[str, np.ndarray], clean: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """One decision (Discrete action move * looks + look) in every copy, the events up to
        its next decision, and the next decider's observation written into row k of
        ``out`` ("belief", "examined", "vector", "action_mask"; the belief row only on the
        support where ``clean[k]``). Returns (gain, gain_p, executed, hit): the sum of
        q (1 - t / K) and of the removed team mass over the completions, whether the
        decision was executed, and whether it detected the target (the detecting look's
        own terms are :meth:`hit_terms`'s). Raises where a copy met an error (a certain
        detection's update, a bound of the engine)."""
        b = self.b
        actions = np.asarray(actions)
        if actions.shape != (b,) or not np.issubdtype(actions.dtype, np.integer):
            raise ValueError(f"actions must be {b} integers (one per copy), got {actions!r}")
        n_actions = self._tables.neighbours.shape[1] * self.n_looks
        if actions.min() < 0 or actions.max() >= n_actions:
            raise ValueError(f"actions must lie in [0, {n_actions}), got {actions!r}")
        over = np.flatnonzero(self.due < 0)
        if over.size:
            raise ValueError(f"copy {int(over[0])}'s search is over: reset it first")
        outputs, clean = self._outputs(out), self._clean(clean)
        gain, gain_p = np.zeros(b), np.zeros(b)
        executed = np.zeros(b, np.bool_)
        self._kernels.step(
            self._draw,
            self._states,
            self._chan,
            np.asarray(actions, np.int64),
            self._state(),
            self._tables,
            self._params,
            Accumulators(gain, gain_p, executed),
            outputs,
            clean,
        )
        bad = np.flatnonzero(self.error)
        if bad.size:
            k = int(bad[0])
            message = f"copy {k}: {_ERRORS[int(self.error[k])]}"
            if self.error[k] == CERTAIN_DETECTION:
                raise CertainDetection(message)
            raise RuntimeError(message)
        # a copy that detected the target earlier was reset before this step (checked above)
        return gain, gain_p, executed, self.found_by >= 0

    def observe(self, ks: np.ndarray, out: dict[str, np.ndarray], clean: np.ndarray) -> None:
        """Write the observation of copies ``ks``' agents due into ``out`` (as :meth:`step`)."""
        ks = np.asarray(ks)
        if ks.ndim != 1 or (ks.size and not np.issubdtype(ks.dtype, np.integer)):
            raise ValueError(f"ks must be a 1-D array of copy indices, got {ks!r}")
        if not ks.size:
            ks = np.zeros(0, np.int64)
        bad = np.flatnonzero((ks < 0) | (ks >= self.b))
        if bad.size:
            raise ValueError(f"copy index {int(ks[bad[0]])} is not in [0, {self.b})")
        over = [int(k) for k in ks if self.due[k] < 0]
        if over:
            raise ValueError(f"copy {over[0]}'s search is over: reset it first")
        outputs, clean = self._outputs(out), self._clean(clean)
        self._kernels.observe(
            ks.astype(np.int64), self._state(), self._tables, self._params, outputs, clean
        )

    def hit_terms(self, k: int) -> tuple[float, float]:
        """(q, p_f) of copy k's detecting look, as EventSearch computes them: P(f) under the
        truth and under the common prior, each capped at 1 (NumPy's dot products)."""
        r = int(self.hit_row[k])
        if r < 0:
            raise ValueError(f"copy {k} has not detected the target")
        det = self.model.detection
        idx, val, _ = det.table(r // self.n_looks).update_args(r % self.n_looks)
        q = min(1.0, float(self.w[k, 0][idx] @ val) / self.tot[k, 0])
        p_f = min(1.0, float(self.w[k, 1][idx] @ val) / self.tot[k, 1])
        return q, p_f

    @property
    def tables(self) -> EngineTables:
        """The model's tables the kernels read (shared, read-only)."""
        return self._tables

    def knowledge(self, k: int, agent: int) -> Knowledge:
        """What copy k's ``agent`` knows now, built as EventSearch.knowledge builds it (the
        same values, bit for bit): its belief on the support, the broadcasts it heard, its
        camera state, remaining budget and teammates' last known viewpoints. The action
        values and features come from it (:meth:`Knowledge.action_values`), so their
        formulas have one home for both engines."""
        k, agent = self._copy_index(k), as_index(agent, self.m, "agent")
        cells = self._support
        if self.channel:  # row i: what agent i received
            heard = self.counts[k, agent]
            examined, support_examined = heard.copy, heard[cells]
        else:  # row j: what a_j broadcast; E_i = total - own
            total, own = self.total[k], self.counts[k, agent]
            examined, support_examined = (lambda: total - own), total[cells] - own[cells]
        row = agent if self.channel else 0
        mates = [j for j in range(self.m) if j != agent]
        return Knowledge(
            self.model,
            agent,
            CameraState(*(int(x) for x in self.cam[k, agent])),
            self._params.budget - float(self.clocks[k, agent]),
            self.known[k, row, mates],
            examined=examined,
            support_belief=self.w[k, 2 + agent, : self.s] / self.tot[k, 2 + agent],
            support_examined=support_examined,
        )

    def known_repeats(self, k: int, agent: int) -> np.ndarray | None:
        """(moves, looks) bool: the operations copy k's ``agent`` knows the team selected,
        as EventSearch.known_repeats; None where repeats are independent trials."""
        k, agent = self._copy_index(k), as_index(agent, self.m, "agent")
        if not self._params.no_repeats:
            return None
        v = int(self.cam[k, agent, 0])
        fresh = self.fresh[k, agent if self.channel else 0].take(self._tables.dests[v], axis=0)
        return (fresh == 0) & (self._tables.neighbours[v] >= 0)[:, None]

    def team_mass(self, k: int) -> float:
        """Copy k's team mass left (the common prior's p0 prod (1 - b), as Belief.mass)."""
        return float(self.tot[k, 1] * math.exp(self.logs[k, 1]))

    def _state(self) -> EngineState:
        # built once: the state arrays are only ever written in place (a copy rebuilds it)
        state = self.__dict__.get("_engine_state")
        if state is None:
            state = EngineState(*(getattr(self, name) for name in EngineState._fields))
            self._engine_state = state
        return state

    def _outputs(self, out: dict[str, np.ndarray]) -> Outputs:
        """``out``'s four arrays as the kernels write them, each checked whole: the kernels
        index rows without bounds checks, so a short or mistyped array would be written
        out of bounds."""
        if not isinstance(out, dict):
            raise ValueError(f"out must be a dict of arrays, got {_describe(out)}")
        b, n = self.b, self.model.n
        rows = {
            "belief": (n, np.float32),
            "examined": (n, np.float32),
            "vector": (9 + 2 * (self.m - 1), np.float32),
            "action_mask": (self._tables.neighbours.shape[1] * self.n_looks, np.int8),
        }
        arrays = []
        for key, (size, dtype) in rows.items():
            a = out.get(key)
            if (
                not isinstance(a, np.ndarray)
                or a.dtype != dtype
                or not a.flags.c_contiguous
                or not a.flags.writeable
                or a.ndim < 2
                or (a.ndim != 2 and key in ("vector", "action_mask"))  # rows the kernels index
                or a.shape[0] != b
                or a[0].size != size
            ):
                got = "nothing" if key not in out else _describe(a)
                raise ValueError(
                    f"out[{key!r}] must be a writeable C-contiguous {np.dtype(dtype).name} "
                    f"array of {b} rows of {size} values, got {got}"
                )
            arrays.append(a.reshape(b, -1) if key in ("belief", "examined") else a)
        return Outputs(*arrays)

    def _clean(self, clean: np.ndarray) -> np.ndarray:
        """The kernels read and write ``clean[k]`` for every copy they observe."""
        if (
            not isinstance(clean, np.ndarray)
            or clean.dtype != np.bool_
            or clean.shape != (self.b,)
            or not clean.flags.writeable
        ):
            got = _describe(clean)
            raise ValueError(
                f"clean must be a writeable bool array of shape ({self.b},), got {got}"
            )
        return clean


def _describe(a: Any) -> str:
    if isinstance(a, np.ndarray):
        return f"{a.dtype} array of shape {a.shape}"
    return f"{type(a).__name__} {reprlib.repr(a)}"


def _compiled() -> Any:
    """The compiled step and observation (numba, disk-cached), imported on first use."""
    from cosearch import _batched_kernels

    return _batched_kernels
