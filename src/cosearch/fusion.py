"""The team's common prior: p(c, tau_0) = sum_k w_k p(a_k, c), the fusion of the agents'
initial distributions."""

from __future__ import annotations

import numpy as np

from cosearch._checks import BELIEF_TOL, as_belief, as_nonnegative

__all__ = ["fuse_priors", "fuse_unchecked"]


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
