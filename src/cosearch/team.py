"""Team knowledge: examination situation maps, external stimuli, coordination, fusion."""

from __future__ import annotations

from typing import Any

import numpy as np

from cosearch import _kernels
from cosearch._checks import BELIEF_TOL, as_belief, as_index, as_indices, as_nonnegative

__all__ = [
    "DeliveredExamination",
    "ExaminationMaps",
    "coordination",
    "examined_sums",
    "external_stimulus",
    "fuse_priors",
    "sensed_examination",
    "sensible_probability",
    "update_distance_weights",
]


class _ExaminedView:
    """The examined map E(c) = sum_{j != i} E(a_j, c) that agent i knows, with its float32
    E / (1 + E) for observations refreshed only at cells that changed since the last read,
    so an observation costs a copy instead of O(n) arithmetic."""

    _MAX_STALE = 256  # pending changes per agent before a full recompute is cheaper

    def __init__(self, m: int, n: int) -> None:
        self._fraction = np.zeros((m, n), dtype=np.float32)
        self._stale: list[list[np.ndarray] | None] = [[] for _ in range(m)]  # None: all

    @property
    def m(self) -> int:
        return self._fraction.shape[0]

    @property
    def n(self) -> int:
        return self._fraction.shape[1]

    def others(self, agent: int) -> np.ndarray:
        raise NotImplementedError

    def others_at(self, agent: int, cells: np.ndarray) -> np.ndarray:
        """sum_{j != agent} E(a_j, c) as ``agent`` knows it, for the given cells only:
        O(len(cells)), the indices checked."""
        agent = as_index(agent, self.m, "agent")
        return self._others_at(agent, as_indices(cells, self.n, "cells"))

    def _others_at(self, agent: int, cells: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _changed(self, agent: int, cells: np.ndarray) -> None:
        stale = self._stale[agent]
        if stale is not None:
            stale.append(cells)
            if len(stale) > self._MAX_STALE:  # an agent that seldom reads: redo it all
                self._stale[agent] = None

    def others_fraction(self, agent: int) -> np.ndarray:
        """E / (1 + E) in float32 with E = sum_{j != agent} E(a_j, c): the examined map of
        an observation (a new array)."""
        stale, frac = self._stale[agent], self._fraction[agent]
        if stale is None:
            np.copyto(frac, self.others(agent), casting="unsafe")
            np.divide(frac, frac + np.float32(1.0), out=frac)
            self._stale[agent] = []
        elif stale:
            # E(agent) changes only where a teammate broadcast; repeated cells are harmless
            cells = np.concatenate(stale) if len(stale) > 1 else stale[0]
            e = self._others_at(agent, cells).astype(np.float32)
            frac[cells] = e / (e + np.float32(1.0))
            stale.clear()
        return frac.copy()

    def reset(self) -> None:
        self._fraction[:] = 0
        self._stale = [[] for _ in range(self.m)]


class ExaminationMaps(_ExaminedView):
    """The examination situation maps E(a_j, c) of a team of m agents over n cells.

    In the paper every agent a_i keeps E(a_j, c) for every other agent a_j, updated from a_j's
    broadcasts: for all c in EV(f), E(a_j, c) += 1. A broadcast reaches every teammate, so
    those m - 1 copies of a_j's map are equal; they are stored once, and agent i's knowledge is
    the view that leaves out its own row (``of``, ``others``). A broadcast then costs
    O(|EV(f)|), not O(m |EV(f)|).
    """

    def __init__(self, m: int, n: int) -> None:
        super().__init__(m, n)
        self.counts = np.zeros((m, n), dtype=np.int32)  # row j: cells broadcast by a_j
        self.total = np.zeros(n, dtype=np.int32)

    def receive(self, sender: int, ev_cells: np.ndarray) -> int:
        """Every teammate of ``sender`` records its broadcast of EV(f) (distinct cells).

        Returns how many of those cells some other agent had already examined.
        """
        sender = as_index(sender, self.m, "sender")
        return self._receive(sender, as_indices(ev_cells, self.n, "ev_cells", distinct=True))

    def _receive(self, sender: int, ev_cells: np.ndarray) -> int:
        """:meth:`receive` without the checks, for the EV(f) of a look table."""
        for i in range(self.m):
            if i != sender:
                self._changed(i, ev_cells)
        return _kernels.broadcast(self.counts[sender], self.total, ev_cells)

    def of(self, agent: int, other: int) -> np.ndarray:
        """E(a_other, c) as ``agent`` knows it (read-only view)."""
        agent, other = as_index(agent, self.m, "agent"), as_index(other, self.m, "other")
        if agent == other:
            raise ValueError(f"agent {agent} keeps no examination map of itself")
        view = self.counts[other]
        view.flags.writeable = False
        return view

    def others(self, agent: int) -> np.ndarray:
        """sum_{j != agent} E(a_j, c) over all cells (a new array)."""
        return self.total - self.counts[as_index(agent, self.m, "agent")]

    def _others_at(self, agent: int, cells: np.ndarray) -> np.ndarray:
        return self.total[cells] - self.counts[agent][cells]

    def reset(self) -> None:
        super().reset()
        self.counts[:] = 0
        self.total[:] = 0


class DeliveredExamination(_ExaminedView):
    """Examination situation maps built only from the broadcasts each agent received.

    With a lossy or delayed channel teammates know different things, so each receiver i
    keeps its own sum E_i(c) = sum_{j != i} E(a_j, c) over the EV(f) of the teammates'
    operations delivered to it (the sum is all that ES, E_s and the observations read).
    """

    def __init__(self, m: int, n: int) -> None:
        super().__init__(m, n)
        self.counts = np.zeros((m, n), dtype=np.int32)  # row i: what agent i has received

    def deliver(self, receivers: list[int] | np.ndarray, ev_cells: np.ndarray) -> None:
        """Each of ``receivers`` records one teammate operation's EV(f) (distinct cells)."""
        receivers = as_indices(np.asarray(receivers), self.m, "receivers", distinct=True)
        self._deliver(receivers, as_indices(ev_cells, self.n, "ev_cells", distinct=True))

    def _deliver(self, receivers: list[int] | np.ndarray, ev_cells: np.ndarray) -> None:
        """:meth:`deliver` without the checks, for the EV(f) of a look table."""
        if len(receivers) == 1:
            self.counts[receivers[0]][ev_cells] += 1
        else:
            _kernels.deliver(self.counts, np.asarray(receivers, dtype=np.intp), ev_cells)
        for j in receivers:
            self._changed(j, ev_cells)

    def others(self, agent: int) -> np.ndarray:
        return self.counts[as_index(agent, self.m, "agent")].copy()

    def _others_at(self, agent: int, cells: np.ndarray) -> np.ndarray:
        return self.counts[agent][cells]

    def reset(self) -> None:
        super().reset()
        self.counts[:] = 0


def external_stimulus(omega: Any, examined_by_others: np.ndarray) -> np.ndarray | float:
    """ES(f) = sum_{c in Omega(f)} sum_{j != i} E(a_j, c), eq (6).

    ``omega`` is the cell index array of one action's Omega(f), or a sparse (q, n) matrix whose
    nonzero pattern gives Omega of q actions (all scored in one product).
    """
    if isinstance(omega, np.ndarray):
        return float(examined_by_others[omega].sum())
    pattern = omega.copy()
    pattern.data = np.ones_like(pattern.data)
    return examined_sums(pattern, examined_by_others)


def examined_sums(pattern: Any, examined: np.ndarray, normalised: bool = False) -> np.ndarray:
    """Per row of a 0/1 sparse cell pattern (q, n): sum_{c in row} E(c), the batched
    ES(f) of eq (6) (rows Omega(f)) or E_s(x, y) of eq (7) (rows SS(x, y)); with
    ``normalised`` the fraction of the row's cells with E(c) > 0, in [0, 1]."""
    if not normalised:
        return pattern @ examined.astype(np.float64)
    sizes = np.maximum(np.diff(pattern.indptr), 1)
    return (pattern @ (examined > 0).astype(np.float64)) / sizes


def sensible_probability(p: np.ndarray, sensed: np.ndarray) -> float:
    """S_prob(x, y): the belief summed over the sensed sphere SS(x, y) of a position."""
    return float(p[sensed].sum())


def sensed_examination(examined_by_others: np.ndarray, sensed: np.ndarray) -> float:
    """E_s(x, y) = sum_{c in SS(x, y)} sum_{j != i} E(a_j, c), eq (7)."""
    return float(examined_by_others[sensed].sum())


def coordination(xy: np.ndarray, others_xy: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """D(x, y) = sum_{j != i} w_ij ||(x, y) - (x_j, y_j)||, eq (9), for one or many (x, y)."""
    xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    dist = np.linalg.norm(xy[:, None, :] - np.asarray(others_xy)[None, :, :], axis=-1)
    return dist @ np.asarray(weights, dtype=np.float64)


def update_distance_weights(weights: np.ndarray, distances: np.ndarray, delta: float) -> np.ndarray:
    """The paper's rule after a successful search: w_ij <- delta w_ij + (1 - delta) l_ij / l_sum.

    ``weights`` and ``distances`` cover the other agents j != i; the result still sums to 1.
    """
    w = as_nonnegative(weights, "weights", ndim=1)
    if abs(w.sum() - 1.0) > BELIEF_TOL:
        raise ValueError(f"weights must sum to 1, got {w.sum()!r}")
    l = as_nonnegative(distances, "distances", ndim=1)
    if l.shape != w.shape:
        raise ValueError(f"distances must have shape {w.shape}, got {l.shape}")
    if not 0.0 <= delta <= 1.0:
        raise ValueError(f"delta must lie in [0, 1], got {delta!r}")
    total = l.sum()
    share = l / total if total > 0 else np.full_like(w, 1.0 / w.size)
    return delta * w + (1.0 - delta) * share


def fuse_priors(priors: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Common initial distribution p(c, tau_0) = sum_k w_k p(a_k, c), weights >= 0 summing to 1."""
    priors = as_nonnegative(priors, "priors", ndim=2)
    weights = as_nonnegative(weights, "weights", ndim=1)
    if weights.shape[0] != priors.shape[0]:
        raise ValueError(
            f"weights must have one entry per prior ({priors.shape[0]}), got {weights.shape[0]}"
        )
    if abs(weights.sum() - 1.0) > BELIEF_TOL:
        raise ValueError(f"weights must sum to 1, got {weights.sum()!r}")
    for k, row in enumerate(priors):
        as_belief(row, f"priors[{k}]")
    return fuse_unchecked(priors, weights)


def fuse_unchecked(priors: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """:func:`fuse_priors` without its argument checks, for priors and weights validated
    already (the environment's reset path)."""
    return weights @ priors
