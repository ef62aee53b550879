"""Reference limits on P[F] within the budget K, for small instances.

An instance gives each agent a finite set of actions (rows of a detection matrix B_i, shape
(q_i, n)) with fixed times t_i (q_i,), and the budget K per agent. Fixed times mean no
order-dependent costs (no travel or slew), which is what makes the belief, and P[F], a
function of how often each action was used (Lemma 1): P[F] = sum_c p0(c) [1 - prod_f
(1 - b(c, f))^(k_f)].
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from cosearch.model import SearchModel

from cosearch._checks import as_belief, as_detection, as_nonnegative
from cosearch.knowledge import fits_budget

__all__ = [
    "count_vectors",
    "fixed_view_instance",
    "greedy_index_allocation",
    "optimal_allocation",
    "relaxation_bound",
]


def _instance(
    p0: np.ndarray, B_list: list[np.ndarray], t_list: list[np.ndarray]
) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    p0 = as_belief(p0, "p0")
    if len(B_list) != len(t_list) or not B_list:
        raise ValueError("need one (B, t) pair per agent, at least one agent")
    Bs, ts = [], []
    for i, (B, t) in enumerate(zip(B_list, t_list, strict=True)):
        B = as_detection(B, f"B[{i}]", ndim=2)
        t = as_nonnegative(t, f"t[{i}]", ndim=1)
        if B.shape[1] != p0.size - 1 or t.shape != (B.shape[0],):
            raise ValueError(f"B[{i}] must be (q, {p0.size - 1}) with t[{i}] of length q")
        if np.any(t <= 0):
            raise ValueError(f"t[{i}] must be positive, got minimum {t.min()!r}")
        Bs.append(B)
        ts.append(t)
    return p0, Bs, ts


def count_vectors(times: np.ndarray, budget: float) -> np.ndarray:
    """Every count vector k (how often each action is used) with sum_f k_f t_f <= budget."""
    q = len(times)
    out: list[list[int]] = []
    counts = [0] * q

    def rec(f: int, left: float) -> None:
        if f == q:
            out.append(counts.copy())
            return
        k = 0
        while fits_budget(k * times[f], left):
            counts[f] = k
            rec(f + 1, left - k * times[f])
            k += 1
        counts[f] = 0

    rec(0, budget)
    return np.array(out, dtype=np.int64).reshape(-1, q)


def _miss(B: np.ndarray, K: np.ndarray) -> np.ndarray:
    """prod_f (1 - b(c, f))^(k_f) for every count vector (rows of K): (len(K), n)."""
    with np.errstate(divide="ignore"):
        log_miss = np.log1p(-B)  # -inf where b = 1
    out = np.empty((len(K), B.shape[1]))
    for a in range(0, len(K), 4096):
        chunk = K[a : a + 4096]
        used = chunk > 0
        # 0 * -inf must stay 0 for unused actions
        out[a : a + 4096] = np.exp(
            np.where(used[:, :, None], chunk[:, :, None] * log_miss, 0).sum(1)
        )
    return out


def optimal_allocation(
    p0: np.ndarray, B_list: list[np.ndarray], t_list: list[np.ndarray], budget: float
) -> tuple[float, list[np.ndarray]]:
    """The exact optimum of P[F] within ``budget`` per agent, for one or two agents.

    Dynamic programming over the counts of failed actions: every count vector within the
    budget is a state whose P[F] is known in closed form, so the optimum is the best state.
    Returns (P*, the optimal count vector of each agent).
    """
    p0, Bs, ts = _instance(p0, B_list, t_list)
    if len(Bs) > 2:
        raise ValueError(f"optimal_allocation handles 1 or 2 agents, got {len(Bs)}")
    cells = p0[:-1]
    Ks = [count_vectors(t, budget) for t in ts]
    Ms = [_miss(B, K) for B, K in zip(Bs, Ks, strict=True)]
    if len(Bs) == 1:
        left = Ms[0] @ cells
        a = int(np.argmin(left))
        return float(cells.sum() - left[a]), [Ks[0][a]]
    weighted = Ms[0] * cells
    best, arg = np.inf, (0, 0)
    for a in range(0, len(weighted), 2048):
        left = weighted[a : a + 2048] @ Ms[1].T  # mass left inside for each pair
        k = int(np.argmin(left))
        if left.flat[k] < best:
            best = float(left.flat[k])
            arg = (a + k // left.shape[1], k % left.shape[1])
    return float(cells.sum() - best), [Ks[0][arg[0]], Ks[1][arg[1]]]


def relaxation_bound(
    p0: np.ndarray, B_list: list[np.ndarray], t_list: list[np.ndarray], budget: float
) -> float:
    """Upper bound on P[F] within the budget: the concave relaxation
    max_x sum_c p0(c) [1 - exp(-sum_f x_f lambda_cf)], lambda_cf = -ln(1 - b(c, f)),
    over real x >= 0 with sum_f t_f x_f <= K for each agent (its optimum is >= every
    integer allocation's P[F])."""
    p0, Bs, ts = _instance(p0, B_list, t_list)
    cells = p0[:-1]
    lam = -np.log1p(-np.minimum(np.vstack(Bs), 1.0 - 1e-12))  # (q, n)
    t = np.concatenate(ts)
    owner = np.concatenate([np.full(len(x), i) for i, x in enumerate(ts)])

    def negative(x: np.ndarray) -> tuple[float, np.ndarray]:
        e = np.exp(-(x @ lam))
        return -(cells @ (1.0 - e)), -(lam @ (cells * e))

    cons = [
        {"type": "ineq", "fun": (lambda x, i=i: budget - t[owner == i] @ x[owner == i]),
         "jac": (lambda x, i=i: -np.where(owner == i, t, 0.0))}
        for i in range(len(ts))
    ]  # fmt: skip
    from scipy.optimize import minimize  # here: scipy.optimize costs ~0.1 s to import

    x0 = np.concatenate([budget / (len(x) * x) for x in ts])  # each agent spends K evenly
    res = minimize(
        negative, x0, jac=True, method="SLSQP", bounds=[(0, None)] * len(t),
        constraints=cons, options={"maxiter": 500, "ftol": 1e-12},
    )  # fmt: skip
    return float(-res.fun)


def greedy_index_allocation(
    p0: np.ndarray, B: np.ndarray, t: np.ndarray, budget: float
) -> tuple[float, np.ndarray]:
    """One agent choosing, look after look, the action of largest P(f) / t(f) on the current
    belief that still fits (Blackwell's index rule); returns (P[F], counts)."""
    p0, (B,), (t,) = _instance(p0, [B], [t])
    w = p0[:-1].copy()
    counts = np.zeros(len(t), dtype=np.int64)
    left = budget
    while True:
        fits = fits_budget(t, left)
        if not fits.any():
            break
        index = np.where(fits, (B @ w) / t, -np.inf)
        f = int(np.argmax(index))
        if index[f] <= 0:
            break
        w *= 1.0 - B[f]
        counts[f] += 1
        left -= t[f]
    return float(p0[:-1].sum() - w.sum()), counts


def fixed_view_instance(
    model: SearchModel, starts: Sequence[int] | np.ndarray
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The (B_i, t_i) of each agent: every look at its start viewpoint, for scenarios whose
    look times do not depend on the camera's previous state (no moves, instant slews and
    zoom, as ``tiny_dp``). Raises if they do, since the DP would then not be exact."""
    from cosearch.camera import CameraState

    det = model.detection
    Bs, ts = [], []
    for v in starts:
        v = int(v)
        if (model.region.neighbours[v, 1:] >= 0).any():
            raise ValueError(f"viewpoint {v} allows moves; the fixed-view instance needs none")
        times = [model.cost.look_times(CameraState(v, *det.look_components(k)[:3])) for k in
                 range(det.n_looks)]  # fmt: skip
        spread = np.ptp(np.array(times), axis=0).max()
        if spread > 1e-6:
            raise ValueError(
                f"look times depend on the previous camera state (spread {spread:.3g} s)"
            )
        Bs.append(np.array([det.dense(v, k) for k in range(det.n_looks)]))
        ts.append(np.asarray(times[0]))
    return Bs, ts
