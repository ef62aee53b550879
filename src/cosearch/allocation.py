"""Detection probability of an effort allocation F = {f_1, ..., f_q} (the paper's global view)."""

from __future__ import annotations

import numpy as np

from cosearch._checks import as_belief, as_detection, check_cells
from cosearch.belief import bayes_update

__all__ = [
    "allocation_detection_probability",
    "lemma1_belief",
    "sequential_detection_probability",
]


def _inputs(p0: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p0 = as_belief(p0, "p0")
    B = as_detection(B, "B", ndim=2)
    check_cells(p0, B, "p0", "B")
    return p0, B


def allocation_detection_probability(p0: np.ndarray, B: np.ndarray) -> float:
    """P[F] by formula (4) in closed form: sum_c p0(c) [1 - prod_f (1 - b(c, f))].

    ``B`` has one row per action (shape (q, n)). The inclusion-exclusion sum of formula (4)
    factorises into this product, which makes Lemma 3 (order independence) evident.
    """
    p0, B = _inputs(p0, B)
    miss = np.prod(1.0 - B, axis=0)
    return float(p0[:-1] @ (1.0 - miss))


def sequential_detection_probability(p0: np.ndarray, B: np.ndarray) -> float:
    """P[F] by formula (2): P(f_1) + (1 - P(f_1)) P(f_2) + ..., updating the belief after each."""
    p0, B = _inputs(p0, B)
    p = p0
    p_fail = 1.0
    total = 0.0
    for b in B:
        p_f = float(p[:-1] @ b)
        total += p_fail * p_f
        p_fail *= 1.0 - p_f
        if p_fail <= 0.0:
            break
        p = bayes_update(p, b)
    return total


def lemma1_belief(p0: np.ndarray, B: np.ndarray) -> np.ndarray:
    """p^[k] after the q failed actions in B, by Lemma 1 (eq 3) in closed form.

    p^[k](c) = p0(c) prod_f (1 - b(c, f)) / prod_i (1 - P(f_i)); the denominator equals the
    mass left, sum_c p0(c) prod_f (1 - b(c, f)) + p0(c_out).
    """
    p0, B = _inputs(p0, B)
    out = p0.copy()
    out[:-1] *= np.prod(1.0 - B, axis=0)
    mass = out.sum()
    if mass <= 0.0:
        raise ValueError("B detects the target with certainty under p0; no failed sequence exists")
    return out / mass
