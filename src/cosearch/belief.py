"""Beliefs over the cells and c_out, and the Bayes update after a failed action.

Convention: a belief is a float64 vector of length n + 1; entry n is c_out, the target
being outside the region. Detection vectors ``b`` have length n (c_out is never seen).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from scipy import sparse

from cosearch import _kernels
from cosearch._checks import as_belief, as_detection, as_indices, check_cells

__all__ = ["Belief", "CertainDetection", "bayes_update", "detection_probability"]


class CertainDetection(ValueError):
    """A Bayes update after a failure of a look that detects the target with certainty:
    the failure is impossible (no mass is left to renormalise)."""


def detection_probability(p: np.ndarray, b: np.ndarray) -> float:
    """P(f) = sum_c p(c) b(c, f), eq (1)."""
    p = as_belief(p, "p")
    b = as_detection(b, "b")
    check_cells(p, b)
    return float(p[:-1] @ b)


def bayes_update(p: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Belief after a failed action: p(c) (1 - b(c)) / (1 - P(f)), over the n cells and c_out.

    Returns a new array; ``p`` is not modified. Raises if the action cannot fail (P(f) = 1).
    """
    p = as_belief(p, "p")
    b = as_detection(b, "b")
    check_cells(p, b)
    out = p.copy()
    out[:-1] *= 1.0 - b
    total = out.sum()
    if total <= 0.0:
        raise ValueError("b detects the target with certainty under p; a failure is impossible")
    out /= total
    return out


class Belief:
    """A belief kept as unnormalised weights with a running total.

    An update touches only the cells of the action's influence range Omega(f), so its cost
    is O(|Omega(f)|), not O(n). The weights are rescaled (O(n), rarely) before the total can
    underflow, and the log of the accumulated scale is kept so that ``mass`` is the exact
    unnormalised mass p0 * prod(1 - b): for the team-consistent belief, 1 - mass is P[F].
    """

    # The running total loses relative precision as it shrinks (each subtraction errs by
    # ~eps times the last exact total), so it is recomputed exactly and the weights rescaled
    # to 1 once it falls below _RESCALE; that is O(n) once per 1000-fold drop. Updates drop
    # weights below _FLUSH to zero (see cosearch._kernels).
    _RESCALE = 1e-3
    _FLUSH = _kernels.FLUSH

    def __init__(self, p0: np.ndarray, cells: np.ndarray | None = None) -> None:
        """``cells``: the sorted flat indices of the only cells that can hold mass (a
        support). The weights are then kept over those cells and c_out alone, so the
        working set shrinks with the support, and update indices are positions in
        ``cells``. Without it, the weights cover all n cells."""
        p0 = as_belief(p0, "p0")
        self._n = p0.shape[0] - 1
        if cells is None:
            self._cells = None
            self._w = p0.copy()
        else:
            cells = np.asarray(cells, dtype=np.intp)
            if cells.ndim != 1 or np.any(np.diff(cells) <= 0):
                raise ValueError("cells must be a sorted 1-D array of distinct cell indices")
            if cells.size and not (cells[0] >= 0 and cells[-1] < self._n):
                raise ValueError(f"cells must lie in [0, {self._n}), got [{cells[0]}, {cells[-1]}]")
            off = p0[:-1].copy()
            off[cells] = 0.0
            if off.any():
                raise ValueError(f"p0 has mass {off.sum():.3g} off the given cells")
            self._cells = cells
            self._w = np.append(p0[cells], p0[-1])
        self._total = float(self._w.sum())
        self._log_scale = 0.0

    @classmethod
    def _trusted(cls, p0: np.ndarray, cells: np.ndarray | None) -> Belief:
        """``Belief(p0, cells)`` without its O(n) checks, for a prior that is a
        distribution on the support by construction (the fusion of the model's priors at
        every reset); the same weights and total."""
        out = cls.__new__(cls)
        out._n = p0.shape[0] - 1
        out._cells = None if cells is None else np.asarray(cells, dtype=np.intp)
        out._w = p0.copy() if cells is None else np.append(p0[cells], p0[-1])
        out._total = float(out._w.sum())
        out._log_scale = 0.0
        return out

    @property
    def n(self) -> int:
        """Number of cells in the region (c_out excluded)."""
        return self._n

    @property
    def weights(self) -> tuple[np.ndarray, float, float]:
        """The unnormalised state ``(w, total, log_scale)``: the weights over the support
        positions then c_out (read-only view), their sum and the log of the scale; the
        probabilities are w / total and the mass total * exp(log_scale). The batched
        engine starts its copies from it."""
        w = self._w.view()
        w.flags.writeable = False
        return w, self._total, self._log_scale

    @property
    def mass(self) -> float:
        """Unnormalised mass left: p0 . prod_f (1 - b(., f)) summed over all cells and c_out."""
        return self._total * math.exp(self._log_scale)

    def probabilities(self, out: np.ndarray | None = None) -> np.ndarray:
        """The normalised belief over the n cells and c_out (a fresh array, or written into
        ``out``)."""
        if self._cells is None:
            return np.multiply(self._w, 1.0 / self._total, out=out)
        if out is None:
            out = np.zeros(self._n + 1)
        else:
            out[:] = 0
        inv = 1.0 / self._total
        out[self._cells] = self._w[:-1] * inv
        out[-1] = self._w[-1] * inv
        return out

    def cell_probabilities(
        self, dtype: type = np.float64, out: np.ndarray | None = None, clean: bool = False
    ) -> np.ndarray:
        """The normalised belief over the n cells (c_out left out), as a new ``dtype`` array
        or written into ``out`` (n contiguous values of its own dtype, e.g. a batch row).
        ``clean``: ``out`` is known to be 0 off this belief's support (it last held a
        belief over the same cells), so only the support is written."""
        if out is None:
            flat = out = np.empty(self._n, dtype)
            clean = False
        else:
            flat = out.reshape(-1)  # a view when out is contiguous, else a copy
            if flat.size != self._n or not np.may_share_memory(flat, out):
                raise ValueError(f"out must be {self._n} contiguous values, got shape {out.shape}")
        if self._cells is None:
            np.copyto(flat, self._w[:-1], casting="same_kind")
            flat *= flat.dtype.type(1.0 / self._total)
        else:
            _kernels.scatter_scaled(flat, self._cells, self._w, 1.0 / self._total, not clean)
        return out

    def position_probabilities(self) -> np.ndarray:
        """The normalised belief over its weight positions (the ``cells`` of a support, or
        all n cells), c_out left out: the vector :attr:`LookTable.b_support` scores."""
        return self._w[:-1] / self._total

    def outside_probability(self) -> float:
        """p(a_i, c_out): the normalised probability that the target is outside the region."""
        return float(self._w[-1] / self._total)

    def detection_probability(self, idx: np.ndarray, vals: np.ndarray) -> float:
        """P(f) of a sparse detection vector (weight positions ``idx`` with values ``vals``:
        cells, or positions in ``cells`` for a belief over a support), eq (1)."""
        idx, vals = self._checked(idx, vals)
        return float(self._w[idx] @ vals) / self._total

    def score(self, matrix: np.ndarray | sparse.spmatrix) -> np.ndarray:
        """P(f) for every row of a sparse (q, n) detection matrix, as one product."""
        if self._cells is None:
            return matrix @ self._w[:-1] / self._total
        return matrix @ self.cell_probabilities()

    def update(self, idx: np.ndarray, vals: np.ndarray, miss: np.ndarray | None = None) -> float:
        """Bayes update after the action (idx, vals) failed; returns its P(f) before the update.

        ``idx`` holds distinct weight positions (as every detection row does): cells, or
        positions in ``cells`` for a belief over a support; ``vals`` in [0, 1]. ``miss`` =
        1 - vals may be passed precomputed (the detection cache keeps it). Checked at
        O(len(idx)); raises :class:`CertainDetection` if the action cannot fail.
        """
        idx, vals = self._checked(idx, vals)
        if miss is None:
            miss = 1.0 - vals
        else:
            miss = as_detection(miss, "miss")
            if miss.shape != vals.shape or np.any(np.abs(miss - (1.0 - vals)) > 1e-12):
                raise ValueError("miss must equal 1 - vals, entry by entry")
        return self._update(idx, vals, miss)

    def _checked(self, idx: object, vals: object) -> tuple[np.ndarray, np.ndarray]:
        idx = as_indices(idx, self._w.size - 1, "idx", distinct=True)
        vals = as_detection(vals, "vals")
        if vals.shape != idx.shape:
            raise ValueError(f"vals must have the shape of idx {idx.shape}, got {vals.shape}")
        return idx, vals

    def _update(self, idx: np.ndarray, vals: np.ndarray, miss: np.ndarray) -> float:
        """:meth:`update` without the checks, for the rows of a look table."""
        return self._settle(_kernels.update(self._w, idx, vals, miss, self._total))

    def _settle(self, removed: float) -> float:
        """The bookkeeping of an update that took ``removed`` off the weights: P(f)."""
        remaining = self._total - removed
        if remaining <= 0.0:  # the weights are left as they were (see _kernels.update)
            raise CertainDetection(
                "action detects the target with certainty; a failure is impossible"
            )
        p_f = removed / self._total
        self._total = remaining
        if remaining < self._RESCALE:
            self._rescale()
        return p_f

    @staticmethod
    def _update_three(
        beliefs: tuple[Belief, Belief, Belief], idx: np.ndarray, vals: np.ndarray, miss: np.ndarray
    ) -> tuple[float, float, float]:
        """:meth:`_update` of three beliefs over the same cells (or support) by one failed
        action, in one compiled call; returns the three P(f)."""
        a, b, c = beliefs
        removed = _kernels.update3(a._w, b._w, c._w, idx, vals, miss, a._total, b._total, c._total)
        return a._settle(removed[0]), b._settle(removed[1]), c._settle(removed[2])

    def _rescale(self) -> None:
        # Recompute the total exactly too, so rounding in the running total cannot build up.
        total = float(self._w.sum())
        if total <= 0.0:  # the running total was positive by rounding alone
            raise CertainDetection("belief has no mass left; every cell was ruled out")
        self._w /= total
        self._w[self._w < self._FLUSH] = 0.0
        self._log_scale += math.log(total)
        self._total = float(self._w.sum())

    def copy(self) -> Belief:
        """An independent copy (its own weights)."""
        other = Belief.__new__(Belief)
        other._n = self._n
        other._cells = self._cells  # shared: never written
        other._w = self._w.copy()
        other._total = self._total
        other._log_scale = self._log_scale
        return other
