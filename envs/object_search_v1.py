"""``object_search_v1``: the asynchronous collaborative object search environment (PettingZoo).

One step is one decision of the agent due to decide, in simulated-time order; see
:class:`ObjectSearchV1Env` for the spec.
"""

from __future__ import annotations

from cosearch.envs.object_search_async import ObjectSearchV1AEC, ObjectSearchV1Env

__all__ = ["ObjectSearchV1AEC", "ObjectSearchV1Env", "env", "parallel_env", "raw_env"]


def parallel_env(scenario="office", render_mode=None, **kwargs) -> ObjectSearchV1Env:
    """The native ParallelEnv (one decision per step); see :class:`ObjectSearchV1Env`."""
    return ObjectSearchV1Env(scenario=scenario, render_mode=render_mode, **kwargs)


def raw_env(scenario="office", render_mode=None, **kwargs) -> ObjectSearchV1AEC:
    """The native AEC env, without PettingZoo's order enforcing."""
    return ObjectSearchV1AEC(scenario, render_mode, **kwargs)


def env(scenario="office", render_mode=None, **kwargs):
    """The native AEC env (``agent_selection`` = the agent due), order-enforcing."""
    from pettingzoo.utils import wrappers

    return wrappers.OrderEnforcingWrapper(raw_env(scenario, render_mode, **kwargs))
