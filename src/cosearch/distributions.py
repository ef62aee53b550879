"""Target distributions: the scenario's truth, agents' priors and the uniform prior."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cosearch import _kernels
from cosearch._checks import as_belief
from cosearch.region import FREE, WALL, Region

__all__ = [
    "make_prior",
    "misleading_distribution",
    "misleading_picks",
    "misleading_rows",
    "misleading_weights",
    "prior_rows",
    "sample_target",
    "surface_cells",
    "true_distribution",
    "uniform_prior",
]


def surface_cells(region: Region, weights: dict[str, float]) -> np.ndarray:
    """Weight of every cell as a resting place: free cells on the floor or on top of
    furniture, weighted by ``weights['floor']`` or by the furniture's kind (flat, length n)."""
    labels = region.labels
    out = np.zeros(labels.shape)
    free = labels == FREE
    out[0][free[0]] = weights["floor"]
    below = labels[:-1]
    on_top = free[1:] & (below != FREE) & (below != WALL)
    for k, kind in enumerate(region.furniture_kinds):
        out[1:][on_top & (below == 2 + k)] = weights[kind]
    return out.ravel()


def _with_outside(inside: np.ndarray, p_out: float) -> np.ndarray:
    if isinstance(p_out, bool) or not isinstance(p_out, int | float | np.number):
        raise ValueError(f"p_out must be a number in [0, 1], got {p_out!r}")
    if not 0.0 <= p_out <= 1.0:  # NaN too
        raise ValueError(f"p_out must be a probability in [0, 1], got {p_out!r}")
    total = inside.sum()
    if total <= 0:
        raise ValueError("distribution has no mass inside the region")
    return np.append(inside * ((1.0 - p_out) / total), p_out)


def true_distribution(region: Region, weights: dict[str, float], p_out: float) -> np.ndarray:
    """The scenario's truth: mass on top surfaces of furniture and floor, plus p_out."""
    return _with_outside(surface_cells(region, weights), p_out)


def uniform_prior(region: Region, p_out: float = 0.5) -> np.ndarray:
    """The paper's uninformed prior: (1 - p_out) / n on every cell a target can occupy.

    Solid cells cannot hold the target's centre, so n counts the free cells here.
    """
    return _with_outside((~region.solid.ravel()).astype(np.float64), p_out)


def misleading_distribution(
    region: Region, surface: np.ndarray, rng: np.random.Generator, spots: int = 3
) -> np.ndarray:
    """A wrong but plausible belief over the cells: on the cells where a target can rest
    (``surface`` > 0, from :func:`surface_cells`), a Gaussian of 0.5 m around each of
    ``spots`` such cells drawn at random, ignoring where the truth puts its mass; no c_out
    entry (length n)."""
    cand = np.flatnonzero(surface)
    out = np.zeros(region.n)
    out[cand] = misleading_weights(region.cell_centres()[cand], rng, spots)
    return out


def misleading_weights(
    centres: np.ndarray, rng: np.random.Generator, spots: int = 3, width: float = 0.5
) -> np.ndarray:
    """:func:`misleading_distribution` on the k resting cells with ``centres`` (k, 3): the
    largest of ``spots`` Gaussians of standard deviation ``width`` metres centred on cells
    drawn at random."""
    centres = np.asarray(centres, dtype=np.float64)
    return misleading_rows(centres.T, misleading_picks(centres, rng, spots)[None], width)[0]


def misleading_picks(centres: np.ndarray, rng: np.random.Generator, spots: int = 3) -> np.ndarray:
    """(spots, 3): the centres of :func:`misleading_weights`'s Gaussians, drawn from ``rng``
    (the only draw it makes)."""
    k = len(centres)
    return centres[rng.choice(k, size=min(spots, k), replace=False)]


def misleading_rows(xyz: np.ndarray, picks: np.ndarray, width: float = 0.5) -> np.ndarray:
    """(a, k) :func:`misleading_weights` of a agents at once from the cells' coordinates
    ``xyz`` (3, k) and each agent's ``picks`` (a, spots, 3); row r equals the single call
    with picks[r], value for value."""
    d2 = np.empty((len(picks), xyz.shape[1]))
    _kernels.nearest_square_distance(xyz, picks, d2)
    arg = -d2 / (2.0 * width * width)
    # exp is exactly 0 below -746 and ~13x slower there than on normal results: skip those
    return np.exp(arg, out=np.zeros_like(arg), where=arg > -746.0)


def make_prior(
    truth: np.ndarray,
    misleading: np.ndarray,
    reliability: float,
    p_out: float,
) -> np.ndarray:
    """An agent's prior: reliability * truth + (1 - reliability) * misleading over the cells,
    normalised to 1 - p_out, with its own p_out for c_out."""
    truth = as_belief(truth, "truth")
    if not 0.0 <= reliability <= 1.0:
        raise ValueError(f"reliability must lie in [0, 1], got {reliability!r}")
    if not 0.0 <= p_out < 1.0:
        raise ValueError(f"p_out must lie in [0, 1), got {p_out!r}")
    t = truth[:-1] / max(truth[:-1].sum(), 1e-300)
    return prior_rows(t, np.asarray(misleading)[None], [reliability], [p_out])[0]


def prior_rows(
    truth_cells: np.ndarray,
    misleading: np.ndarray,
    reliabilities: Sequence[float],
    p_outs: Sequence[float],
) -> np.ndarray:
    """(a, k + 1) :func:`make_prior` of a agents at once, unchecked: ``truth_cells`` the
    truth over the k cells normalised to 1, ``misleading`` (a, k); row r equals the single
    call with reliabilities[r] and p_outs[r], value for value."""
    rel = np.asarray(reliabilities, dtype=np.float64)[:, None]
    p_out = np.asarray(p_outs, dtype=np.float64)[:, None]
    m = misleading / np.maximum(misleading.sum(axis=1, keepdims=True), 1e-300)
    inside = rel * truth_cells + (1.0 - rel) * m
    total = inside.sum(axis=1, keepdims=True)
    if np.any(total <= 0):
        raise ValueError("distribution has no mass inside the region")
    return np.concatenate([inside * ((1.0 - p_out) / total), p_out], axis=1)


def sample_target(p: np.ndarray, rng: np.random.Generator) -> int:
    """Draw the target's cell from a distribution; n (the last index) means outside."""
    p = as_belief(p, "p")
    return int(rng.choice(p.size, p=p))
