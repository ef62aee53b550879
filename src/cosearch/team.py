"""The examination situation maps E(a_j, c): what each agent knows its teammates examined."""

from __future__ import annotations

import numpy as np

from cosearch import _kernels
from cosearch._checks import as_index, as_indices

__all__ = ["DeliveredExamination", "ExaminationMaps"]


class _ExaminedView:
    """The examined map E(c) = sum_{j != i} E(a_j, c) that agent i knows, and which of its
    cells changed since the agent's last read (:meth:`changed_cells`), so that an encoding
    of it (the env's float32 E / (1 + E)) is refreshed where it changed, not over all n."""

    _MAX_STALE = 256  # pending changes per agent before a full recompute is cheaper

    def __init__(self, m: int, n: int) -> None:
        self._m, self._n = m, n
        self._stale: list[list[np.ndarray] | None] = [None] * m  # None: every cell

    @property
    def m(self) -> int:
        """Team size."""
        return self._m

    @property
    def n(self) -> int:
        """Number of cells."""
        return self._n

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

    def changed_cells(self, agent: int) -> np.ndarray | None:
        """The cells where ``agent``'s E(c) may have changed since its previous call (cells
        may repeat; E(c) there is ``plus[c] - minus[c]`` of :meth:`terms`), or None when
        every cell may have (the first read of an episode, or after many changes: read
        :meth:`others`); the record then starts afresh."""
        stale = self._stale[agent]
        self._stale[agent] = []
        if stale is None:
            return None
        if not stale:
            return np.zeros(0, dtype=np.intp)
        return np.concatenate(stale) if len(stale) > 1 else stale[0]

    def terms(self, agent: int) -> tuple[np.ndarray, np.ndarray]:
        """(plus, minus), (n,) int32 each: E(c) = plus[c] - minus[c] as ``agent`` knows it
        (the maps' own arrays, not to be written: a kernel reads the few cells it needs
        instead of a gathered copy)."""
        raise NotImplementedError

    def reset(self) -> None:
        """A new episode: nobody has heard anything; every cell counts as changed."""
        self._stale = [None] * self.m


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

    def terms(self, agent: int) -> tuple[np.ndarray, np.ndarray]:
        """(total, the agent's own row): E_i = total - own."""
        return self.total, self.counts[agent]

    def reset(self) -> None:
        """Forget every broadcast (a new episode)."""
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
        self._nothing = np.zeros(n, dtype=np.int32)  # the minus of :meth:`terms`
        self._nothing.flags.writeable = False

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
        """E_i(c) = sum_{j != agent} E(a_j, c) as delivered to ``agent`` (a new array)."""
        return self.counts[as_index(agent, self.m, "agent")].copy()

    def _others_at(self, agent: int, cells: np.ndarray) -> np.ndarray:
        return self.counts[agent][cells]

    def terms(self, agent: int) -> tuple[np.ndarray, np.ndarray]:
        """(what the agent received, zeros)."""
        return self.counts[agent], self._nothing

    def reset(self) -> None:
        """Forget every delivery (a new episode)."""
        super().reset()
        self.counts[:] = 0
