"""What the arithmetic of a v1 decision costs when it is compiled for all B copies at once:
the ceiling a compiled batched engine could reach, beside ObjectSearchVectorEnv in the same
run. A prototype for planning, not an engine: nothing here is part of the package.

Each step is one numba call for all B copies, their state in arrays with a leading batch
axis, on office's own look tables. Per decision it does what the engine's decision and
observation do in bulk: a random valid move and look, the Bayes update of three weight
vectors (truth, team, the agent's belief) over the look's support cells, one uniform draw
(the hit test), the broadcast of EV(f) into the counts, and the observation of the next
agent due (its belief scattered over the support into a row that keeps its zeros, its
examined cache refreshed at the EVs it has not seen and copied whole, a 15-value vector,
the move mask of its viewpoint); every 40 decisions a copy resets (weights, counts and
caches rewritten, its rows cleared). It leaves out the event queue, the cost model and the
budget, messages, repeat bookkeeping and the gym API, so it is a floor of the work, and
the agents take turns instead of following their clocks. Not bit-compatible with anything.
Run: ``python benchmarks/compiled_floor.py [--copies 1 8 64] [--decisions N]``.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np
from bench_vector import drive_vector
from scipy import sparse

from cosearch import SearchModel, _kernels, load_scenario
from cosearch.envs.vector import ObjectSearchVectorEnv

EPISODE = 40  # decisions per episode, about what random play lasts on office


@numba.njit(nogil=True)
def reset_copy(k, w, tot, counts, total, frac, npend, vp, due, age, ob, oe, prior, starts):  # type: ignore[no-untyped-def]  # pragma: no cover
    for j in range(w.shape[1]):
        w[k, j, :] = prior
        tot[k, j] = 1.0
    counts[k] = 0
    total[k] = 0
    frac[k] = 0.0
    npend[k] = 0
    vp[k] = starts
    due[k] = 0
    age[k] = 0
    ob[k] = 0.0
    oe[k] = 0.0


@numba.njit(nogil=True)
def step_all(seed, state, tables, looks):  # type: ignore[no-untyped-def]  # pragma: no cover
    w, tot, counts, total, frac, pend, npend, vp, due, age, ob, oe, ov, om = state
    upd_ptr, upd_c, upd_v, ev_ptr, ev_c, dests, valid, prior, support, vp_xy = tables
    np.random.seed(seed)
    one = np.float32(1.0)
    for k in range(vp.shape[0]):
        a = due[k]
        v = vp[k, a]
        d = -1
        while d < 0:
            d = dests[v, np.random.randint(dests.shape[1])]
        r = d * looks + np.random.randint(looks)
        vp[k, a] = d
        for j in (0, 1, 2 + a):  # truth, team, the agent's belief
            removed = 0.0
            for q in range(upd_ptr[r], upd_ptr[r + 1]):
                removed += w[k, j, upd_c[q]] * upd_v[q]
            for q in range(upd_ptr[r], upd_ptr[r + 1]):
                w[k, j, upd_c[q]] *= 1.0 - upd_v[q]
            tot[k, j] -= removed
        np.random.random()  # the hit test
        for q in range(ev_ptr[r], ev_ptr[r + 1]):
            counts[k, a, ev_c[q]] += 1
            total[k, ev_c[q]] += 1
        for j in range(vp.shape[1]):
            if j != a and npend[k, j] < pend.shape[2]:
                pend[k, j, npend[k, j]] = r
                npend[k, j] += 1
        age[k] += 1
        if age[k] >= EPISODE:
            reset_copy(
                k, w, tot, counts, total, frac, npend, vp, due, age, ob, oe, prior, vp[k].copy()
            )
        else:
            due[k] = (a + 1) % vp.shape[1]
        i = due[k]
        scale = 1.0 / tot[k, 2 + i]
        for q in range(support.size):
            ob[k, support[q]] = w[k, 2 + i, q] * scale
        for p in range(npend[k, i]):
            rr = pend[k, i, p]
            for q in range(ev_ptr[rr], ev_ptr[rr + 1]):
                c = ev_c[q]
                e = np.float32(total[k, c] - counts[k, i, c])
                frac[k, i, c] = e / (e + one)
        npend[k, i] = 0
        for c in range(oe.shape[1]):
            oe[k, c] = frac[k, i, c]
        vi = vp[k, i]
        ov[k, 0] = vp_xy[vi, 0]
        ov[k, 1] = vp_xy[vi, 1]
        for j in range(2, ov.shape[1]):
            ov[k, j] = np.float32(scale)
        om[k] = valid[vi].ravel()


def office_tables(model: SearchModel) -> tuple:
    """The look tables' support rows and EVs of every (viewpoint, look), as flat CSR arrays."""
    det = model.detection
    n_vp = len(model.region.viewpoints)
    upd = det.b_support_stacked  # row v * looks + f: look f at viewpoint v, on the support
    ev = sparse.vstack([det.table(v).ev for v in range(n_vp)], format="csr")  # the same rows
    dests = np.array([list(nb) for nb in model.region.neighbours], dtype=np.int64)
    valid = np.zeros((n_vp, dests.shape[1], det.n_looks), np.int8)
    for v in range(n_vp):
        valid[v, dests[v] >= 0, :] = 1
    support = det.support_cells.astype(np.int64)
    prior = np.append(model.truth[support], model.truth[-1])
    return (
        upd.indptr.astype(np.int64),
        upd.indices.astype(np.int64),
        upd.data,
        ev.indptr.astype(np.int64),
        ev.indices.astype(np.int64),
        dests,
        valid,
        prior / prior.sum(),
        support,
        model.region.viewpoint_xy().astype(np.float32),
    )


def batch_state(model: SearchModel, tables: tuple, b: int, seed: int = 0) -> tuple:
    """The state of b copies (the order step_all unpacks), each reset once, out of phase."""
    m, n = model.m, model.n
    dests, valid, prior, support = tables[5], tables[6], tables[7], tables[8]
    w, totals = np.zeros((b, m + 2, support.size + 1)), np.ones((b, m + 2))
    counts, total = np.zeros((b, m, n), np.int32), np.zeros((b, n), np.int32)
    frac = np.zeros((b, m, n), np.float32)
    pend, npend = np.zeros((b, m, 64), np.int64), np.zeros((b, m), np.int64)
    vp, due, age = np.zeros((b, m), np.int64), np.zeros(b, np.int64), np.zeros(b, np.int64)
    ob, oe = np.zeros((b, n), np.float32), np.zeros((b, n), np.float32)
    ov, om = np.zeros((b, 15), np.float32), np.zeros((b, valid[0].size), np.int8)
    rng = np.random.default_rng(seed)
    for c in range(b):
        starts = rng.integers(0, dests.shape[0], m)
        reset_copy(c, w, totals, counts, total, frac, npend, vp, due, age, ob, oe, prior, starts)
        age[c] = rng.integers(0, EPISODE)  # copies out of phase, as auto-resets leave them
    return (w, totals, counts, total, frac, pend, npend, vp, due, age, ob, oe, ov, om)


def drive_floor(state: tuple, tables: tuple, looks: int, decisions: int) -> float:
    b = state[0].shape[0]
    steps = max(1, decisions // b)
    t = time.perf_counter()
    for s in range(steps):
        step_all(s, state, tables, looks)
    return steps * b / (time.perf_counter() - t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--copies", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument("--decisions", type=int, default=20000)
    args = parser.parse_args()
    _kernels.use_numba()
    model = SearchModel(load_scenario("office"))
    tables = office_tables(model)
    looks = model.detection.n_looks
    states = {b: batch_state(model, tables, b) for b in args.copies}
    engine = ObjectSearchVectorEnv(max(args.copies), model, copy=False)
    for state in states.values():
        drive_floor(state, tables, looks, 200)  # compile
    drive_vector(engine, 2000)
    best = dict.fromkeys([*states, "engine"], 0.0)
    for _ in range(3):  # interleaved, best of 3
        for b, state in states.items():
            best[b] = max(best[b], drive_floor(state, tables, looks, args.decisions))
        best["engine"] = max(best["engine"], drive_vector(engine, args.decisions))
    print("office, the compiled floor of a v1 decision and its observation (prototype), best of 3")
    for b, state in states.items():
        per_copy = sum(x.nbytes for x in state) / b / 2**20
        print(f"  B = {b:3d}: {best[b]:9.0f} decisions/s ({per_copy:.2f} MiB of state a copy)")
    b = engine.num_envs
    print(
        f"  ObjectSearchVectorEnv, B = {b}, copy=False, {engine.engine} engine, same run: "
        f"{best['engine']:9.0f} "
        f"decisions/s (the floor at B = {b} is {best[b] / best['engine']:.1f}x it)"
    )


if __name__ == "__main__":
    main()
