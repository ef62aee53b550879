"""The compiled kernels of :mod:`cosearch.batched` (numba; imported only where it runs).

Module-level functions, not closures: numba keys a closure's disk cache on its captured
dispatchers, which differ in every process, so a closure calling another kernel compiles
again in each (and leaves one more cache file each time).
"""

import math

import numpy as np

from cosearch import _numba_kernels as nb
from cosearch._kernels import njit_cached
from cosearch.batched import CERTAIN_DETECTION, NO_ERROR, TOO_MANY_EVENTS, TOO_MANY_OPERATIONS
from cosearch.events import COMPLETE, DECIDE, DELIVER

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


# the event kinds are cosearch.events' COMPLETE, DELIVER, DECIDE and a copy's error codes
# cosearch.batched's NO_ERROR, CERTAIN_DETECTION, ... (numba folds such globals into the
# compiled code)


@jit
def pending(npend, pend, k, i, r):  # type: ignore[no-untyped-def]  # pragma: no cover
    # agent i's examined map may have changed at EV of look row r (ExaminationMaps._changed)
    if npend[k, i] != -1:
        if npend[k, i] < pend.shape[2]:
            pend[k, i, npend[k, i]] = r
            npend[k, i] += 1
        else:
            npend[k, i] = -1


@jit
def push(k, state, t, kind, agent, seq, row, recv, sent):  # type: ignore[no-untyped-def]  # pragma: no cover
    # heapq.heappush of (t, kind, agent, seq, data); False where the queue is full
    ev_n, ev_t, ev_key = state.ev_n, state.ev_t, state.ev_key
    ev_row, ev_recv, ev_sent = state.ev_row, state.ev_recv, state.ev_sent
    e = ev_n[k]
    if e == ev_t.shape[1]:
        return False
    ev_t[k, e] = t
    ev_key[k, e, 0], ev_key[k, e, 1], ev_key[k, e, 2] = kind, agent, seq
    ev_row[k, e], ev_recv[k, e], ev_sent[k, e] = row, recv, sent
    ev_n[k] = e + 1
    return True


@jit
def earliest(k, state):  # type: ignore[no-untyped-def]  # pragma: no cover
    # the event heapq pops: the least (t, kind, agent, seq), unique among pending events
    ev_n, ev_t, ev_key = state.ev_n, state.ev_t, state.ev_key
    best = -1
    for e in range(ev_n[k]):
        if best < 0 or ev_t[k, e] < ev_t[k, best]:
            best = e
        elif ev_t[k, e] == ev_t[k, best]:
            for x in range(3):
                if ev_key[k, e, x] != ev_key[k, best, x]:
                    if ev_key[k, e, x] < ev_key[k, best, x]:
                        best = e
                    break
    return best


@jit
def deliver(k, sender, op, recv, r, sent, state, tables):  # type: ignore[no-untyped-def]  # pragma: no cover
    # EventSearch._deliver: EV counts once per operation, from its first message to arrive
    counts, pend, npend, fresh = state.counts, state.pend, state.npend, state.fresh
    known, since, heard = state.known, state.since, state.heard
    ev_ptr, ev_c = tables.ev_ptr, tables.ev_cells
    looks = fresh.shape[3]
    vp, look = r // looks, r % looks
    new = recv & ~heard[k, op]
    if new:
        heard[k, op] |= new
        for j in range(counts.shape[1]):
            if new >> j & 1:
                fresh[k, j, vp, look] = 0
                for q in range(ev_ptr[r], ev_ptr[r + 1]):
                    counts[k, j, ev_c[q]] += 1
                pending(npend, pend, k, j, r)
    for j in range(counts.shape[1]):
        if recv >> j & 1 and sent >= since[k, j, sender]:
            since[k, j, sender] = sent
            known[k, j, sender] = vp


@jit
def send(k, sender, op, r, t, draw, chan, state, tables, params):  # type: ignore[no-untyped-def]  # pragma: no cover
    # EventSearch._send: to every teammate in range, each kept with probability 1 - loss
    cam, error = state.cam, state.error
    vp_xy64 = tables.vp_xy64
    m = cam.shape[1]
    delay, loss, range2 = params.delay, params.loss, params.range2
    recv = 0
    s = cam[k, sender, 0]
    for j in range(m):
        if j != sender:
            if range2 >= 0.0:
                dx = vp_xy64[cam[k, j, 0], 0] - vp_xy64[s, 0]
                dy = vp_xy64[cam[k, j, 0], 1] - vp_xy64[s, 1]
                if not dx * dx + dy * dy <= range2:
                    continue
            recv |= 1 << j
    if loss > 0.0 and recv:
        for j in range(m):
            if recv >> j & 1 and not draw(chan[k]) >= loss:
                recv &= ~(1 << j)
    if not recv:
        return
    if delay == 0.0:
        deliver(k, sender, op, recv, r, t, state, tables)
    elif not push(k, state, t + delay, DELIVER, sender, op, r, recv, t):
        error[k] = TOO_MANY_EVENTS


@jit
def observe_one(k, state, tables, params, outputs, clean):  # type: ignore[no-untyped-def]  # pragma: no cover
    clocks, cam, due, w, tot = state.clocks, state.cam, state.due, state.w, state.tot
    counts, total, frac = state.counts, state.total, state.frac
    pend, npend, fresh, known = state.pend, state.npend, state.fresh, state.known
    ev_ptr, ev_c, dests = tables.ev_ptr, tables.ev_cells, tables.dests
    valid_looks, support = tables.valid_looks, tables.support
    vp_xy, pan_cs, tilt_n, zoom_n = tables.vp_xy, tables.pan_cs, tables.tilt, tables.zoom
    ob, oe, ov, om = outputs.belief, outputs.examined, outputs.vector, outputs.action_mask
    i = due[k]
    row = i if params.channel else 0  # the knowledge row: the agent's own, or shared
    one = np.float32(1.0)
    # the belief map: Belief.cell_probabilities over the support
    wi = w[k, 2 + i]
    nb.scatter_scaled(ob[k], support, wi, 1.0 / tot[k, 2 + i], not clean[k])
    # the examined map: ExaminedEncoding.read, refreshed where E changed; E = plus - minus
    # (shared: every broadcast less the agent's own; else what it received, less zeros)
    fi = frac[k, i]
    if not params.channel:
        plus, minus = total[k], counts[k, i]
    else:
        plus, minus = counts[k, i], total[k]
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
    vec[6] = 1.0 - clocks[k, i] / params.budget
    vec[7] = wi[wi.size - 1] / tot[k, 2 + i]
    p = 8
    for j in range(cam.shape[1]):
        if j != i:
            vec[p] = vp_xy[known[k, row, j], 0]
            vec[p + 1] = vp_xy[known[k, row, j], 1]
            p += 2
    vec[p] = 1.0
    # the action mask: EventSearch.allowed_actions
    mask = om[k]
    looks = fresh.shape[3]
    allowed = 0
    if params.no_repeats:
        for mv in range(dests.shape[1]):
            d = dests[v, mv]
            for f in range(looks):
                x = fresh[k, row, d, f]
                mask[mv * looks + f] = x
                allowed += x != 0
    if allowed == 0:
        for a in range(mask.size):
            mask[a] = valid_looks[v, a]


@jit
def complete(k, j, op, r, end, draw, states, chan, state, tables, params, acc):  # type: ignore[no-untyped-def]  # pragma: no cover
    # EventSearch._complete of agent j's operation op (look row r) in copy k
    live, ev_n, seq = state.live, state.ev_n, state.seq
    w, tot, logs = state.w, state.tot, state.logs
    executed, target, found_by = state.executed, state.target, state.found_by
    found_time, error, hit_row = state.found_time, state.error, state.hit_row
    upd_ptr, upd_pos, upd_val = tables.upd_ptr, tables.upd_pos, tables.upd_val
    row_ptr, row_c, row_b = tables.row_ptr, tables.row_cells, tables.row_b
    gain, gain_p = acc.gain, acc.gain_p
    budget = params.budget
    if not (params.no_repeats and executed[k, r]):  # not a repeat (which carries nothing)
        executed[k, r] = True
        hit = False
        tg = target[k]
        a, z = row_ptr[r], row_ptr[r + 1]
        if tg < params.n:  # inside the region (n: outside)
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
            ev_n[k] = 0  # messages on their way are never delivered
            return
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
                error[k] = CERTAIN_DETECTION
                return
        late = 1.0 - end / budget
        gain[k] += p[0] * late
        gain_p[k] += p[1] * mass
    if params.channel:  # the failure message
        send(k, j, op, r, end, draw, chan, state, tables, params)
    if not push(k, state, end, DECIDE, j, seq[k], 0, 0, 0.0):
        error[k] = TOO_MANY_EVENTS
    seq[k] += 1


@jit
def step(draw, states, chan, actions, state, tables, params, acc, outputs, clean):  # type: ignore[no-untyped-def]  # pragma: no cover
    clocks, last, now, cam, live = state.clocks, state.last, state.now, state.cam, state.live
    ev_t, ev_key, ev_row = state.ev_t, state.ev_key, state.ev_row
    ev_recv, ev_sent, ev_n = state.ev_recv, state.ev_sent, state.ev_n
    seq, due, counts, total = state.seq, state.due, state.counts, state.total
    pend, npend, fresh, known = state.pend, state.npend, state.fresh, state.known
    heard, found_by, error = state.heard, state.found_by, state.error
    nbr, parts, path = tables.neighbours, tables.parts, tables.travel
    pan_t, tilt_t, zoom_t = tables.pan_time, tables.tilt_time, tables.zoom_time
    rec_t, fixed = tables.rec_time, tables.fixed_time
    ev_ptr, ev_c = tables.ev_ptr, tables.ev_cells
    executed_out = acc.executed
    looks = parts.shape[0]
    budget, tol, channel = params.budget, params.tol, params.channel
    m = clocks.shape[1]
    for k in range(actions.size):
        a = due[k]
        move, look = actions[k] // looks, actions[k] % looks
        cv, cp, ct, cz = cam[k, a, 0], cam[k, a, 1], cam[k, a, 2], cam[k, a, 3]
        vp = nbr[cv, move]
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
            op = seq[k]
            seq[k] += 1
            if op >= heard.shape[1]:
                error[k] = TOO_MANY_OPERATIONS
            if not channel:  # the intention reaches every teammate now
                for i in range(m):
                    if i != a:
                        pending(npend, pend, k, i, r)
                row, tot_e = counts[k, a], total[k]
                for q in range(ev_ptr[r], ev_ptr[r + 1]):
                    row[ev_c[q]] += 1
                    tot_e[ev_c[q]] += 1
                fresh[k, 0, vp, look] = 0
                known[k, 0, a] = vp
            elif error[k] == NO_ERROR:
                fresh[k, a, vp, look] = 0
                send(k, a, op, r, start, draw, chan, state, tables, params)
            if not push(k, state, end, COMPLETE, a, op, r, 0, start):
                error[k] = TOO_MANY_EVENTS
        # EventSearch._next: completions and deliveries until a decision is due or the end
        due[k] = -1
        while found_by[k] < 0 and error[k] == NO_ERROR:
            e = earliest(k, state)
            if e < 0:
                break
            t, kind, agent, s = ev_t[k, e], ev_key[k, e, 0], ev_key[k, e, 1], ev_key[k, e, 2]
            r, recv, sent = ev_row[k, e], ev_recv[k, e], ev_sent[k, e]
            last_e = ev_n[k] - 1  # removed: the last pending event takes its place
            ev_t[k, e] = ev_t[k, last_e]
            for x in range(3):
                ev_key[k, e, x] = ev_key[k, last_e, x]
            ev_row[k, e], ev_recv[k, e], ev_sent[k, e] = (
                ev_row[k, last_e],
                ev_recv[k, last_e],
                ev_sent[k, last_e],
            )
            ev_n[k] = last_e
            now[k] = t
            if kind == COMPLETE:
                complete(k, agent, s, r, t, draw, states, chan, state, tables, params, acc)
            elif kind == DELIVER:
                deliver(k, agent, s, recv, r, sent, state, tables)
            else:
                due[k] = agent
                break
        if due[k] >= 0:
            observe_one(k, state, tables, params, outputs, clean)
            clean[k] = True


@jit
def observe(ks, state, tables, params, outputs, clean):  # type: ignore[no-untyped-def]  # pragma: no cover
    for k in ks:
        observe_one(k, state, tables, params, outputs, clean)
        clean[k] = True
