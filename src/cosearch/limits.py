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

from cosearch._checks import as_belief, as_count, as_detection, as_nonnegative
from cosearch.knowledge import fits_budget

__all__ = [
    "count_vectors",
    "fixed_view_instance",
    "greedy_index_allocation",
    "j_cell_bounds",
    "j_coverage_bound",
    "j_upper_bound",
    "knapsack_j",
    "look_durations",
    "optimal_allocation",
    "optimal_team_j",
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
    lam = _lambda(np.vstack(Bs))  # (q, n)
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


# -- J (the v1 objective) ------------------------------------------------------------------


def _lambda(b: np.ndarray) -> np.ndarray:
    """lambda = -ln(1 - b), the detection's hazard (b capped below 1: a certain look has a
    large, finite lambda)."""
    return -np.log1p(-np.minimum(b, 1.0 - 1e-12))


def _start_travel(model: SearchModel, starts: Sequence[int] | np.ndarray) -> np.ndarray:
    """(m, V) each agent's travel time from its start viewpoint to every viewpoint."""
    n_vp = len(model.region.viewpoints)
    starts = np.asarray(starts, dtype=np.int64)
    if starts.shape != (model.m,) or starts.min() < 0 or starts.max() >= n_vp:
        raise ValueError(f"starts must be {model.m} viewpoints in [0, {n_vp}), got {starts!r}")
    return np.array([cost.time_tables()[0][v] for cost, v in zip(model.costs, starts, strict=True)])


def look_durations(model: SearchModel) -> np.ndarray:
    """(n_looks,) the least time any agent's look f can take: its recognizer's time plus
    picture and update, with no travel, slew or zoom change (every t(f) is at least this)."""
    det = model.detection
    rec = np.array([det.look_components(f)[3] for f in range(det.n_looks)])
    least = []
    for cost in model.costs:
        *_, rec_time, fixed = cost.time_tables()
        least.append(rec_time[rec] + fixed)
    return np.min(least, axis=0)


def j_cell_bounds(model: SearchModel, repeat_looks: str | None = None) -> np.ndarray:
    """(n,) an upper bound on J*(c), the best J of any team plan with the target known to be
    in cell c (0 off the support); see :func:`j_upper_bound`."""
    det = model.detection
    tau = np.tile(look_durations(model), len(model.region.viewpoints))  # row v * looks + f
    B = det.b_support_stacked.tocsc()  # (V * looks, support): one column per cell
    cols = np.repeat(np.arange(B.shape[1]), np.diff(B.indptr))
    rule = repeat_looks or model.scenario.repeat_looks or "none"
    bound = knapsack_j(
        cols, B.data, tau[B.indices], B.shape[1], model.m, model.scenario.budget, rule
    )
    cells = det.support_cells
    out = np.zeros(model.n)
    out[np.arange(model.n) if cells is None else cells] = bound
    return out


def knapsack_j(
    cols: np.ndarray,
    b: np.ndarray,
    tau: np.ndarray,
    n_cells: int,
    m: int,
    budget: float,
    repeat_looks: str = "none",
) -> np.ndarray:
    """(n_cells,) the J of the fractional relaxation of :func:`j_upper_bound` for each cell,
    in closed form, from the looks (cell ``cols[k]``, detection ``b[k]``, least duration
    ``tau[k]``; one entry per look and cell it senses)."""
    if repeat_looks not in ("none", "independent"):
        raise ValueError(f"repeat_looks must be 'none' or 'independent', got {repeat_looks!r}")
    keep = b > 0
    lam = _lambda(b[keep])  # lambda_cf = -ln(1 - b(c, f))
    cols, t = cols[keep], tau[keep]
    ratio = lam / t
    if repeat_looks == "independent":  # a look may repeat: the team at its best rate throughout
        best = np.zeros(n_cells)
        np.maximum.at(best, cols, ratio)
        cols = np.unique(cols)
        start, slope, length = np.zeros(cols.size), m * best[cols], np.full(cols.size, np.inf)
        before, total = np.zeros(cols.size), None
    else:
        order = np.lexsort((-ratio, cols))  # per cell, its looks by lambda / tau, best first
        cols, t, lam = cols[order], t[order], lam[order]
        # by time t the team's looks fill at most m t seconds of look time: a cell's looks
        # in time one after the other, look k on [start, start + tau / m) at slope m lam / tau
        first = np.r_[0, np.flatnonzero(np.diff(cols)) + 1] if cols.size else cols[:0]
        size = np.diff(np.r_[first, cols.size])

        def within_cell(x: np.ndarray) -> np.ndarray:  # cumulative sum restarted per cell
            c = np.cumsum(x)
            return c - np.repeat(np.r_[0.0, c[first[1:] - 1]], size)

        length = t / m
        start = within_cell(length) - length
        before = within_cell(lam) - lam  # Lambda at the segment's start
        slope = m * lam / t
        last = np.r_[first[1:] - 1, cols.size - 1] if cols.size else first
        total = (cols[last], start[last] + length[last], before[last] + lam[last])
    # no look ends before the quickest one can: Lambda(t) = 0 on [0, t_min)
    t_min = min(float(tau.min()) if tau.size else budget, budget)
    lo = np.minimum(np.maximum(start, t_min), budget)
    hi = np.minimum(start + length, budget)
    span = np.maximum(hi - lo, 0.0)
    at_lo = before + slope * np.maximum(lo - start, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        piece = np.exp(-at_lo) * np.where(slope > 0, -np.expm1(-slope * span) / slope, span)
    survive = np.zeros(n_cells)  # int_0^K exp(-Lambda_c(t)) dt
    np.add.at(survive, cols, np.where(span > 0, piece, 0.0))
    if total is not None:  # after a cell's last look, Lambda stays at its sum
        c, end, lam_all = total
        np.add.at(survive, c, np.maximum(budget - np.maximum(end, t_min), 0.0) * np.exp(-lam_all))
    seen = np.zeros(n_cells, bool)
    seen[cols] = True
    survive = np.where(seen, survive + t_min, budget)  # a cell no look senses: never found
    return np.clip(1.0 - survive / budget, 0.0, 1.0)


def j_upper_bound(
    model: SearchModel,
    repeat_looks: str | None = None,
    starts: Sequence[int] | np.ndarray | None = None,
    grid: int = 200,
) -> float:
    """An upper bound on the J of every object_search_v1 policy on ``model`` (J = the
    normalised area under the true-distribution P[F](t) within K, exact for deterministic
    policies).

    Knowing the target's cell c can only help, so E_c[J*(c)] under the true distribution
    bounds J. For a known cell, J*(c) = 1 - (1/K) int_0^K exp(-Lambda_c(t)) dt with
    Lambda_c(t) = sum lambda_cf over the looks completed by t, lambda_cf = -ln(1 - b(c, f)).
    Relaxed: every look takes only its least duration tau_f (:func:`look_durations`: travel,
    slews and zoom changes dropped), the m agents pool their time, so the looks done by t
    have sum tau_f <= m t, and looks are divisible. Lambda_c(t) is then at most the
    fractional knapsack of capacity m t over the looks sorted by lambda / tau (each distinct
    look once under ``repeat_looks: none``; the best look repeated under ``independent``),
    and 0 before the quickest look can end. Without ``starts`` the bound holds for every
    episode, in closed form per cell (:func:`knapsack_j`).

    With the episode's ``starts`` (viewpoints), travel is kept in part: a look at viewpoint
    v cannot end before the nearest agent's travel time to v plus tau_f, so the knapsack at
    time t takes only the looks available by t (``repeat_looks: none``), and its capacity
    for cell c is sum_a max(0, t - arrive_a(c)), arrive_a(c) agent a's travel time to the
    nearest viewpoint with a look that senses c (before it, a spends no time on such looks).
    Lambda_c(t) only grows, so the survival integral is bounded below on a grid of ``grid``
    steps by each step's right end: the bound stays valid, loose by O(1 / grid). The
    smaller of the two bounds is returned.
    """
    if starts is None:
        return float(j_cell_bounds(model, repeat_looks) @ model.truth[:-1])
    rule = repeat_looks or model.scenario.repeat_looks or "none"
    if rule != "none":
        raise ValueError(f"a bound with starts needs repeat_looks 'none', got {rule!r}")
    travel = _start_travel(model, starts)  # (m, V)
    as_count(grid, "grid")
    det = model.detection
    n_vp = len(model.region.viewpoints)
    reach = travel.min(axis=0)  # the nearest agent's
    tau = look_durations(model)
    B = det.b_support_stacked.tocsc()
    keep = B.data > 0
    cols = np.repeat(np.arange(B.shape[1]), np.diff(B.indptr))[keep]
    look = B.indices[keep]
    lam = _lambda(B.data[keep])
    t = np.tile(tau, n_vp)[look]
    ready = np.repeat(reach, det.n_looks)[look] + t  # the earliest end of each look
    order = np.lexsort((-lam / t, cols))
    cols, lam, t, ready = cols[order], lam[order], t[order], ready[order]
    # agent a spends no time on looks that sense cell c before it reaches a viewpoint that
    # has one: by time t, at most t - arrive[a, c] seconds of such looks
    arrive = np.full((model.m, B.shape[1]), np.inf)
    vp = look // det.n_looks
    for a in range(model.m):
        np.minimum.at(arrive[a], cols, travel[a][vp][order])
    first = np.r_[0, np.flatnonzero(np.diff(cols)) + 1] if cols.size else cols[:0]
    size = np.diff(np.r_[first, cols.size])
    budget = model.scenario.budget
    survive = np.zeros(B.shape[1])
    edges = np.linspace(0.0, budget, grid + 1)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        used = np.where(ready <= hi, t, 0.0)
        filled = np.cumsum(used)
        filled -= np.repeat(np.r_[0.0, filled[first[1:] - 1]], size)  # within each cell
        capacity = np.maximum(hi - arrive, 0.0).sum(axis=0)  # (cells,) look time by hi
        room = np.clip(capacity[cols] - (filled - used), 0.0, used)  # each look's part taken
        with np.errstate(invalid="ignore", divide="ignore"):
            taken = np.where(used > 0, room / used, 0.0)
        big_lambda = np.bincount(cols, lam * taken, minlength=B.shape[1])
        survive += (hi - lo) * np.exp(-big_lambda)
    cells = det.support_cells
    bound = np.zeros(model.n)
    bound[np.arange(model.n) if cells is None else cells] = np.clip(1 - survive / budget, 0, 1)
    # the grid's looseness can put it above the closed form where travel matters little
    return min(float(bound @ model.truth[:-1]), j_upper_bound(model, rule))


def optimal_team_j(model: SearchModel, starts: Sequence[int] | np.ndarray) -> float:
    """The exact optimum of J for a fixed-view instance (every agent at a viewpoint with no
    moves, every look of one fixed time tau: ``tiny_dp``, ``tiny_dp_shared``), with the v1
    repeat rule (a look already executed carries nothing).

    With equal times the team works in rounds: at round r every agent ends one look at r tau,
    and J = sum_r (1 - r tau / K) (P[F](S_r) - P[F](S_(r-1))) with S_r the distinct looks done
    by round r. P[F] only grows with S, so a fresh look is never worse than a repeat and an
    optimal plan adds distinct looks; this is a search over the sets S_r (memoised), split
    into groups of agents whose looks share no cell (their J adds up).
    """
    import itertools

    Bs, ts = fixed_view_instance(model, starts)
    tau = float(np.concatenate(ts).max())
    if np.ptp(np.concatenate(ts)) > 1e-6:
        raise ValueError("optimal_team_j needs every look to take the same time")
    budget = model.scenario.budget
    rounds = 0
    while fits_budget((rounds + 1) * tau, budget):
        rounds += 1
    weights = [1.0 - r * tau / budget for r in range(1, rounds + 1)]
    # the distinct operations: agents at one viewpoint share its looks
    ops: dict[tuple[int, int], int] = {}
    rows: list[np.ndarray] = []
    mine: list[list[int]] = []
    for v, B in zip(starts, Bs, strict=True):
        own = []
        for k in range(len(B)):
            if (int(v), k) not in ops:
                ops[(int(v), k)] = len(rows)
                rows.append(B[k])
            own.append(ops[(int(v), k)])
        mine.append(own)
    log_miss = np.log1p(-np.minimum(np.array(rows), 1.0 - 1e-15))  # (ops, n)
    p = model.truth[:-1]
    # groups of agents coupled through shared cells
    touches = [np.flatnonzero((log_miss[own] != 0).any(axis=0)) for own in mine]
    group = list(range(len(mine)))
    for i, j in itertools.combinations(range(len(mine)), 2):
        if np.intersect1d(touches[i], touches[j]).size:
            gi, gj = group[i], group[j]
            group = [gi if g == gj else g for g in group]
    total = 0.0
    for g in sorted(set(group)):
        agents = [i for i in range(len(mine)) if group[i] == g]
        cells = np.unique(np.concatenate([touches[i] for i in agents]))
        total += _group_optimum(log_miss[:, cells], p[cells], [mine[i] for i in agents], weights)
    return total


def _group_optimum(
    log_miss: np.ndarray, p: np.ndarray, mine: list[list[int]], weights: list[float]
) -> float:
    """The best sum_r weights[r] (P[F](S_r) - P[F](S_(r-1))) of one group of agents
    (``mine[i]``: agent i's looks), memoised over the sets of looks done."""
    import itertools

    detected: dict[frozenset[int], float] = {}

    def p_f(s: frozenset[int]) -> float:
        if s not in detected:
            detected[s] = float(p @ -np.expm1(log_miss[sorted(s)].sum(axis=0))) if s else 0.0
        return detected[s]

    best: dict[tuple[int, frozenset[int]], float] = {}

    def value(r: int, s: frozenset[int]) -> float:
        if r == len(weights):
            return 0.0
        if (r, s) not in best:
            # each agent a fresh look or nothing new (a repeat), the fresh ones distinct
            options = [[o for o in own if o not in s] + [-1] for own in mine]
            picks = set()
            for c in itertools.product(*options):
                fresh = [o for o in c if o >= 0]
                if len(set(fresh)) == len(fresh):
                    picks.add(s | frozenset(fresh))
            before = p_f(s)
            best[(r, s)] = max(weights[r] * (p_f(t) - before) + value(r + 1, t) for t in picks)
        return best[(r, s)]

    return value(0, frozenset())


def _knapsack_vertex(score: np.ndarray, tau: np.ndarray, capacity: float) -> np.ndarray:
    """argmax of score . s over s in [0, 1]^F with tau . s <= capacity (the fractional
    knapsack: looks by score / tau, best first, the last one in part)."""
    s = np.zeros_like(score)
    order = np.argsort(-score / tau, kind="stable")
    order = order[score[order] > 0]
    filled = np.cumsum(tau[order])
    whole = order[filled <= capacity]
    s[whole] = 1.0
    if whole.size < order.size:
        k = order[whole.size]
        s[k] = (capacity - (filled[whole.size - 1] if whole.size else 0.0)) / tau[k]
    return s


def j_coverage_bound(
    model: SearchModel,
    starts: Sequence[int] | np.ndarray | None = None,
    grid: int = 96,
    iterations: int = 40,
) -> tuple[float, np.ndarray, np.ndarray]:
    """An upper bound on the J of every object_search_v1 policy (``repeat_looks: none``) that,
    unlike :func:`j_upper_bound`, does not know the target's cell.

    On the failure path the looks S(t) completed by t are one set for every cell, and
    P[F](t) = sum_c p(c) (1 - exp(-sum_{f in S(t)} lambda_cf)). Relaxed as in
    :func:`j_upper_bound` (least durations tau_f, the m agents' time pooled, looks
    divisible), P[F](t) <= U(t) = max sum_c p(c) (1 - exp(-Lambda_c(x))) over x in [0, 1]^F
    with tau . x <= m t, a concave maximisation. Frank-Wolfe solves it; at every iterate x
    with gradient g and knapsack vertex s, f(x) + g . (s - x) >= U(t) (concavity), so the
    least such certificate bounds U(t) however far the iterations went. U only grows with t,
    so J = (1/K) int P[F] <= (1/K) sum_i (t_i - t_(i-1)) U(t_i) on ``grid`` steps (0 before
    the quickest look can end). With the episode's ``starts`` (viewpoints), a look at
    viewpoint v is available only once the nearest agent could have travelled there and
    looked (as in :func:`j_upper_bound`). Returns (the bound, the grid's t_i, the bounds
    U(t_i)); the smaller of it and :func:`j_upper_bound` is the tighter bound."""
    as_count(grid, "grid")
    as_count(iterations, "iterations")
    rule = model.scenario.repeat_looks or "none"
    if rule != "none":
        raise ValueError(f"the coverage bound needs repeat_looks 'none', got {rule!r}")
    det = model.detection
    L = det.b_support_stacked.tocsr(copy=True)  # (V * looks, support): b, then lambda_cf
    L.data = _lambda(L.data)
    LT = L.T.tocsr()
    n_vp = len(model.region.viewpoints)
    tau = np.tile(look_durations(model), n_vp)
    ready = tau.copy()  # the earliest end of each look
    if starts is not None:  # the nearest agent's travel time to each viewpoint
        ready += np.repeat(_start_travel(model, starts).min(axis=0), det.n_looks)
    cells = det.support_cells
    p = model.truth[:-1] if cells is None else model.truth[:-1][cells]
    budget = model.scenario.budget
    t_min = float(ready.min())
    times = np.linspace(0.0, budget, grid + 1)[1:]
    upper = np.zeros(grid)
    x = np.zeros(tau.size)
    lam = np.zeros(p.size)  # Lambda(x)
    for i, t in enumerate(times):
        if t < t_min:
            continue  # no look has ended
        capacity = model.m * t
        closed = ready > t  # looks no agent could have ended by t: x stays 0 there
        best = np.inf
        for _ in range(iterations):
            miss = np.exp(-lam)
            value = float(p @ (1.0 - miss))
            g = L @ (p * miss)
            g[closed] = 0.0
            s = _knapsack_vertex(g, tau, capacity)
            best = min(best, value + float(g @ (s - x)))
            d = LT @ (s - x)  # Lambda moves along d
            # the exact line search: f(gamma) is concave, f'(gamma) = p . d exp(-lam - gamma d)
            lo, hi = 0.0, 1.0
            if float((p * d) @ np.exp(-lam - d)) >= 0.0:
                lo = 1.0
            else:
                for _ in range(30):
                    mid = 0.5 * (lo + hi)
                    if float((p * d) @ np.exp(-lam - mid * d)) > 0.0:
                        lo = mid
                    else:
                        hi = mid
            x = x + lo * (s - x)
            lam = lam + lo * d
        upper[i] = min(best, float(p.sum()))
    bound = float(np.diff(np.r_[0.0, times]) @ upper) / budget
    return bound, times, upper
