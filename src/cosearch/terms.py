"""The paper's team terms: the external stimulus ES(f) (eq 6), the sensible probability
S_prob and examination E_s of a position (eq 7), the coordination factor D (eq 9) and the
learning rule of its distance weights w_ij."""

from __future__ import annotations

from typing import Any

import numpy as np

from cosearch._checks import BELIEF_TOL, as_nonnegative

__all__ = [
    "coordination",
    "examined_sums",
    "external_stimulus",
    "sensed_examination",
    "sensible_probability",
    "update_distance_weights",
]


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
