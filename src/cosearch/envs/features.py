"""The ``action_features`` observation: one row per action, built by name from the raw
quantities the core computes (:class:`cosearch.search.ActionValues`)."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from cosearch import _kernels
from cosearch.search import ActionValues

ACTION_FEATURES = (
    "p_own",  # P(f) on the own belief / the best action's
    "p_new",  # P(f) on cells no teammate examined / the best action's
    "log_p_new",  # 1 + log10(P_new) / 6, clipped to [0, 1]
    "time",  # t(f) / the slowest feasible action's
    "fits",  # 1 if the move is valid and t(f) fits in the remaining budget
    "rate",  # P_new / t(f) / the best action's
    "sensible",  # S_prob over unexamined cells at the destination / the best viewpoint's
    "closer",  # metres gained towards the best viewpoint / the longest lattice step
)
N_ACTION_FEATURES = len(ACTION_FEATURES)
_COLUMN = {name: k for k, name in enumerate(ACTION_FEATURES)}


def _relative(x: np.ndarray, top: float | None = None) -> np.ndarray:
    """x / max(x) (or / top), 0 where the maximum is 0."""
    top = float(x.max()) if top is None else top
    return x / top if top > 0.0 else np.zeros_like(x)


def action_feature_rows(values: ActionValues, dests: np.ndarray, max_step: float) -> np.ndarray:
    """(moves x looks, 8) float32 rows of ACTION_FEATURES in the order of the Discrete index,
    from one agent's action values; ``dests`` are its moves' destination viewpoints (-1:
    invalid move), ``max_step`` the longest lattice step in metres. In one compiled pass
    once the core's kernels are compiled (:mod:`cosearch._kernels`), else in numpy: the
    same values bit for bit."""
    if not _kernels.compiled():
        return action_feature_rows_numpy(values, dests, max_step)
    out = np.empty((*values.time.shape, N_ACTION_FEATURES), np.float32)
    log_p = np.log10(values.p_new + 1e-12)  # numpy's log10 in both paths (libm's may differ)
    sens = values.sensible[np.maximum(dests, 0)] * (dests >= 0)
    closer = np.ascontiguousarray(values.closer, dtype=np.float64)
    _rows_kernel()(
        *(np.ascontiguousarray(x) for x in (values.p_own, values.p_new, log_p, values.time)),
        np.ascontiguousarray(values.fits),
        sens,
        float(values.sensible.max()),
        closer,
        float(max_step),
        out,
    )
    return out.reshape(-1, N_ACTION_FEATURES)


def action_feature_rows_numpy(
    values: ActionValues, dests: np.ndarray, max_step: float
) -> np.ndarray:
    """:func:`action_feature_rows` in numpy (the reference the compiled pass must equal)."""
    out = np.zeros((*values.time.shape, N_ACTION_FEATURES), np.float32)

    def put(name: str, column: np.ndarray) -> None:
        out[..., _COLUMN[name]] = column

    fits = values.fits
    if fits.any():
        rate = np.where(fits, values.p_new / np.where(fits, values.time, 1.0), 0.0)
        put("p_own", _relative(np.where(fits, values.p_own, 0.0)))
        put("p_new", _relative(np.where(fits, values.p_new, 0.0)))
        put("log_p_new", np.clip(1.0 + np.log10(values.p_new + 1e-12) / 6.0, 0.0, 1.0) * fits)
        put("time", np.where(fits, values.time, 0.0) / values.time[fits].max())
        put("rate", _relative(rate))
    put("fits", fits)
    sens = values.sensible[np.maximum(dests, 0)] * (dests >= 0)
    put("sensible", _relative(sens, values.sensible.max())[:, None])
    put("closer", np.clip(values.closer / max_step, -1.0, 1.0)[:, None])
    return out.reshape(-1, N_ACTION_FEATURES)


@functools.cache
def _rows_kernel() -> Any:
    """The compiled pass of :func:`action_feature_rows` (numba imported on first use)."""
    from cosearch._kernels import njit_cached

    # error_model="numpy": a division by zero gives inf / nan as numpy's does, not an error
    @njit_cached(nogil=True, error_model="numpy")
    def rows(p_own, p_new, lp, time, fits, sens, sens_top, closer, step, out):  # pragma: no cover
        moves, looks = time.shape
        top_own = top_new = top_rate = top_time = 0.0
        any_fits = False
        for m in range(moves):
            for f in range(looks):
                if fits[m, f]:
                    if not any_fits:
                        top_time = time[m, f]
                    any_fits = True
                    top_own = max(top_own, p_own[m, f])
                    top_new = max(top_new, p_new[m, f])
                    top_rate = max(top_rate, p_new[m, f] / time[m, f])
                    top_time = max(top_time, time[m, f])
        for m in range(moves):
            s = sens[m] / sens_top if sens_top > 0.0 else 0.0
            c = min(max(closer[m] / step, -1.0), 1.0)
            for f in range(looks):
                row = out[m, f]
                ok = fits[m, f]
                if ok:
                    row[0] = p_own[m, f] / top_own if top_own > 0.0 else 0.0
                    row[1] = p_new[m, f] / top_new if top_new > 0.0 else 0.0
                    row[2] = min(max(1.0 + lp[m, f] / 6.0, 0.0), 1.0)
                    row[3] = time[m, f] / top_time
                    rate = p_new[m, f] / time[m, f]
                    row[5] = rate / top_rate if top_rate > 0.0 else 0.0
                else:
                    row[0] = row[1] = row[2] = row[3] = row[5] = 0.0
                row[4] = 1.0 if ok else 0.0
                row[6] = s
                row[7] = c

    return rows
