"""The compiled kernels of :mod:`cosearch.batched` (numba; imported only where it runs).

Module-level functions, not closures: numba keys a closure's disk cache on its captured
dispatchers, which differ in every process, so a closure calling another kernel compiles
again in each (and leaves one more cache file each time).
"""

import math

import numpy as np

from cosearch import _numba_kernels as nb
from cosearch._kernels import njit_cached

jit = njit_cached(nogil=True)
# Belief's constants (tests/test_vector.py checks they agree): literals, since a cached
# kernel does not see a change in another module's value
flush = 1e-250  # _kernels.FLUSH
rescale_below = 1e-3  # Belief._RESCALE


@jit
def block_sum(a, lo, n):  # type: ignore[no-untyped-def]  # pragma: no cover
    # a leaf of NumPy's pairwise summation (its DOUBLE_pairwise_sum, n <= 128)
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@jit
def pairwise_sum(a, lo, n):  # type: ignore[no-untyped-def]  # pragma: no cover
    # NumPy's pairwise summation of a[lo:lo + n], so a rescale's totals equal Belief's
    # ``w.sum()`` bit for bit: halves (rounded down to a multiple of 8) summed apart,
    # down to blocks of 128. Its recursion unrolled on explicit stacks, as numba does
    # not cache recursive functions: frames (start, length, halves done) and the sums.
    starts, lengths = np.empty(64, np.int64), np.empty(64, np.int64)
    done, sums = np.zeros(64, np.int64), np.empty(64)
    starts[0], lengths[0], done[0] = lo, n, 0
    depth, nsums = 1, 0
    while depth > 0:
        t = depth - 1
        if lengths[t] <= 128:
            sums[nsums] = block_sum(a, starts[t], lengths[t])
            nsums += 1
            depth -= 1
            continue
        half = lengths[t] // 2
        half -= half % 8
        if done[t] < 2:  # push the first half, then the second
            offset = 0 if done[t] == 0 else half
            size = half if done[t] == 0 else lengths[t] - half
            done[t] += 1
            starts[depth], lengths[depth], done[depth] = starts[t] + offset, size, 0
            depth += 1
        else:  # both halves summed: left + right
            sums[nsums - 2] = sums[nsums - 2] + sums[nsums - 1]
            nsums -= 1
            depth -= 1
    return sums[0]


@jit
def settle(w, tot, logs, j, removed):  # type: ignore[no-untyped-def]  # pragma: no cover
    # Belief._settle: P(f), or -1.0 where the failure was impossible
    total = tot[j]
    remaining = total - removed
    if remaining <= 0.0:
        return -1.0
    p_f = removed / total
    tot[j] = remaining
    if remaining < rescale_below:
        row = w[j]
        exact = pairwise_sum(row, 0, row.size)
        if exact <= 0.0:
            return -1.0
        for c in range(row.size):
            row[c] /= exact
            if row[c] < flush:
                row[c] = 0.0
        logs[j] += math.log(exact)
        tot[j] = pairwise_sum(row, 0, row.size)
    return p_f


@jit
def observe_one(k, state, tables, params, outputs, clean):  # type: ignore[no-untyped-def]  # pragma: no cover
    (clocks, _, _, cam, _, _, _, _, due, w, tot, _, counts, total, frac, pend, npend,
     fresh, _, known, _, _, _) = state  # fmt: skip
    (_, _, _, _, _, _, _, _, _, _, _, _, _, _, ev_ptr, ev_c, dests, valid_looks, support,
     vp_xy, pan_cs, tilt_n, zoom_n) = tables  # fmt: skip
    ob, oe, ov, om = outputs
    i = due[k]
    one = np.float32(1.0)
    # the belief map: Belief.cell_probabilities over the support
    wi = w[k, 2 + i]
    nb.scatter_scaled(ob[k], support, wi, 1.0 / tot[k, 2 + i], not clean[k])
    # the examined map: ExaminedEncoding.read, refreshed where teammates broadcast
    fi = frac[k, i]
    plus, minus = total[k], counts[k, i]
    if npend[k, i] == -1:
        nb.examined_fraction_all(fi, plus, minus, oe[k])
    else:
        for p in range(npend[k, i]):
            r = pend[k, i, p]
            for q in range(ev_ptr[r], ev_ptr[r + 1]):
                c = ev_c[q]
                e = np.float32(plus[c] - minus[c])
                fi[c] = e / (e + one)
        erow = oe[k]
        for c in range(fi.size):  # a loop: numba's slice copy goes through a temporary
            erow[c] = fi[c]
    npend[k, i] = 0
    # the pose vector of the v1 env
    v, pan, tilt, zoom = cam[k, i, 0], cam[k, i, 1], cam[k, i, 2], cam[k, i, 3]
    vec = ov[k]
    vec[0] = vp_xy[v, 0]
    vec[1] = vp_xy[v, 1]
    vec[2] = pan_cs[pan, 0]
    vec[3] = pan_cs[pan, 1]
    vec[4] = tilt_n[tilt]
    vec[5] = zoom_n[zoom]
    vec[6] = 1.0 - clocks[k, i] / params[0]
    vec[7] = wi[wi.size - 1] / tot[k, 2 + i]
    p = 8
    for j in range(known.shape[1]):
        if j != i:
            vec[p] = vp_xy[known[k, j], 0]
            vec[p + 1] = vp_xy[known[k, j], 1]
            p += 2
    vec[p] = 1.0
    # the action mask: EventSearch.allowed_actions
    mask = om[k]
    looks = fresh.shape[2]
    allowed = 0
    if params[2] > 0.0:
        for mv in range(dests.shape[1]):
            d = dests[v, mv]
            for f in range(looks):
                x = fresh[k, d, f]
                mask[mv * looks + f] = x
                allowed += x != 0
    if allowed == 0:
        for a in range(mask.size):
            mask[a] = valid_looks[v, a]


@jit
def complete(k, j, draw, states, state, tables, params, acc):  # type: ignore[no-untyped-def]  # pragma: no cover
    # EventSearch._complete of agent j's operation in copy k; True: the search goes on
    (_, _, _, _, live, ev_t, ev_kind, ev_row, _, w, tot, logs, _, _, _, _, _, _,
     executed, _, target, found_by, found_time) = state  # fmt: skip
    (_, _, _, _, _, _, _, _, upd_ptr, upd_pos, upd_val, row_ptr, row_c, row_b, _, _, _, _,
     _, _, _, _, _) = tables  # fmt: skip
    gain, gain_p, _, hit_row, error = acc
    r = ev_row[k, j]
    end = ev_t[k, j]
    budget = params[0]
    if params[2] > 0.0 and executed[k, r]:  # a repeat: no information
        ev_kind[k, j] = 2
        return True
    executed[k, r] = True
    hit = False
    tg = target[k]
    a, z = row_ptr[r], row_ptr[r + 1]
    if tg < params[3]:  # inside the region (n: outside)
        lo, hi = a, z  # bisect_left over the row's sorted cells
        while lo < hi:
            mid = (lo + hi) // 2
            if row_c[mid] < tg:
                lo = mid + 1
            else:
                hi = mid
        if lo < z and row_c[lo] == tg:
            hit = draw(states[k]) < row_b[lo]
    if hit:  # its P(f) terms are the caller's (hit_terms); the search ends here
        hit_row[k] = r
        found_by[k] = j
        found_time[k] = end
        for i in range(live.shape[1]):
            live[k, i] = False
            ev_kind[k, i] = -1
        return False
    mass = tot[k, 1] * math.exp(logs[k, 1])
    ua, uz = upd_ptr[r], upd_ptr[r + 1]
    removed = np.empty(3)
    rows = (0, 1, 2 + j)
    pos, val = upd_pos[ua:uz], upd_val[ua:uz]
    for x in range(3):  # the core's kernel; it reads 1 - val, not the miss argument
        removed[x] = nb.update(w[k, rows[x]], pos, val, val, tot[k, rows[x]])
    p = np.empty(3)
    for x in range(3):
        p[x] = settle(w[k], tot[k], logs[k], rows[x], removed[x])
        if p[x] < 0.0:
            error[k] = 1
            return False
    late = 1.0 - end / budget
    gain[k] += p[0] * late
    gain_p[k] += p[1] * mass
    ev_kind[k, j] = 2
    return True


@jit
def step(draw, states, actions, state, tables, params, acc, outputs, clean):  # type: ignore[no-untyped-def]  # pragma: no cover
    (clocks, last, now, cam, live, ev_t, ev_kind, ev_row, due, _, _, _, counts,
     total, _, pend, npend, fresh, _, known, _, found_by, _) = state  # fmt: skip
    (nb, parts, path, pan_t, tilt_t, zoom_t, rec_t, fixed, _, _, _, _, _, _, ev_ptr, ev_c,
     _, _, _, _, _, _, _) = tables  # fmt: skip
    _, _, executed_out, _, error = acc
    looks = parts.shape[0]
    budget, tol = params[0], params[1]
    m = clocks.shape[1]
    for k in range(actions.size):
        a = due[k]
        move, look = actions[k] // looks, actions[k] % looks
        cv, cp, ct, cz = cam[k, a, 0], cam[k, a, 1], cam[k, a, 2], cam[k, a, 3]
        vp = nb[cv, move]
        if vp < 0:
            vp = cv
        pan, tilt, zoom, rec = parts[look, 0], parts[look, 1], parts[look, 2], parts[look, 3]
        start = clocks[k, a]
        cost = (
            path[a, cv, vp]
            + pan_t[a, cp, pan]
            + tilt_t[a, ct, tilt]
            + zoom_t[a, cz, zoom]
            + rec_t[a, rec]
            + fixed[a]
        )
        end = start + cost
        last[k, a] = start
        if not end <= budget + tol:
            live[k, a] = False
        else:
            executed_out[k] = True
            cam[k, a, 0], cam[k, a, 1], cam[k, a, 2], cam[k, a, 3] = vp, pan, tilt, zoom
            clocks[k, a] = end
            r = vp * looks + look
            for i in range(m):  # the teammates' examined maps change at EV(f)
                if i != a and npend[k, i] != -1:
                    if npend[k, i] < pend.shape[2]:
                        pend[k, i, npend[k, i]] = r
                        npend[k, i] += 1
                    else:
                        npend[k, i] = -1
            row, tot_e = counts[k, a], total[k]
            for q in range(ev_ptr[r], ev_ptr[r + 1]):
                row[ev_c[q]] += 1
                tot_e[ev_c[q]] += 1
            fresh[k, vp, look] = 0
            known[k, a] = vp
            ev_t[k, a], ev_kind[k, a], ev_row[k, a] = end, 0, r
        # EventSearch._next: completions until a decision is due or the search ends
        due[k] = -1
        while found_by[k] < 0 and error[k] == 0:
            j = -1
            for i in range(m):  # the earliest (time, kind, agent)
                if ev_kind[k, i] >= 0 and (
                    j < 0
                    or ev_t[k, i] < ev_t[k, j]
                    or (ev_t[k, i] == ev_t[k, j] and ev_kind[k, i] < ev_kind[k, j])
                ):
                    j = i
            if j < 0:
                break
            now[k] = ev_t[k, j]
            if ev_kind[k, j] == 2:
                ev_kind[k, j] = -1
                due[k] = j
                break
            ev_kind[k, j] = -1
            complete(k, j, draw, states, state, tables, params, acc)
        if due[k] >= 0:
            observe_one(k, state, tables, params, outputs, clean)
            clean[k] = True


@jit
def observe(ks, state, tables, params, outputs, clean):  # type: ignore[no-untyped-def]  # pragma: no cover
    for k in ks:
        observe_one(k, state, tables, params, outputs, clean)
        clean[k] = True
