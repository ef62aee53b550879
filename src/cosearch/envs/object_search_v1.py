"""``object_search_v1``: the asynchronous collaborative object search environment (PettingZoo).

One step is one decision of the agent due to decide, in simulated-time order; see
:class:`ObjectSearchV1Env` for the spec and :mod:`cosearch.envs.wrappers` for the
``observation_layout`` and ``finished`` arguments.
"""

from __future__ import annotations

from cosearch.envs.object_search_async import ObjectSearchV1AEC, ObjectSearchV1Env
from cosearch.envs.wrappers import wrap

__all__ = ["ObjectSearchV1AEC", "ObjectSearchV1Env", "env", "parallel_env", "raw_env"]


def parallel_env(
    scenario="office",
    render_mode=None,
    observation_layout: str = "dict",
    finished: str = "wait",
    **kwargs,
):
    """The ParallelEnv (one decision per step); see :class:`ObjectSearchV1Env`. Finished
    agents wait for the team by default (``finished="wait"``; ``"leave"``: the plain env);
    see :mod:`cosearch.envs.wrappers`."""
    env = ObjectSearchV1Env(scenario=scenario, render_mode=render_mode, **kwargs)
    return wrap(env, observation_layout, finished)


def raw_env(scenario="office", render_mode=None, **kwargs) -> ObjectSearchV1AEC:
    """The native AEC env, without PettingZoo's order enforcing."""
    return ObjectSearchV1AEC(scenario, render_mode, **kwargs)


def env(scenario="office", render_mode=None, **kwargs):
    """The native AEC env (``agent_selection`` = the agent due), order-enforcing."""
    from pettingzoo.utils import wrappers

    return wrappers.OrderEnforcingWrapper(raw_env(scenario, render_mode, **kwargs))
