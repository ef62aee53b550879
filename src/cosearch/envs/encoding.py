"""The examined map of an observation: E / (1 + E) in float32, E(c) = sum_{j != i} E(a_j, c)
as agent i knows it, in [0, 1)."""

from __future__ import annotations

import numpy as np

from cosearch import _kernels
from cosearch.team import DeliveredExamination, ExaminationMaps


class ExaminedEncoding:
    """One float32 E / (1 + E) map per agent, refreshed only at the cells the core reports
    changed since that agent's previous read (:meth:`ExaminationMaps.changed_cells`), so an
    observation costs a copy instead of O(n) arithmetic."""

    def __init__(self, m: int, n: int) -> None:
        self._fraction = np.zeros((m, n), dtype=np.float32)

    def read(
        self,
        exam: ExaminationMaps | DeliveredExamination,
        agent: int,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """The agent's examined map now: a new array, or copied into ``out`` (n values)."""
        frac = self._fraction[agent]
        if out is None:
            out = np.empty_like(frac)
        flat = out.reshape(-1)  # a view when out is contiguous (e.g. a batch row), else a copy
        if flat.size != frac.size or not np.may_share_memory(flat, out):
            raise ValueError(f"out must be {frac.size} contiguous values, got shape {out.shape}")
        cells = exam.changed_cells(agent)
        if cells is None:  # one pass over the counts, not numpy's five
            _kernels.examined_fraction_all(frac, *exam.terms(agent), flat)
        else:
            # E changes only where a teammate broadcast; repeated cells are harmless
            _kernels.examined_fraction(frac, cells, *exam.terms(agent), flat)
        return out

    @staticmethod
    def decode(x: np.ndarray) -> np.ndarray:
        """The counts E from an examined map E / (1 + E) (float64, exact for the counts a
        float32 map can tell apart)."""
        x = np.asarray(x, dtype=np.float64)
        return np.rint(x / np.maximum(1.0 - x, 1e-12))
