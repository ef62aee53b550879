"""The ``action_features`` observation: one row per action, built by name from the raw
quantities the core computes (:class:`cosearch.search.ActionValues`)."""

from __future__ import annotations

import numpy as np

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
    invalid move), ``max_step`` the longest lattice step in metres."""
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
