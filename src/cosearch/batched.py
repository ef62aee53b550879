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
  interface, so the generator advances exactly as ``rng.random()`` advances it.

Episodes start in Python: :meth:`reset` draws copy k's episode with the EventSearch's own
draws (:meth:`SearchBase.draw_episode`) and writes its start into row k. A detection
leaves its last P(f) to the caller (:meth:`hit_terms`, NumPy's dot product, as EventSearch
computes it). Only the perfect channel (instant, unlimited, lossless: every agent knows
the same) and one fixed layout are covered; :func:`unsupported` says why a search is not.
"""

from __future__ import annotations

import ctypes
import math
from typing import Any

import numpy as np

from cosearch import _kernels
from cosearch.events import EventSearch
from cosearch.knowledge import BUDGET_TOL
from cosearch.scenario import CommunicationSpec

__all__ = ["BatchedEventSearch", "unsupported"]

# event slots: one pending event per agent at most (its completion or its next decision)
_NONE, _COMPLETE, _DECIDE = -1, 0, 2
_FULL = -1  # npend: every cell of the examined map may have changed (read them all)
_PENDING = 256  # EV rows kept per agent before a full recompute, as ExaminationMaps does
# the uniform draw of a NumPy bit generator's C interface, called with its state address
_NEXT_DOUBLE = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_uint64)


def unsupported(search: EventSearch) -> str | None:
    """Why ``search`` cannot run batched (None: it can)."""
    if not _kernels.HAVE_NUMBA:
        return "numba is not installed (or COSEARCH_NUMPY_KERNELS is set)"
    if not search._shared or search.communication != CommunicationSpec():
        return "the channel is not the perfect one (delay, range or loss set)"
    if search.repeat_looks not in ("none", "independent"):
        return f"repeat_looks {search.repeat_looks!r}"
    return None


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


class BatchedEventSearch:
    """The state of ``b`` copies of an EventSearch over ``search.model`` (one shared model
    and its look tables, all built here), and the compiled step over them.

    ``encoding`` holds the observation's tables: ``vp_xy`` (V, 2), ``pan_cs`` (pans, 2),
    ``tilt`` and ``zoom`` (float32, as the env encodes a pose)."""

    def __init__(self, search: EventSearch, b: int, encoding: dict[str, np.ndarray]) -> None:
        why = unsupported(search)
        if why is not None:
            raise ValueError(f"this search cannot run batched: {why}")
        model = search.model
        det = model.detection
        self.model, self.b = model, b
        m, n, n_vp, looks = model.m, model.n, len(model.region.viewpoints), det.n_looks
        self.m, self.n, self.n_looks = m, n, looks
        tables = [det.table(v) for v in range(n_vp)]
        upd = _stack([(t.upd_indptr, t.upd_cells, t.upd_vals) for t in tables])
        row = _stack([(t.b.indptr, t.cells, t.b.data) for t in tables])
        ev = _stack([(t.ev.indptr, t.ev_flat) for t in tables])
        support = det.support_cells
        support = np.arange(n) if support is None else support
        self.s = s = support.size
        lists = [c._lists for c in model.costs]  # (pan, tilt, zoom, recognizer) times
        self._tables = (
            np.asarray(model.region.neighbours, np.int64),
            np.array([det.look_components(f) for f in range(looks)], np.int64),
            np.stack([np.array(c._path) for c in model.costs]),
            *(np.stack([np.array(x[j]) for x in lists]) for j in range(4)),
            np.array([c._fixed for c in model.costs]),
            upd[0],
            upd[1].astype(np.int64),
            upd[2],
            row[0],
            row[1].astype(np.int64),
            row[2],
            ev[0],
            ev[1].astype(np.int64),
            search._dests.astype(np.int64),
            search._valid_looks.reshape(n_vp, -1),
            support.astype(np.int64),
            encoding["vp_xy"].astype(np.float32),
            encoding["pan_cs"].astype(np.float32),
            encoding["tilt"].astype(np.float32),
            encoding["zoom"].astype(np.float32),
        )
        # budget K, its tolerance, 1.0 where repeats carry no information, n
        self._params = np.array(
            [search.budget, BUDGET_TOL, float(search.repeat_looks == "none"), float(n)]
        )
        self.clocks = np.zeros((b, m))
        self.last = np.zeros((b, m))
        self.now = np.zeros(b)
        self.cam = np.zeros((b, m, 4), np.int64)  # viewpoint, pan, tilt, zoom
        self.live = np.zeros((b, m), np.bool_)
        self.ev_t = np.zeros((b, m))
        self.ev_kind = np.full((b, m), _NONE, np.int64)
        self.ev_row = np.zeros((b, m), np.int64)  # viewpoint * looks + look of a completion
        self.due = np.full(b, -1, np.int64)
        # rows 0 truth, 1 team (common prior), 2 + i agent i's belief: weights over the
        # support and c_out, their running totals and log scales (see Belief)
        self.w = np.zeros((b, m + 2, s + 1))
        self.tot = np.ones((b, m + 2))
        self.logs = np.zeros((b, m + 2))
        self.counts = np.zeros((b, m, n), np.int32)
        self.total = np.zeros((b, n), np.int32)
        self.frac = np.zeros((b, m, n), np.float32)  # each agent's E / (1 + E) as last read
        self.pend = np.zeros((b, m, _PENDING), np.int64)
        self.npend = np.full((b, m), _FULL, np.int64)
        self.fresh = np.zeros((b, n_vp + 1, looks), np.int8)  # as EventSearch._fresh[0]
        self.executed = np.zeros((b, n_vp * looks), np.bool_)
        self.known = np.zeros((b, m), np.int64)  # where every agent is known to be
        self.target = np.zeros(b, np.int64)
        self.found_by = np.full(b, -1, np.int64)
        self.found_time = np.full(b, -1.0)
        self._states = np.zeros(b, np.uint64)  # each copy's bit generator state address
        self._rngs: list[Any] = [None] * b  # kept alive while their addresses are in use
        self._draw: Any = None  # the next_double of the copies' bit generator type
        self._kernels = _compiled()
        self._search = search  # draws the episodes (its own state is not used)
        self._support = support

    def reset(self, k: int, rng: np.random.Generator, target: int | None = None) -> None:
        """A new episode in copy k, drawn from ``rng`` as EventSearch.reset draws it
        (``target`` fixes the target: n = outside); its hit tests draw from ``rng`` too.
        Then, as there: every belief at the common prior but the truth's, all agents due
        at time 0, the first of them deciding, nothing heard or executed."""
        ep, p0 = self._search.draw_episode(rng, target)
        s, truth = self.s, self._search._truth0
        team = self.w[k, 1]  # Belief._trusted(p0, support): the same values, the same sum
        team[:s] = p0[self._support]
        team[s] = p0[-1]
        self.w[k, 0] = truth._w
        self.w[k, 2:] = team
        self.tot[k] = float(team.sum())
        self.tot[k, 0] = truth._total
        self.logs[k] = 0.0
        self.logs[k, 0] = truth._log_scale
        self.clocks[k] = 0.0
        self.last[k] = 0.0
        self.now[k] = 0.0
        self.cam[k] = 0
        self.cam[k, :, 0] = ep.starts
        self.known[k] = ep.starts
        self.live[k] = True
        self.ev_t[k] = 0.0
        self.ev_kind[k] = _DECIDE
        self.ev_kind[k, 0] = _NONE  # popped: agent 0 decides first (ties go by index)
        self.due[k] = 0
        self.counts[k] = 0
        self.total[k] = 0
        self.npend[k] = _FULL
        self.fresh[k] = 1
        self.fresh[k, -1] = 0
        self.executed[k] = False
        self.target[k] = ep.target
        self.found_by[k] = -1
        self.found_time[k] = -1.0
        self.bind_rng(k, rng)

    def bind_rng(self, k: int, rng: np.random.Generator) -> None:
        """Copy k's hit tests draw from ``rng`` (as ``rng.random()`` would)."""
        c = rng.bit_generator.ctypes
        address = ctypes.cast(c.next_double, ctypes.c_void_p).value or 0
        if self._draw is None:
            self._draw, self._draw_address = _NEXT_DOUBLE(address), address
        elif address != self._draw_address:
            raise ValueError(
                f"every copy's generator must use one bit generator type; copy {k} has "
                f"{type(rng.bit_generator).__name__}"
            )
        self._rngs[k] = rng
        self._states[k] = c.state_address

    def step(
        self, actions: np.ndarray, out: dict[str, np.ndarray], clean: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """One decision (Discrete action move * looks + look) in every copy, the events up to
        its next decision, and the next decider's observation written into row k of
        ``out`` ("belief", "examined", "vector", "action_mask"; the belief row only on the
        support where ``clean[k]``). Returns (gain, gain_p, executed, hit_row, error):
        the sum of q (1 - t / K) and of the removed team mass over the completions, whether
        the decision was executed, the look row of a detection (-1: none; its own terms
        are :meth:`hit_terms`'s), and 1 where an update met a certain detection."""
        b = self.b
        actions = np.asarray(actions)
        if actions.shape != (b,) or not np.issubdtype(actions.dtype, np.integer):
            raise ValueError(f"actions must be {b} integers (one per copy), got {actions!r}")
        n_actions = self._tables[0].shape[1] * self.n_looks
        if actions.min() < 0 or actions.max() >= n_actions:
            raise ValueError(f"actions must lie in [0, {n_actions}), got {actions!r}")
        over = np.flatnonzero(self.due < 0)
        if over.size:
            raise ValueError(f"copy {int(over[0])}'s search is over: reset it first")
        gain, gain_p = np.zeros(b), np.zeros(b)
        executed = np.zeros(b, np.bool_)
        hit_row = np.full(b, -1, np.int64)
        error = np.zeros(b, np.int64)
        self._kernels.step(
            self._draw,
            self._states,
            np.asarray(actions, np.int64),
            self._state(),
            self._tables,
            self._params,
            (gain, gain_p, executed, hit_row, error),
            self._outputs(out),
            clean,
        )
        return gain, gain_p, executed, hit_row, error

    def observe(self, ks: np.ndarray, out: dict[str, np.ndarray], clean: np.ndarray) -> None:
        """Write the observation of copies ``ks``' agents due into ``out`` (as :meth:`step`)."""
        self._kernels.observe(
            np.asarray(ks, np.int64),
            self._state(),
            self._tables,
            self._params,
            self._outputs(out),
            clean,
        )

    def hit_terms(self, k: int) -> tuple[float, float]:
        """(q, p_f) of copy k's detecting look, as EventSearch computes them: P(f) under the
        truth and under the common prior, each capped at 1 (NumPy's dot products)."""
        r = int(self._hit_row(k))
        det = self.model.detection
        idx, val, _ = det.table(r // self.n_looks).update_args(r % self.n_looks)
        q = min(1.0, float(self.w[k, 0][idx] @ val) / self.tot[k, 0])
        p_f = min(1.0, float(self.w[k, 1][idx] @ val) / self.tot[k, 1])
        return q, p_f

    def team_mass(self, k: int) -> float:
        """Copy k's team mass left (the common prior's p0 prod (1 - b), as Belief.mass)."""
        return float(self.tot[k, 1] * math.exp(self.logs[k, 1]))

    def _hit_row(self, k: int) -> int:
        a = self.found_by[k]
        if a < 0:
            raise ValueError(f"copy {k} has not detected the target")
        return int(self.ev_row[k, a])

    def _state(self) -> tuple[np.ndarray, ...]:
        return (
            self.clocks,
            self.last,
            self.now,
            self.cam,
            self.live,
            self.ev_t,
            self.ev_kind,
            self.ev_row,
            self.due,
            self.w,
            self.tot,
            self.logs,
            self.counts,
            self.total,
            self.frac,
            self.pend,
            self.npend,
            self.fresh,
            self.executed,
            self.known,
            self.target,
            self.found_by,
            self.found_time,
        )

    def _outputs(self, out: dict[str, np.ndarray]) -> tuple[np.ndarray, ...]:
        b = self.b
        arrays = {key: out[key] for key in ("belief", "examined", "vector", "action_mask")}
        for key, a in arrays.items():  # a reshape of anything else would be a copy
            if not a.flags.c_contiguous or a.shape[0] != b:
                raise ValueError(f"out[{key!r}] must be a C-contiguous array of {b} rows")
        return (
            arrays["belief"].reshape(b, -1),
            arrays["examined"].reshape(b, -1),
            arrays["vector"],
            arrays["action_mask"],
        )


def _compiled() -> Any:
    """The compiled step and observation (numba, disk-cached), imported on first use."""
    from cosearch import _batched_kernels

    return _batched_kernels
