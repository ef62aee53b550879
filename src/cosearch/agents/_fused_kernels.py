"""The numba kernels of :mod:`cosearch.agents.fused_scoring` (imported when first used:
numba is part of the train extra).

fastmath allows reassociation only (the sums over actions vectorise; nothing is assumed
about NaN or inf). Every helper is inlined at numba's level, so each kernel is one LLVM
function, compiled alike in every process: with helpers called across functions, a fresh
compile and numba's cached code rounded the sums differently (tests/test_fused_scoring.py).
"""

from __future__ import annotations

import numba
import numpy as np

from cosearch._kernels import njit_cached

FAST = {"reassoc"}


@njit_cached(nogil=True, inline="always")
def relu(z):  # pragma: no cover
    # NaN stays NaN, as torch's ReLU keeps it (``z if z > 0 else 0`` would return 0)
    return np.float32(0.0) if z <= np.float32(0.0) else z


@njit_cached(nogil=True, inline="always")
def transposed(x, b):  # pragma: no cover
    # sample b's rows as (features, actions): the loops below run along actions
    n_a, n_f = x.shape[1], x.shape[2]
    xt = np.empty((n_f, n_a), dtype=np.float32)
    for a in range(n_a):
        for k in range(n_f):
            xt[k, a] = x[b, a, k]
    return xt


@njit_cached(nogil=True, inline="always")
def embedding(xt, w_t, c, h, z):  # pragma: no cover
    # z[a] = x[a] . W[h] + c[h]: hidden unit h before its ReLU, for every action
    z[:] = c[h]
    for k in range(xt.shape[0]):
        wk = w_t[k, h]
        for a in range(z.size):
            z[a] += xt[k, a] * wk


@njit_cached(nogil=True, parallel=True)
def forward(x, w_t, c, u, out):  # pragma: no cover
    n_b, n_a = out.shape
    for b in numba.prange(n_b):
        xt = transposed(x, b)
        z = np.empty(n_a, dtype=np.float32)
        s = np.zeros(n_a, dtype=np.float32)
        for h in range(c.size):
            embedding(xt, w_t, c, h, z)
            uh = u[b, h]
            for a in range(n_a):
                s[a] += relu(z[a]) * uh
        out[b] = s


@njit_cached(nogil=True, parallel=True, fastmath=FAST)
def backward(x, w_t, c, u, grad, grad_u, grad_w, grad_c):  # pragma: no cover
    # per-sample sums; the caller adds them over the batch
    n_b, n_a = grad.shape
    zero = np.float32(0.0)
    for b in numba.prange(n_b):
        xt = transposed(x, b)
        z = np.empty(n_a, dtype=np.float32)
        t = np.empty(n_a, dtype=np.float32)  # the gradient at unit h's input, over u[b, h]
        for h in range(c.size):
            embedding(xt, w_t, c, h, z)
            su = sc = zero
            for a in range(n_a):
                ga = grad[b, a]
                ta = zero if z[a] <= zero else ga  # ReLU's gradient, as torch's (NaN passes)
                t[a] = ta
                su += ga * relu(z[a])
                sc += ta
            uh = u[b, h]
            grad_u[b, h] = su
            grad_c[b, h] = sc * uh
            for k in range(xt.shape[0]):
                sw = zero
                for a in range(n_a):
                    sw += t[a] * xt[k, a]
                grad_w[b, k, h] = sw * uh
