"""``object_search_v0``: the collaborative object search environment (PettingZoo)."""

from __future__ import annotations

from pettingzoo.utils import parallel_to_aec
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from cosearch.envs.object_search import ObjectSearchEnv
from cosearch.envs.wrappers import wrap

__all__ = ["ObjectSearchEnv", "env", "parallel_env", "raw_env"]


def parallel_env(
    scenario="office",
    render_mode=None,
    observation_layout: str = "dict",
    finished: str = "leave",
    **kwargs,
):
    """The native ParallelEnv; see :class:`ObjectSearchEnv` for the arguments and
    :mod:`cosearch.envs.wrappers` for ``observation_layout`` and ``finished``."""
    env = ObjectSearchEnv(scenario=scenario, render_mode=render_mode, **kwargs)
    return wrap(env, observation_layout, finished)


def raw_env(scenario="office", render_mode=None, **kwargs):
    """The AEC env derived from the ParallelEnv, without PettingZoo's order enforcing."""
    return parallel_to_aec_wrapper(parallel_env(scenario, render_mode, **kwargs))


def env(scenario="office", render_mode=None, **kwargs):
    """The AEC env (``parallel_to_aec``, order-enforcing)."""
    return parallel_to_aec(parallel_env(scenario, render_mode, **kwargs))
